"""Learned references for repeated scans (pea_stage.core.kernels.learning, core.learning):
the kernel's sliding update is the pass-to-pass law it states, nothing changes with
nothing learned, the designed learning converges on the realistic stage, the fast loop
learns the offline samples, the freezes act and stay within the drive's limits, and
the learned file is refused for another trajectory, rate, stage or channel."""

from __future__ import annotations

import numpy as np
import pytest

import pea_stage as ps
from pea_stage.backends.fastloop import F_U, F_X, FastLoop
from pea_stage.backends.safety_config import SafetyConfig
from pea_stage.core.batch import simulate_batch
from pea_stage.core.errors import ParameterError
from pea_stage.core.kernels import learning as kernel
from pea_stage.core.kernels.learning import LearningTables
from pea_stage.core.learning import store
from pea_stage.core.learning.design import design
from pea_stage.core.learning.run import learn_offline, linear_mask, pass_metrics
from pea_stage.core.reference import TriangleReference

PERIOD = 1e-4
PASSES = 12


@pytest.fixture(scope="module")
def realistic():
    return ps.load_stage("realistic")


@pytest.fixture(scope="module")
def robust():
    return ps.build_law(ps.law_config("robust_ntsmc", 10_000.0))


def triangle(frequency, low=10.0, high=48.0, passes=PASSES):
    return TriangleReference(low, high, frequency, duration=passes / frequency)


@pytest.fixture(scope="module")
def design_10hz(robust, realistic):
    return design(robust, realistic, triangle(10.0), period=PERIOD)


def test_the_kernels_sliding_update_is_the_pass_to_pass_law():
    """u(m + N) = Σ q_j u(m + j) + Σ f_j e(m + j), e(p) = xd(p) − y(p + d_w): the kernel
    one sample at a time against the formula over whole records (random taps)."""
    rng = np.random.default_rng(0)
    n, q, f, f_low, align = 200, rng.normal(size=7), rng.normal(size=11), -3, 2
    lead = align + f_low + f.size
    column = kernel.parameter_column(period=n, lead=lead, align=align, q_taps=q, f_taps=f,
                                     f_low=f_low, ff_limit=1e9, growth=1e9, settle=0)
    tables = LearningTables([column])
    samples = 4 * n
    xd, y = rng.normal(size=samples), rng.normal(size=samples)
    applied = []
    for k in range(samples):
        applied.append(kernel.correction(0, PERIOD, tables.LP, tables.LS, tables.LM)[1])
        kernel.learn(0, y[k], xd[k], False, False, tables.LP, tables.LS, tables.LM)
    e = np.zeros(samples)
    e[:samples - align] = xd[:samples - align] - y[align:]
    u = np.zeros(samples + n)
    for m in range(samples - lead):
        u[m + n] = sum(q[j + 3] * u[m + j] for j in range(-3, 4) if m + j >= 0) + \
            sum(f[j - f_low] * e[m + j] for j in range(f_low, f_low + f.size) if m + j >= 0)
    np.testing.assert_allclose(np.array(applied)[:samples - lead], u[:samples - lead],
                               rtol=0, atol=1e-12)
    assert np.max(np.abs(u[n:samples - lead])) > 1.0  # the comparison is not of zeros


def test_nothing_learned_changes_no_sample(robust, realistic):
    """A learning with nothing in it (every tap 0, in both channels) gives the samples
    of no learning, bit for bit: the feedforward and the reference correction add 0."""
    reference = triangle(50.0, passes=3)
    plain = simulate_batch([robust], reference, [realistic.build(period=PERIOD)],
                           period=PERIOD, x0=10.0)
    for mode in (kernel.INPUT, kernel.REFERENCE):
        column = kernel.parameter_column(period=200, lead=3, align=0, q_taps=[0.0],
                                         f_taps=[0.0], f_low=0, mode=mode)
        run = simulate_batch([robust], reference, [realistic.build(period=PERIOD)],
                             period=PERIOD, x0=10.0, learning=LearningTables([column]))
        np.testing.assert_array_equal(run.u, plain.u)
        np.testing.assert_array_equal(run.x, plain.x)


