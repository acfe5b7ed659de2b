"""The plant's hardware loop on its own (no ROS): life cycle, safety layer, fault
recovery with back-off (inline and in a worker thread), the emergency ramp, the ramp
from the device's present voltage, the stop ramp and latency statistics."""

from __future__ import annotations

import math
import threading

import pytest
from hypothesis import given, settings, strategies as st

from pea_stage.backends.base import BackendInfo, Measurement
from pea_stage.backends.errors import BackendFault
from pea_stage.backends.loop import HardwareLoop, LoopConfig, LoopState, LoopStateError
from pea_stage.backends.loop_config import TRANSITIONS
from pea_stage.backends.safety_config import SafetyConfig, State
from pea_stage.backends.sim import SimBackend
from pea_stage.core.errors import ParameterError

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

RATE = 1000.0
PERIOD = 1.0 / RATE


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class FakeBackend:
    """A device with limits [-4, 20] V; read fails while ``failing``; every call and
    every voltage it took are recorded."""

    name = "fake"

    def __init__(self, *, present: float | None = None, blind: bool = False) -> None:
        self.calls: list[str] = []
        self.voltages: list[float] = []
        self.failing = False
        self.recover = True
        self.on_error_gate: threading.Event | None = None
        self.in_on_error = threading.Event()
        self._present = present
        self.x = 0.0
        self.u = 0.0
        if blind:
            self.emergency_write = self._emergency_write
        if present is not None:
            self.activate_from_present = self._activate_from_present

    def configure(self) -> BackendInfo:
        self.calls.append("configure")
        return BackendInfo("fake", -4.0, 20.0, 0.0, 100.0, 2000.0, False, "a fake device")

    def activate(self) -> None:
        self.calls.append("activate")
        self._apply(0.0)

    def _activate_from_present(self) -> float:
        self.calls.append("activate_from_present")
        return self.u if self._present is None else self._present

    def read(self) -> Measurement:
        self.calls.append("read")
        if self.failing:
            raise BackendFault("injected: sensor cable unplugged", code=42)
        self.x += 1e-3  # a noisy sensor never repeats
        return Measurement(5.0 * self.u + self.x)

    def _apply(self, u: float) -> None:
        assert -4.0 <= u <= 20.0, u
        self.u = u
        self.voltages.append(u)

    def write(self, u: float) -> None:
        self.calls.append("write")
        self._apply(u)

    def _emergency_write(self, u: float) -> bool:
        self.calls.append("emergency_write")
        self._apply(u)
        return True

    def advance(self, dt: float) -> None:
        pass

    def deactivate(self) -> None:
        self.calls.append("deactivate")
        self._apply(0.0)

    def on_error(self, error: Exception) -> bool:
        self.calls.append("on_error")
        self.in_on_error.set()
        if self.on_error_gate is not None:
            self.on_error_gate.wait(30)
        self._present = self.u if self._present is not None else None
        return self.recover and not self.failing

    def shutdown(self) -> None:
        self.calls.append("shutdown")


def make_loop(backend, *, slew=1e4, realtime=True, threaded=False, clock=None, **safety):
    config = SafetyConfig(period=PERIOD, u_min=-5.0, u_max=20.0, slew_rate=slew,
                          watchdog_periods=100_000, resume_periods=3, **safety)
    loop_config = LoopConfig(rate_hz=RATE, realtime=realtime, recovery_backoff_s=0.1,
                             recovery_backoff_max_s=0.4, threaded_recovery=threaded)
    lines: list[tuple[str, str]] = []
    loop = HardwareLoop(backend, config, loop_config, name="fake",
                        log=lambda level, text: lines.append((level, text)),
                        clock=clock or FakeClock())
    loop.lines = lines
    return loop


def run(loop, n, t0, u=None):
    """n periods from t0 (a command of u before each when given); the last time."""
    t = t0
    for _ in range(n):
        t += PERIOD
        if u is not None:
            loop.command(u, t)
        loop.tick(t, PERIOD)
    return t


def check_slew(voltages, step):
    for a, b in zip(voltages, voltages[1:]):
        assert abs(b - a) <= step * (1 + 1e-9) + 1e-12, f"{a} -> {b} V: more than {step} V"


