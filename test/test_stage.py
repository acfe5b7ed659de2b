"""The realistic stage (pea_stage.core.stage): each part on its own, and all off."""

import math

import numpy as np
import pytest

from pea_stage.core.errors import ParameterError
from pea_stage.core.model import NO_DISTURBANCE, SimulatedStage, StageModel, TrigDisturbance
from pea_stage.core.stage import (Creep, Drive, Hysteresis, ModelError, RealisticStage,
                                  SecondMode, Sensor, StageConfig, bouc_wen_increment)
from pea_stage.core.stage.openloop import (calibrate_loop, fit_creep, loop_width,
                                           periodic_drive, step_response)
from pea_stage.stages import load_stage

MODEL = StageModel()
GAIN = MODEL.static_gain
REALISTIC = load_stage("realistic")


def _drive(stage, commands):
    """True x, measured y (after each period) and h, for a command sequence."""
    xs, ys, hs = [], [], []
    for u in commands:
        x, _ = stage.advance(u)
        xs.append(x)
        ys.append(stage.measure())
        hs.append(stage.h)
    return np.array(xs), np.array(ys), np.array(hs)


# -- all parts off -----------------------------------------------------------------
@pytest.mark.parametrize("substeps", [1, 2, 3])
@pytest.mark.parametrize("disturbance", [TrigDisturbance(), TrigDisturbance().scaled(1e4)])
def test_all_parts_off_equals_simulated_stage(substeps, disturbance):
    # a rounding apart: SimulatedStage computes Γ·(u + p/b0), the stage's compiled step
    # Γ·W + (Γ/b0)·p; v (±2.8e5 µm/s here) is the sum of terms ~1e3 times larger than x,
    # so near its zero crossings it is compared against the run's velocity scale
    rng = np.random.default_rng(4)
    commands = (rng.normal(size=5000) * 3 + 5).tolist()
    old = SimulatedStage(MODEL, period=1e-4, substeps=substeps, disturbance=disturbance,
                         x0=5.0, v0=-2.0)
    new = load_stage("nominal").build(MODEL, period=1e-4, substeps=substeps,
                                      disturbance=disturbance, x0=5.0, v0=-2.0)
    assert new.measure() == 5.0
    vs_old, vs_new = [], []
    for u in commands:
        xo, vo = old.advance(u)
        xn, vn = new.advance(u)
        assert abs(xn - xo) <= 1e-12 * max(1.0, abs(xo))
        vs_old.append(vo)
        vs_new.append(vn)
        assert new.measure() == xn and (new.x, new.v) == (xn, vn)
    vs_old = np.array(vs_old)
    assert np.max(np.abs(np.array(vs_new) - vs_old)) <= 1e-13 * np.max(np.abs(vs_old))
    old.reset(1.0, 3.0)
    new.reset(1.0, 3.0)
    assert new.advance(2.0) == pytest.approx(old.advance(2.0), rel=1e-12, abs=1e-12)


def test_general_linear_path_with_a_zero_part_equals_the_nominal_one():
    """The creep / second-mode discretisation (one big matrix exponential) with its
    extra states unexcited gives the nominal response (a check of that code path).
    Both matrix exponentials are accurate to ≈ 1e-12; over 3000 periods of the lightly
    damped mode the two roundings part by ≈ 1e-9 relative in the velocity."""
    tiny_creep = StageConfig(creep=Creep(per_decade=1e-300, tau_min_s=1.0, tau_max_s=1.0))
    a = tiny_creep.build(MODEL, period=1e-4, disturbance=TrigDisturbance().scaled(100))
    b = SimulatedStage(MODEL, period=1e-4, disturbance=TrigDisturbance().scaled(100))
    for u in np.linspace(0, 10, 3000).tolist():
        xa, va = a.advance(u)
        xb, vb = b.advance(u)
        assert xa == pytest.approx(xb, rel=1e-11, abs=1e-11)
        assert va == pytest.approx(vb, rel=1e-8, abs=1e-8)


