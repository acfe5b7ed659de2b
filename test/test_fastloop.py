"""The fast loop (ROS-free): the same samples as the offline batch loop whatever the
pacing, a live gain change whole at one stated sample within the slew limit, the
e-stop and a missing reference ramping to the safe voltage, the ring's hand-out.
No wall-clock speed is asserted (scripts/bench_fastloop.py measures it)."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest

from pea_stage.backends.fastloop import (C_ACTIVE, C_REF_VALID, F_FAULT, F_K, F_U, F_X, F_Y,
                                         FAULT_ESTOP, FAULT_REFERENCE, FastLoop,
                                         bare_lateness_us)
from pea_stage.backends.safety_config import SafetyConfig
from pea_stage.core.batch.loop import simulate_batch
from pea_stage.core.kernels.step import LawTables
from pea_stage.core.closed_loop import simulate_position_feedback
from pea_stage.core.errors import ParameterError
from pea_stage.core.model import StageModel
from pea_stage.core.position_pid import PositionPid
from pea_stage.core.reference import published_complex
from pea_stage.core.robust_ntsmc import RobustDesign, RobustNtsmc
from pea_stage.stages import load_stage

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

PERIOD = 1e-4
LIMITS = dict(u_min=-4.0, u_max=20.0)
SLEW = 1e4  # V/s


def stage():
    return load_stage("realistic").build(StageModel(), period=PERIOD)


def robust(**changes):
    return RobustNtsmc(replace(RobustDesign(), **changes), StageModel(), period=PERIOD,
                       slew_rate=SLEW, **LIMITS)


def limits(**changes):
    return SafetyConfig(**({"period": PERIOD} | LIMITS | {"slew_rate": SLEW} | changes))


WAIT_S = 60.0  # a 0.3–0.6 s run on a loaded machine takes well under this


def wait_until(loop, condition, what: str, timeout: float = WAIT_S, each=None) -> None:
    """Poll ``condition()`` (calling ``each()`` between polls) until it holds; fail with
    ``what`` and the loop's state after ``timeout`` s, or at once when the loop's thread
    has ended (a dead loop never hangs the suite)."""
    deadline = time.monotonic() + timeout
    while True:
        alive = loop._thread is not None and loop._thread.is_alive()  # before the look
        if condition():
            return
        if not alive or time.monotonic() >= deadline:
            why = f"timed out after {timeout:g} s" if alive else "the loop's thread ended"
            raise AssertionError(f"{what}: {why} (written {loop.written}, done {loop.done}, "
                                 f"error {loop.error!r})")
        if each is not None:
            each()
        time.sleep(0.005)


@pytest.mark.parametrize("make_law", [robust, lambda: PositionPid(period=PERIOD, **LIMITS)],
                         ids=["robust_ntsmc", "pid_ff"])
@pytest.mark.parametrize("paced", [False, True], ids=["unpaced", "paced"])
def test_the_loop_gives_the_offline_samples_whatever_the_pacing(make_law, paced):
    reference = published_complex(0.2)
    loop = FastLoop(make_law(), stage(), reference, limits=limits(), x0=5.0, v0=-2.0,
                    paced=paced)
    loop.start().join(timeout=60)
    assert loop.done and loop.error is None
    records = loop.drain()
    offline = simulate_batch([make_law()], reference, [stage()], period=PERIOD, x0=5.0, v0=-2.0)
    assert records.shape[0] == offline.t.size == loop.count
    np.testing.assert_array_equal(records[:, F_K], np.arange(loop.count))
    np.testing.assert_array_equal(records[:, F_U], offline.u[0])
    np.testing.assert_array_equal(records[:, F_Y], offline.y[0])
    np.testing.assert_array_equal(records[:, F_X], offline.x[0])
    assert not np.any(records[:, F_FAULT])


def test_the_loop_reports_the_adapted_gain_the_single_run_law_ends_at():
    reference = published_complex(0.5)  # the fit starts after 0.3 s
    loop = FastLoop(robust(gain_adaptation_s=0.25), stage(), reference, limits=limits(),
                    x0=5.0, v0=-2.0, paced=False)
    loop.start().join(timeout=60)
    assert loop.done and loop.error is None
    single = robust(gain_adaptation_s=0.25)
    simulate_position_feedback(single, reference, stage(), period=PERIOD, x0=5.0, v0=-2.0)
    factor = loop.law_status["input_gain_factor"]
    assert factor != 1.0
    assert factor == pytest.approx(single.input_gain / single.b0, rel=1e-12)
    loop.set_law(robust(gain_adaptation_s=0.0))  # off: the law's gain is b0·b0_scale again
    assert loop.law_status == {"input_gain_factor": 1.0}
    pid = FastLoop(PositionPid(period=PERIOD, **LIMITS), stage(), reference, limits=limits())
    assert pid.law_status == {}


def test_a_live_gain_change_takes_effect_whole_at_the_sample_it_states():
    reference = published_complex(0.6)
    new = robust(control_bandwidth_hz=150.0, observer_bandwidth_hz=300.0)
    loop = FastLoop(robust(), stage(), reference, limits=limits(), x0=5.0, v0=-2.0).start()
    drained = []
    wait_until(loop, lambda: loop.written >= 1000, "1000 samples written")  # change it live
    loop.set_law(new)
    wait_until(loop, lambda: loop.done, "the run's end", each=lambda: drained.append(loop.drain()))
    assert loop.join(timeout=10), "the loop's thread did not end after its run"
    drained.append(loop.drain())
    records = np.concatenate(drained)
    at = loop.applied_at
    assert 1000 <= at < loop.count
    np.testing.assert_array_equal(records[:, F_K], np.arange(loop.count))  # none lost
    assert np.max(np.abs(np.diff(records[:, F_U]))) <= SLEW * PERIOD * (1 + 1e-12)
    # the offline twin: the same change scheduled at that sample gives every sample
    twin = FastLoop(robust(), stage(), reference, limits=limits(), x0=5.0, v0=-2.0,
                    paced=False)
    twin.set_law(new, at_sample=at)
    twin.run()
    np.testing.assert_array_equal(twin.drain()[:, F_U], records[:, F_U])
    # and the old gains hold up to that sample, not one after
    unchanged = FastLoop(robust(), stage(), reference, limits=limits(), x0=5.0, v0=-2.0,
                         paced=False).run().drain()
    np.testing.assert_array_equal(unchanged[:at, F_U], records[:at, F_U])
    assert not np.array_equal(unchanged[at:at + 50, F_U], records[at:at + 50, F_U])


def test_a_gain_change_of_another_law_or_period_is_refused():
    loop = FastLoop(robust(), stage(), published_complex(0.01), limits=limits(), paced=False)
    with pytest.raises(ParameterError, match="robust_ntsmc at 0.0001 s"):
        loop.set_law(PositionPid(period=PERIOD, **LIMITS))
    with pytest.raises(ParameterError, match="the running law"):
        loop.set_law(RobustNtsmc(period=2 * PERIOD, slew_rate=SLEW, **LIMITS))


@pytest.mark.parametrize("fault", ["estop", "reference"])
def test_a_fault_ramps_to_the_safe_voltage_at_the_slew_limit_and_stays(fault):
    safe = 1.0
    loop = FastLoop(robust(), stage(), published_complex(0.1), x0=5.0, v0=-2.0,
                    limits=limits(safe_voltage=safe, slew_rate=2e3), paced=False)
    if fault == "reference":
        loop.ctrl[C_REF_VALID] = 300  # the reference ends there
    else:
        loop.estop()
    records = loop.run().drain()
    u, faults = records[:, F_U], records[:, F_FAULT]
    first = int(np.argmax(faults != 0))
    assert faults[first] == (FAULT_REFERENCE if fault == "reference" else FAULT_ESTOP)
    assert np.all(faults[first:] == faults[first])  # stays safe
    assert np.max(np.abs(np.diff(u))) <= 2e3 * PERIOD * (1 + 1e-12)
    assert u[-1] == pytest.approx(safe, abs=1e-12)


def test_the_ring_hands_out_every_record_once_and_counts_what_a_slow_reader_lost():
    loop = FastLoop(robust(), stage(), published_complex(0.05), limits=limits(), paced=False,
                    ring_size=128)
    loop.run()
    records = loop.drain()
    assert records.shape[0] == 128 and loop.lost == loop.count - 128
    np.testing.assert_array_equal(records[:, F_K], np.arange(loop.count - 128, loop.count))
    assert loop.drain().shape[0] == 0


def test_limits_are_checked_with_expected_and_found():
    with pytest.raises(ParameterError, match="limits = .*allowed a SafetyConfig"):
        FastLoop(robust(), stage(), published_complex(0.01), limits=LIMITS, paced=False)
    with pytest.raises(ParameterError, match="limits.period = 0.001 is invalid: allowed "
                       "the law's period 0.0001 s"):
        FastLoop(robust(), stage(), published_complex(0.01), limits=limits(period=1e-3),
                 paced=False)
    with pytest.raises(ParameterError, match="late_threshold_us = -1.0 is invalid: allowed "
                       ">= 0 µs"):
        FastLoop(robust(), stage(), published_complex(0.01), limits=limits(),
                 late_threshold_us=-1.0, paced=False)


def test_the_bare_loop_reports_the_lateness_of_every_deadline():
    begin = time.perf_counter()
    lateness = bare_lateness_us(10_000.0, 0.05)
    elapsed_us = (time.perf_counter() - begin) * 1e6
    assert lateness.shape == (500,) and np.all(np.isfinite(lateness))
    assert np.all(lateness >= 0.0)  # a wait never returns before its deadline
    # each value is a clock read after the deadline, so almost never 0 ns exactly:
    # measured here 0–2 of 500 at 0 (min 0.003 µs, median 29–34 µs, max 110–608 µs on
    # a shared, loaded machine); an array of zeros, or one never written, fails
    assert np.count_nonzero(lateness > 0.0) >= 450, np.count_nonzero(lateness > 0.0)
    # the wake-ups (deadline k·100 µs + lateness) come in order, and the last one
    # within the call's own wall time: not numbers from elsewhere
    wake_us = np.arange(500) * 100.0 + lateness
    assert np.all(np.diff(wake_us) >= 0.0)
    assert wake_us[-1] < elapsed_us, (wake_us[-1], elapsed_us)


def test_the_law_object_the_batch_loop_and_the_fast_loop_give_the_same_voltages():
    from pea_stage.core.closed_loop import simulate_position_feedback

    reference = published_complex(0.3)
    single = simulate_position_feedback(robust(), reference, stage(), period=PERIOD, x0=5.0,
                                        v0=-2.0)
    batch = simulate_batch([robust()], reference, [stage()], period=PERIOD, x0=5.0, v0=-2.0)
    fast = FastLoop(robust(), stage(), reference, limits=limits(), x0=5.0, v0=-2.0,
                    paced=False).run().drain()
    assert np.max(np.abs(single.u - batch.u[0])) <= 1e-12
    assert np.max(np.abs(single.u - fast[:, F_U])) <= 1e-12


def test_two_gain_changes_in_a_row_both_take_effect_one_after_the_other():
    first, second = robust(control_bandwidth_hz=200.0), robust(control_bandwidth_hz=150.0)
    loop = FastLoop(robust(), stage(), published_complex(0.3), limits=limits(), x0=5.0, v0=-2.0)
    loop.start()
    wait_until(loop, lambda: loop.written >= 500, "500 samples written")
    loop.set_law(first)
    loop.set_law(second)  # waits until the loop has taken the first
    assert loop.join(timeout=30) and loop.error is None
    in_use = int(loop.ctrl[C_ACTIVE])
    expected = LawTables([second])  # its limit rows narrowed to the loop's safety config
    expected.set_limits(loop.limits.u_min, loop.limits.u_max, loop.limits.slew_rate * loop.period)
    np.testing.assert_array_equal(loop._tables[0][in_use], expected.P)
    assert 500 <= loop.applied_at < loop.count
