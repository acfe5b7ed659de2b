"""The benchmark's pure part (pea_stage.analysis.benchmark): the grid, the reference
specs, the per-case metrics on synthetic traces with known answers, one case's row,
determinism, the decay and comparison helpers."""

import math

import numpy as np
import pytest

from pea_stage.analysis import benchmark as bm
from pea_stage.analysis.benchmark_compare import compare
from pea_stage.core.errors import ParameterError
from pea_stage.core.robust_ntsmc import ROBUST_1KHZ, ROBUST_10KHZ
from pea_stage.presets import preset_gains
from pea_stage.stages import load_stage

PERIOD = 1e-4


# -- the grid ------------------------------------------------------------------------

def test_the_full_grid_has_every_law_stage_reference_and_rate_and_ntsmc_on_nominal_only():
    cases = bm.grid()
    # nominal, realistic, its 8 corners and the 9 real-loop presets
    assert len(bm.STAGES) == 19 and len(set(bm.STAGES)) == 19
    assert len(cases) == 4 * 19 * 12 * 2 + 12 * 2
    assert len(set(cases)) == len(cases)
    published = [c for c in cases if c.law == "ntsmc"]
    assert {c.stage for c in published} == {"nominal"}
    assert {c.law for c in cases} == set(bm.ALL_LAWS)
    assert {c.reference for c in cases} == set(bm.REFERENCES)
    assert {c.rate_hz for c in cases} == {10_000.0, 1_000.0}
    assert set(bm.REFERENCES) >= {"complex", "step_1um", "step_10um", "step_100um", "sine_1hz",
                                  "sine_100hz", "triangle_10hz", "triangle_50hz"}


def test_the_filters_narrow_the_grid():
    cases = bm.grid(laws=("robust_ntsmc", "ntsmc"), stages=("realistic", "nominal"),
                    references=("complex", "step_10um"), rates=(1000.0,))
    assert sorted(cases) == sorted([
        bm.Case(law, stage, ref, 1000.0)
        for law, stage in (("robust_ntsmc", "realistic"), ("robust_ntsmc", "nominal"),
                           ("ntsmc", "nominal"))
        for ref in ("complex", "step_10um")])


def test_the_grid_refuses_unknown_names_and_an_empty_selection():
    with pytest.raises(ParameterError, match="law = 'pid' is invalid: allowed one of"):
        bm.grid(laws=("pid",))
    with pytest.raises(ParameterError, match="rate_hz = 500.0 is invalid"):
        bm.grid(rates=(500.0,))
    with pytest.raises(ParameterError, match="reference = 'ramp' is invalid"):
        bm.grid(references=("ramp",))
    with pytest.raises(ParameterError, match="runs on nominal only"):
        bm.grid(laws=("ntsmc",), stages=("realistic",))


def test_reference_specs():
    complex_ = bm.reference_spec("complex", bm.Settings(complex_duration_s=4.0))
    assert (complex_.x0, complex_.v0, complex_.duration_s) == (5.0, -2.0, 4.0)
    assert complex_.window_start_s == 1.0 and complex_.peak_to_peak_um == 38.0
    step = bm.reference_spec("step_100um")
    assert step.family == "step" and step.amplitude_um == 100.0 and step.peak_to_peak_um == 100.0
    assert step.reference.sample(0.0).position == 100.0
    sine = bm.reference_spec("sine_10hz")
    first = sine.reference.sample(0.0)
    assert first.position == pytest.approx(-19.0) and first.velocity == pytest.approx(0.0, abs=1e-9)
    assert sine.reference.sample(0.05).position == pytest.approx(19.0)
    assert sine.x0 == -19.0 and sine.duration_s == pytest.approx(2.0)
    assert bm.reference_spec("triangle_1hz").duration_s == pytest.approx(2.5)
    assert bm.reference_spec("triangle_1hz").reference.sample(0.5).position == pytest.approx(19.0)
    for bad in ("step_0um", "step_200um", "sine_0hz", "sine_fast", "square_10hz"):
        with pytest.raises(ParameterError, match="reference"):
            bm.reference_spec(bad)


# -- the metrics on synthetic traces ---------------------------------------------------

def _t(duration):
    return np.arange(int(round(duration / PERIOD)) + 1) * PERIOD


