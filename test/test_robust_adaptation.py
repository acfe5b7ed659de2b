"""The robust NTSMC's input-gain adaptation (RobustDesign.gain_adaptation_s)."""

import dataclasses

import numpy as np
import pytest

from pea_stage.analysis.benchmark import reference_spec, within_travel
from pea_stage.core.batch import simulate_batch
from pea_stage.core.closed_loop import simulate_position_feedback
from pea_stage.core.errors import ParameterError
from pea_stage.core.laws import build_law, law_status
from pea_stage.core.model import StageModel
from pea_stage.core.reference import StepReference, published_complex
from pea_stage.core.kernels.law import law_step
from pea_stage.core.kernels.robust import ADAPTATION_RATE, GAIN_ERROR
from pea_stage.core.robust_ntsmc import ROBUST_1KHZ, RobustDesign
from pea_stage.stages import load_stage
from pea_stage.tools.simulate import law_config

RATE_HZ = 1e4
T = 1.0 / RATE_HZ
WEAK = "realistic_drive_gain_minus30"  # the plant's b0 × 0.70


def shipped(**changes):
    """The shipped 10 kHz design (its controller params file) with ``changes``."""
    return build_law(law_config("robust_ntsmc", RATE_HZ, None)
                     | {f"robust.{k}": v for k, v in changes.items()})


def triangle(law, stage_name: str):
    """(RMSE % of p-p in the benchmark's window, the law) of the 10 Hz triangle, moved into
    the stage's travel as the benchmark moves it."""
    config = load_stage(stage_name)
    spec = within_travel(reference_spec("triangle_10hz"), config.travel_um)
    run = simulate_position_feedback(law, spec.reference, config.build(StageModel(), period=T),
                                     period=T, duration=spec.duration_s, x0=spec.x0)
    error = (run.x - run.xd)[run.t >= spec.window_start_s]
    return 100.0 * float(np.sqrt(np.mean(error ** 2))) / spec.peak_to_peak_um, law


@pytest.fixture(scope="module")
def weak_triangle():
    """(RMSE %, the law after it) of the shipped law's 10 Hz triangle on the weak drive,
    run once for the tests that read it (none changes the law)."""
    return triangle(shipped(), WEAK)


def test_the_adapted_gain_follows_the_stages_drive_gain(weak_triangle):
    """On the stage with a 30 % weaker drive the gain the law assumes ends 0.70 × what it
    ends at on `realistic`, where it stays near the design's b0·b0_scale."""
    _, on_realistic = triangle(shipped(), "realistic")
    _, on_weak = weak_triangle
    start = on_realistic.b0  # b0·b0_scale, the same for both
    assert on_realistic.input_gain == pytest.approx(start, rel=0.15)
    assert on_weak.input_gain / on_realistic.input_gain == pytest.approx(0.70, rel=0.05)


def test_the_law_reports_its_adapted_gain(weak_triangle):
    """What the controller puts into /diagnostics (law.input_gain, law.input_gain_factor)."""
    _, law = weak_triangle
    status = law_status(law)
    assert status["input_gain"] == law.input_gain
    assert status["input_gain_factor"] == pytest.approx(law.input_gain / law.b0)
    assert status["input_gain_factor"] < 0.8  # it moved: 1 at the start
    assert law_status(build_law(law_config("pid_ff", RATE_HZ, None))) == {}


def test_turned_off_live_the_law_assumes_b0_b0_scale_again(weak_triangle):
    """The fast loop keeps a law's state across a live change: with the rate 0 the
    kernel ignores the θ̂ it carries."""
    _, law = weak_triangle
    parameters = law._parameters.copy()
    parameters[ADAPTATION_RATE] = 0.0
    carried = law._flat_state.copy()
    cleared = carried.copy()
    cleared[GAIN_ERROR] = 0.0
    assert carried[GAIN_ERROR] < -0.2
    k = law.KERNEL
    assert law_step(k.kind, 20.0, 20.5, 0.0, 0.0, T, parameters, carried, k.p_rows,
                    k.s_rows, 0.0) == \
        law_step(k.kind, 20.0, 20.5, 0.0, 0.0, T, parameters, cleared, k.p_rows, k.s_rows, 0.0)


