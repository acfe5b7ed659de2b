"""The robust sampled-data NTSMC: its linear analysis, its margins, and its figures on
the realistic stage from position alone (docs/robust_ntsmc.md)."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from pea_stage.core.closed_loop import MeasuredStage, simulate_position_feedback
from pea_stage.core.errors import ParameterError
from pea_stage.core.estimators import RobustExactDifferentiator
from pea_stage.core.gains import NtsmcGains
from pea_stage.core.metrics import step_metrics
from pea_stage.core.model import NO_DISTURBANCE, SimulatedStage, StageModel
from pea_stage.core.pid import Pid, PidGains
from pea_stage.core.reference import ReferenceSample, StepReference, TriangleReference, \
    published_complex
from pea_stage.core.robust_linear import TruePlant, closed_loop_matrix, least_damping, \
    spectral_radius
from pea_stage.core.robust_ntsmc import (
    QUASI_STATIC_BANDWIDTH_LIMIT_HZ,
    ROBUST_1KHZ,
    ROBUST_10KHZ,
    RobustDesign,
    RobustNtsmc,
    implicit_reaching_step,
)
from pea_stage.core.stage import RealisticStage
from pea_stage.stages import load_stage

NOMINAL = StageModel()
T10, T1 = 1e-4, 1e-3
ZERO = ReferenceSample(0.0, 0.0, 0.0)
# κ (the implicit reaching step's secant slope) and the secant gains of sig^α over the
# errors met in operation (1 nm … 100 µm, 1 … 1e4 µm/s around the 1 µm scale)
SCALES = [(k, c1, c2) for k in (0.01, 1.0) for c1 in (0.63, 1.5) for c2 in (0.7, 1.8)]
PI_TUNED = PidGains(kp=0.0, ki=30.0, kd=0.0)  # the best stable point of the study's grid


def stable(law, plant) -> bool:
    return all(spectral_radius(closed_loop_matrix(law, plant, reaching_gain=k, c1_scale=c1,
                                                  c2_scale=c2)) < 1.0 for k, c1, c2 in SCALES)


def scaled(a0=1.0, a1=1.0, b0=1.0) -> StageModel:
    return StageModel(NOMINAL.a1 * a1, NOMINAL.a0 * a0, NOMINAL.b0 * b0)


# -- the linear model is the law ----------------------------------------------------

def _linear_design(**over):
    values = dict(exponent_n=1.0, k1=0.0, k2=0.0, eta2=0.0)
    values.update(over)
    return RobustDesign(**values)


@pytest.mark.parametrize("design, period", [
    (_linear_design(), T10),
    (_linear_design(extended_states=1, observer_bandwidth_hz=800.0), T10),
    (_linear_design(discretisation="quasi_static", control_bandwidth_hz=40.0,
                    observer_bandwidth_hz=8.0, b0_scale=1.0), T1),
    (_linear_design(discretisation="quasi_static", control_bandwidth_hz=40.0,
                    observer_bandwidth_hz=30.0, b0_scale=1.0, nyquist_zero=True), T1),
])
def test_closed_loop_matrix_reproduces_the_law_step_by_step(design, period):
    true_model = scaled(a0=1.1, a1=0.8, b0=0.85)
    law = RobustNtsmc(design, NOMINAL, period=period)
    stage = SimulatedStage(true_model, period=period, substeps=1, disturbance=NO_DISTURBANCE,
                           x0=1.0, v0=-30.0)
    matrix = closed_loop_matrix(law, TruePlant(model=true_model), reaching_gain=0.0)
    states = []
    for _ in range(300):
        u = law.update(stage.x, math.nan, ZERO)
        if law.quasi_static:
            controller = [*law._command, law.disturbance, u, stage.x]  # y_k last
        else:
            e2, feedback, _ = law._previous
            controller = [*law.estimate[:law.observer.order], u, law.u_r, e2, feedback]
        states.append(np.array([stage.x, stage.v, *controller]))
        stage.advance(u)
    states = np.array(states)
    predicted = states[2:-1] @ matrix.T
    scale = np.maximum(np.max(np.abs(states), axis=0), 1e-12)
    assert np.max(np.abs(predicted - states[3:]) / scale) < 1e-9
    assert np.max(np.abs(states[-1, :2])) < np.max(np.abs(states[0, :2]))  # it did converge


def test_the_dynamic_law_linearised_on_the_exact_model_has_the_designed_poles():
    # separation: the observer's poles at exp(−ω_o T) (×4); the error dynamics are
    # those of a double integrator under the held, implicitly evaluated acceleration
    # a = −c1 e⁺ − c2 e'⁺ (ζ = 2: real poles); u_r's pole at 1 − κ; the stores at 0
    law = RobustNtsmc(_linear_design(b0_scale=1.0), NOMINAL, period=T10)
    eig = np.linalg.eigvals(closed_loop_matrix(law, TruePlant(), reaching_gain=0.0))
    wc, zeta = ROBUST_10KHZ.omega_c, ROBUST_10KHZ.damping
    c1, c2 = wc * wc, 2 * zeta * wc
    d = 1 + c2 * T10 + c1 * T10**2 / 2
    gain = np.array([[-c1 / d, -(c2 + c1 * T10) / d]])
    held = np.array([[1.0, T10], [0.0, 1.0]]) + np.array([[T10**2 / 2], [T10]]) @ gain
    observer = math.exp(-2 * math.pi * ROBUST_10KHZ.observer_bandwidth_hz * T10)
    assert np.sum(np.abs(eig - observer) < 2e-3) == 4
    for pole in np.linalg.eigvals(held):
        assert np.min(np.abs(eig - pole)) < 0.02  # the spring is cancelled at mid-period only
    assert np.min(np.abs(eig - 1.0)) < 1e-12  # κ = 0: u_r frozen
    assert np.sum(np.abs(eig) < 1e-12) == 3
    eig = np.linalg.eigvals(closed_loop_matrix(law, TruePlant(), reaching_gain=0.25))
    assert np.min(np.abs(eig - 0.75)) < 0.03 and np.max(np.abs(eig)) < 0.96  # u_r: 1 − κ
    # the plant's own pair (ζ = 0.028 at 522 Hz) is not a pole of the loop
    open_loop = np.exp(complex(-0.028 * 3280.2, 3280.2 * math.sqrt(1 - 0.028**2)) * T10)
    assert np.min(np.abs(eig - open_loop)) > 0.05


# -- stability margins (the numbers of docs/robust_ntsmc.md) -------------------------

def test_margin_on_the_input_gain():
    law = RobustNtsmc(ROBUST_10KHZ, period=T10)
    assumed = ROBUST_10KHZ.b0_scale
    # true/assumed input gain: stable from 0.1 to 1.75, unstable at 0.05 and 1.9
    for ratio in (0.1, 0.3, 0.55, 1.0, 1.5, 1.75):
        assert stable(law, TruePlant(input_gain=ratio * assumed)), ratio
    assert not stable(law, TruePlant(input_gain=1.9 * assumed))
    assert not stable(law, TruePlant(input_gain=0.05 * assumed))
    # the realistic stage's incremental gain spans d(1 − A) … d = 0.85 … 1.43 of the
    # nominal b0 (Bouc–Wen after a reversal … saturated), ±10 %: 0.77 … 1.57
    for gain in (0.77, 0.85, 1.0, 1.2, 1.43, 1.57):
        assert stable(law, TruePlant(input_gain=gain))
        assert stable(law, TruePlant(input_gain=gain, delay_samples=1))
        assert stable(law, TruePlant(input_gain=gain, second_mode_hz=2000.0))
    # one sample of delay: up to 1.7; the 2 kHz mode (phase-stabilised): up to 1.45
    assert stable(law, TruePlant(input_gain=1.7 * assumed, delay_samples=1))
    assert stable(law, TruePlant(input_gain=1.45 * assumed, second_mode_hz=2000.0))
    assert not stable(law, TruePlant(input_gain=1.6 * assumed, second_mode_hz=2000.0))


def test_margin_on_the_stiffness_and_the_damping():
    law = RobustNtsmc(ROBUST_10KHZ, period=T10)
    for factor in (0.55, 0.9, 1.0, 1.1, 2.0, 3.0):
        assert stable(law, TruePlant(model=scaled(a0=factor))), factor
    assert not stable(law, TruePlant(model=scaled(a0=0.45)))
    for factor in (0.1, 0.5, 2.0, 3.0):
        assert stable(law, TruePlant(model=scaled(a1=factor))), factor


def test_the_loop_damps_the_resonance_on_every_corner():
    law = RobustNtsmc(ROBUST_10KHZ, period=T10)
    zeta, hz = least_damping(closed_loop_matrix(law, TruePlant(), reaching_gain=0.05), T10)
    assert zeta > 0.3 and 400.0 < hz < 600.0  # open loop: 0.028 at 522 Hz
    for plant in (TruePlant(model=scaled(a0=1.1)), TruePlant(model=scaled(a0=0.9)),
                  TruePlant(model=scaled(a1=0.9)), TruePlant(input_gain=0.9),
                  TruePlant(input_gain=1.1), TruePlant(delay_samples=1)):
        zeta, _ = least_damping(closed_loop_matrix(law, plant, reaching_gain=0.05), T10)
        assert zeta > 0.2


def test_at_1khz_the_dynamic_law_diverges_and_the_quasi_static_one_does_not():
    dynamic = RobustNtsmc(RobustDesign(control_bandwidth_hz=20.0, observer_bandwidth_hz=60.0),
                          period=T1)
    assert spectral_radius(closed_loop_matrix(dynamic, TruePlant(), reaching_gain=0.1)) > 1.05
    law = RobustNtsmc(ROBUST_1KHZ, period=T1)  # with its Nyquist zero
    raw = RobustNtsmc(dataclasses.replace(ROBUST_1KHZ, nyquist_zero=False), period=T1)
    for gain in (0.5, 0.77, 1.0, 1.57):  # the realistic stage's range, and below
        for plant in (TruePlant(input_gain=gain), TruePlant(input_gain=gain, delay_samples=1),
                      TruePlant(input_gain=gain, second_mode_hz=2000.0),
                      TruePlant(input_gain=gain, model=scaled(a0=0.9)),
                      TruePlant(input_gain=gain, model=scaled(a0=1.1))):
            assert stable(law, plant) and stable(raw, plant)
    # the static observer's margin on the raw measurement: with a0 −10 % (the softest
    # corner) up to a gain of 1.8; nominal a0 up to 3.65; with the zero beyond 5 on both
    assert stable(raw, TruePlant(input_gain=1.8, model=scaled(a0=0.9)))
    assert not stable(raw, TruePlant(input_gain=1.85, model=scaled(a0=0.9)))
    assert stable(raw, TruePlant(input_gain=3.65))
    assert stable(law, TruePlant(input_gain=5.0, model=scaled(a0=0.9)))
    assert stable(law, TruePlant(input_gain=5.0))


# -- the implicit reaching step -------------------------------------------------------

GAINS = RobustDesign().gains()


@settings(max_examples=200, deadline=None)
@given(s=st.floats(-1e9, 1e9, allow_nan=False))
def test_implicit_reaching_step_solves_its_inclusion(s):
    z = implicit_reaching_step(s, T10, GAINS)
    g = GAINS
    assert abs(z) <= abs(s)
    if abs(s) <= T10 * g.eta2:
        assert z == 0.0
        return
    assert math.copysign(1.0, z) == math.copysign(1.0, s) or z == 0.0
    m = abs(z)
    lhs = m + T10 * (g.k1 * m**g.beta1 + g.k2 * m**g.beta2 + g.eta2)
    assert lhs == pytest.approx(abs(s), rel=1e-10, abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(a=st.floats(-1e7, 1e7, allow_nan=False), b=st.floats(-1e7, 1e7, allow_nan=False))
def test_implicit_reaching_step_has_a_secant_slope_in_0_1(a, b):
    # Δu_r = z − s = −κ s with κ ∈ [0, 1]: s ↦ z and s ↦ s − z are both non-decreasing
    if a == b:
        return
    za, zb = implicit_reaching_step(a, T10, GAINS), implicit_reaching_step(b, T10, GAINS)
    slope = (za - zb) / (a - b)
    assert -1e-9 <= slope <= 1.0 + 1e-9


def test_sliding_variable_is_u_r_plus_the_unexplained_acceleration():
    # on the exact model with nothing to explain, u_r stays 0 and s stays ≈ 0;
    # with a constant unmodelled force the observer absorbs it and s returns to 0
    law = RobustNtsmc(ROBUST_10KHZ, NOMINAL, period=T10)
    stage = MeasuredStage(SimulatedStage(NOMINAL, period=T10, substeps=1,
                                         disturbance=NO_DISTURBANCE, x0=0.0))
    s = []
    for k in range(3000):
        u = law.update(stage.measure(), math.nan, ReferenceSample(1.0, 0.0, 0.0))
        s.append(law.sliding_variable)
        stage.advance(u + (2.0 if k >= 1500 else 0.0) / 1.4)  # 2 V/1.4 of input offset at k = 1500
    s = np.array(s)
    assert np.max(np.abs(s[1200:1500])) < 1e-3 * np.max(np.abs(s))
    assert np.max(np.abs(s[1500:1700])) > 1e3 * np.max(np.abs(s[1200:1500]))
    assert abs(s[-1]) < 1e-6 * np.max(np.abs(s[1500:1700]))


# -- the law's contract ----------------------------------------------------------------

def test_the_law_uses_the_measured_position_only():
    outputs = []
    for velocity in (math.nan, 0.0, 1e9):
        law = RobustNtsmc(ROBUST_10KHZ, period=T10)
        outputs.append([law.update(0.01 * k, velocity, ReferenceSample(1.0, 0.0, 0.0))
                        for k in range(50)])
    assert outputs[0] == outputs[1] == outputs[2]


def test_limits_hold_u_r_and_tell_the_observer_what_was_applied():
    law = RobustNtsmc(ROBUST_10KHZ, period=T10, u_min=-1.0, u_max=2.0, slew_rate=5000.0)
    previous = 0.0
    for k in range(200):
        u_r_before = law.u_r
        u = law.update(0.0, math.nan, ReferenceSample(50.0, 0.0, 0.0))  # needs ≈ 9 V
        assert -1.0 <= u <= 2.0
        assert abs(u - previous) <= 5000.0 * T10 + 1e-12
        assert law.held_voltage == u
        if law.saturated:
            assert law.u_r == u_r_before
        previous = u
    assert u == 2.0 and law.saturated


def test_reset_forgets_everything():
    law = RobustNtsmc(ROBUST_10KHZ, period=T10)
    first = [law.update(0.1 * k, math.nan, ZERO) for k in range(20)]
    law.reset()
    assert [law.update(0.1 * k, math.nan, ZERO) for k in range(20)] == first


@pytest.mark.parametrize("kwargs, match", [
    (dict(exponent_n=1.2), r"exponent_n = 1\.2 is invalid: allowed 0 < N <= 1"),
    (dict(exponent_n=0.0), r"exponent_n = 0\.0 is invalid"),
    (dict(control_bandwidth_hz=-1.0), r"control_bandwidth_hz = -1\.0 is invalid"),
    (dict(observer_bandwidth_hz=math.inf), r"observer_bandwidth_hz = inf is invalid"),
    (dict(extended_states=3), r"extended_states = 3 is invalid: allowed 1 or 2"),
    (dict(rho3=1.0), r"rho3 = 1\.0 is invalid: allowed > 1"),
    (dict(k1=-2.0), r"k1 = -2\.0 is invalid: allowed a finite number >= 0"),
    (dict(b0_scale=0.0), r"b0_scale = 0\.0 is invalid"),
    (dict(discretisation="euler"), r"discretisation = 'euler' is invalid: allowed one of "
                                   r"dynamic, quasi_static"),
    (dict(discretisation="quasi_static", observer_bandwidth_hz=40.0),
     rf"observer_bandwidth_hz = 40\.0 is invalid: allowed <= {QUASI_STATIC_BANDWIDTH_LIMIT_HZ}"),
])
def test_design_rejects_bad_parameters(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        RobustDesign(**kwargs)


@pytest.mark.parametrize("kwargs, match", [
    (dict(period=0.0), r"period = 0\.0 is invalid"),
    (dict(period=T10, u_min=3.0, u_max=2.0), r"u_max = 2\.0 is invalid: allowed a voltage > "
                                             r"u_min = 3\.0"),
    (dict(period=T10, slew_rate=0.0), r"slew_rate = 0\.0 is invalid"),
    (dict(period=0.9), r"bandwidth_hz = 500\.0 is invalid: allowed below the Nyquist"),
])
def test_law_rejects_bad_parameters(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        RobustNtsmc(ROBUST_10KHZ, **kwargs)


def test_design_gains_follow_the_published_rules():
    gains = ROBUST_10KHZ.gains()
    assert isinstance(gains, NtsmcGains)
    assert gains.alpha1 == 0.9 and gains.alpha2 == pytest.approx(0.9 / 1.1)
    assert 0 < gains.exponent_n < 1  # finite time
    # the secant gains at the error scale are the linear design's
    wc = ROBUST_10KHZ.omega_c
    assert gains.c1 * 1.0 ** (gains.alpha1 - 1) == pytest.approx(wc * wc)
    assert gains.c2 * wc ** (gains.alpha2 - 1) == pytest.approx(2 * ROBUST_10KHZ.damping * wc)
    with pytest.raises(ParameterError, match=r"reaching_gain = 1\.5 is invalid"):
        closed_loop_matrix(RobustNtsmc(period=T10), reaching_gain=1.5)


# -- on the realistic stage, position only (its targets) ----------------------------

def realistic_run(stage_name, reference, *, law="robust", rate_hz=10_000.0, x0=0.0, v0=0.0,
                  config=None):
    period = 1.0 / rate_hz
    config = load_stage(stage_name) if config is None else config
    low, high = config.drive.amplifier_limits_v
    slew = config.drive.slew_rate_v_per_s
    stage = RealisticStage(NOMINAL, period=period, config=config, disturbance=NO_DISTURBANCE)
    differentiator = None
    if law == "robust":
        design = ROBUST_10KHZ if rate_hz == 10_000.0 else ROBUST_1KHZ
        controller = RobustNtsmc(design, NOMINAL, period=period, u_min=low, u_max=high,
                                 slew_rate=slew)
    else:
        controller = Pid(PI_TUNED, period=period, u_min=low, u_max=high, feedforward=True)
        differentiator = RobustExactDifferentiator(period=period, lipschitz=1e6)
    return simulate_position_feedback(controller, reference, stage, period=period, x0=x0, v0=v0,
                                      differentiator=differentiator)


def tracking_pct(run, t0):
    window = run.t >= t0
    error = run.error[window]
    return (100 * float(np.sqrt(np.mean(error**2))) / 38.0,
            100 * float(np.max(np.abs(error))) / 38.0)


# The bounds below are 2–3× the figures measured with this code (RMSE and peak of the
# error from t = 1 s, % of the 38 µm peak-to-peak), written beside each: the law's
# error grown 3× fails here, where the documented targets let a tenfold one pass.

def test_complex_signal_on_the_realistic_stage_and_against_pi_feedforward():
    reference = published_complex(2.5)
    robust = realistic_run("realistic", reference, x0=5.0, v0=-2.0)
    rmse, peak = tracking_pct(robust, 1.0)
    assert rmse <= 0.2 and peak <= 1.0  # the targets (docs/robust_ntsmc.md)
    assert rmse <= 0.025 and peak <= 0.075  # measured 0.0103 %, 0.0300 %
    pi = realistic_run("realistic", reference, law="pi", x0=5.0, v0=-2.0)
    pi_rmse, _ = tracking_pct(pi, 1.0)
    assert rmse < pi_rmse / 5.0  # measured ≈ 0.14 % for the tuned PI + feedforward


def with_amplifier(config, low):
    return dataclasses.replace(config, drive=dataclasses.replace(
        config.drive, amplifier_limits_v=(low, config.drive.amplifier_limits_v[1])))


@pytest.mark.parametrize("stage_name, rmse_bound", [  # RMSE measured (%):
    ("realistic_a0_minus10", 0.025),  # 0.0104
    ("realistic_a1_plus10", 0.025),   # 0.0105
    ("realistic_a1_minus10", 0.025),  # 0.0105
    ("realistic_b0_plus10", 0.025),   # 0.0103
    ("realistic_delay", 0.075),       # 0.0299
    ("realistic_mode2", 0.025),       # 0.0105
])
def test_complex_signal_on_every_uncertainty_corner(stage_name, rmse_bound):
    run = realistic_run(stage_name, published_complex(2.0), x0=5.0, v0=-2.0)
    assert not run.diverged
    rmse, _ = tracking_pct(run, 1.0)
    assert rmse <= rmse_bound, rmse


@pytest.mark.parametrize("stage_name, saturated_bounds", [  # saturated RMSE, peak measured:
    ("realistic_a0_plus10", (0.65, 4.0)),   # 0.259 %, 1.655 %
    ("realistic_b0_minus10", (0.9, 5.0)),   # 0.356 %, 2.132 %
])
def test_the_stiffer_and_weaker_corners_need_more_than_the_presets_minus_4_volts(
        stage_name, saturated_bounds):
    # a0 +10 % or b0 −10 % asks for ≈ −4.15 … −4.2 V at the complex signal's minimum
    # (−19 µm on the falling branch of the hysteresis): the preset's amplifier stops
    # at −4 V, so any law saturates there. With the amplifier at −5 V (the DAC's
    # range) the law meets the corner target; at −4 V it saturates but stays stable.
    config = with_amplifier(load_stage(stage_name), -5.0)
    run = realistic_run(stage_name, published_complex(2.0), x0=5.0, v0=-2.0, config=config)
    rmse, _ = tracking_pct(run, 1.0)
    # at −5 V: measured 0.0105 % on both, the lowest command −4.11 V and −4.15 V
    assert rmse <= 0.025 and np.min(run.u[run.t >= 1.0]) < -4.05
    saturated = realistic_run(stage_name, published_complex(2.0), x0=5.0, v0=-2.0)
    rmse, peak = tracking_pct(saturated, 1.0)
    rmse_bound, peak_bound = saturated_bounds
    assert np.min(saturated.u) == -4.0 and rmse < rmse_bound and peak < peak_bound, (rmse, peak)


def test_triangle_at_10hz():
    run = realistic_run("realistic", TriangleReference(-19.0, 19.0, 10.0, duration=1.0), x0=-19.0)
    rmse, _ = tracking_pct(run, 0.5)
    assert rmse <= 0.5, rmse  # measured 0.194 % (from 0.5 s, as the study)


@pytest.mark.parametrize("amplitude", [1.0, 10.0, 100.0])
def test_steps_settle_within_20_ms_with_at_most_2_percent_overshoot(amplitude):
    run = realistic_run("realistic", StepReference(amplitude, duration=0.05))
    metrics = step_metrics(run.t, run.x, initial=0.0, final=amplitude)
    assert metrics.settling_time <= 0.020
    assert metrics.overshoot_pct <= 2.0


@pytest.mark.parametrize("stage_name, rmse_bound, peak_bound", [  # measured RMSE, peak (%):
    ("realistic", 1.1, 2.8),               # 0.445, 1.125
    ("realistic_delay", 0.8, 1.9),         # 0.319, 0.772
    ("realistic_mode2", 1.1, 2.8),         # 0.449, 1.138
    ("realistic_a0_minus10", 0.6, 1.6),    # 0.230, 0.643
    ("realistic_b0_minus10", 2.2, 5.0),    # 0.900, 2.738 (the peak's earlier bound, 1.8×)
])
def test_at_1khz_the_law_stays_stable(stage_name, rmse_bound, peak_bound):
    run = realistic_run(stage_name, published_complex(3.0), rate_hz=1000.0, x0=5.0, v0=-2.0)
    assert not run.diverged
    rmse, peak = tracking_pct(run, 1.0)
    assert rmse < rmse_bound and peak < peak_bound, (rmse, peak)  # stable, no limit cycle


def test_the_linearisation_refuses_a_filter_it_does_not_model():
    with pytest.raises(ParameterError, match="notch_hz = 300.0 is invalid: allowed 0 for the"):
        closed_loop_matrix(RobustNtsmc(RobustDesign(notch_hz=300.0), period=T10))
    with pytest.raises(ParameterError, match="nyquist_zero = True is invalid.*dynamic"):
        closed_loop_matrix(RobustNtsmc(RobustDesign(nyquist_zero=True), period=T10))
