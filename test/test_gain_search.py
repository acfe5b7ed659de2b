"""The gain search over a Monte Carlo set (pea_stage.analysis.gain_search)."""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

import pytest

from pea_stage.analysis import benchmark as bm
from pea_stage.analysis import gain_search as gs
from pea_stage.core.errors import ParameterError
from pea_stage.core.robust_ntsmc import ROBUST_1KHZ, RobustNtsmc
from pea_stage.core.tuning import (CHATTER_FREE_RATIO, CHATTER_WEIGHT, STEP_WEIGHT,
                                   UNSTABLE_COST, UNSTABLE_SPAN, Parameter)
from pea_stage.stages import load_stage

SMALL = bm.Settings(complex_duration_s=1.3, step_duration_s=0.1)
START = {"kp": 1e-3, "ki": 10.0, "kd": 1e-8, "derivative_cutoff_hz": 1000.0}


def objective(plants=3, **kwargs) -> gs.MonteCarloObjective:
    return gs.MonteCarloObjective("pid_ff", 10_000.0, START, load_stage("realistic"),
                                  plants=plants, seed=3, settings=SMALL, **kwargs)


def test_every_law_of_the_batch_loop_has_a_space_within_nyquist():
    for law in bm.LAWS:
        for rate in bm.RATES_HZ:
            space = gs.search_space(law, rate)
            assert space and all(p.low < p.high for p in space)
            for p in space:
                if p.name.endswith("_hz") and p.name != "control_bandwidth_hz":
                    assert p.high <= 0.4 * rate
    # 1 kHz: up to the quasi-static design's bound with the Nyquist zero, and no further
    highest = gs.search_space("robust_ntsmc", 1000.0)[4]
    assert highest.name == "observer_bandwidth_hz" and highest.high == 100.0
    design = replace(ROBUST_1KHZ, observer_bandwidth_hz=highest.high)
    RobustNtsmc(design, period=1e-3)
    with pytest.raises(ParameterError, match=r"observer_bandwidth_hz.*0\.1 × the rate"):
        RobustNtsmc(replace(design, observer_bandwidth_hz=1.01 * highest.high), period=1e-3)
    with pytest.raises(ParameterError, match="one of pid_ff"):
        gs.search_space("ntsmc", 10_000.0)


def test_the_objective_is_the_p95_rmse_plus_the_penalties():
    o = objective()
    ff = o.tv_feedforward
    assert ff > 0.0
    calm = gs.Figures(0.2, CHATTER_FREE_RATIO * ff, 1.0, 0.01, 0.0)
    assert o.value(calm) == pytest.approx(0.2)  # within every bound: the RMSE alone
    chattering = calm._replace(tv_p95_v_per_s=(CHATTER_FREE_RATIO + 3.0) * ff)
    assert o.value(chattering) == pytest.approx(0.2 + 3.0 * CHATTER_WEIGHT)
    overshooting = calm._replace(overshoot_p95_pct=6.0, settling_p95_s=0.03)
    assert o.value(overshooting) == pytest.approx(0.2 + STEP_WEIGHT * (2.0 + 0.5))
    lost = calm._replace(unstable_fraction=0.25)
    assert o.value(lost) == pytest.approx(UNSTABLE_COST + 0.25 * UNSTABLE_SPAN)
    assert o.value(lost) > o.value(overshooting._replace(rmse_p95_pct=900.0))


def test_the_figures_are_the_percentiles_of_the_monte_carlo_rows():
    o = objective(plants=4)
    result = o.run({})
    figures = o.figures(result)
    complex_rmse = sorted(r["rmse_pct"] for r in result.rows if r["reference"] == "complex")
    assert len(complex_rmse) == 4 and figures.unstable_fraction == 0.0
    # p95 of 4 values: 0.15 of the way from the 3rd to the 4th
    expected = complex_rmse[2] + 0.85 * (complex_rmse[3] - complex_rmse[2])
    assert figures.rmse_p95_pct == pytest.approx(expected, rel=1e-12)
    value, again = o({})
    assert again == figures and value == o.value(figures)


def test_a_law_the_batch_loop_cannot_run_is_refused():
    with pytest.raises(ParameterError, match="law"):
        gs.MonteCarloObjective("ntsmc", 10_000.0, {}, load_stage("realistic"), plants=2)
    with pytest.raises(ParameterError, match="plants"):
        gs.MonteCarloObjective("pid_ff", 10_000.0, START, load_stage("realistic"), plants=0)


def test_the_search_starts_at_the_clipped_start_and_is_seeded():
    space = (Parameter("kp", 2e-3, 1.0), Parameter("ki", 1.0, 3000.0))
    first = gs.gain_search(objective(), space, budget=4, seed=11)
    assert [t.number for t in first.trials] == [0, 1, 2, 3]
    assert first.trials[0].params == {"kp": 2e-3, "ki": 10.0}  # kp clipped into its range
    assert first.best.value == min(t.value for t in first.trials) <= first.start.value
    assert first.gains == {**START, **first.best.params}
    for trial in first.trials:
        assert all(p.low <= trial.params[p.name] <= p.high for p in space)
    again = gs.gain_search(objective(), space, budget=4, seed=11)
    assert [t.params for t in again.trials] == [t.params for t in first.trials]
    assert [t.value for t in again.trials] == [t.value for t in first.trials]
    other = gs.gain_search(objective(), space, budget=4, seed=12)
    assert [t.params for t in other.trials[1:]] != [t.params for t in first.trials[1:]]


def test_local_processes_give_the_same_search():
    space = (Parameter("ki", 1.0, 3000.0),)
    here = gs.gain_search(objective(plants=4), space, budget=3, seed=5)
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("fork")) as pool:
        there = gs.gain_search(objective(plants=4, chunk=2, executor=pool), space, budget=3, seed=5)
    assert [(t.params, t.value, t.figures) for t in there.trials] == \
        [(t.params, t.value, t.figures) for t in here.trials]


def test_bad_budgets_and_missing_start_values_are_refused():
    with pytest.raises(ParameterError, match="budget"):
        gs.gain_search(objective(), (Parameter("ki", 1.0, 10.0),), budget=0)
    with pytest.raises(ParameterError, match="a starting value for every searched gain"):
        gs.gain_search(objective(), (Parameter("nope", 1.0, 10.0),), budget=1)
