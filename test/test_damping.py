"""IRC + PI (damping plus tracking) and the linear analysis of sampled laws."""

import math

import numpy as np
import pytest

from pea_stage.core.closed_loop import MeasuredStage, simulate_position_feedback
from pea_stage.core.damping import (IrcGains, IrcPi, closed_loop_bandwidth, closed_loop_matrices,
                                    compensator_matrices, feedback_bandwidth, frequency_response,
                                    least_damped, plant_matrices, prewarped_step, sensitivity,
                                    spectral_radius)
from pea_stage.core.errors import ParameterError
from pea_stage.core.model import NO_DISTURBANCE, SimulatedStage, StageModel
from pea_stage.core.reference import ReferenceSample, published_complex

MODEL = StageModel()
G = MODEL.static_gain
T = 1e-4


def test_irc_damps_the_first_mode_from_0028_to_above_03():
    phi, _, _ = plant_matrices(MODEL, T)
    open_zeta, open_hz = least_damped(phi, T)
    assert open_zeta == pytest.approx(MODEL.damping_ratio, rel=1e-6)  # 0.028
    assert open_hz == pytest.approx(MODEL.natural_frequency_hz * math.sqrt(1 - 0.028**2), rel=1e-3)
    law = IrcPi(period=T)
    m, _, _ = closed_loop_matrices(law)
    zeta, _ = least_damped(m, T)
    assert zeta > 0.3
    assert spectral_radius(m) < 1.0


def test_irc_damping_depends_on_the_gain():
    """A tiny IRC gain leaves the mode as lightly damped as the open loop."""
    law = IrcPi(IrcGains(irc_gain=1.0, feedthrough=1.5 * G, kp=0.0, ki=0.0), period=T)
    zeta, _ = least_damped(closed_loop_matrices(law)[0], T)
    assert zeta < 0.05


def test_prewarped_tustin_matches_the_continuous_compensator_at_the_first_mode():
    """Inner IRC alone (kp = ki = 0): u/y = k/(s + k·D') in continuous time."""
    gains = IrcGains(irc_gain=540.0, feedthrough=1.5 * G, kp=0.0, ki=0.0)
    law = IrcPi(gains, period=T)
    a, b, c, d = compensator_matrices(law)

    def discrete(f):
        z = np.exp(2j * math.pi * f * T)
        return c @ np.linalg.solve(z * np.eye(a.shape[0]) - a, b[:, 0]) + d[0]

    def continuous(f):
        return gains.irc_gain / (2j * math.pi * f + gains.irc_gain * gains.feedthrough)

    fn = MODEL.natural_frequency_hz
    assert discrete(fn) == pytest.approx(continuous(fn), rel=1e-9)
    off = 4000.0  # away from the prewarp frequency the bilinear map warps
    assert abs(discrete(off) / continuous(off) - 1.0) > 1e-3
    plain = IrcPi(gains, period=T, prewarp_hz=None)
    assert plain.step == T
    assert law.step == pytest.approx(prewarped_step(T, fn)) and law.step > T
    # 1 kHz: the first mode is above Nyquist, plain Tustin
    assert IrcPi(gains, period=1e-3).step == 1e-3


def test_inner_loop_static_gain_is_one_and_the_pi_removes_a_gain_error():
    inner = IrcPi(IrcGains(irc_gain=540.0, feedthrough=1.5 * G, kp=0.0, ki=0.0), period=T)
    low_gain = StageModel(MODEL.a1, MODEL.a0, 0.9 * MODEL.b0)
    assert abs(frequency_response(inner, [0.01], MODEL)[0]) == pytest.approx(1.0, abs=1e-6)
    wrong = abs(frequency_response(inner, [0.01], low_gain)[0])
    assert abs(wrong - 1.0) > 0.05  # the static feedforward alone is off by the gain error
    with_pi = IrcPi(IrcGains(irc_gain=540.0, feedthrough=1.5 * G, kp=0.0, ki=300.0), period=T)
    assert abs(frequency_response(with_pi, [0.01], low_gain)[0]) == pytest.approx(1.0, abs=1e-4)


