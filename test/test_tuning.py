"""The tuning procedure: chattering index, cases, objective, budget and determinism."""

import math

import numpy as np
import pytest

from pea_stage.core.baselines import make_baseline
from pea_stage.core.closed_loop import MeasuredStage
from pea_stage.core.errors import ParameterError
from pea_stage.core.model import NO_DISTURBANCE, SimulatedStage, StageModel
from pea_stage.core.reference import published_complex
from pea_stage.core.tuning import (CORNER_WEIGHT, STEP_WEIGHT, UNSTABLE_COST, UNSTABLE_SPAN, Evaluation,
                                   Parameter, TrackingObjective, chattering_index,
                                   latin_hypercube, search, step_case, tracking_case, tune)

T = 1e-3  # 1 kHz keeps the closed-loop tests fast


class ExactStage:
    """A stage 'config' whose build() gives the nominal stage with exact measurement."""

    def __init__(self, b0_factor: float = 1.0) -> None:
        self.b0_factor = b0_factor

    def build(self, model: StageModel, *, period: float):
        plant = StageModel(model.a1, model.a0, model.b0 * self.b0_factor)
        return MeasuredStage(SimulatedStage(plant, period=period, disturbance=NO_DISTURBANCE))


class Bowl:
    """A cheap objective: squared distance in log space from a known optimum."""

    calls = 0

    def __call__(self, params):
        Bowl.calls += 1
        value = (math.log10(params["a"] / 3.0)) ** 2 + (params["b"] - 0.25) ** 2
        return Evaluation(dict(params), value, ())


SPACE = (Parameter("a", 0.01, 100.0), Parameter("b", -1.0, 1.0, log=False))


def test_chattering_index_of_known_signals():
    n = 10_000
    t = np.arange(n) * 1e-4
    assert chattering_index(np.full(n, 2.0), 1e-4) == (0.0, 0.0)
    slow = 3.0 * np.sin(2 * math.pi * 10.0 * t)  # ten periods
    tv, hf = chattering_index(slow, 1e-4)
    assert tv == pytest.approx(4 * 3.0 * 10.0 * n / (n - 1), rel=1e-3)  # 4A per period
    assert hf < 1e-9
    assert chattering_index(slow[:7777], 1e-4).hf_fraction < 1e-9  # not whole periods
    square = np.where(np.arange(n) % 2 == 0, 0.1, -0.1)  # switching every sample
    tv, hf = chattering_index(slow + square, 1e-4)
    assert tv == pytest.approx(0.2 * 1e4, rel=0.01)
    assert hf == pytest.approx(0.01 / (0.01 + 4.5), rel=0.05)  # power above 100 Hz / total
    assert chattering_index([0.0, math.nan, 1.0], 1e-4).tv_per_s == math.inf
    with pytest.raises(ParameterError, match="1-D array of at least 3"):
        chattering_index([1.0, 2.0], 1e-4)


def test_parameter_ranges():
    log = Parameter("k", 1.0, 1000.0)
    assert log.value(0.0) == 1.0 and log.value(1.0) == pytest.approx(1000.0)
    assert log.value(0.5) == pytest.approx(math.sqrt(1000.0))
    assert log.unit(log.value(0.3)) == pytest.approx(0.3)
    assert log.unit(1e6) == 1.0 and log.unit(1e-6) == 0.0
    lin = Parameter("x", -1.0, 1.0, log=False)
    assert lin.value(0.75) == 0.5
    with pytest.raises(ParameterError, match="> 0 for a log-uniform range"):
        Parameter("k", 0.0, 1.0)
    with pytest.raises(ParameterError, match="> low"):
        Parameter("k", 2.0, 1.0)


def test_latin_hypercube_has_one_point_per_stratum():
    points = latin_hypercube(20, 3, np.random.default_rng(1))
    assert points.shape == (20, 3)
    for j in range(3):
        assert sorted(np.floor(points[:, j] * 20).astype(int)) == list(range(20))


def test_search_spends_exactly_the_budget_and_is_deterministic():
    Bowl.calls = 0
    first = search(Bowl(), SPACE, budget=37, seed=3, initial={"a": 1.0, "b": 0.0}, batch=4)
    assert Bowl.calls == 37 and len(first.evaluations) == 37
    assert first.evaluations[0].params == pytest.approx({"a": 1.0, "b": 0.0})
    again = search(Bowl(), SPACE, budget=37, seed=3, initial={"a": 1.0, "b": 0.0}, batch=4)
    assert [e.params for e in again.evaluations] == [e.params for e in first.evaluations]
    assert again.best == first.best and again.value == first.value
    other = search(Bowl(), SPACE, budget=37, seed=4, initial={"a": 1.0, "b": 0.0}, batch=4)
    assert [e.params for e in other.evaluations] != [e.params for e in first.evaluations]
    # it improves on the hand design, towards the known optimum
    assert first.value < first.evaluations[0].value
    assert first.value < 0.01
    assert first.best_evaluation.value == first.value
    assert first.evaluations[first.best_index].params == first.best