def _rk4_full(config, x, u, duration, steps):
    """Fine RK4 of the continuous linear system (both modes and the creep modes),
    constant hysteretic drive W = u (no hysteresis), no disturbance."""
    plant = config.model_error.apply(MODEL)
    taus = np.array(config.creep.time_constants)
    weights = np.array(config.creep.weights)
    second = config.second_mode
    r = second.gain_fraction
    w2 = 2 * math.pi * second.frequency_hz

    def f(s):
        x1, v1, x2, v2, z = s[0], s[1], s[2], s[3], s[4:]
        drive = u + z.sum()
        return np.concatenate([
            [v1, (1 - r) * plant.b0 * drive - plant.a1 * v1 - plant.a0 * x1,
             v2, r * plant.static_gain * w2 * w2 * drive - 2 * second.damping * w2 * v2
             - w2 * w2 * x2],
            (weights * u - z) / taus])

    h = duration / steps
    for _ in range(steps):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def test_creep_and_second_mode_are_integrated_exactly():
    config = StageConfig(creep=Creep(per_decade=0.05, tau_min_s=1e-3, tau_max_s=0.1),
                         second_mode=SecondMode(), model_error=ModelError(1.05, 0.9, 0.95))
    stage = config.build(MODEL, period=1e-4, substeps=1, disturbance=NO_DISTURBANCE)
    n = len(config.creep.time_constants)
    state = np.zeros(4 + n)
    for u in (3.0, 3.5, 2.0, 2.5, 2.5, 4.0):
        stage.advance(u)
        state = _rk4_full(config, state, u, 1e-4, 400)
        assert stage.x == pytest.approx(state[0] + state[2], rel=1e-9, abs=1e-12)
        assert stage.v == pytest.approx(state[1] + state[3], rel=1e-8, abs=1e-9)
        assert stage.z == pytest.approx(state[4:].tolist(), rel=1e-9, abs=1e-15)


# -- hysteresis ------------------------------------------------------------------
def _bw_euler(h, du, A, beta, gamma, d, pieces=200_000):
    step = du / pieces
    for _ in range(pieces):
        h += A * d * step - beta * abs(step) * h - gamma * step * abs(h)
    return h


@pytest.mark.parametrize(("h", "du"), [(0.0, 5.0), (1.5, -4.0), (-2.0, 6.0), (2.0, 3.0),
                                       (-1.0, -2.0), (0.3, -0.1)])
@pytest.mark.parametrize(("beta", "gamma"), [(0.045, 0.045), (0.06, 0.02), (0.05, -0.03)])
def test_bouc_wen_increment_is_the_exact_solution(h, du, beta, gamma):
    exact = bouc_wen_increment(h, du, 0.406, beta, gamma, 1.43)
    assert exact == pytest.approx(_bw_euler(h, du, 0.406, beta, gamma, 1.43), abs=2e-5)
    # exact means independent of how the increment is split
    split = h
    for piece in np.full(1000, du / 1000).tolist():
        split = bouc_wen_increment(split, piece, 0.406, beta, gamma, 1.43)
    assert split == pytest.approx(exact, abs=1e-11)


def test_bouc_wen_is_bounded_by_its_saturation():
    A, beta, gamma, d = 0.406, 0.045, 0.045, 1.43
    h = 0.0
    for du in np.random.default_rng(0).normal(size=5000).tolist():
        h = bouc_wen_increment(h, 10 * du, A, beta, gamma, d)
        assert abs(h) <= A * d / (beta + gamma) + 1e-12


def test_hysteresis_parameters_are_validated():
    with pytest.raises(ParameterError, match=r"hysteresis.A = -0.1 is invalid: allowed a finite"):
        Hysteresis(A=-0.1)
    with pytest.raises(ParameterError, match=r"hysteresis.gamma = 0.1 .* <= beta"):
        Hysteresis(beta=0.05, gamma=0.1)
    with pytest.raises(ParameterError, match=r"hysteresis.gamma .*beta \+ gamma > 0"):
        Hysteresis(beta=0.0, gamma=-0.01)