@pytest.mark.parametrize("ratio", [1.5, 6.2])
def test_the_inner_loop_amplifies_a_slow_input_disturbance_by_dp_over_dp_minus_g(ratio):
    """The price of IRC's damping (docs/baselines.md): y feeds back positively at low
    frequency, so a disturbance at the plant input (hysteresis, creep) reaches y
    D'/(D' − g) times larger than in open loop, before the outer PI acts."""
    law = IrcPi(IrcGains(irc_gain=540.0, feedthrough=ratio * G, kp=0.0, ki=0.0), period=T)
    m, _, cy = closed_loop_matrices(law)
    _, gamma, _ = plant_matrices(MODEL, T)
    input_disturbance = np.concatenate([gamma, np.zeros(m.shape[0] - 2)])
    z = np.exp(2j * math.pi * 0.01 * T)
    gain = abs(cy @ np.linalg.solve(z * np.eye(m.shape[0]) - m, input_disturbance)) / G
    assert gain == pytest.approx(ratio / (ratio - 1.0), rel=1e-6)


def test_the_closed_loop_matrices_reproduce_the_simulation():
    """The linear analysis is read off the law's own update: iterating the matrices
    gives the simulated closed loop on the linear stage to rounding."""
    law = IrcPi(period=T)
    reference = published_complex(0.05)
    stage = MeasuredStage(SimulatedStage(MODEL, period=T, substeps=1, disturbance=NO_DISTURBANCE))
    run = simulate_position_feedback(law, reference, stage, period=T, x0=0.0)
    m, n, cy = closed_loop_matrices(law)
    # the law's start-up (no previous sample) is not in the matrices: start from the
    # state after the first update, both sides (x = xd = 0 there, so u_0 = 0 and the
    # plant is still at rest after it)
    law.reset()
    first = reference.sample(0.0)
    law.update(0.0, math.nan, first)
    state = np.concatenate([[0.0, 0.0], law.state])
    # the law's stored previous inputs equal those of a run started at rest
    y = [cy @ state]
    for k in range(1, run.t.size - 1):
        w = reference.sample(k * T)
        state = m @ state + n @ np.array(w)
        y.append(cy @ state)
    # the matrix state at index k holds the plant after u_{k-1}; compare positions
    x_sim = run.x[1:run.t.size - 1]
    x_lin = np.array(y[:-1])
    assert x_sim.size == x_lin.size
    assert np.max(np.abs(x_sim - x_lin)) < 1e-9 * max(1.0, np.max(np.abs(x_sim)))


def test_bandwidths_tracking_with_feedforward_and_feedback_alone():
    """±3 dB of y/xd includes the feedforward; |S| = −3 dB is the feedback's own.
    Integral control alone: its −3 dB sensitivity frequency is its crossover
    ki·g/2π (≈ 8.7 Hz for ki = 10); with exact static feedforward the tracking
    bandwidth is the plant's own (+3 dB at 0.54 fn). IRC + PI damps the mode and
    tracks past it."""
    from pea_stage.core.position_pid import PositionPid, PositionPidGains
    integral = PositionPid(PositionPidGains(ki=10.0), period=T, feedforward=False)
    assert feedback_bandwidth(integral) == pytest.approx(10.0 * G / (2 * math.pi), rel=0.02)
    assert closed_loop_bandwidth(integral) == pytest.approx(feedback_bandwidth(integral), rel=0.1)
    with_ff = PositionPid(PositionPidGains(ki=10.0), period=T)
    assert closed_loop_bandwidth(with_ff) == pytest.approx(
        MODEL.natural_frequency_hz * math.sqrt(1 - 1 / math.sqrt(2)), rel=0.02)
    irc = IrcPi(period=T)
    assert closed_loop_bandwidth(irc) > 400.0 > closed_loop_bandwidth(with_ff)
    # low-frequency sensitivity of IRC + PI: the outer integral rejects slow disturbances
    assert abs(sensitivity(irc, [0.1])[0]) < 0.01


def test_anti_windup_holds_the_outer_integral_and_leaves_the_limit_at_once():
    law = IrcPi(period=T, u_min=-4.0, u_max=20.0)
    unreachable = ReferenceSample(1000.0, 0.0, 0.0)  # needs 183 V
    outputs, integrals = [], []
    for _ in range(2000):
        outputs.append(law.update(0.0, math.nan, unreachable))
        integrals.append(law.integral)
    assert outputs[-1] == 20.0 and law.saturated
    saturated_from = next(i for i, u in enumerate(outputs) if u == 20.0)
    assert saturated_from < 2000 - 100
    # the integral stops growing once the output is clamped (conditional integration)
    assert integrals[-1] == integrals[saturated_from + 1]
    # the error reverses: the output leaves the limit within two samples (the
    # trapezoidal rule still holds the last input for one), not after unwinding
    back = [law.update(0.0, math.nan, ReferenceSample(0.0, 0.0, 0.0)) for _ in range(2)]
    assert back[-1] < 20.0 and not law.saturated