def test_search_result_does_not_depend_on_the_worker_count():
    serial = search(Bowl(), SPACE, budget=12, seed=5, batch=3)
    parallel = search(Bowl(), SPACE, budget=12, seed=5, batch=3, workers=2)
    assert [e.params for e in parallel.evaluations] == [e.params for e in serial.evaluations]
    assert parallel.best == serial.best


def test_search_refuses_bad_arguments():
    with pytest.raises(ParameterError, match="budget"):
        search(Bowl(), SPACE, budget=1, seed=0)
    with pytest.raises(ParameterError, match="initial"):
        search(Bowl(), SPACE, budget=4, seed=0, initial={"c": 1.0})
    with pytest.raises(ParameterError, match="names unique"):
        search(Bowl(), SPACE + SPACE[:1], budget=4, seed=0)


def test_a_failing_objective_in_a_worker_is_reported_not_hung():
    class Failing:
        def __call__(self, params):
            raise ParameterError("x", 1, "something specific")  # not picklable back

    with pytest.raises(RuntimeError, match="something specific"):
        search(Failing(), SPACE, budget=4, seed=0, workers=2)


def pid_factory(params, period):
    return make_baseline("pid_ff", params, period=period)


def test_objective_is_the_worst_stage_and_an_unstable_candidate_costs_the_penalty():
    reference = published_complex(1.0)
    objective = TrackingObjective(pid_factory, (ExactStage(1.1), ExactStage(0.9)), reference,
                                  T, x0=5.0, v0=-2.0, t_start=0.2)
    good = objective({"ki": 10.0, "kp": 0.0, "kd": 0.0})
    assert len(good.cases) == 2 and all(c.stable for c in good.cases)
    assert good.value == max(c.cost for c in good.cases)
    assert good.value == pytest.approx(max(c.rmse_pct for c in good.cases))  # no chattering
    bad = objective({"ki": 2000.0})  # far above the 29 Hz limit of integral action
    assert len(bad.cases) == 1 and not bad.cases[0].stable
    assert bad.value == UNSTABLE_COST + UNSTABLE_SPAN  # failed the first of its two runs
    refused = objective({"derivative_cutoff_hz": 900.0})  # above Nyquist at 1 kHz
    assert refused.value == UNSTABLE_COST + UNSTABLE_SPAN and refused.cases == ()


def test_bounded_objective_is_the_primary_stage_plus_the_corners_excess():
    reference = published_complex(1.0)
    stages = (ExactStage(), ExactStage(0.9), ExactStage(1.1))
    gains = {"ki": 10.0, "kp": 0.0, "kd": 0.0}
    worst = TrackingObjective(pid_factory, stages, reference, T, x0=5.0, v0=-2.0)(gains)
    rmse = [c.rmse_pct for c in worst.cases]
    assert rmse[0] < min(rmse[1:])  # the exact stage is the easiest
    loose = TrackingObjective(pid_factory, stages, reference, T, x0=5.0, v0=-2.0,
                              corner_bound_pct=10.0)(gains)
    assert loose.value == pytest.approx(rmse[0])  # corners within the bound cost nothing
    bound = 0.5 * (rmse[1] + rmse[2])
    tight = TrackingObjective(pid_factory, stages, reference, T, x0=5.0, v0=-2.0,
                              corner_bound_pct=bound)(gains)
    excess = max(0.0, rmse[1] - bound) + max(0.0, rmse[2] - bound)
    assert excess > 0.0
    assert tight.value == pytest.approx(rmse[0] + CORNER_WEIGHT * excess)


class StepHater:
    """Tracks sines, runs to the limit on a step (to test the step constraint)."""

    def __init__(self, period):
        self.law = make_baseline("pid_ff", {"ki": 10.0}, period=period)
        self.sliding_variable = 0.0

    def reset(self):
        self.law.reset()

    def update(self, x, v, reference):
        if reference.velocity == 0.0 and reference.position != 0.0:
            return 20.0
        return self.law.update(x, v, reference)


def test_step_stages_are_a_stability_constraint():
    reference = published_complex(0.5)
    common = dict(x0=5.0, v0=-2.0, t_start=0.2, step_stages=(ExactStage(),))
    fine = TrackingObjective(pid_factory, (ExactStage(),), reference, T, **common)({"ki": 10.0})
    assert len(fine.steps) == 1 and fine.steps[0].stable and fine.value < 1.0
    hater = TrackingObjective(lambda params, period: StepHater(period), (ExactStage(),),
                              reference, T, **common)({})
    assert hater.cases[0].stable  # fine on the complex signal
    assert not hater.steps[0].stable
    assert hater.value == pytest.approx(UNSTABLE_COST + 0.5 * UNSTABLE_SPAN)  # passed 1 of 2