def test_tracking_errors_are_over_the_window_in_percent_of_the_peak_to_peak():
    spec = bm.reference_spec("complex", bm.Settings(complex_duration_s=3.0))
    t = _t(3.0)
    xd = np.sin(t)
    error = np.where(t < 1.0, 30.0, 0.38 * np.sin(2 * np.pi * 10 * t))  # huge before 1 s
    out = bm.case_metrics(t, xd + error, xd, np.zeros_like(t), spec, period=PERIOD)
    assert out["rmse_pct"] == pytest.approx(100 * 0.38 / math.sqrt(2) / 38, rel=1e-3)
    assert out["max_pct"] == pytest.approx(1.0, rel=1e-6)
    assert out["settling_s"] is None and out["overshoot_pct"] is None and out["settled"] is None
    assert out["stable"] is True and out["diverged"] is False
    assert out["tv_u_per_s"] == 0.0 and out["hf_fraction"] == 0.0 and out["u_rms_v"] == 0.0


def test_a_max_error_of_half_the_peak_to_peak_is_unstable():
    spec = bm.reference_spec("triangle_10hz")
    t = _t(spec.duration_s)
    xd = np.zeros_like(t)
    out = bm.case_metrics(t, xd + 0.5 * 38.0, xd, np.ones_like(t), spec, period=PERIOD)
    assert out["max_pct"] == pytest.approx(50.0) and out["stable"] is False
    out = bm.case_metrics(t, xd + 0.49 * 38.0, xd, np.ones_like(t), spec, period=PERIOD)
    assert out["stable"] is True and out["u_rms_v"] == pytest.approx(1.0)


def test_a_lost_run_has_no_numbers_and_is_not_stable():
    spec = bm.reference_spec("step_10um")
    t = _t(1.0)
    x = np.full_like(t, np.nan)
    out = bm.case_metrics(t, x, np.full_like(t, 10.0), np.zeros_like(t), spec, period=PERIOD)
    assert out["diverged"] is True and out["stable"] is False
    assert out["rmse_pct"] is None and out["settling_s"] is None and out["tv_u_per_s"] is None
    ok = bm.case_metrics(t, np.full_like(t, 10.0), np.full_like(t, 10.0), np.zeros_like(t), spec,
                         period=PERIOD, diverged=True)
    assert ok["diverged"] is True and ok["stable"] is False


def test_step_settling_and_overshoot_first_order():
    spec = bm.reference_spec("step_10um")
    t = _t(1.0)
    tau = 0.01
    x = 10.0 * (1.0 - np.exp(-t / tau))
    out = bm.case_metrics(t, x, np.full_like(t, 10.0), np.zeros_like(t), spec, period=PERIOD)
    assert out["settling_s"] == pytest.approx(tau * math.log(50.0), abs=2e-6)
    assert out["overshoot_pct"] == 0.0 and out["settled"] is True
    assert spec.window_start_s == 0.5
    # steady state over the second half: e = −10 exp(−t/τ) ≈ 0 there
    assert out["max_pct"] == pytest.approx(100 * math.exp(-0.5 / tau), abs=1e-12)


def test_step_overshoot_and_settling_of_a_known_excursion():
    spec = bm.reference_spec("step_1um")
    t = _t(1.0)
    x = np.where(t < 0.01, 0.0, np.where(t < 0.02 - 1e-9, 1.05, 1.0))
    out = bm.case_metrics(t, x, np.ones_like(t), np.zeros_like(t), spec, period=PERIOD)
    assert out["overshoot_pct"] == pytest.approx(5.0)
    assert out["settling_s"] == pytest.approx(0.02, abs=PERIOD)
    never = bm.case_metrics(t, 0.9 * np.ones_like(t), np.ones_like(t), np.zeros_like(t), spec,
                            period=PERIOD)
    assert never["settled"] is False and never["settling_s"] is None
    assert never["rmse_pct"] == pytest.approx(10.0) and never["stable"] is True


def test_chattering_and_limits_of_an_alternating_u():
    spec = bm.reference_spec("complex", bm.Settings(complex_duration_s=2.0))
    t = _t(2.0)
    u = np.where(np.arange(t.size) % 2 == 0, -4.0, 20.0)  # between the controller's limits
    out = bm.case_metrics(t, np.zeros_like(t), np.zeros_like(t), u, spec, period=PERIOD)
    assert out["tv_u_per_s"] == pytest.approx(24.0 / PERIOD, rel=1e-3)
    assert out["hf_fraction"] > 0.99
    assert out["at_limit_pct"] == pytest.approx(100.0)
    assert (out["u_min_v"], out["u_max_v"]) == (-4.0, 20.0)


def test_metrics_refuse_mismatched_arrays_and_a_window_beyond_the_run():
    spec = bm.reference_spec("complex")
    t = _t(0.5)
    with pytest.raises(ParameterError, match="1-D arrays of the shape of t"):
        bm.case_metrics(t, t[:-1], t, t, spec, period=PERIOD)
    with pytest.raises(ParameterError, match="window_start_s = 1.0 is invalid"):
        bm.case_metrics(t, t, t, t, spec, period=PERIOD)


# -- one case ------------------------------------------------------------------------

