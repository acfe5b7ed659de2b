"""BatchStage (pea_stage.core.batch.stage) equals RealisticStage run by run."""

import math
from dataclasses import replace

import numpy as np
import pytest

from pea_stage.core.batch import BatchStage
from pea_stage.core.batch.stage import bouc_wen
from pea_stage.core.closed_loop import MeasuredStage
from pea_stage.core.errors import ParameterError
from pea_stage.core.model import SimulatedStage
from pea_stage.core.stage import bouc_wen_increment
from pea_stage.stages import load_stage

PERIOD = 1e-4
PRESETS = ("nominal", "realistic", "realistic_a0_plus10", "realistic_b0_minus10",
           "realistic_delay", "realistic_mode2", "realistic_delay_1p5", "realistic_delay_0p5",
           "realistic_mode2_series")


def single_stages():
    out = []
    for i, name in enumerate(PRESETS):
        config = load_stage(name)
        out.append(replace(config, sensor=replace(config.sensor, seed=11 + i)).build(period=PERIOD))
    out.append(MeasuredStage(SimulatedStage(period=PERIOD)))
    return out


def test_block_draws_equal_successive_draws():
    # the batch draws each run's noise in blocks of its own length; the single-run
    # stage in blocks of 8192 (and one draw at reset): the streams must be the same
    whole = np.random.default_rng(4).standard_normal(20000)
    rng = np.random.default_rng(4)
    pieces = np.concatenate([rng.standard_normal(1), rng.standard_normal(8192),
                             rng.standard_normal(5000), rng.standard_normal(6807)])
    rng = np.random.default_rng(4)
    scalars = np.array([rng.standard_normal() for _ in range(20000)])
    assert np.array_equal(whole, pieces)
    assert np.array_equal(whole, scalars)


def test_bouc_wen_elementwise_equals_scalar():
    rng = np.random.default_rng(0)
    h = rng.uniform(-3.0, 3.0, 500)
    du = rng.uniform(-4.0, 4.0, 500)
    du[::7] = 0.0
    h[::11] = 0.0
    params = (0.406, 0.045, 0.03, 1.43)
    expected = np.array([bouc_wen_increment(a, b, *params) for a, b in zip(h, du)])
    found = bouc_wen(h, du, *(np.full(500, p) for p in params))
    assert np.max(np.abs(found - expected)) <= 1e-12
    assert np.array_equal(found[::7], h[::7])  # du = 0 leaves h as it is


def test_batch_stage_equals_single_stages_under_a_random_drive():
    singles = single_stages()
    batch = BatchStage(singles)
    rng = np.random.default_rng(1)
    drive = np.cumsum(rng.normal(0.0, 0.4, (1500, len(singles))), axis=0)
    drive[700:720] = 40.0  # beyond the DAC range and the amplifier limits
    x0 = np.linspace(-1.0, 1.0, len(singles))
    batch.reset(x0, 0.0)
    for stage, start in zip(singles, x0):
        stage.reset(start, 0.0)
    worst = 0.0
    for k in range(drive.shape[0]):
        measured = np.array([s.measure() for s in singles])
        true = np.array([s.x for s in singles])
        worst = max(worst, np.max(np.abs(batch.measure() - measured)),
                    np.max(np.abs(batch.x - true)))
        for stage, u in zip(singles, drive[k]):
            stage.advance(u)
        batch.advance(drive[k])
    assert worst <= 1e-9
    assert np.max(np.abs(batch.v - np.array([s.v for s in singles]))) <= 1e-6


def test_batch_stage_refuses_mixed_periods_and_unknown_stages():
    with pytest.raises(ParameterError, match="period.*one value shared"):
        BatchStage([load_stage("nominal").build(period=1e-4),
                    load_stage("nominal").build(period=1e-3)])
    with pytest.raises(ParameterError, match="RealisticStage or MeasuredStage"):
        BatchStage([object()])
    with pytest.raises(ParameterError, match="at least one stage"):
        BatchStage([])


def test_batch_stage_refuses_a_disturbance_it_cannot_evaluate():
    stage = SimulatedStage(period=PERIOD, disturbance=lambda x, v: math.sin(x))
    with pytest.raises(ParameterError, match="TrigDisturbance"):
        BatchStage([MeasuredStage(stage)])