def test_irc_rejects_a_feedthrough_below_the_static_gain():
    with pytest.raises(ParameterError, match="static gain"):
        IrcPi(IrcGains(feedthrough=0.9 * G), period=T)
    with pytest.raises(ParameterError, match="irc_gain"):
        IrcGains(irc_gain=-1.0)
    with pytest.raises(ParameterError, match="a gain of IrcGains"):
        IrcGains.from_mapping({"k": 1.0})
    with pytest.raises(ParameterError, match="finite measured position"):
        IrcPi(period=T).update(math.nan, math.nan, ReferenceSample(0.0, 0.0, 0.0))


def test_compensator_matrices_refuse_an_affine_law():
    class Offset(IrcPi):
        def update(self, x, v, reference):
            return super().update(x, v, reference) + 1.0

        def unsaturated(self):
            return Offset(self.gains, period=self.period)

    with pytest.raises(ParameterError, match="linear"):
        compensator_matrices(Offset(period=T))


@pytest.mark.parametrize("period", [1e-4, 1e-3])
def test_irc_is_scipys_bilinear_map_of_the_continuous_law(period):
    """IrcPi's update (trapezoidal integrators with the prewarped step h) against
    scipy.signal.cont2discrete(method="bilinear") of the continuous law at dt = h
    (Tustin prewarped at f_n): the same transfer functions y → u and xd → u."""
    from scipy import signal

    gains = IrcGains(irc_gain=540.0, feedthrough=1.5 * G, kp=0.3, ki=300.0)
    law = IrcPi(gains, period=period)
    k, dp, kp, ki = gains.irc_gain, gains.feedthrough, gains.kp, gains.ki
    sigma = (dp - G) / G
    # q' = xd − y, z' = k·(y − D'z + σ·(xd + kp·(xd − y) + ki·q)), u = z; inputs (y, xd)
    a = np.array([[0.0, 0.0], [k * sigma * ki, -k * dp]])
    b = np.array([[-1.0, 1.0], [k * (1.0 - sigma * kp), k * sigma * (1.0 + kp)]])
    ad, bd, cd, dd, _ = signal.cont2discrete((a, b, np.array([[0.0, 1.0]]), np.zeros((1, 2))),
                                             law.step, method="bilinear")
    al, bl, cl, dl = compensator_matrices(law)
    for f in (1.0, 30.0, 300.0, 0.4 / period):
        z = np.exp(2j * math.pi * f * period)
        scipy_tf = cd @ np.linalg.solve(z * np.eye(2) - ad, bd) + dd
        law_tf = cl @ np.linalg.solve(z * np.eye(al.shape[0]) - al, bl[:, :2]) + dl[:2]
        np.testing.assert_allclose(law_tf, scipy_tf[0], rtol=1e-9)


def test_a_slew_limit_moves_the_output_at_most_its_step_and_holds_the_integral():
    """slew_rate (V/s): the drive's limit, through the one voltage rule; the outer
    integral is held while it acts and the error drives further."""
    law = IrcPi(period=T, slew_rate=1e3)  # 0.1 V per period
    target = ReferenceSample(50.0, 0.0, 0.0)
    outputs = [law.update(0.0, math.nan, target) for _ in range(20)]
    assert np.max(np.abs(np.diff([0.0] + outputs))) == pytest.approx(0.1)
    assert law.saturated
    held = law.integral
    law.update(0.0, math.nan, target)
    assert law.integral == held
    with pytest.raises(ParameterError, match="slew_rate"):
        IrcPi(period=T, slew_rate=0.0)


def test_state_round_trip_continues_the_law():
    law = IrcPi(period=T)
    assert all(math.isnan(v) for v in law.state[2:])  # no sample yet
    for y in (0.5, 1.0):
        law.update(y, math.nan, ReferenceSample(1.0, 0.0, 0.0))
    other = IrcPi(period=T)
    other.set_state(law.state)
    assert other.state == law.state
    ref = ReferenceSample(1.2, 0.0, 0.0)
    assert other.update(1.1, math.nan, ref) == law.update(1.1, math.nan, ref)
    with pytest.raises(ParameterError, match="both NaN"):
        other.set_state((0.0, 0.0, math.nan, 1.0))
