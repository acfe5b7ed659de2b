"""PositionPid: the PID baseline (static feedforward, anti-windup) from position only."""

import math

import numpy as np
import pytest

from pea_stage.core.damping import closed_loop_matrices, least_damped, spectral_radius
from pea_stage.core.errors import ParameterError
from pea_stage.core.model import StageModel
from pea_stage.core.position_pid import PositionPid, PositionPidGains
from pea_stage.core.reference import ReferenceSample

T = 1e-4
ZERO = ReferenceSample(0.0, 0.0, 0.0)


def test_velocity_estimate_has_unit_gain_on_a_ramp_and_needs_no_velocity():
    law = PositionPid(PositionPidGains(kp=0.0, ki=0.0, kd=1e-5, derivative_cutoff_hz=500.0),
                      period=T, feedforward=False)
    slope = 40.0  # µm/s
    for k in range(400):  # 40 ms = 125 filter time constants
        u = law.update(slope * k * T, math.nan, ZERO)
        assert math.isfinite(u)
    assert law.velocity == pytest.approx(slope, rel=1e-9)
    assert u == pytest.approx(1e-5 * (0.0 - slope) + 0.0, rel=1e-9)


def test_integral_control_is_stable_only_below_the_29_hz_limit():
    """SPEC section 5: integral control of this stage is stable up to ≈ 2ζ·fn ≈ 29 Hz
    of loop bandwidth (ki·g ≈ 2ζωn, ki ≈ 34 V/(µm·s)). Discrete closed-loop
    eigenvalues at 10 kHz, position only."""
    stable = PositionPid(PositionPidGains(ki=10.0), period=T)
    unstable = PositionPid(PositionPidGains(ki=60.0), period=T)
    assert spectral_radius(closed_loop_matrices(stable)[0]) < 1.0
    assert spectral_radius(closed_loop_matrices(unstable)[0]) > 1.0


def test_derivative_on_the_filtered_difference_damps_the_mode():
    law = PositionPid(PositionPidGains(kp=0.0, ki=10.0, kd=5e-5, derivative_cutoff_hz=3000.0),
                      period=T)
    zeta, _ = least_damped(closed_loop_matrices(law)[0], T)
    assert zeta > 0.3
    undamped, _ = least_damped(closed_loop_matrices(PositionPid(period=T))[0], T)
    assert undamped < StageModel().damping_ratio


def test_anti_windup_holds_the_integral_in_saturation():
    law = PositionPid(PositionPidGains(kp=0.0, ki=100.0), period=T, u_min=-4.0, u_max=20.0,
                      feedforward=False)
    target = ReferenceSample(1000.0, 0.0, 0.0)  # needs 183 V
    outputs = [law.update(0.0, math.nan, target) for _ in range(1000)]
    assert outputs[-1] == 20.0 and law.saturated
    held = law.integral
    assert held * 100.0 == pytest.approx(20.0, rel=0.01)  # stopped at the limit, not beyond
    law.update(0.0, math.nan, target)
    assert law.integral == held
    # the error reverses: the output leaves the limit at once
    assert law.update(1001.0, math.nan, target) < 20.0


def test_feedforward_is_the_static_inverse():
    law = PositionPid(PositionPidGains(kp=0.0, ki=0.0), period=T)
    assert law.update(10.0, math.nan, ReferenceSample(10.0, 0.0, 0.0)) == pytest.approx(
        10.0 / StageModel().static_gain)


def test_state_round_trip_and_errors():
    law = PositionPid(period=T)
    law.update(1.0, math.nan, ZERO)
    law.update(2.0, math.nan, ZERO)
    state = law.state
    other = PositionPid(period=T)
    other.set_state(state)
    assert other.update(3.0, math.nan, ZERO) == law.update(3.0, math.nan, ZERO)
    with pytest.raises(ParameterError, match="Nyquist"):
        PositionPid(PositionPidGains(derivative_cutoff_hz=600.0), period=1e-3)
    with pytest.raises(ParameterError, match="derivative_cutoff_hz"):
        PositionPidGains(derivative_cutoff_hz=0.0)
    with pytest.raises(ParameterError, match="kp"):
        PositionPidGains(kp=-1.0)
    with pytest.raises(ParameterError, match="finite measured position"):
        law.update(math.inf, math.nan, ZERO)
    assert PositionPidGains.from_mapping({"kp": 1, "ki": 2.5}) == PositionPidGains(1.0, 2.5)
    assert np.isnan(PositionPid(period=T).state[2])  # no sample yet


def test_a_slew_limit_moves_the_output_at_most_its_step_and_holds_the_integral():
    law = PositionPid(PositionPidGains(kp=1.0, ki=100.0), period=T, feedforward=False,
                      slew_rate=1e3)  # 0.1 V per period; kp·e = 50 V is out of its reach
    target = ReferenceSample(50.0, 0.0, 0.0)
    outputs = [law.update(0.0, math.nan, target) for _ in range(20)]
    assert np.max(np.abs(np.diff([0.0] + outputs))) == pytest.approx(0.1)
    assert law.saturated and law.max_step == pytest.approx(0.1)
    assert law.integral == 0.0  # held from the first sample: the error drives further
    assert law.update(100.0, math.nan, target) < outputs[-1]  # it reverses: down at once
    with pytest.raises(ParameterError, match="slew_rate"):
        PositionPid(period=T, slew_rate=-1.0)
