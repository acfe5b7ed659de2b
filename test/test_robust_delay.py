"""The robust NTSMC across a known loop delay (RobustDesign.delay_samples)."""

import dataclasses
import hashlib
import math

import numpy as np
import pytest

from pea_stage.core.batch import simulate_batch
from pea_stage.core.closed_loop import simulate_position_feedback
from pea_stage.core.errors import ParameterError
from pea_stage.core.laws import build_law
from pea_stage.core.model import StageModel
from pea_stage.core.reference import published_complex
from pea_stage.core.kernels.layout import columns
from pea_stage.core.kernels.robust import MAX_DELAY_SAMPLES, predictor_rows
from pea_stage.core.robust_linear import closed_loop_matrix
from pea_stage.core.robust_ntsmc import ROBUST_1KHZ, ROBUST_10KHZ, RobustDesign, RobustNtsmc
from pea_stage.params import defaults
from pea_stage.stages import load_stage
from pea_stage.tools.simulate import law_config

PEAK_TO_PEAK_UM = 38.0
# sha256 of u (little-endian float64) of the law before delay_samples existed: the
# published complex signal on `realistic` from x(0) = 5 µm, x'(0) = −2 µm/s
# (every design field spelt out, so that a change of the presets' defaults leaves it);
# at 10 kHz since the ZOH matrices come from scipy.linalg.expm (the hand-written expm
# before it was 1e-12 off in Φ: u moved by at most 3.2e-9 V, x by 7e-11 µm)
BEFORE = {10_000.0: (0.05, "53292c8c1ce88ba502ee8b3de6b7762d5cd82a087e2b90b512f0409064d4ffdb"),
          1_000.0: (0.3, "6e5fbe889551060fa71967f21028371919b312c3d854346fe0f8ea78238fd6a4")}
FIXED = {10_000.0: RobustDesign(
    control_bandwidth_hz=250.0, damping=2.0, exponent_n=0.9, error_scale_um=1.0,
    observer_bandwidth_hz=500.0, extended_states=2, k1=1000.0, k2=1000.0, rho3=8.0, eta2=0.2,
    b0_scale=1.4, discretisation="dynamic"), 1_000.0: RobustDesign(
    control_bandwidth_hz=50.0, damping=1.0, exponent_n=0.9, error_scale_um=1.0,
    observer_bandwidth_hz=8.0, extended_states=2, k1=0.0, k2=0.0, rho3=8.0, eta2=0.2,
    b0_scale=1.0, discretisation="quasi_static")}


def law(design, rate_hz, delay=0.0):
    return RobustNtsmc(dataclasses.replace(design, delay_samples=delay), StageModel(),
                       period=1.0 / rate_hz, u_min=-4.0, u_max=20.0, slew_rate=1e4)


def shipped(rate_hz, delay=0.0):
    """The shipped design at ``rate_hz`` (its controller params file) with ``delay``."""
    return build_law(law_config("robust_ntsmc", rate_hz, None)
                     | {"robust.delay_samples": float(delay)})


def stage(rate_hz, delay=0):
    config = load_stage("realistic")
    config = config.with_parts(sensor=dataclasses.replace(config.sensor, delay_samples=delay))
    return config.build(StageModel(), period=1.0 / rate_hz)


def digest(u):
    return hashlib.sha256(np.ascontiguousarray(u, dtype="<f8").tobytes()).hexdigest()


@pytest.mark.parametrize("rate_hz", [10_000.0, 1_000.0])
def test_delay_zero_is_the_law_as_it_was(rate_hz):
    assert ROBUST_10KHZ.delay_samples == ROBUST_1KHZ.delay_samples == 0.0
    design = FIXED[rate_hz]
    assert design.delay_samples == 0.0
    duration, expected = BEFORE[rate_hz]
    run = simulate_position_feedback(law(design, rate_hz), published_complex(duration),
                                     stage(rate_hz), period=1.0 / rate_hz, x0=5.0, v0=-2.0)
    assert digest(run.u) == expected, run.u[:4]
    batch = simulate_batch([law(design, rate_hz)], published_complex(duration),
                           [stage(rate_hz)], period=1.0 / rate_hz, x0=5.0, v0=-2.0)
    assert digest(batch.u[0]) == expected


def complex_rmse(laws, delays, rate_hz, duration, start):
    """(RMSE % p-p after ``start``, or inf when lost) of each law on realistic with its delay."""
    run = simulate_batch(laws, published_complex(duration), [stage(rate_hz, d) for d in delays],
                         period=1.0 / rate_hz, x0=5.0, v0=-2.0, limit_um=100.0)
    window = run.t >= start
    out = []
    for i in range(len(laws)):
        error = (run.x[i] - run.xd[i])[window]
        lost = run.diverged[i] or not np.all(np.isfinite(error))
        out.append(math.inf if lost else 100.0 * float(np.sqrt(np.mean(error ** 2)))
                   / PEAK_TO_PEAK_UM)
    return out