def test_the_design_learns_a_10hz_scan_to_the_noise_floor(robust, realistic, design_10hz):
    """10 Hz, 38 µm p-p on realistic: the law alone 0.157 % of p-p (pass 2), after 10
    learning passes 0.0074 % (measured; bound 2.5×), never unstable, not frozen."""
    run = learn_offline(robust, realistic.build(period=PERIOD), triangle(10.0), design_10hz,
                        passes=PASSES, period=PERIOD)
    pct = [p.rmse_pct for p in run.passes]
    assert pct[1] > 0.1
    assert pct[-1] <= 0.0185
    assert max(pct[2:]) < pct[1]  # no learning pass is worse than the law alone
    assert not run.status["frozen"]
    assert np.all(np.isfinite(run.record.u))


def test_the_fast_loop_learns_the_offline_samples(robust, realistic, design_10hz):
    """The fast loop (unpaced: the same compiled kernels) with the same learning gives
    the offline run's outputs bit for bit, and the same learned pass."""
    reference = triangle(10.0, passes=4)
    offline = learn_offline(robust, realistic.build(period=PERIOD), reference, design_10hz,
                            passes=4, period=PERIOD)
    tables = LearningTables([design_10hz.parameter_column(1000)])
    limits = SafetyConfig(period=PERIOD, u_min=robust.u_min, u_max=robust.u_max,
                          slew_rate=robust.max_step / PERIOD)
    loop = FastLoop(robust, realistic.build(period=PERIOD), reference, limits=limits, x0=10.0,
                    paced=False, learning=tables)
    loop.run()
    records = loop.drain()
    n = offline.record.u.shape[1]
    np.testing.assert_array_equal(records[:n, F_U], offline.record.u[0])
    np.testing.assert_array_equal(records[:n, F_X], offline.record.x[0])
    np.testing.assert_array_equal(tables.learned_pass(), offline.learned)
    assert np.max(np.abs(offline.learned)) > 0.01  # µm: something was learned


def test_a_reference_the_drive_cannot_reach_freezes_within_the_limits(robust, realistic):
    """−30 … 8 µm at 100 Hz needs more than the drive's −4 V (−5.5 V at −30 µm): the learning
    freezes ("saturated"), every output stays within the range and the slew, and the
    passes after the freeze do not grow."""
    reference = triangle(100.0, low=-30.0, high=8.0)
    learning = design(robust, realistic, reference, period=PERIOD)
    run = learn_offline(robust, realistic.build(period=PERIOD), reference, learning,
                        passes=PASSES, period=PERIOD)
    assert run.status["frozen"] and run.status["freeze_reason"] == "saturated"
    u = run.record.u[0]
    assert np.all(u >= robust.u_min) and np.all(u <= robust.u_max)
    assert np.max(np.abs(np.diff(u))) <= robust.max_step * (1 + 1e-12)
    after = [p.rmse_um for p in run.passes[run.status["frozen_at_pass"]:]]
    assert max(after) <= 1.1 * after[0]


def test_a_pass_whose_error_grows_freezes_the_learning(robust, realistic, design_10hz):
    """A learning filter of the wrong sign makes the error grow: frozen ("error
    grew") within the first learning passes, reverted to the best pass's values, and
    every pass after it is back at the best pass's error."""
    from dataclasses import replace
    wrong = replace(design_10hz, f_taps=-3.0 * design_10hz.f_taps)
    run = learn_offline(robust, realistic.build(period=PERIOD), triangle(10.0), wrong,
                        passes=PASSES, period=PERIOD)
    assert run.status["freeze_reason"] == "error grew" and run.status["reverted"]
    frozen_at = run.status["frozen_at_pass"]
    assert frozen_at <= 6
    assert run.passes[frozen_at - 1].rmse_um > 2.0 * run.status["best_rmse_um"]
    after = [p.rmse_um for p in run.passes[frozen_at + 1:]]
    assert after and max(after) <= 1.2 * run.status["best_rmse_um"]


@pytest.mark.parametrize("law", ["irc_pi", "sign_smc"])
def test_a_law_without_an_input_for_learning_is_refused(law, realistic):
    with pytest.raises(ParameterError, match="a law that takes a feedforward"):
        design(ps.build_law(ps.law_config(law, 10_000.0)), realistic, triangle(10.0),
               period=PERIOD)