def test_a_simulated_stage_runs_behind_the_safety_layer_and_ramps_to_safe_on_stop():
    backend = SimBackend(rate_hz=RATE, safe_voltage=0.0)
    loop = make_loop(backend, slew=2000.0)  # 2 V per period
    info = loop.configure()
    assert info.name == "sim" and loop.safety.limits.u_max == 20.0
    loop.activate(0.0)
    assert loop.safety.state is State.ACTIVE
    t = run(loop, 20, 0.0, u=10.0)
    assert loop.u == 10.0 and loop.measurement.position > 0
    assert loop.command(math.nan, t) is False  # rejected, never applied
    assert loop.u == 10.0
    ramp = loop.stop(t, sleep=False)
    assert ramp == 5  # 10 V at 2 V per period
    assert backend.u == 0.0


def test_the_loop_goes_through_its_states_and_refuses_an_illegal_change():
    """inactive → ramp_in → active → emergency_ramp → recovering → ramp_in → active →
    finalized, and nothing else: activate() twice, or anything after stop(), is refused."""
    assert set(TRANSITIONS) == set(LoopState)
    backend = FakeBackend(present=5.0, blind=True)
    loop = make_loop(backend, slew=2.0 * RATE)  # 2 V per period
    assert loop.state is LoopState.INACTIVE
    loop.configure()
    loop.activate(0.0)
    assert loop.state is LoopState.RAMP_IN and loop.ramping_in
    with pytest.raises(LoopStateError, match=r"activate\(\) needs the inactive state, "
                                             r"found ramp_in"):
        loop.activate(0.0)
    t = run(loop, 3, 0.0)  # 5 V → 3, 1, 0
    assert loop.state is LoopState.ACTIVE and backend.voltages[-3:] == [3.0, 1.0, 0.0]
    t = run(loop, 5, t, u=6.0)
    assert backend.u == 6.0
    backend.failing = True
    t = run(loop, 1, t)  # detected by the read; the write is the ramp's first step
    assert loop.state is LoopState.EMERGENCY_RAMP and backend.u == 4.0
    assert loop.broken is not None and loop.reset(t)[0] is False
    t = run(loop, 2, t)
    assert loop.state is LoopState.RECOVERING and backend.u == 0.0
    backend.failing = False
    t = run(loop, 1, t)  # on_error (inline) succeeds: the device holds 0 V
    assert loop.state is LoopState.ACTIVE and loop.broken is None and loop.recoveries == 1
    assert loop.stop(t, sleep=False) == 0
    assert loop.state is LoopState.FINALIZED and backend.calls[-1] == "shutdown"
    assert loop.stop(t, sleep=False) == 0 and backend.calls.count("shutdown") == 1
    with pytest.raises(LoopStateError, match="cannot go from finalized to active "
                                             r"\(allowed: none\)"):
        loop._enter(LoopState.ACTIVE)


def test_a_rate_above_the_backends_is_refused_and_the_backend_shut_down():
    backend = FakeBackend()
    config = SafetyConfig(period=1 / 5000.0)
    loop = HardwareLoop(backend, config, LoopConfig(rate_hz=5000.0), name="fake")
    with pytest.raises(ParameterError, match=r"rate_hz = 5000.0 is invalid: allowed "
                                             r"<= 2000 Hz, the fastest loop of backend 'fake'"):
        loop.configure()
    assert backend.calls[-1] == "shutdown"


@pytest.mark.parametrize("changes, name", [
    (dict(rate_hz=0.0), "rate_hz"), (dict(recovery_backoff_s=-1.0), "recovery_backoff_s"),
    (dict(recovery_backoff_s=2.0, recovery_backoff_max_s=1.0), "recovery_backoff_max_s"),
])
def test_a_bad_loop_configuration_names_the_value(changes, name):
    with pytest.raises(ParameterError, match=f"{name} = .* is invalid"):
        LoopConfig(**{"rate_hz": RATE, **changes})


