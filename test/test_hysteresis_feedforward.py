"""The hysteresis inverse in the loop (pea_stage.core.kernels.hysteresis.compensate): with
the stage's own Bouc–Wen it linearises the drive (d·u − h equals the law's v), its output
keeps the voltage rule, it runs in the batch loop and the fast loop alike, it changes the
tracking where hysteresis matters, and a learned file made with it is refused by a loop
without it."""

from __future__ import annotations

import numpy as np
import pytest

from pea_stage.backends.fastloop import F_U, F_X, FastLoop
from pea_stage.backends.safety_config import SafetyConfig
from pea_stage.core.batch import simulate_batch
from pea_stage.core.kernels import stage as stage_kernel
from pea_stage.core.kernels.hysteresis import HysteresisFeedforward, compensate
from pea_stage.core.learning import store
from pea_stage.core.learning.run import learn_offline
from pea_stage.core.reference import TriangleReference
from pea_stage.core.kernels.stage import StageTables
from pea_stage.stages import load_stage
from pea_stage.tools import learn

PERIOD = 1e-4


@pytest.fixture(scope="module")
def realistic():
    return load_stage("realistic")


def test_with_the_stages_own_model_the_drive_is_the_laws_output(realistic):
    tables = StageTables([realistic.build(period=PERIOD)])
    tables.reset(np.array([0.0]), np.array([0.0]))
    ff = HysteresisFeedforward([realistic.hysteresis])
    d = realistic.hysteresis.d
    k = np.arange(4000)
    v = 5.0 + 4.0 * np.sin(2 * np.pi * 7.0 * k * PERIOD) + 2.0 * np.sin(2 * np.pi * 31 * k * PERIOD)
    drive, h_off = [], []
    for value in v:
        u = compensate(0, value, -4.0, 20.0, 1.0, ff.HP, ff.HS)
        tables.advance(np.array([u]))
        drive.append(d * u - tables.state[stage_kernel.H, 0])
    drive = np.array(drive)
    # after the 0 V → 5 V start (slew-limited, 1 V per period): d·u − h = v to 1 mV
    # (measured 0.37 mV, the 16-bit DAC's steps; h changes by up to 37 mV per sample
    # here: the inverse solves for h at its own output)
    assert np.max(np.abs(drive[200:] - v[200:])) < 1e-3
    assert np.max(np.abs(tables.state[stage_kernel.H, 0])) > 0.5  # there was h to cancel


def test_the_output_keeps_the_voltage_rule(realistic):
    ff = HysteresisFeedforward([realistic.hysteresis])
    outputs, last = [], 0.0
    for value in np.r_[np.linspace(0, 40, 200), np.linspace(40, -20, 300)]:
        u = compensate(0, value, -4.0, 20.0, 0.5, ff.HP, ff.HS)
        assert -4.0 <= u <= 20.0 and abs(u - last) <= 0.5 + 1e-12
        outputs.append(u)
        last = u
    assert max(outputs) == 20.0 and min(outputs) == -4.0
    off = HysteresisFeedforward.off(1)
    assert compensate(0, 33.0, -4.0, 20.0, 0.5, off.HP, off.HS) == 33.0  # off: v itself


def test_the_fast_loop_runs_the_batch_loops_samples_with_it(realistic):
    law = learn.build_law("robust_ntsmc", realistic)
    reference = TriangleReference(10.0, 48.0, 50.0, duration=0.06)
    batch = simulate_batch([law], reference, [realistic.build(period=PERIOD)], period=PERIOD,
                           x0=10.0, hysteresis=HysteresisFeedforward([realistic.hysteresis]))
    fast = FastLoop(law, realistic.build(period=PERIOD), reference,
                    limits=SafetyConfig(PERIOD, law.u_min, law.u_max, 0.0,
                                        law.max_step / PERIOD), x0=10.0, paced=False,
                    hysteresis=HysteresisFeedforward([realistic.hysteresis])).run()
    records = fast.drain()
    np.testing.assert_array_equal(records[:, F_U], batch.u[0])
    np.testing.assert_array_equal(records[:, F_X], batch.x[0])


def test_it_changes_the_tracking_where_hysteresis_matters(realistic):
    """50 Hz triangles, the law alone: measured 2.26 % of p-p without the inverse, 1.40 %
    with it (pass 3; docs/learning.md has the table)."""
    law = learn.build_law("robust_ntsmc", realistic)
    reference = TriangleReference(10.0, 48.0, 50.0, duration=0.06)
    rmse = [learn_offline(law, realistic.build(period=PERIOD), reference, None, passes=3,
                          period=PERIOD, hysteresis=part).passes[-1].rmse_pct
            for part in (None, realistic.hysteresis)]
    assert rmse[1] < 0.85 * rmse[0], rmse


def test_a_learned_file_made_with_it_is_refused_without_it(tmp_path, realistic):
    reference = np.zeros((3, 100))
    path = store.save(tmp_path / "scan.npz", np.zeros(100), reference=reference, rate_hz=1e4,
                      stage_config=realistic, channel="reference", law="robust_ntsmc",
                      design={}, rmse_per_pass=[], status={},
                      hysteresis_ff=realistic.hysteresis)
    store.load(path, reference=reference, rate_hz=1e4, stage_config=realistic,
               channel="reference", hysteresis_ff=realistic.hysteresis)
    with pytest.raises(store.LearnedFileRefused, match="hysteresis_ff"):
        store.load(path, reference=reference, rate_hz=1e4, stage_config=realistic,
                   channel="reference")