def test_the_linear_part_of_each_ramp_is_its_middle_80_percent():
    xd = np.array([TriangleReference(0.0, 1.0, 10.0).sample(k * PERIOD).position
                   for k in range(1000)])
    mask = linear_mask(xd)
    assert mask.sum() == 800
    assert not mask[:50].any() and mask[50:450].all() and not mask[450:550].any()
    e = np.where(mask, 1e-3, 5e-3)
    metrics = pass_metrics(xd + e, xd, np.zeros(1000), 1000, u_limits=(-4.0, 20.0),
                           max_step=1.0)[0]
    assert metrics.rmse_linear_um == pytest.approx(1e-3)
    assert metrics.rmse_um == pytest.approx(np.sqrt(0.8 * 1e-6 + 0.2 * 25e-6))
    assert metrics.rmse_pct == pytest.approx(100 * metrics.rmse_um / np.ptp(xd))


def test_the_learned_file_is_reloaded_and_refused_when_it_is_not_this_runs(tmp_path,
                                                                          realistic):
    reference = store.reference_pass(triangle(10.0), 1000, PERIOD)
    learned = np.sin(np.arange(1000) / 50.0)
    path = store.save(tmp_path / "scan.npz", learned, reference=reference, rate_hz=1e4,
                      stage_config=realistic, channel="reference", law="robust_ntsmc",
                      design={"cutoff_hz": 3000.0}, rmse_per_pass=[1e-2, 1e-3],
                      status={"passes": 2})
    kept, meta = store.load(path, reference=reference, rate_hz=1e4, stage_config=realistic,
                            channel="reference")
    np.testing.assert_array_equal(kept, learned)
    assert meta["passes"] == 2 and meta["law"] == "robust_ntsmc"
    moved = reference.copy()
    moved[0, 417] += 1e-3  # 1 nm in one sample
    with pytest.raises(store.LearnedFileRefused, match="trajectory.*xd of sample 417"):
        store.load(path, reference=moved, rate_hz=1e4, stage_config=realistic,
                   channel="reference")
    with pytest.raises(store.LearnedFileRefused, match="rate_hz"):
        store.load(path, reference=reference, rate_hz=2e4, stage_config=realistic,
                   channel="reference")
    with pytest.raises(store.LearnedFileRefused, match="stage"):
        store.load(path, reference=reference, rate_hz=1e4,
                   stage_config=ps.load_stage("realistic_delay_3"), channel="reference")
    with pytest.raises(store.LearnedFileRefused, match="channel"):
        store.load(path, reference=reference, rate_hz=1e4, stage_config=realistic,
                   channel="input")
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(store.LearnedFileRefused, match="pea_stage.learned/1"):
        store.load(tmp_path / "bad.npz", reference=reference, rate_hz=1e4,
                   stage_config=realistic, channel="reference")


def test_the_mode_band_shaping_takes_out_exactly_the_scans_content_in_the_band():
    from pea_stage.core.learning.design import mode_band_shaping
    n = 1000  # a 10 Hz pass at 10 kHz
    one_pass = store.reference_pass(triangle(10.0), n, PERIOD)
    shaping = mode_band_shaping(one_pass, (1440.0, 2250.0), 1.0 / PERIOD)
    assert shaping.shape == (2, n)
    frequency = np.fft.rfftfreq(n, PERIOD)
    inside = (frequency >= 1440.0) & (frequency <= 2250.0)
    for row in range(2):
        before = np.fft.rfft(one_pass[row])
        after = np.fft.rfft(one_pass[row] + shaping[row])
        assert np.max(np.abs(before[inside])) > 1e-6 * np.max(np.abs(before[1:]))  # there is some
        assert np.max(np.abs(after[inside])) < 1e-9 * np.max(np.abs(before))
        np.testing.assert_allclose(after[~inside], before[~inside], atol=1e-9 * n)


def test_a_design_kept_with_its_shaping_needs_the_pass_to_make_it_from(design_10hz):
    from dataclasses import replace
    from pea_stage.core.learning.design import LearningDesign
    shaped = replace(design_10hz, shaping_hz=(1440.0, 2250.0))
    kept = LearningDesign.from_summary(shaped.summary(), shaped.q_taps, shaped.f_taps)
    assert kept.shaping_hz == (1440.0, 2250.0)
    assert LearningDesign.from_summary(design_10hz.summary(), design_10hz.q_taps,
                                       design_10hz.f_taps).shaping_hz is None
    n = int(round(1.0 / (10.0 * PERIOD)))
    with pytest.raises(ParameterError, match="shaping"):
        kept.parameter_column(n)
    column = kept.parameter_column(n, store.reference_pass(triangle(10.0), n, PERIOD))
    assert column[kernel.SHAPE_AT] > 0 and design_10hz.parameter_column(n)[kernel.SHAPE_AT] == 0