def test_a_delay_beyond_the_margin_is_compensated_at_10khz():
    """The shipped design's delay margin is 3.05 samples: 4 (and 3.5) samples of sensor
    delay lose it uncompensated, and the predictor keeps it on track."""
    compensated, mismatched, uncompensated, fraction, fraction_off, none = complex_rmse(
        [shipped(1e4, 4.0), shipped(1e4, 4.5), shipped(1e4), shipped(1e4, 3.5), shipped(1e4),
         shipped(1e4)], [4, 4, 4, 3.5, 3.5, 0], 1e4, 1.5, 0.5)
    assert compensated < 0.05 and compensated < 2.0 * none, (compensated, none)
    assert mismatched < 0.05  # half a sample assumed too many
    assert uncompensated > 20.0 * compensated, (uncompensated, compensated)  # lost
    assert fraction < 0.05 and fraction_off > 20.0 * fraction, (fraction, fraction_off)


def test_the_quasi_static_law_compares_the_measurement_with_the_delayed_command():
    compensated, uncompensated, none = complex_rmse(
        [shipped(1e3, 2.0), shipped(1e3), shipped(1e3)],
        [2, 2, 0], 1e3, 4.0, 1.0)
    assert compensated < 1.1 * none, (compensated, none)
    assert uncompensated > 2.0 * compensated, (uncompensated, compensated)


@pytest.mark.parametrize("fraction", [0.25, 0.5, 0.75])
def test_the_sub_sample_step_composes_to_the_observer_period(fraction):
    """φ(δ), Γ(δ) and Γa = φ(1−δ)Γ(δ) of the ESO's model: two sub-steps of δ = 1/2 make
    one period; Γa, the share of the older input, grows with δ."""
    half = law(ROBUST_10KHZ, 1e4, 2.5)
    rows = predictor_rows(half)
    phi_d, gamma_d = rows[4:20].reshape(4, 4), rows[20:24]
    phi, gamma = half.observer.phi, half.observer.gamma
    np.testing.assert_allclose(phi_d @ phi_d, phi, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(phi_d @ gamma_d + gamma_d, gamma, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(rows[:4], phi_d @ gamma_d, rtol=1e-12, atol=1e-18)
    share = predictor_rows(law(ROBUST_10KHZ, 1e4, 1.0 + fraction))[1] / gamma[1]
    assert share == pytest.approx(fraction, rel=0.05)
    assert not predictor_rows(law(ROBUST_10KHZ, 1e4, 3.0)).any()  # whole samples: none


@pytest.mark.parametrize("value", [math.nan, math.inf, -0.5, MAX_DELAY_SAMPLES + 0.5, True, "2"])
def test_a_bad_delay_is_a_parameter_error(value):
    with pytest.raises(ParameterError, match="delay_samples"):
        RobustDesign(delay_samples=value)
    config = defaults("controller") | {"law": "robust_ntsmc", "robust.delay_samples": value}
    with pytest.raises(ParameterError, match="robust.delay_samples"):
        build_law(config)


def test_a_delayed_law_has_no_linearisation():
    delayed = law(ROBUST_10KHZ, 1e4, 1.0)
    with pytest.raises(ParameterError, match="delay_samples"):
        closed_loop_matrix(delayed)
    assert build_law(defaults("controller") | {"law": "robust_ntsmc",
                                               "robust.delay_samples": 1.5}
                     ).design.delay_samples == 1.5


@pytest.mark.parametrize("delay", [1.0, 2.25, 3.5])
def test_the_prediction_is_the_state_now_on_the_observers_own_model(delay):
    """A plant that is the ESO's model (f = 0), at rest before t = 0 and measured d
    samples late: the predicted (x̂, x̂') is the state at t_k, to rounding."""
    from pea_stage.core.kernels import robust as rk

    law_ = law(ROBUST_10KHZ, 1e4, delay)
    obs, sub = law_.observer, 4  # the true plant on a grid of T/4
    a = np.array([[0.0, 1.0], [-obs.a0, -obs.a1]])
    phi_q, gamma_q = rk.discretise_zoh(a, np.array([0.0, obs.b0]), law_.period / sub)
    rng = np.random.default_rng(3)
    u = rng.uniform(-1.0, 1.0, 400)
    lag = int(round(delay * sub))
    states = [np.zeros(2)] * (lag + 1)  # at rest before t = 0
    for k in range(len(u)):
        for _ in range(sub):
            states.append(phi_q @ states[-1] + gamma_q * u[k])
    P, phi, gamma, gain, S, z = columns(law_._parameters, np.zeros(law_.KERNEL.state_size),
                                        rk.P_ROWS, rk.S_ROWS)
    for k in range(len(u)):
        now, y = states[lag + sub * k], states[sub * k][0]  # x(t_k), x(t_k − dT)
        w = rk._predicted_estimate(0, y, k == 0, P, phi, gamma, gain, S, z, 1.0)
        rk._remember(0, u[k], S)
        assert w[0] == pytest.approx(now[0], rel=1e-9, abs=1e-9)
        assert w[1] == pytest.approx(now[1], rel=1e-9, abs=1e-6)
    assert np.ptp([s[0] for s in states]) > 1.0  # the inputs moved the stage
