"""The stage parts and presets of real loops: a fractional sensor delay (Thiran
all-pass), a second mode in series with the first, a payload, a weak drive, a noisy
sensor; the stage's tables and the batch simulator equal to the per-sample stage on them."""

import math
from dataclasses import replace

import numpy as np
import pytest

from pea_stage.core.batch import available_backends, simulate_batch
from pea_stage.core.closed_loop import simulate_position_feedback
from pea_stage.core.errors import ParameterError
from pea_stage.core.margins import delay_response, frequency_grid, plant_response
from pea_stage.core.model import StageModel
from pea_stage.core.reference import StepReference
from pea_stage.core.robust_ntsmc import ROBUST_10KHZ, RobustNtsmc
from pea_stage.core.stage import SecondMode, Sensor, StageConfig
from pea_stage.core.stage.parts import thiran_split
from pea_stage.core.baselines import make_baseline
from pea_stage.stages import load_stage

PERIOD = 1e-4
NEW = ("realistic_delay_0p5", "realistic_delay_1p5", "realistic_delay_3",
       "realistic_mode2_series_1p5k", "realistic_mode2_series", "realistic_mode2_series_2p5k",
       "realistic_payload",
       "realistic_drive_gain_minus30", "realistic_noise_4nm")


def test_the_presets_carry_what_they_name():
    realistic = load_stage("realistic")
    assert load_stage("realistic_delay_0p5").sensor.delay_samples == 0.5
    assert load_stage("realistic_delay_1p5").sensor.delay_samples == 1.5
    assert load_stage("realistic_delay_3").sensor.delay_samples == 3
    series = load_stage("realistic_mode2_series").second_mode
    assert (series.topology, series.frequency_hz, series.damping) == ("series", 1800.0, 0.01)
    near = load_stage("realistic_mode2_series_1p5k").second_mode
    assert (near.topology, near.frequency_hz, near.damping) == ("series", 1500.0, 0.014)
    assert load_stage("realistic_mode2").second_mode.topology == "parallel"
    payload = load_stage("realistic_payload").model_error
    assert (payload.a0, payload.a1, payload.b0) == (0.75, 1.0, 0.75)
    weak = load_stage("realistic_drive_gain_minus30")
    assert weak.model_error.b0 == 0.70 and weak.travel_um == (-11.0, 70.0)
    assert realistic.travel_um is None
    assert load_stage("realistic_noise_4nm").sensor.noise_rms_nm == 4.0
    for name in NEW:  # everything else is the realistic stage's
        config = load_stage(name)
        assert config.hysteresis == realistic.hysteresis and config.drive == realistic.drive


def test_thiran_split_and_its_delay():
    assert thiran_split(0) == (0, None) and thiran_split(3) == (3, None)
    assert thiran_split(1.5) == (1, pytest.approx(1.0 / 3.0))  # d = 0.5
    assert thiran_split(1.2) == (0, pytest.approx(-0.2 / 2.2))  # d = 1.2 in [0.5, 1.5)
    assert thiran_split(0.3) == (0, pytest.approx(0.7 / 1.3))
    omega = np.array([0.01, 0.1, 0.3])
    for delay in (0.5, 1.2, 1.5, 2.7):
        response = delay_response(delay, omega)
        assert np.allclose(np.abs(response), 1.0, atol=1e-12)  # all-pass
        phase_delay = -np.unwrap(np.angle(response)) / omega
        assert np.allclose(phase_delay, delay, rtol=0.01)


def test_sensor_delay_validation():
    assert Sensor(delay_samples=2.0).delay_samples == 2 and \
        isinstance(Sensor(delay_samples=2.0).delay_samples, int)
    for bad in (-0.1, 100.5, math.nan, True, "1"):
        with pytest.raises(ParameterError, match="sensor.delay_samples"):
            Sensor(delay_samples=bad)
    with pytest.raises(ParameterError, match="second_mode.topology"):
        SecondMode(topology="serial")


def test_fractional_delay_is_the_all_pass_of_the_undelayed_measurement():
    drive = np.cumsum(np.random.default_rng(2).normal(0.0, 0.3, 600))
    measured = {}
    for delay in (0, 1.5):
        stage = StageConfig(sensor=Sensor(delay_samples=delay)).build(period=PERIOD)
        stage.reset(0.0, 0.0)
        out = []
        for u in drive:
            out.append(stage.measure())
            stage.advance(u)
        measured[delay] = np.array(out)
    whole, eta = thiran_split(1.5)
    x = np.concatenate([np.zeros(whole), measured[0][:-whole]])
    expected = np.empty_like(x)
    prev_in = prev_out = 0.0
    for k, value in enumerate(x):
        expected[k] = prev_out = eta * value + prev_in - eta * prev_out
        prev_in = value
    assert np.max(np.abs(measured[1.5] - expected)) <= 1e-12
    assert np.max(np.abs(measured[1.5])) > 1.0  # the drive moved the stage