def test_the_adaptation_holds_the_triangle_on_the_weak_drive(weak_triangle):
    adapted, _ = weak_triangle
    fixed, law = triangle(shipped(gain_adaptation_s=0.0), WEAK)
    assert law.input_gain == law.b0  # off: the gain stays b0·b0_scale
    assert adapted <= 0.3 < fixed, (adapted, fixed)  # docs/robust_ntsmc.md §11
    assert adapted < 0.6 * fixed


def watched(law):
    """``law`` with its updates recorded: (saturated, the input gain before, after)."""
    steps = []
    update = law.update

    def recorded(x, v, reference):
        before = law.input_gain
        u = update(x, v, reference)
        steps.append((law.saturated, before, law.input_gain))
        return u

    law.update = recorded
    return law, steps


def stage_inputs(steps):
    return np.array([after for _, _, after in steps])


def test_the_gain_does_not_move_while_the_reference_rests():
    """Noise, creep and the approach from 0 V move the input; the reference does not, and
    the fit's instrument is the reference."""
    law, steps = watched(shipped())
    stage = load_stage("realistic_noise_4nm").build(StageModel(), period=T)
    simulate_position_feedback(law, StepReference(0.0, initial=10.0, duration=1.3), stage,
                               period=T, x0=10.0)
    assert len(steps) == 13001 and np.ptp(stage_inputs(steps)) == 0.0


def test_on_the_published_model_the_gain_goes_to_b0_after_a_warm_up():
    """`nominal` is the model itself (b = b0, no hysteresis): the law starts from
    b0·b0_scale and ends near b0; for the first 0.3 s (the filters' warm-up) it does not
    move, which keeps a 1 Hz sine from its low point stable (it was lost without)."""
    law, steps = watched(shipped())
    config = load_stage("nominal")
    spec = reference_spec("sine_1hz")
    run = simulate_position_feedback(law, spec.reference, config.build(StageModel(), period=T),
                                     period=T, duration=spec.duration_s, x0=spec.x0)
    assert not run.diverged
    gains = stage_inputs(steps)
    assert np.ptp(gains[:3000]) == 0.0 and gains[0] == law.b0
    assert law.input_gain == pytest.approx(StageModel().b0, rel=0.03)
    error = (run.x - run.xd)[run.t >= spec.window_start_s]
    assert 100.0 * np.sqrt(np.mean(error ** 2)) / spec.peak_to_peak_um < 0.01


def test_the_gain_holds_while_the_output_is_limited():
    law, steps = watched(build_law(law_config("robust_ntsmc", RATE_HZ, None) | {"u_max": 3.0}))
    triangle(law, "realistic")  # it needs ≈ 6 V at each top
    saturated = [after - before for limited, before, after in steps if limited]
    free = [after - before for limited, before, after in steps if not limited]
    assert len(saturated) > 1000 and len(free) > 1000
    assert all(change == 0.0 for change in saturated)
    assert any(change != 0.0 for change in free)


def test_the_per_run_batch_kernel_adapts_as_the_single_run_law_does():
    config = load_stage(WEAK)
    reference = published_complex(0.2)
    single = simulate_position_feedback(shipped(), reference,
                                        config.build(StageModel(), period=T), period=T)
    batch = simulate_batch([shipped()], reference, [config.build(StageModel(), period=T)],
                           period=T, backend="numba")
    np.testing.assert_array_equal(batch.u[0], single.u)


def test_a_bad_adaptation_time_is_refused():
    with pytest.raises(ParameterError, match="gain_adaptation_s = -1.*>= 0"):
        RobustDesign(gain_adaptation_s=-1.0)
    with pytest.raises(ParameterError, match="gain_adaptation_s.*quasi_static"):
        dataclasses.replace(ROBUST_1KHZ, gain_adaptation_s=0.5)
    with pytest.raises(ParameterError, match="gain_adaptation_s"):
        shipped(gain_adaptation_s=float("nan"))