def test_hysteresis_loop_width_is_ten_to_fifteen_percent_at_one_hz():
    only_hysteresis = StageConfig(hysteresis=REALISTIC.hysteresis)
    loop = calibrate_loop(only_hysteresis, (0.0, 100.0), rate_hz=5000.0, cycles=3)
    low, high = loop.range_um
    assert low == pytest.approx(0.0, abs=0.05) and high == pytest.approx(100.0, abs=0.05)
    assert 10.0 <= loop.width_pct <= 15.0
    assert loop.width_pct == pytest.approx(12.3, abs=0.3)  # documented in realistic.yaml
    # without hysteresis the same drive gives no loop (only the 522 Hz ringing)
    plain = calibrate_loop(StageConfig(), (0.0, 100.0), rate_hz=5000.0, cycles=2,
                           waveform="sine")
    assert plain.width_pct < 0.1


def test_hysteresis_is_rate_independent():
    config = StageConfig(hysteresis=REALISTIC.hysteresis)
    commands, _ = periodic_drive(-3.0, 15.0, 1.0, 1000.0, 2, "sine")
    slow = config.build(MODEL, period=10.0 / 1000, disturbance=NO_DISTURBANCE)  # 0.1 Hz
    fast = config.build(MODEL, period=0.1 / 1000, disturbance=NO_DISTURBANCE)   # 10 Hz
    _, _, h_slow = _drive(slow, commands.tolist())
    _, _, h_fast = _drive(fast, commands.tolist())
    np.testing.assert_allclose(h_fast, h_slow, rtol=0, atol=1e-12)  # h depends on u's path only
    assert np.ptp(h_slow) > 1.0
    # the position loop is the same at 0.1 Hz and 10 Hz (quasi-static: 10 Hz << 522 Hz)
    widths = []
    for frequency, rate in ((0.1, 200.0), (10.0, 20_000.0)):
        u, _ = periodic_drive(-3.0, 15.0, frequency, rate, 2, "sine")
        stage = config.build(MODEL, period=1.0 / rate, disturbance=NO_DISTURBANCE)
        x, _, _ = _drive(stage, u.tolist())
        per_cycle = int(round(rate / frequency))
        widths.append(loop_width(u[-per_cycle - 1:], x[-per_cycle - 1:]))
    assert widths[0] > 10.0
    assert widths[1] == pytest.approx(widths[0], rel=0.01)


def test_hysteresis_lowers_the_gain_right_after_a_reversal():
    """SPEC 4.1: the incremental gain after a reversal is d·(1 − A) of the nominal one."""
    hyst = REALISTIC.hysteresis
    stage = StageConfig(hysteresis=hyst).build(MODEL, period=1e-3, disturbance=NO_DISTURBANCE)
    for _ in range(200):
        stage.advance(10.0)
    before = stage.x
    for _ in range(200):
        stage.advance(9.99)
    slope = (before - stage.x) / 0.01
    assert slope == pytest.approx(GAIN * hyst.d * (1 - hyst.A), rel=1e-3)


# -- creep --------------------------------------------------------------------
def test_creep_time_constants_and_weights():
    creep = REALISTIC.creep
    assert creep.time_constants == pytest.approx([0.03, 0.3, 3.0, 30.0, 300.0, 3000.0])
    assert creep.weights == pytest.approx([0.015] * 6)
    assert Creep(modes_per_decade=2, tau_min_s=1, tau_max_s=10).time_constants == \
        pytest.approx([1.0, 10**0.5, 10.0])


