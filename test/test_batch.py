"""simulate_batch (pea_stage.core.batch) equals simulate_position_feedback run by run: the
batch loop and the single-run loop drive the same kernels, through different loops."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from pea_stage.core.baselines import make_baseline
from pea_stage.core.batch import available_backends, simulate_batch
from pea_stage.core.closed_loop import simulate_position_feedback
from pea_stage.core.errors import ParameterError
from pea_stage.core.reference import StepReference, published_complex
from pea_stage.core.robust_ntsmc import ROBUST_1KHZ, RobustDesign, RobustNtsmc
from pea_stage.core.sign_smc import SignSmc, SignSmcGains
from pea_stage.presets import law_gains
from pea_stage.stages import load_stage

ROOT = Path(__file__).resolve().parents[1]
PERIOD = 1e-4
PRESETS = ("nominal", "realistic", "realistic_a0_minus10", "realistic_delay", "realistic_mode2")
DESIGNS = (RobustDesign(), RobustDesign(control_bandwidth_hz=200.0),
           RobustDesign(observer_bandwidth_hz=400.0, extended_states=1),
           RobustDesign(k1=0.0, k2=0.0, eta2=0.0), RobustDesign(b0_scale=1.2))
U_MAX = (20.0, 20.0, 12.0, 20.0, 15.0)  # per run: two runs saturate on the step
TUNED = {name: law_gains(name, 10_000.0)[0] for name in ("pid_ff", "irc_pi", "sign_smc")}
KINDS = ["robust_ntsmc", "pid_ff", "irc_pi", "sign_smc"]
REFERENCES = {
    "complex": published_complex(0.1),
    "step": StepReference(100.0, t_step=0.005, duration=0.04),  # saturates the drive
}


def stages():
    out = []
    for i, name in enumerate(PRESETS):
        config = load_stage(name)
        out.append(replace(config, sensor=replace(config.sensor, seed=3 + 5 * i))
                   .build(period=PERIOD))
    return out


def law(kind: str, i: int):
    if kind == "robust_ntsmc":
        return RobustNtsmc(DESIGNS[i], period=PERIOD, u_min=-4.0, u_max=U_MAX[i],
                           slew_rate=1e4)
    gains = dict(TUNED[kind])
    varied = {"pid_ff": "ki", "irc_pi": "ki", "sign_smc": "lam"}[kind]
    gains[varied] *= 1.0 + 0.1 * i
    if kind == "sign_smc" and i == 3:  # the other equivalent-control form
        return SignSmc(SignSmcGains(**gains), period=PERIOD, u_max=U_MAX[i], slew_rate=1e4,
                       equivalent="state")
    return make_baseline(kind, gains, period=PERIOD, u_max=U_MAX[i], slew_rate=1e4)


def assert_runs_equal(batch, kind, reference, x0=0.0):
    for i, stage in enumerate(stages()):
        ref = reference[i] if isinstance(reference, list) else reference
        single = simulate_position_feedback(law(kind, i), ref, stage, period=PERIOD, x0=x0)
        run = batch.run(i)
        assert run.diverged == single.diverged
        assert np.array_equal(run.t, single.t)
        for field in ("x", "y", "u", "xd", "xd_dot", "s"):
            a, b = getattr(run, field), getattr(single, field)
            assert np.array_equal(np.isnan(a), np.isnan(b)), field
            # µm, V, µm/s; s is a backward difference over one period (of e2 for the
            # robust law): its rounding is 1/T times that of e2
            scale = 1e-9 / PERIOD if field == "s" else 1e-9
            assert np.nanmax(np.abs(a - b)) <= scale, (field, i, np.nanmax(np.abs(a - b)))


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("reference", ["complex", "step"])
def test_batch_equals_single_runs(kind, reference):
    ref = REFERENCES[reference]
    batch = simulate_batch([law(kind, i) for i in range(5)], ref, stages(), period=PERIOD)
    assert_runs_equal(batch, kind, ref)
    assert not batch.diverged.any()
    if reference == "step":  # the step drives some runs into their limits
        assert np.sum(np.nanmax(batch.u, axis=1) >= np.array(U_MAX) - 1e-12) >= 2


@pytest.mark.skipif("numba" not in available_backends(), reason="numba is not installed")
@pytest.mark.parametrize("kind", KINDS)
def test_the_uncompiled_loop_gives_the_compiled_loops_runs(kind):
    # backend "python": the same loop and kernels as plain Python (a machine without numba)
    ref = StepReference(100.0, t_step=0.002, duration=0.01)  # into the limits too
    runs = [simulate_batch([law(kind, i) for i in range(5)], ref, stages(), period=PERIOD,
                           backend=backend) for backend in ("python", "numba")]
    for field in ("x", "y", "u", "s"):
        assert np.array_equal(getattr(runs[0], field), getattr(runs[1], field)), field


def test_per_run_references_and_initial_state():
    refs = [published_complex(0.05), StepReference(10.0, duration=0.05),
            published_complex(0.05), StepReference(-5.0, t_step=0.01, duration=0.05),
            StepReference(10.0, duration=0.05)]
    batch = simulate_batch([law("robust_ntsmc", i) for i in range(5)], refs, stages(),
                           period=PERIOD, x0=0.5)  # backend "auto"
    assert_runs_equal(batch, "robust_ntsmc", refs, x0=0.5)
    assert batch.xd[1, -1] == 10.0 and batch.xd[3, -1] == -5.0


@pytest.mark.parametrize("backend", available_backends())
def test_a_run_that_diverges_stops_alone(backend):
    # run 2's limit is crossed by the step: it is stopped and NaN from there, as the
    # single-run loop does; the other runs go on unchanged
    limits = np.array([1e4, 1e4, 50.0, 1e4, 1e4])
    ref = REFERENCES["step"]
    batch = simulate_batch([law("pid_ff", i) for i in range(5)], ref, stages(), period=PERIOD,
                           limit_um=limits, backend=backend)
    assert batch.diverged.tolist() == [False, False, True, False, False]
    for i, stage in enumerate(stages()):
        single = simulate_position_feedback(law("pid_ff", i), ref, stage, period=PERIOD,
                                            limit_um=limits[i])
        run = batch.run(i)
        assert run.diverged == single.diverged
        assert np.array_equal(np.isnan(run.x), np.isnan(single.x))
        assert np.nanmax(np.abs(run.x - single.x)) <= 1e-9


def test_inputs_are_checked():
    laws = [law("pid_ff", i) for i in range(5)]
    ref = REFERENCES["complex"]
    with pytest.raises(ParameterError, match="one per law"):
        simulate_batch(laws, ref, stages()[:3], period=PERIOD)
    with pytest.raises(ParameterError, match="one reference, or one per run"):
        simulate_batch(laws, [ref, ref], stages(), period=PERIOD)
    with pytest.raises(ParameterError, match="backend.*auto or one of numba"):
        simulate_batch(laws, ref, stages(), period=PERIOD, backend="cuda")
    with pytest.raises(ParameterError, match="period 0.001"):
        simulate_batch(laws, ref, stages(), period=1e-3)
    with pytest.raises(ParameterError, match=r"x0.*shape \(5,\)"):
        simulate_batch(laws, ref, stages(), period=PERIOD, x0=[0.0, 1.0])
    with pytest.raises(ParameterError, match="a law with a compiled kernel"):
        simulate_batch([object()] * 5, ref, stages(), period=PERIOD)
    with pytest.raises(ParameterError, match=r"laws of one kind \(pid_ff\)"):
        simulate_batch([laws[0], law("robust_ntsmc", 0)], ref, stages()[:2], period=PERIOD)


def test_the_quasi_static_robust_law_runs_in_the_batch_as_in_the_single_run_loop():
    period = 1e-3
    ref = REFERENCES["complex"]
    laws = [RobustNtsmc(replace(ROBUST_1KHZ, control_bandwidth_hz=40.0 + 5.0 * i), period=period,
                        u_min=-4.0, u_max=20.0) for i in range(3)]
    plants = [load_stage(name).build(period=period)
              for name in ("realistic", "realistic_a0_plus10", "realistic_b0_minus10")]
    batch = simulate_batch(laws, ref, plants, period=period, backend="numba", x0=5.0, v0=-2.0)
    for i, (single_law, plant) in enumerate(zip(laws, plants)):
        single = simulate_position_feedback(single_law, ref, plant, period=period, x0=5.0,
                                            v0=-2.0)
        assert np.max(np.abs(batch.u[i] - single.u)) <= 1e-12
        np.testing.assert_allclose(batch.x[i], single.x, rtol=0, atol=1e-9)
