"""The stage's compiled step (pea_stage.core.kernels.stage): the Bouc–Wen kernel against
its closed form, StageTables of N stages against the N stages run one by one, and what
the tables refuse."""

import math
from dataclasses import replace

import numpy as np
import pytest

from pea_stage.core.closed_loop import MeasuredStage
from pea_stage.core.errors import ParameterError
from pea_stage.core.jit import HAVE_NUMBA, compiled
from pea_stage.core.kernels.stage import UA, StageTables, bouc_wen
from pea_stage.core.model import SimulatedStage, TrigDisturbance
from pea_stage.core.stage import RealisticStage, StageConfig, bouc_wen_increment
from pea_stage.stages import load_stage

PERIOD = 1e-4
PRESETS = ("nominal", "realistic", "realistic_a0_plus10", "realistic_b0_minus10",
           "realistic_delay", "realistic_mode2", "realistic_delay_1p5", "realistic_delay_0p5",
           "realistic_delay_3", "realistic_mode2_series", "realistic_noise_4nm")
BW = (0.406, 0.045, 0.03, 1.43)  # A, β, γ, d (β > γ: both regions of the law)


def single_stages():
    out = []
    for i, name in enumerate(PRESETS):
        config = load_stage(name)
        out.append(replace(config, sensor=replace(config.sensor, seed=11 + i)).build(period=PERIOD))
    out.append(MeasuredStage(SimulatedStage(period=PERIOD)))
    return out


def test_block_draws_equal_successive_draws():
    # the tables draw each run's noise a sample at a time (and one at reset); the
    # single-run stage in blocks of 8192: the streams must be the same
    whole = np.random.default_rng(4).standard_normal(20000)
    rng = np.random.default_rng(4)
    pieces = np.concatenate([rng.standard_normal(1), rng.standard_normal(8192),
                             rng.standard_normal(5000), rng.standard_normal(6807)])
    rng = np.random.default_rng(4)
    scalars = np.array([rng.standard_normal() for _ in range(20000)])
    assert np.array_equal(whole, pieces)
    assert np.array_equal(whole, scalars)


def _bouc_wen_each(h, du, A, beta, gamma, d, out):
    for i in range(h.shape[0]):
        out[i] = bouc_wen(h[i], du[i], A, beta, gamma, d)


def _closed_form(h, du, A, beta, gamma, d):
    """Bouc–Wen over a monotone increment, written from the law: dh/dq = s·A·d − k·h
    (q = |du|, s = sign du), k = β − γ while h opposes s, β + γ once h is on s's side."""
    s, q = math.copysign(1.0, du), abs(du)
    if h * s < 0.0:  # towards zero at rate k = β − γ: reaches 0 after q0
        k = beta - gamma
        q0 = math.log(1.0 + k * abs(h) / (A * d)) / k
        if q0 >= q:
            return s * A * d / k + (h - s * A * d / k) * math.exp(-k * q)
        h, q = 0.0, q - q0
    k = beta + gamma
    return s * A * d / k + (h - s * A * d / k) * math.exp(-k * q)


def test_bouc_wen_kernel_equals_the_closed_form():
    rng = np.random.default_rng(0)
    h = rng.uniform(-3.0, 3.0, 500)
    du = rng.uniform(-4.0, 4.0, 500)
    du[::7] = 0.0
    h[::11] = 0.0
    expected = np.array([h0 if d0 == 0.0 else _closed_form(h0, d0, *BW)
                         for h0, d0 in zip(h, du)])
    plain = np.array([bouc_wen_increment(a, b, *BW) for a, b in zip(h, du)])
    assert np.max(np.abs(plain - expected)) <= 1e-12
    assert np.array_equal(plain[::7], h[::7])  # du = 0 leaves h as it is
    if HAVE_NUMBA:  # the kernel as the compiled step calls it
        found = np.empty(500)
        compiled(_bouc_wen_each)(h, du, *BW, found)
        assert np.max(np.abs(found - expected)) <= 1e-12
        assert np.array_equal(found[::7], h[::7])


def _drive(n_runs: int, samples: int, seed: int) -> np.ndarray:
    drive = np.cumsum(np.random.default_rng(seed).normal(0.0, 0.4, (samples, n_runs)), axis=0)
    drive[700:720] = 40.0  # beyond the DAC range and the amplifier limits
    return drive