def test_creep_per_decade_is_one_to_two_percent():
    config = StageConfig(creep=REALISTIC.creep)
    t, y = step_response(config, 5.0, duration=10.0, rate_hz=1000.0)
    fit = fit_creep(t, y)
    assert 0.01 <= fit.per_decade <= 0.02
    assert fit.per_decade == pytest.approx(0.0148, abs=0.0003)
    assert fit.max_deviation < 0.001  # a log law over two decades
    # linear: the position is the static gain times the sum of the modes' step responses
    # (to 1e-7: the 522 Hz mode lags the slow creep drive by ≈ a1/a0 = 17 µs)
    creep = REALISTIC.creep
    for k in (2000, 10_000):
        expected = GAIN * 5.0 * (1 + sum(w * (1 - math.exp(-t[k] / tau))
                                         for w, tau in zip(creep.weights, creep.time_constants)))
        assert y[k] == pytest.approx(expected, rel=1e-7)


def test_fit_creep_recovers_a_log_law():
    t = np.linspace(0, 50, 50_001)
    y = 40.0 * (1 + 0.017 * np.log10(np.maximum(t, 1e-3) / 0.1))
    fit = fit_creep(t, y)
    assert fit.per_decade == pytest.approx(0.017, rel=1e-6)
    assert abs(fit.intercept) < 1e-6
    with pytest.raises(ParameterError, match="duration"):
        fit_creep(t[:500], y[:500])


# -- second mode ---------------------------------------------------------------
def test_second_mode_keeps_the_static_gain_and_rings_at_its_frequency():
    mode = SecondMode(frequency_hz=2000.0, damping=0.02, gain_fraction=0.05)
    rate = 20_000.0
    stage = StageConfig(second_mode=mode).build(MODEL, period=1 / rate, disturbance=NO_DISTURBANCE)
    plain = SimulatedStage(MODEL, period=1 / rate, disturbance=NO_DISTURBANCE)
    x2, x1 = [], []
    for _ in range(20_000):
        x2.append(stage.advance(1.0)[0])
        x1.append(plain.advance(1.0)[0])
    assert x2[-1] == pytest.approx(GAIN, rel=1e-9)
    # the difference to the nominal stage: r·(mode-2 step − mode-1 step), rings at 2 kHz
    diff = np.array(x2[:2000]) - np.array(x1[:2000])
    spectrum = np.abs(np.fft.rfft(diff - diff.mean()))
    freqs = np.fft.rfftfreq(len(diff), 1 / rate)
    peak = freqs[np.argmax(spectrum * (freqs > 1000))]
    assert peak == pytest.approx(2000.0, abs=20.0)
    wn, z = 2 * math.pi * 2000.0, 0.02
    wd = wn * math.sqrt(1 - z * z)
    t = np.arange(1, 2001) / rate
    step2 = 1 - np.exp(-z * wn * t) * (np.cos(wd * t) + z / math.sqrt(1 - z * z) * np.sin(wd * t))
    np.testing.assert_allclose(diff, 0.05 * (GAIN * step2 - np.array(x1[:2000])), atol=1e-9)


# -- sensor chain -------------------------------------------------------------------
def test_sensor_noise_rms_and_seed():
    config = StageConfig(sensor=Sensor(noise_rms_nm=1.0, seed=7))
    stage = config.build(MODEL, period=1e-4, disturbance=NO_DISTURBANCE)
    y = []
    for _ in range(20_000):
        stage.advance(0.0)
        y.append(stage.measure() - stage.x)
    y = np.array(y)
    assert np.std(y) * 1e3 == pytest.approx(1.0, rel=0.03)  # nm
    assert abs(np.mean(y)) * 1e3 < 0.03
    stage.reset()
    again = []
    for _ in range(100):
        stage.advance(0.0)
        again.append(stage.measure())
    np.testing.assert_array_equal(again, y[:100])  # reset restarts the same sequence
    other = StageConfig(sensor=Sensor(noise_rms_nm=1.0, seed=8)).build(MODEL, period=1e-4)
    other.advance(0.0)
    assert other.measure() != again[0]