def _robust(rate):
    design = ROBUST_10KHZ if rate == 10_000.0 else ROBUST_1KHZ
    return bm.LawSpec("robust_ntsmc", rate, design.as_dict(), "built-in")


SHORT = bm.Settings(complex_duration_s=1.5, step_duration_s=0.3)


def test_a_row_has_the_keys_and_types():
    realistic = load_stage("realistic")
    for reference in ("complex", "step_10um"):
        row = bm.run_case(bm.Case("robust_ntsmc", "realistic", reference, 1000.0), realistic,
                          _robust(1000.0), SHORT).row
        assert tuple(row) == bm.ROW_KEYS
        assert (row["law"], row["stage"], row["reference"], row["rate_hz"]) == \
            ("robust_ntsmc", "realistic", reference, 1000.0)
        assert isinstance(row["stable"], bool) and row["stable"] is True
        for key in ("rmse_pct", "max_pct", "tv_u_per_s", "hf_fraction", "u_rms_v", "seconds"):
            assert isinstance(row[key], float) and math.isfinite(row[key]), key
        assert row["samples"] == int(round(row["duration_s"] * 1000)) + 1
        if reference == "complex":
            assert row["settling_s"] is None and row["overshoot_pct"] is None
            assert row["family"] == "complex" and row["window_start_s"] == 1.0
        else:
            assert isinstance(row["settling_s"], float) and isinstance(row["overshoot_pct"], float)
            assert row["family"] == "step" and row["peak_to_peak_um"] == 10.0


def test_a_reference_is_moved_into_the_stated_travel_by_the_least_offset():
    complex_ = bm.reference_spec("complex", SHORT)  # -19 ... 19 µm, from x0 = 5 µm
    assert bm.within_travel(complex_, None) is complex_
    assert bm.within_travel(complex_, (-20.0, 100.0)) is complex_  # it fits
    up = bm.within_travel(complex_, (-11.0, 70.0))
    assert up.offset_um == pytest.approx(8.0, abs=0.01) and up.x0 == complex_.x0 + up.offset_um
    for t in (0.0, 0.3, 1.7):
        moved, given = up.reference.sample(t), complex_.reference.sample(t)
        assert moved.position == given.position + up.offset_um
        assert moved[1:] == given[1:]
    down = bm.within_travel(bm.reference_spec("triangle_10hz"), (-40.0, 10.0))
    assert down.offset_um == pytest.approx(-9.0) and down.x0 == -28.0
    assert bm.within_travel(bm.reference_spec("step_100um"), (-11.0, 70.0)).offset_um is None
    weak = load_stage("realistic_drive_gain_minus30")  # the shipped preset with a travel
    row = bm.run_case(bm.Case("robust_ntsmc", "weak", "complex", 1000.0), weak,
                      _robust(1000.0), SHORT).row
    assert row["reference_offset_um"] == up.offset_um and row["u_min_v"] > -4.0
    assert bm.run_case(bm.Case("robust_ntsmc", "realistic", "complex", 1000.0),
                       load_stage("realistic"), _robust(1000.0), SHORT
                       ).row["reference_offset_um"] == 0.0


def test_the_law_spec_must_match_the_case():
    with pytest.raises(ParameterError, match="the case's law and rate"):
        bm.run_case(bm.Case("robust_ntsmc", "realistic", "complex", 10_000.0),
                    load_stage("realistic"), _robust(1000.0), SHORT)
    bad = bm.LawSpec("robust_ntsmc", 1000.0, {"bandwidth": 3.0}, "x.yaml")
    with pytest.raises(ParameterError, match=r"x.yaml: gains.bandwidth .* a field of RobustDesign"):
        bm.build_law(bad)


def test_the_same_seed_gives_the_same_numbers_and_another_seed_others():
    realistic = load_stage("realistic")
    case = bm.Case("robust_ntsmc", "realistic", "complex", 1000.0)

    def numbers(seed):
        row = bm.run_case(case, realistic, _robust(1000.0), SHORT, seed=seed).row
        return {k: v for k, v in row.items() if k != "seconds"}

    first, again, other = numbers(3), numbers(3), numbers(4)
    assert first == again
    assert first["rmse_pct"] != other["rmse_pct"]


# the published complex-signal figures (pea_stage/data/complex.json: RMSE 0.2208 µm, MAE
# 0.0624 µm over the whole run) against the benchmark's ntsmc row, sampled at 10 kHz,
# measured here: RMSE 0.22421 µm (+1.5 %), MAE 0.0607 µm (−2.7 %; docs/reproduction.md).
# The tolerances are 2.6× those deviations; simulate --check's reproduction tolerance
# (15 %) is for the reproduction tables, not this row.
PUBLISHED_RMSE_REL = 0.04
PUBLISHED_MAE_REL = 0.07