def test_a_fault_ramps_to_safe_backs_off_and_recovers_when_it_clears():
    clock = FakeClock()
    backend = FakeBackend()
    loop = make_loop(backend, clock=clock)
    loop.configure()
    loop.activate(0.0)
    t = run(loop, 5, 0.0, u=8.0)
    backend.failing = True
    t = run(loop, 1, t)
    assert loop.broken is not None and "sensor cable unplugged" in loop.last_fault
    assert loop.safety.state is State.FAULT
    assert any(level == "error" and "backend fault" in text for level, text in loop.lines)
    assert loop.reset(t)[0] is False and "persists" in loop.reset(t)[1]
    tries = []
    for _ in range(40):  # 40 periods, 50 ms of back-off clock each
        clock.t += 0.05
        before = backend.calls.count("on_error")
        t = run(loop, 1, t, u=8.0)
        if backend.calls.count("on_error") > before:
            tries.append(clock.t)
    gaps = [b - a for a, b in zip(tries, tries[1:])]
    assert len(tries) >= 4 and gaps[-1] > gaps[0]  # backing off, not hammering
    assert max(gaps) <= 0.4 + 0.05 + 1e-9   # up to recovery_backoff_max_s
    assert "write" not in backend.calls[backend.calls.index("on_error"):]  # link left alone
    backend.failing = False
    clock.t += 1.0
    t = run(loop, 1, t)
    assert loop.broken is None and loop.recoveries == 1
    assert backend.calls.count("activate") == 2  # activated again after on_error
    assert any("backend recovered (recovery 1)" in text for _, text in loop.lines)
    t = run(loop, 5, t, u=8.0)  # a new command resumes control
    assert loop.safety.state is State.ACTIVE and loop.u == 8.0


def test_with_emergency_write_the_safe_voltage_is_reached_within_three_periods():
    """slew 8 V per period ≥ |20 V - 0 V| / 3 periods: at most 3 steps, none bigger."""
    backend = FakeBackend(blind=True)
    loop = make_loop(backend, slew=8.0 * RATE)
    loop.configure()
    loop.activate(0.0)
    t = run(loop, 10, 0.0, u=20.0)
    assert backend.u == 20.0
    backend.failing = True
    start = len(backend.voltages)
    t = run(loop, 5, t, u=20.0)
    after = backend.voltages[start:]
    assert after[:3] == [12.0, 4.0, 0.0]
    assert loop.safe_after_periods == 2  # detected by the read of the 1st step's period
    assert backend.calls.count("on_error") >= 1  # tried once the ramp was done
    check_slew(backend.voltages, 8.0)


def test_after_a_reconnection_the_loop_ramps_from_the_devices_voltage():
    """A link that could not take the emergency ramp: activate_from_present reports the
    held voltage, the loop ramps from there at the slew limit, commands ignored meanwhile."""
    backend = FakeBackend(present=0.0)
    loop = make_loop(backend, slew=2.0 * RATE)
    loop.configure()
    loop.activate(0.0)
    assert backend.calls.count("activate_from_present") == 1
    t = run(loop, 10, 0.0, u=9.0)
    assert backend.u == 9.0
    backend.failing = True
    t = run(loop, 1, t)
    backend.failing = False  # on_error succeeds; the device still holds 9 V
    start = len(backend.voltages)
    t = run(loop, 3, t, u=15.0)
    assert loop.ramping_in and loop.safety.state is State.INACTIVE
    t = run(loop, 6, t, u=15.0)
    ramp = backend.voltages[start:]
    assert ramp[:5] == [7.0, 5.0, 3.0, 1.0, 0.0]
    assert loop.ramp_in_periods == 5 and loop.recoveries == 1
    assert any("9 V after reconnecting" in text for _, text in loop.lines)
    t = run(loop, 20, t, u=15.0)  # then control resumes, slew-limited from 0 V
    assert backend.u == 15.0
    check_slew(backend.voltages, 2.0)


def test_a_threaded_on_error_leaves_the_loop_and_its_services_free():
    backend = FakeBackend()
    backend.on_error_gate = threading.Event()
    loop = make_loop(backend, threaded=True)
    loop.configure()
    loop.activate(0.0)
    t = run(loop, 5, 0.0, u=5.0)
    backend.failing = True
    t = run(loop, 1, t)
    t = run(loop, 1, t)  # starts the worker
    assert backend.in_on_error.wait(30)
    assert loop.recovering
    calls = len(backend.calls)
    t = run(loop, 20, t, u=5.0)  # the loop goes on without touching the backend
    assert backend.calls[calls:] == []
    ok, message = loop.estop(t)  # a service answers while on_error blocks
    assert ok and "e-stop latched" in message
    backend.failing = False
    backend.on_error_gate.set()
    for _ in range(2000):
        t = run(loop, 1, t)
        if loop.broken is None:
            break
        threading.Event().wait(0.005)
    assert loop.broken is None and loop.recoveries == 1
    assert loop.safety.state is State.ESTOP  # the latch survives the recovery
    assert loop.reset(t)[0] is True