def test_adc_quantisation_step_and_clipping():
    sensor = Sensor(adc_bits=16, range_um=(-25.0, 125.0))
    lsb = sensor.lsb_um
    assert lsb == pytest.approx(150.0 / 65535) and lsb * 1e3 == pytest.approx(2.289, abs=1e-3)
    stage = StageConfig(sensor=sensor).build(MODEL, period=1e-4, disturbance=NO_DISTURBANCE)
    levels = []
    for u in np.linspace(0.0, 0.01, 2000).tolist():  # 0 … 55 nm, slowly
        stage.advance(u)
        y = stage.measure()
        assert abs(y - stage.x) <= lsb / 2 + 1e-12
        code = (y + 25.0) / lsb
        assert code == pytest.approx(round(code), abs=1e-6)
        levels.append(y)
    steps = np.diff(np.unique(np.round(levels, 12)))
    assert steps == pytest.approx(lsb, rel=1e-6)
    assert len(steps) >= 20
    high = StageConfig(sensor=sensor).build(MODEL, period=1e-3, disturbance=NO_DISTURBANCE)
    for _ in range(300):
        high.advance(30.0)  # 164 µm: beyond the range
    assert high.x > 125 and high.measure() == pytest.approx(125.0, abs=1e-9)


def test_sensor_delay_is_exactly_one_sample():
    rng = np.random.default_rng(2)
    commands = (rng.normal(size=500) + 3).tolist()
    fresh = StageConfig(sensor=Sensor(noise_rms_nm=1.0, adc_bits=16)).build(
        MODEL, period=1e-4, x0=2.0)
    late = StageConfig(sensor=Sensor(noise_rms_nm=1.0, adc_bits=16, delay_samples=1)).build(
        MODEL, period=1e-4, x0=2.0)
    assert late.measure() == fresh.measure()
    previous = fresh.measure()
    for u in commands:
        fresh.advance(u)
        late.advance(u)
        assert late.measure() == previous
        assert late.x == fresh.x
        previous = fresh.measure()


# -- drive chain -----------------------------------------------------------------
def test_dac_quantisation():
    drive = Drive(dac_bits=8, dac_range_v=(0.0, 10.0))
    lsb = drive.dac_lsb_v
    assert lsb == pytest.approx(10.0 / 255)
    stage = StageConfig(drive=drive).build(MODEL, period=1e-3, disturbance=NO_DISTURBANCE)
    for u in (0.01, 3.3333, 7.77, 12.0, -1.0):
        stage.advance(u)
        expected = min(max(round(u / lsb), 0), 255) * lsb
        assert stage.u_applied == pytest.approx(expected, abs=1e-12)
        assert abs(stage.u_applied - min(max(u, 0.0), 10.0)) <= lsb / 2 + 1e-12
    for _ in range(500):
        stage.advance(3.3333)
    assert stage.x == pytest.approx(GAIN * round(3.3333 / lsb) * lsb, rel=1e-9)


def test_amplifier_limits_and_slew_rate():
    drive = Drive(amplifier_limits_v=(-4.0, 20.0), slew_rate_v_per_s=1e4)
    stage = StageConfig(drive=drive).build(MODEL, period=1e-4, disturbance=NO_DISTURBANCE)
    applied = []
    for _ in range(30):
        stage.advance(50.0)
        applied.append(stage.u_applied)
    # 1 V per 0.1 ms period, then the amplifier's upper limit
    np.testing.assert_allclose(applied, np.minimum(np.arange(1, 31) * 1.0, 20.0), atol=1e-12)
    for _ in range(30):
        stage.advance(-50.0)
    assert stage.u_applied == -4.0
    # a step below the slew limit is applied within the period (its ramp takes 10 µs)
    stage.advance(-3.9)
    assert stage.u_applied == pytest.approx(-3.9, abs=1e-12)