@pytest.fixture(scope="module")
def ntsmc_row():
    """ntsmc with state feedback on nominal, the thesis gains, the complex signal at
    10 kHz over the whole 15.5 s: the benchmark's published row (its trace kept)."""
    spec = bm.LawSpec("ntsmc", 10_000.0, preset_gains("thesis").__dict__, "thesis")
    result = bm.run_case(bm.Case("ntsmc", "nominal", "complex", 10_000.0), load_stage("nominal"),
                         spec, bm.Settings(), keep_trace=True)
    assert result.row["stable"] is True
    assert (result.trace["t"][0], result.trace["t"][-1]) == (0.0, pytest.approx(15.5))
    return result


def test_the_ntsmc_rows_rmse_and_mae_are_within_4_and_7_percent_of_the_published_ones(ntsmc_row):
    from pea_stage.published import published_complex_metrics

    published = published_complex_metrics()
    error = ntsmc_row.trace["x"] - ntsmc_row.trace["xd"]
    assert published["rmse_um"] == 0.2208 and published["mae_um"] == 0.0624
    assert float(np.sqrt(np.mean(error**2))) == pytest.approx(published["rmse_um"],
                                                              rel=PUBLISHED_RMSE_REL)
    assert float(np.mean(np.abs(error))) == pytest.approx(published["mae_um"],
                                                          rel=PUBLISHED_MAE_REL)


def test_regression_pin_the_ntsmc_row_keeps_this_codes_own_rmse_0_2242_um(ntsmc_row):
    """Not the published figure (above): this code's own sampled reproduction
    (docs/reproduction.md, "sampled 10 kHz"), so that a change of it is seen."""
    error = ntsmc_row.trace["x"] - ntsmc_row.trace["xd"]
    assert float(np.sqrt(np.mean(error**2))) == pytest.approx(0.2242, abs=5e-5)


# -- helpers ---------------------------------------------------------------------------

def test_decay_times_and_zero_crossings():
    t = np.linspace(0.0, 10.0, 100_001)
    times = bm.decay_times(t, 10.0 * np.exp(-t), 10.0, levels=(1e-1, 1e-2, 1e-5))
    assert times[0] == pytest.approx(math.log(10), abs=1e-4)
    assert times[1] == pytest.approx(math.log(100), abs=1e-4)
    assert times[2] is None  # exp(-10) = 4.5e-5 > 1e-5: not reached
    assert bm.zero_crossings([1.0, -1.0, 0.0, -2.0, 3.0, np.nan, 4.0]) == 2


def test_robust_variant_changes_only_what_it_names():
    spec = bm.robust_variant(_robust(10_000.0), exponent_n=1.0)
    assert spec.gains["exponent_n"] == 1.0
    assert spec.gains["observer_bandwidth_hz"] == ROBUST_10KHZ.observer_bandwidth_hz
    assert "exponent_n = 1" in spec.source


def _row(law, stage, reference, rmse, stable=True, family="complex"):
    return dict(law=law, stage=stage, reference=reference, rate_hz=10_000.0, family=family,
                rmse_pct=rmse, stable=stable, diverged=False)


def test_compare_counts_wins_losses_and_unstable_cases():
    rows = [_row("robust_ntsmc", "a", "complex", 0.1), _row("pid_ff", "a", "complex", 0.2),
            _row("robust_ntsmc", "b", "complex", 0.3), _row("pid_ff", "b", "complex", 0.1),
            _row("robust_ntsmc", "c", "complex", 0.3), _row("pid_ff", "c", "complex", 9, False),
            _row("robust_ntsmc", "d", "complex", 9, False), _row("pid_ff", "d", "complex", 9, False)]
    result = compare(rows, "pid_ff", 10_000.0, "rmse_pct", ("complex",))
    assert (result.wins, result.losses, result.ties) == (2, 1, 1)
    assert result.median_ratio == pytest.approx(np.median([0.5, 3.0]))
    assert result.lost == [("b", "complex", 0.3, 0.1)]


def test_the_report_names_the_references_moved_into_a_travel():
    from pea_stage.analysis.benchmark_report import moved_references

    rows = [dict(stage="weak", reference="complex", reference_offset_um=8.0),
            dict(stage="weak", reference="complex", reference_offset_um=8.0),  # 2nd rate
            dict(stage="weak", reference="step_100um", reference_offset_um=None),
            dict(stage="realistic", reference="complex", reference_offset_um=0.0),
            dict(stage="old", reference="complex")]  # a results file from before the key
    assert moved_references(rows) == \
        "- `weak`: complex +8.00 µm, step_100um longer than the travel\n"
    assert moved_references(rows[3:]) == ""