def test_stop_waits_for_a_running_on_error_before_deactivating():
    backend = FakeBackend()
    backend.on_error_gate = threading.Event()
    loop = make_loop(backend, threaded=True)
    loop.configure()
    loop.activate(0.0)
    backend.failing = True
    t = run(loop, 2, 0.0)
    assert backend.in_on_error.wait(30)
    threading.Timer(0.2, backend.on_error_gate.set).start()
    loop.stop(t, sleep=False)
    assert backend.calls[-1] == "shutdown"
    assert backend.calls.index("on_error") < backend.calls.index("shutdown")


def test_latency_statistics_pair_each_command_with_the_measurement_it_used():
    loop = make_loop(FakeBackend())
    assert loop.take_latency() == {}
    for k in range(100):
        loop.note_published(k * 1_000_000)             # a measurement every 1 ms
        loop.note_command(k * 1_000_000 + 200_000,      # stamped 0.2 ms later
                          k * 1_000_000 + 300_000,      # arrives 0.1 ms after its stamp
                          k * 1_000_000 + 400_000 + k)  # written 0.4 ms after the reading
    stats = loop.take_latency()
    assert stats["latency_samples"] == 100
    assert stats["command_age_us_p50"] == pytest.approx(100.0)
    assert stats["measurement_to_write_us_max"] == pytest.approx(400.099)
    assert loop.take_latency() == {}  # cleared


@settings(max_examples=150, deadline=None)
@given(st.lists(st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.sampled_from(["fault", "clear", "gap", "estop", "reset"])), max_size=120))
def test_the_backend_never_gets_an_out_of_limit_or_over_slew_voltage(stream):
    """Arbitrary commands (NaN, inf, huge), faults, gaps and e-stops: every voltage the
    backend took (write, emergency write, ramp from the present voltage) is within
    [-4, 20] V and at most one slew step from the previous one."""
    backend = FakeBackend(present=0.0, blind=True)
    loop = make_loop(backend, slew=3.0 * RATE)
    loop.configure()
    loop.activate(0.0)
    t = 0.0
    for item in stream:
        t += PERIOD
        if item == "fault":
            backend.failing = True
        elif item == "clear":
            backend.failing = False
        elif item == "estop":
            loop.estop(t)
        elif item == "reset":
            loop.reset(t)
        elif item != "gap":
            loop.command(item, t)
        loop.tick(t, PERIOD)
    loop.stop(t, sleep=False)
    assert all(-4.0 <= u <= 20.0 for u in backend.voltages)
    # deactivate() applies the safe voltage at once: after the stop ramp, no jump left
    check_slew(backend.voltages, 3.0)


def test_a_fault_or_a_stop_during_the_ramp_from_the_devices_voltage_never_jumps():
    """Stopped mid-way through a ramp from the device's voltage: the ramp is finished
    first; a fault mid-way: the emergency ramp goes on from the last voltage sent."""
    for finish in ("stop", "fault"):
        backend = FakeBackend(present=12.0, blind=True)
        loop = make_loop(backend, slew=2.0 * RATE)
        loop.configure()
        loop.activate(0.0)  # the device holds 12 V: a ramp of 6 periods
        t = run(loop, 2, 0.0, u=5.0)
        assert loop.ramping_in and backend.voltages == [10.0, 8.0]
        if finish == "stop":
            loop.stop(t, sleep=False)
        else:
            backend.failing = True
            loop.safety.deactivate(t)  # (a write fails: the same path)
            loop._failed(BackendFault("injected"), t)
            t = run(loop, 6, t)
            assert loop.safe_after_periods == 4
        assert backend.voltages[:6] == [10.0, 8.0, 6.0, 4.0, 2.0, 0.0]
        check_slew(backend.voltages, 2.0)
