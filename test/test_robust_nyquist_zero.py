"""The robust NTSMC's Nyquist zero (RobustDesign.nyquist_zero): the measurement averaged
over two samples, for the 1 kHz quasi-static design whose first mode sits at Nyquist."""

import cmath
import dataclasses
import math

import numpy as np
import pytest

from pea_stage.core.batch import simulate_batch
from pea_stage.core.closed_loop import simulate_position_feedback
from pea_stage.core.errors import ParameterError
from pea_stage.core.laws import build_law
from pea_stage.core.margins import linear_loop_stable, margins
from pea_stage.core.model import StageModel
from pea_stage.core.reference import published_complex
from pea_stage.core.kernels.robust import notch_rows
from pea_stage.core.robust_ntsmc import ROBUST_1KHZ, RobustDesign, RobustNtsmc
from pea_stage.stages import load_stage
from pea_stage.tools.simulate import law_config

RATE_HZ = 1000.0
PERIOD = 1.0 / RATE_HZ


def shipped(**changes):
    """The shipped 1 kHz design (its controller params file) with ``changes``."""
    return build_law(law_config("robust_ntsmc", RATE_HZ, None)
                     | {f"robust.{k}": v for k, v in changes.items()})


def test_the_shipped_1khz_design_has_it_and_its_filter_is_the_two_sample_average():
    law = shipped()
    assert law.design.nyquist_zero and law.design.notch_hz == 0.0
    b0, b1, b2, a1, a2 = notch_rows(law)
    assert (b0, b1, b2, a1, a2) == (0.5, 0.5, 0.0, 0.0, 0.0)
    for f_hz in (0.0, 10.0, 100.0, 450.0, 500.0):  # gain cos(πf/fs), half a sample late
        z = cmath.exp(-2j * math.pi * f_hz / RATE_HZ)
        response = b0 + b1 * z
        assert abs(response) == pytest.approx(math.cos(math.pi * f_hz / RATE_HZ), abs=1e-12)
        if f_hz < 500.0:
            assert -cmath.phase(response) == pytest.approx(math.pi * f_hz / RATE_HZ, abs=1e-12)


def test_the_law_predicts_across_its_half_sample_with_the_loops_delay():
    assert RobustDesign(nyquist_zero=True).compensated_delay_samples == 0.5
    assert RobustDesign(nyquist_zero=True, delay_samples=2.0).compensated_delay_samples == 2.5
    assert RobustDesign(delay_samples=2.0).compensated_delay_samples == 2.0
    with pytest.raises(ParameterError, match=r"delay_samples.*<= 7\.5 samples"):
        RobustDesign(nyquist_zero=True, delay_samples=8.0)
    RobustDesign(delay_samples=8.0)


def test_it_is_refused_with_a_notch_and_must_be_a_bool():
    with pytest.raises(ParameterError, match="nyquist_zero.*one filter: a notch or the Nyquist"):
        RobustDesign(nyquist_zero=True, notch_hz=300.0)
    with pytest.raises(ParameterError, match="nyquist_zero = 1 is invalid: allowed true or false"):
        RobustDesign(nyquist_zero=1)


def test_it_lifts_the_quasi_static_observers_29_hz_bound_to_a_tenth_of_the_rate():
    with pytest.raises(ParameterError, match="observer_bandwidth_hz.*29.0 Hz.*without nyquist_zero"):
        dataclasses.replace(ROBUST_1KHZ, nyquist_zero=False, observer_bandwidth_hz=30.0)
    faster = dataclasses.replace(ROBUST_1KHZ, observer_bandwidth_hz=30.0)
    assert faster.nyquist_zero
    RobustNtsmc(faster, period=PERIOD)
    RobustNtsmc(dataclasses.replace(faster, observer_bandwidth_hz=100.0), period=PERIOD)
    with pytest.raises(ParameterError, match="observer_bandwidth_hz.*<= 0.1 × the rate"):
        RobustNtsmc(dataclasses.replace(faster, observer_bandwidth_hz=101.0), period=PERIOD)


@pytest.mark.parametrize("stage", ["realistic", "realistic_a0_minus10", "realistic_b0_plus10"])
def test_with_it_the_linear_loop_keeps_its_margins_where_the_mode_nears_nyquist(stage):
    found = margins(shipped(), load_stage(stage), period=PERIOD)
    assert found.stable and found.delay_margin_checked
    assert found.delay_margin_samples >= 5.6 and found.gain_margin_db >= 15.0


def test_without_it_the_shipped_gains_are_unstable_on_the_weaker_spring():
    """a0 − 10 % puts the mode at 495 Hz, just below Nyquist: without the zero the
    shipped gains, their observer at the 29 Hz it would then be allowed, lose the
    linearised loop there."""
    corner = load_stage("realistic_a0_minus10")
    without = shipped(nyquist_zero=False, observer_bandwidth_hz=29.0)
    assert not linear_loop_stable(without, corner, StageModel(), PERIOD)
    assert linear_loop_stable(shipped(observer_bandwidth_hz=29.0), corner, StageModel(), PERIOD)


def test_the_batch_loop_runs_it_as_the_single_run_loop():
    reference = published_complex(0.4)
    plants = [load_stage(name).build(period=PERIOD)
              for name in ("realistic", "realistic_a0_minus10", "realistic_delay")]
    laws = [shipped(), shipped(), shipped(delay_samples=1.0)]
    batch = simulate_batch(laws, reference, plants, period=PERIOD, backend="numba",
                           x0=5.0, v0=-2.0)
    for i, name in enumerate(("realistic", "realistic_a0_minus10", "realistic_delay")):
        single = simulate_position_feedback(shipped(delay_samples=1.0 if i == 2 else 0.0),
                                            reference, load_stage(name).build(period=PERIOD),
                                            period=PERIOD, x0=5.0, v0=-2.0)
        assert np.max(np.abs(batch.x[i] - single.x)) < 1e-9
        assert np.max(np.abs(batch.u[i] - single.u)) < 1e-9