def test_stage_tables_equal_the_single_stages_run_one_by_one():
    """Each column of N stages' tables (their own parts, creep modes, delay line, seed)
    runs as that stage alone: the same kernel, the same noise stream; the tables pad a
    run's missing parts with exact no-ops."""
    singles = single_stages()
    tables = StageTables(singles)
    drive = _drive(len(singles), 1500, 1)
    x0 = np.linspace(-1.0, 1.0, len(singles))
    tables.reset(x0, 0.0)
    for stage, start in zip(singles, x0):
        stage.reset(start, 0.0)
    real = [i for i, s in enumerate(singles) if isinstance(s, RealisticStage)]
    worst = 0.0
    for k in range(drive.shape[0]):
        measured = np.array([s.measure() for s in singles])
        true = np.array([s.x for s in singles])
        # RealisticStage runs the same compiled step on its own one-run tables
        assert np.array_equal(tables.measure()[real], measured[real]), k
        assert np.array_equal(tables.x[real], true[real]), k
        worst = max(worst, np.max(np.abs(tables.measure() - measured)),
                    np.max(np.abs(tables.x - true)))
        for stage, u in zip(singles, drive[k]):
            stage.advance(u)
        tables.advance(drive[k])  # each run's noise drawn from its own stream
    assert np.array_equal(tables.v[real], np.array([singles[i].v for i in real]))
    # MeasuredStage: SimulatedStage's Γ·(u + p/b0) against the kernel's Γ·u + (Γ/b0)·p
    assert worst <= 1e-9
    assert np.max(np.abs(tables.v - np.array([s.v for s in singles]))) <= 1e-6
    # and the noise is there: a noisy preset's measurement is not its position
    noisy = PRESETS.index("realistic_noise_4nm")
    assert tables.measure()[noisy] != tables.x[noisy]


def test_a_single_stage_state_is_its_tables_column():
    stage = load_stage("realistic_mode2_series").build(period=PERIOD)
    for u in np.linspace(0.0, 12.0, 400):
        x, v = stage.advance(u)
    assert (x, v) == (stage.x, stage.v) == stage.true_state()
    assert stage.u_applied == pytest.approx(12.0, abs=4e-4)  # the DAC's LSB
    assert stage.h != 0.0 and len(stage.z) == 6 and stage.creep == math.fsum(stage.z)
    stage.reset(2.0, 0.0)
    assert (stage.x, stage.v, stage.h, stage.u_applied, stage.creep) == (2.0, 0.0, 0.0, 0.0, 0.0)


def test_stage_tables_refuse_mixed_periods_and_unknown_stages():
    with pytest.raises(ParameterError, match="period.*one value shared"):
        StageTables([load_stage("nominal").build(period=1e-4),
                     load_stage("nominal").build(period=1e-3)])
    with pytest.raises(ParameterError, match="substeps.*one value shared"):
        StageTables([load_stage("nominal").build(period=1e-4, substeps=1),
                     load_stage("nominal").build(period=1e-4, substeps=2)])
    with pytest.raises(ParameterError, match="RealisticStage or MeasuredStage"):
        StageTables([object()])
    with pytest.raises(ParameterError, match="at least one stage"):
        StageTables([])


def test_a_disturbance_the_kernel_cannot_evaluate_is_refused():
    stage = SimulatedStage(period=PERIOD, disturbance=lambda x, v: math.sin(x))
    with pytest.raises(ParameterError, match="TrigDisturbance"):
        StageTables([MeasuredStage(stage)])
    with pytest.raises(ParameterError, match="disturbance.*TrigDisturbance"):
        RealisticStage(period=PERIOD, disturbance=lambda x, v: math.sin(x))
    with pytest.raises(ParameterError, match="disturbance.*TrigDisturbance"):
        StageConfig().build(period=PERIOD, disturbance=lambda x, v: math.sin(x))
    quiet = RealisticStage(period=PERIOD, disturbance=TrigDisturbance(0.0, 0.0))
    assert quiet.disturbance == TrigDisturbance(0.0, 0.0)
    assert quiet.kernel_coefficients()["cos_gain"] == 0.0


def test_the_dac_and_the_adc_clip_however_far_beyond_their_range():
    """A command or a position beyond the converter's range reads as the range's end,
    at any distance (compiled, a floor of 1e300 or inf overflowed int64 and read as the
    bottom); NaN stays NaN (the stage's state with it)."""
    config = load_stage("realistic")
    top_v, lsb_v = config.drive.dac_range_v[1], config.drive.dac_lsb_v
    for u, applied in ((1e300, 1.0), (math.inf, 1.0), (-1e300, -1.0), (-math.inf, -1.0),
                       (top_v + 3 * lsb_v, 1.0)):
        stage = config.build(period=PERIOD)  # slew 1e4 V/s: 1 V in a period
        tables = StageTables([config.build(period=PERIOD)])
        tables.reset()
        stage.advance(u)
        tables.advance([u])
        assert stage.u_applied == pytest.approx(applied, abs=1e-12), u
        assert tables.state[UA, 0] == stage.u_applied and tables.x[0] == stage.x
    stage.advance(math.nan)
    assert math.isnan(stage.x) and math.isnan(stage.measure())
    no_drive = StageConfig(sensor=config.sensor)  # the ADC alone, no drive limits
    low, high = config.sensor.range_um
    for x0, reads in ((1e30, high), (-1e30, low), (1e300, high)):
        stage = no_drive.build(period=PERIOD, x0=x0)
        assert stage.measure() == pytest.approx(reads, abs=1e-9)  # at reset: plain Python
        stage.advance(0.0)
        assert stage.measure() == pytest.approx(reads, abs=1e-9), x0  # compiled