def test_step_bounds_add_a_graded_penalty_for_overshoot_and_settling():
    reference = published_complex(0.5)
    common = dict(x0=5.0, v0=-2.0, t_start=0.2, step_stages=(ExactStage(),))
    free = TrackingObjective(pid_factory, (ExactStage(),), reference, T, **common)({"ki": 10.0})
    step = free.steps[0]
    assert step.overshoot_pct > 10.0  # the static feedforward overshoots a raw step
    bounded = TrackingObjective(pid_factory, (ExactStage(),), reference, T, **common,
                                step_overshoot_bound_pct=2.0,
                                step_settling_bound_s=0.02)({"ki": 10.0})
    expected = STEP_WEIGHT * ((step.overshoot_pct - 2.0) / 2.0
                              + max(0.0, step.settling_s - 0.02) / 0.02)
    assert bounded.value == pytest.approx(free.value + expected)
    loose = TrackingObjective(pid_factory, (ExactStage(),), reference, T, **common,
                              step_overshoot_bound_pct=10 * step.overshoot_pct,
                              step_settling_bound_s=10.0)({"ki": 10.0})
    assert loose.value == pytest.approx(free.value)  # within the bounds: no penalty


def test_cases_measure_tracking_and_steps():
    law = make_baseline("irc_pi", {"ki": 100.0}, period=T)
    case = tracking_case(law, ExactStage().build(StageModel(), period=T), published_complex(1.0),
                         period=T, t_start=0.2)
    assert case.stable and not case.diverged and case.rmse_pct < 1.0
    assert case.max_pct >= case.rmse_pct
    assert case.at_limit_fraction == 0.0
    # the complex signal needs about −3.5 V on the nominal stage: a −2 V limit is hit
    runs = [tracking_case(make_baseline("pid_ff", {"ki": 10.0}, period=T, u_min=u_min),
                          ExactStage().build(StageModel(), period=T), published_complex(2.2),
                          period=T, t_start=0.2) for u_min in (-4.0, -2.0)]
    assert runs[0].at_limit_fraction == 0.0
    assert 0.05 < runs[1].at_limit_fraction < 0.5 and runs[1].rmse_pct > 10 * runs[0].rmse_pct
    step = step_case(make_baseline("pid_ff", {"ki": 10.0}, period=T),
                     ExactStage().build(StageModel(), period=T), amplitude=10.0, period=T)
    assert step.stable and 0.0 < step.settling_s < 1.0 and step.overshoot_pct > 10.0
    lost = step_case(make_baseline("pid_ff", {"ki": 3000.0}, period=T),
                     ExactStage().build(StageModel(), period=T), amplitude=10.0, period=T)
    assert not lost.stable


def test_tune_on_closed_loops_is_reproducible():
    space = (Parameter("ki", 1.0, 100.0), Parameter("kp", 1e-4, 0.01))
    kwargs = dict(period=T, budget=6, seed=11, initial={"ki": 10.0, "kp": 1e-4},
                  x0=5.0, v0=-2.0, t_start=0.2)
    stages = (ExactStage(0.9),)
    first = tune(pid_factory, space, stages, published_complex(0.6), **kwargs)
    second = tune(pid_factory, space, stages, published_complex(0.6), **kwargs)
    assert len(first.evaluations) == 6
    assert first.best == second.best and first.value == second.value
    assert first.value <= first.evaluations[0].value


def test_a_delay_margin_bound_adds_the_shortfall_and_records_the_margin():
    from pea_stage.core.laws import build_law
    from pea_stage.core.margins import margins
    from pea_stage.core.tuning import MARGIN_WEIGHT
    from pea_stage.stages import load_stage
    from pea_stage.tools.simulate import law_config

    config = law_config("robust_ntsmc", 10_000.0, None)

    def factory(params, period):
        return build_law(config | {f"robust.{k}": v for k, v in params.items()})

    stage = load_stage("realistic")
    margin = margins(factory({}, 1e-4), stage, StageModel(), period=1e-4).delay_margin_samples
    assert 1.0 < margin < 10.0
    objective = dict(factory=factory, stages=(stage,), reference=published_complex(0.3),
                     period=1e-4, x0=5.0, v0=-2.0)
    free = TrackingObjective(**objective)({})
    assert free.delay_margin_samples is None
    met = TrackingObjective(**objective, delay_margin_bound_samples=margin - 0.5)({})
    assert met.value == pytest.approx(free.value)
    assert met.delay_margin_samples == pytest.approx(margin)
    short = TrackingObjective(**objective, delay_margin_bound_samples=margin + 0.5)({})
    assert short.value == pytest.approx(free.value + MARGIN_WEIGHT * 0.5)
    # a faster observer lowers the margin, and the shortfall is charged for it
    fast = TrackingObjective(**objective, delay_margin_bound_samples=margin)(
        {"observer_bandwidth_hz": 700.0})
    assert fast.delay_margin_samples < margin - 1.0
    assert fast.value > free.value + MARGIN_WEIGHT * 1.0