@pytest.mark.parametrize("mode_hz, zeta, under_db", [(1800.0, 0.01, 12.6), (1500.0, 0.014, 12.3)])
def test_series_mode_keeps_the_static_gain_and_peaks_where_it_should(mode_hz, zeta, under_db):
    config = StageConfig(second_mode=SecondMode(frequency_hz=mode_hz, damping=zeta,
                                                topology="series"))
    stage = config.build(period=PERIOD, disturbance=None)
    stage.reset(0.0, 0.0)
    for _ in range(20000):  # 2 s at 1 V: both modes settled
        stage.advance(1.0)
    assert stage.x == pytest.approx(StageModel().static_gain, rel=1e-6)
    omega = frequency_grid(1 << 15)
    hz = omega / (2 * math.pi * PERIOD)
    gain = np.abs(plant_response(config, StageModel(), PERIOD, omega))
    first, second = gain[hz < 1000].max(), gain[hz > 1000].max()
    # under_db in continuous time (the presets' comments); the ZOH's sinc(ωT/2) takes
    # 0.47 dB more at 1.8 kHz than at 522 Hz
    sinc = lambda f: math.sin(math.pi * f * PERIOD) / (math.pi * f * PERIOD)  # noqa: E731
    zoh_db = 20 * math.log10(sinc(522.0) / sinc(mode_hz))
    assert 20 * math.log10(first / second) == pytest.approx(under_db + zoh_db, abs=0.15)
    assert abs(hz[hz > 1000][np.argmax(gain[hz > 1000])] - mode_hz) < 10.0
    # the parallel mode of realistic_mode2 keeps its modal-sum response
    parallel = np.abs(plant_response(load_stage("realistic_mode2"), StageModel(), PERIOD, omega))
    assert parallel[hz > 1000].max() < second


def _single_stages(names):
    return [replace(c, sensor=replace(c.sensor, seed=7 + i)).build(period=PERIOD)
            for i, c in enumerate(load_stage(n) for n in names)]


def test_stage_tables_equal_single_stages_on_the_new_parts():
    """The new parts (the all-pass, a 3-sample delay line, the series mode) in tables of
    several stages: each column runs as its stage alone."""
    from pea_stage.core.kernels.stage import StageTables

    names = ("realistic_delay_0p5", "realistic_delay_1p5", "realistic_delay_3",
             "realistic_mode2_series", "realistic_mode2", "realistic")
    singles = _single_stages(names)
    tables = StageTables(singles)
    drive = np.cumsum(np.random.default_rng(3).normal(0.0, 0.4, (1200, len(singles))), axis=0)
    tables.reset(0.3, 0.0)
    for stage in singles:
        stage.reset(0.3, 0.0)
    for k in range(drive.shape[0]):
        assert np.array_equal(tables.measure(), [s.measure() for s in singles]), k
        assert np.array_equal(tables.x, [s.x for s in singles]), k
        for stage, u in zip(singles, drive[k]):
            stage.advance(u)
        tables.advance(drive[k])


def _law(kind: str, backend: str = "numba"):
    if kind == "robust_ntsmc":  # every backend runs the same kernel, adaptation included
        return RobustNtsmc(ROBUST_10KHZ, period=PERIOD, u_min=-4.0, u_max=20.0, slew_rate=1e4)
    return make_baseline(kind, {}, period=PERIOD, u_max=20.0, slew_rate=1e4)


@pytest.mark.parametrize("backend", available_backends())
@pytest.mark.parametrize("kind", ["robust_ntsmc", "pid_ff"])
def test_batch_loop_equals_single_runs_on_the_new_presets(backend, kind):
    names = ("realistic_delay_1p5", "realistic_mode2_series_2p5k", "realistic_payload",
             "realistic_delay_0p5")
    reference = StepReference(5.0, t_step=0.002, duration=0.03)
    batch = simulate_batch([_law(kind, backend) for _ in names], reference,
                           _single_stages(names), period=PERIOD, backend=backend)
    for i, stage in enumerate(_single_stages(names)):
        single = simulate_position_feedback(_law(kind, backend), reference, stage,
                                            period=PERIOD)
        run = batch.run(i)
        assert not single.diverged and np.ptp(single.x) > 1.0  # the step moved the stage
        for field in ("x", "y", "u"):
            assert np.max(np.abs(getattr(run, field) - getattr(single, field))) <= 1e-9, \
                (field, names[i])
