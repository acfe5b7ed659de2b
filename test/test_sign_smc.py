"""SignSmc: the first-order sign SMC, sampled, from position only; what chattering is."""

import math

import numpy as np
import pytest

from pea_stage.core.closed_loop import MeasuredStage
from pea_stage.core.errors import ParameterError
from pea_stage.core.model import NO_DISTURBANCE, SimulatedStage, StageModel
from pea_stage.core.position_pid import PositionPid
from pea_stage.core.reference import ReferenceSample, published_complex
from pea_stage.core.sign_smc import SignSmc, SignSmcGains
from pea_stage.core.tuning import tracking_case

T = 1e-4
MODEL = StageModel()


def exact_stage(b0_factor: float = 1.0) -> MeasuredStage:
    plant = StageModel(MODEL.a1, MODEL.a0, MODEL.b0 * b0_factor)
    return MeasuredStage(SimulatedStage(plant, period=T, disturbance=NO_DISTURBANCE))


def test_chattering_index_far_above_the_pid():
    """Same stage, reference and window: the sign SMC's u varies a hundred times more
    than the PID's, and carries energy above 100 Hz where the PID's has none."""
    reference = published_complex(0.5)
    smc, run = tracking_case(SignSmc(period=T), exact_stage(), reference, period=T,
                             t_start=0.1, return_run=True)
    pid = tracking_case(PositionPid(period=T), exact_stage(), reference, period=T, t_start=0.1)
    assert smc.stable and pid.stable
    assert smc.tv_u_per_s > 50.0 * pid.tv_u_per_s
    assert smc.tv_ratio > 50.0 and pid.tv_ratio < 1.1
    assert smc.hf_fraction > 1e-3 > 1e6 * pid.hf_fraction
    # sampled sliding: once on the surface, sgn(s) flips at (nearly) every sample
    s = run.s[run.t > 0.1]
    flips = np.mean(np.sign(s[1:]) != np.sign(s[:-1]))
    assert flips > 0.9
    # and u jumps by 2K at each flip
    du = np.abs(np.diff(run.u[run.t > 0.1]))
    assert np.median(du) == pytest.approx(2.0 * SignSmcGains().k_switch, rel=0.05)


def test_the_state_equivalent_control_loses_the_stage_when_b0_is_off():
    """u_eq with a0·x̂ cancels the spring on the nominal model; when the true input
    gain is higher (b0 + 10 %) the spring left is negative and the switching term
    K = 0.05 V cannot hold it: lost at the voltage limit. Along the reference the
    same law stays stable (the default)."""
    reference = published_complex(0.5)
    state = tracking_case(SignSmc(period=T, equivalent="state"), exact_stage(1.1), reference,
                          period=T, t_start=0.1)
    along = tracking_case(SignSmc(period=T), exact_stage(1.1), reference, period=T,
                          t_start=0.1)
    assert not state.stable and state.u_rms_v > 15.0
    assert along.stable
    nominal = tracking_case(SignSmc(period=T, equivalent="state"), exact_stage(), reference,
                            period=T, t_start=0.1)
    assert nominal.stable  # on the exact model the textbook form works


def test_switching_sign_and_limits():
    law = SignSmc(SignSmcGains(lam=100.0, k_switch=0.5), period=T, u_min=-4.0, u_max=20.0)
    target = ReferenceSample(1.0, 0.0, 0.0)
    u = law.update(0.0, math.nan, target)  # e = −1: s < 0, u = u_eq + K
    assert law.sliding_variable < 0.0
    assert u == pytest.approx((MODEL.a0 * 1.0) / MODEL.b0 + 0.5)
    far = SignSmc(period=T)
    assert far.update(0.0, math.nan, ReferenceSample(1000.0, 0.0, 0.0)) == 20.0
    assert far.saturated


def test_bad_parameters_are_refused():
    with pytest.raises(ParameterError, match="k_switch"):
        SignSmcGains(k_switch=0.0)
    with pytest.raises(ParameterError, match="equivalent"):
        SignSmc(period=T, equivalent="exact")
    with pytest.raises(ParameterError, match="Nyquist"):
        SignSmc(SignSmcGains(observer_bandwidth_hz=600.0), period=1e-3)
    with pytest.raises(ParameterError, match="finite measured position"):
        SignSmc(period=T).update(math.nan, math.nan, ReferenceSample(0.0, 0.0, 0.0))


def test_the_observer_estimate_and_the_held_voltage_are_the_kernel_state():
    law = SignSmc(period=1e-4, slew_rate=1e4)
    assert math.isnan(law.estimate.position)
    u = law.update(2.0, math.nan, ReferenceSample(2.0, 0.0, 0.0))
    assert law.estimate.position == 2.0 and law.estimate.velocity == 0.0  # starts at y
    assert law.held_voltage == u and abs(u) <= 1.0  # slew 1 V per period from 0 V
    law.reset()
    assert math.isnan(law.estimate.position) and law.held_voltage == 0.0