@pytest.mark.parametrize("linear", ["first mode", "creep and second mode"])
def test_slew_ramp_is_integrated_closely_with_few_substeps(linear):
    drive = Drive(slew_rate_v_per_s=2e4)
    config = StageConfig(drive=drive, hysteresis=REALISTIC.hysteresis)
    if linear != "first mode":
        config = config.with_parts(creep=REALISTIC.creep, second_mode=SecondMode())
    coarse = config.build(MODEL, period=1e-4, substeps=2, disturbance=NO_DISTURBANCE)
    fine = config.build(MODEL, period=1e-4, substeps=200, disturbance=NO_DISTURBANCE)
    worst = 0.0
    for u in [15.0] * 50 + [2.0] * 50:
        worst = max(worst, abs(coarse.advance(u)[0] - fine.advance(u)[0]))
    assert coarse.h == pytest.approx(fine.h, abs=1e-12)  # h follows the voltage path exactly
    assert worst < 1e-3  # µm, on a 15 V (≈ 60 µm) step that slews for 7.5 periods


# -- model error ------------------------------------------------------------------
@pytest.mark.parametrize(("factors", "gain_ratio"), [
    (ModelError(a0=1.1), 1 / 1.1), (ModelError(a0=0.9), 1 / 0.9),
    (ModelError(b0=1.1), 1.1), (ModelError(b0=0.9), 0.9),
    (ModelError(a1=1.1), 1.0), (ModelError(a1=0.9), 1.0)])
def test_model_error_changes_the_static_gain(factors, gain_ratio):
    stage = StageConfig(model_error=factors).build(MODEL, period=1e-3,
                                                   disturbance=NO_DISTURBANCE)
    for _ in range(2000):
        x, _ = stage.advance(2.0)
    assert x == pytest.approx(2.0 * GAIN * gain_ratio, rel=1e-9)
    assert stage.model == MODEL  # the caller's (controller's) model is untouched
    assert stage.plant.a1 == pytest.approx(MODEL.a1 * factors.a1)


def test_model_error_changes_the_damping():
    decays = []
    for factor in (1.0, 2.0):
        stage = StageConfig(model_error=ModelError(a1=factor)).build(
            MODEL, period=1e-5, disturbance=NO_DISTURBANCE, x0=1.0)
        x = [stage.advance(0.0)[0] for _ in range(2000)]
        decays.append(max(abs(np.array(x[1000:]))))
    # the envelope decays as exp(−a1·t/2): over the 10 ms before the window, a1 doubled
    # takes another factor exp(−a1/2 · 0.01) = 0.40
    assert decays[1] / decays[0] == pytest.approx(math.exp(-MODEL.a1 / 2 * 0.01), rel=0.1)


# -- the realistic preset ---------------------------------------------------------------
def test_realistic_stage_at_rest_reads_noise_at_the_quantisation_level():
    stage = REALISTIC.build(MODEL, period=1e-4)
    y = []
    for _ in range(5000):
        stage.advance(0.0)
        y.append(stage.measure())
    rms_nm = np.std(y) * 1e3
    lsb_nm = REALISTIC.sensor.lsb_um * 1e3
    expected = math.sqrt(1.0 + lsb_nm**2 / 12)  # noise and quantisation, in nm
    assert rms_nm == pytest.approx(expected, rel=0.1)


def test_constructor_rejects_bad_arguments():
    with pytest.raises(ParameterError, match="substeps"):
        RealisticStage(MODEL, period=1e-4, substeps=0)
    with pytest.raises(ParameterError, match="period"):
        RealisticStage(MODEL, period=-1.0)
    with pytest.raises(ParameterError, match=r"sensor.delay_samples = -1"):
        Sensor(delay_samples=-1)
    with pytest.raises(ParameterError, match=r"sensor.adc_bits = 1"):
        Sensor(adc_bits=1)
    with pytest.raises(ParameterError, match=r"drive.dac_range_v = \(5.0, 1.0\)"):
        Drive(dac_range_v=(5.0, 1.0))
    with pytest.raises(ParameterError, match=r"model_error.b0 = 0.0"):
        ModelError(b0=0.0)
    with pytest.raises(ParameterError, match=r"second_mode.gain_fraction = 1.5"):
        SecondMode(gain_fraction=1.5)
    with pytest.raises(ParameterError, match=r"creep.tau_max_s = 0.01"):
        Creep(tau_min_s=0.1, tau_max_s=0.01)
