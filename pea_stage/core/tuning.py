"""One tuning procedure for every law: a fixed-budget, seeded search on one objective.

The procedure (docs/baselines.md states it with the numbers used):

1. **Cases.** A candidate gain set is run in closed loop (:func:`~pea_stage.core.
   closed_loop.simulate_position_feedback`: the law sees the measured position
   only) on each stage of a fixed list, on one reference from one initial state;
   optionally also on a step from rest, which must stay stable (a constraint).
2. **Cost of a case.** The RMSE of the true tracking error after ``t_start``, in %
   of the reference's peak-to-peak, plus a chattering penalty
   ``CHATTER_WEIGHT · max(0, tv_ratio − CHATTER_FREE_RATIO)``, where ``tv_ratio``
   is the total variation of u per second over that of the static feedforward
   xd/(b0/a0) (the least variation that tracks the reference). A case is unstable
   if the run diverged or its max error after ``t_start`` exceeds
   ``STABLE_MAX_ERROR_PCT`` % of the peak-to-peak.
3. **Objective.** Either the worst case cost over the stages, or (``corner_bound_pct``
   given) the cost on the first, *primary* stage plus ``CORNER_WEIGHT`` times the
   sum of the amounts by which the other stages' RMSE exceed the bound, plus the
   largest chattering penalty (at most ``STABLE_COST_CAP``). A candidate unstable
   on a run costs ``UNSTABLE_COST`` plus ``UNSTABLE_SPAN`` times the fraction of the
   runs it did not pass (the runs after the failing one are not made): worse than
   any stable candidate, and graded, so that the local phase can move from an
   unstable best towards stability.
4. **Search** over declared ranges (:class:`Parameter`, log-uniform or uniform),
   with a budget of ``budget`` objective evaluations, exactly: the hand design
   first, then a Latin hypercube of ``round(global_fraction · budget) − 1`` points
   (global phase), then batches of ``batch`` Gaussian perturbations of the best
   point so far in the unit cube, reflected at its faces, with a step that starts
   at ``LOCAL_SCALE`` of each range and halves after a batch without improvement
   (local phase). Everything random comes from one ``numpy.random.default_rng(seed)``
   and the proposals of a batch are drawn before it is evaluated, so the result is
   the same for the same seed whatever the number of worker processes
   (:mod:`pea_stage.core.tuning_search`, importable from here).

Everything here is plain functions and small dataclasses so that any law can be
tuned the same way: pass a ``factory(params, period) -> law`` and a search space.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping, NamedTuple, Sequence

import numpy as np

from .batch import simulate_run
from .errors import ParameterError
from .margins import margins
from .metrics import step_metrics
from .model import StageModel
from .reference import Reference, StepReference
from .tuning_search import Parameter, SearchResult, latin_hypercube, search

UNSTABLE_COST = 1000.0  # the least cost of a candidate unstable on any run
UNSTABLE_SPAN = 100.0  # ... plus this × the fraction of its runs it did not pass
STABLE_COST_CAP = 999.0  # a stable candidate never costs more than this
STABLE_MAX_ERROR_PCT = 50.0  # a run whose max error after t_start exceeds this is unstable
CHATTER_FREE_RATIO = 2.0  # total variation of u up to this multiple of the feedforward's: free
CHATTER_WEIGHT = 0.01  # % of p-p per unit of tv_ratio above CHATTER_FREE_RATIO
CORNER_WEIGHT = 10.0  # per % of p-p a corner's RMSE exceeds its bound (bounded objective)
STEP_WEIGHT = 0.1  # % of p-p per bound a step's overshoot or settling time exceeds its bound
MARGIN_WEIGHT = 1.0  # % of p-p per sample the delay margin falls short of its bound
STEP_LIMIT = 10.0  # a step run stops as lost when |x| exceeds this multiple of the step
# a run stops (lost, unstable) when the true position leaves ±(max |xd| + this × p-p):
# beyond max |xd| + STABLE_MAX_ERROR_PCT % of p-p it is unstable by definition anyway
DIVERGENCE_MARGIN = 1.0
CHATTER_CUTOFF_HZ = 100.0


# -- chattering ------------------------------------------------------------------

class Chattering(NamedTuple):
    """Total variation of u per second (V/s) and the fraction of the energy of
    u − mean(u) (Hann window) above ``cutoff_hz``."""

    tv_per_s: float
    hf_fraction: float


def chattering_index(u, period: float, *, cutoff_hz: float = CHATTER_CUTOFF_HZ) -> Chattering:
    """The chattering index of a sampled control u (V, one value per period)."""
    u = np.asarray(u, dtype=float)
    if u.ndim != 1 or u.size < 3:
        raise ParameterError("u", f"shape {u.shape}", "a 1-D array of at least 3 samples")
    if not np.all(np.isfinite(u)):
        return Chattering(math.inf, math.nan)
    duration = (u.size - 1) * period
    tv = float(np.sum(np.abs(np.diff(u)))) / duration
    # a Hann window: a record that is not a whole number of periods of the reference
    # then leaks (almost) nothing above the cut-off
    spectrum = np.abs(np.fft.rfft((u - np.mean(u)) * np.hanning(u.size))) ** 2
    spectrum[1:(u.size + 1) // 2] *= 2.0  # one-sided: the bins that stand for ±f
    frequencies = np.fft.rfftfreq(u.size, period)
    total = float(np.sum(spectrum[1:]))
    high = float(np.sum(spectrum[frequencies > cutoff_hz]))
    rounding = (1e-12 * max(1.0, float(np.max(np.abs(u))))) ** 2 * u.size
    return Chattering(tv, high / total if total > rounding else 0.0)


# -- one closed-loop case ----------------------------------------------------------

@dataclass(frozen=True)
class TrackingCase:
    """One tracking run, errors after ``t_start`` on the true position."""

    rmse_pct: float
    max_pct: float
    tv_u_per_s: float
    tv_ratio: float
    hf_fraction: float
    u_rms_v: float
    stable: bool
    diverged: bool
    at_limit_fraction: float = 0.0  # of the samples after t_start with u at u_min or u_max

    @property
    def cost(self) -> float:
        """RMSE % + the chattering penalty (stable cases only)."""
        return self.rmse_pct + CHATTER_WEIGHT * max(0.0, self.tv_ratio - CHATTER_FREE_RATIO)


def tracking_case(law, stage, reference: Reference, *, period: float, x0: float = 0.0,
                  v0: float = 0.0, t_start: float = 0.2, duration: float | None = None,
                  model: StageModel = StageModel(), peak_to_peak: float | None = None,
                  return_run: bool = False):
    """Run ``law`` on ``stage`` (fresh: it is reset) and measure the case.

    ``peak_to_peak`` defaults to max − min of the reference over the run. The run
    stops as lost once |x| exceeds max |xd| + DIVERGENCE_MARGIN × p-p (+ |x0|)."""
    total = reference.duration if duration is None else duration
    xd = np.array([reference.sample(k * period).position
                   for k in range(int(round(total / period)) + 1)])
    if peak_to_peak is None:
        peak_to_peak = float(np.max(xd) - np.min(xd))
    if not peak_to_peak > 0.0:
        raise ParameterError("peak_to_peak", peak_to_peak, "> 0 µm")
    limit = float(np.max(np.abs(xd))) + DIVERGENCE_MARGIN * peak_to_peak + abs(x0)
    run = simulate_run(law, reference, stage, period=period, duration=duration, x0=x0, v0=v0,
                       limit_um=limit)
    window = run.t >= t_start - 1e-12
    if np.count_nonzero(window) < 3:
        raise ParameterError("t_start", t_start, "a time leaving at least 3 samples in the run")
    if run.diverged:
        case = TrackingCase(math.inf, math.inf, math.inf, math.inf, math.nan, math.inf,
                            False, True)
    else:
        error = run.error[window]
        u = run.u[window]
        rmse = 100.0 * float(np.sqrt(np.mean(error**2))) / peak_to_peak
        worst = 100.0 * float(np.max(np.abs(error))) / peak_to_peak
        chatter = chattering_index(u, period)
        feedforward = chattering_index(run.xd[window] / model.static_gain, period)
        ratio = chatter.tv_per_s / feedforward.tv_per_s if feedforward.tv_per_s > 0 else math.inf
        limits = [v for v in (getattr(law, "u_min", None), getattr(law, "u_max", None))
                  if v is not None]
        at_limit = float(np.mean(np.any([np.abs(u - v) <= 1e-9 * max(1.0, abs(v))
                                         for v in limits], axis=0))) if limits else 0.0
        case = TrackingCase(rmse, worst, chatter.tv_per_s, ratio, chatter.hf_fraction,
                            float(np.sqrt(np.mean(u**2))), worst <= STABLE_MAX_ERROR_PCT,
                            False, at_limit)
    return (case, run) if return_run else case


@dataclass(frozen=True)
class StepCase:
    """A step from rest at 0: settling time to ±band (s, NaN if not settled within
    the run), overshoot (% of the step), chattering, stability."""

    settling_s: float
    overshoot_pct: float
    tv_u_per_s: float
    hf_fraction: float
    stable: bool
    diverged: bool


def step_case(law, stage, *, amplitude: float = 10.0, period: float, duration: float = 1.0,
              band: float = 0.02, return_run: bool = False):
    """A step of ``amplitude`` µm at t = 0 from rest at 0 µm, on the true position.
    Stable: not diverged (|x| beyond STEP_LIMIT × the step) and the error over the
    last 10 % of the run below half the step."""
    reference = StepReference(amplitude, t_step=0.0, duration=duration)
    run = simulate_run(law, reference, stage, period=period, duration=duration,
                       limit_um=STEP_LIMIT * abs(amplitude))
    if run.diverged:
        case = StepCase(math.nan, math.nan, math.inf, math.nan, False, True)
    else:
        metrics = step_metrics(run.t, run.x, initial=0.0, final=amplitude, band=band)
        tail = run.t >= 0.9 * duration
        stable = bool(np.max(np.abs(run.error[tail])) < 0.5 * abs(amplitude))
        chatter = chattering_index(run.u, period)
        case = StepCase(metrics.settling_time, metrics.overshoot_pct, chatter.tv_per_s,
                        chatter.hf_fraction, stable, False)
    return (case, run) if return_run else case


# -- the objective -------------------------------------------------------------------

LawFactory = Callable[[Mapping[str, float], float], object]


@dataclass(frozen=True)
class Evaluation:
    """One evaluation of the objective: the candidate, its value, its tracking
    cases (one per stage run, in order; fewer than the stages if one was unstable)
    and its step checks."""

    params: dict
    value: float
    cases: tuple[TrackingCase, ...]
    steps: tuple[StepCase, ...] = ()
    delay_margin_samples: float | None = None


@dataclass(frozen=True)
class TrackingObjective:
    """The cost of ``factory(params, period)`` on ``reference`` from (x0, v0),
    errors after ``t_start``, over ``stages`` (objects with
    ``build(model, period=...)``, e.g. StageConfig).

    ``corner_bound_pct`` None: the worst case cost over the stages. A number: the
    first stage is the *primary* one and the rest are *corners* that bound it:
    cost = primary cost + ``CORNER_WEIGHT`` · Σ max(0, corner RMSE − bound) +
    the largest chattering penalty of all stages (the issue's form: best on the
    primary stage, within the bound on every corner).

    ``step_stages``: stages on which a step of ``step_um`` from rest (``step_duration``
    s) must stay stable (a constraint). With ``step_overshoot_bound_pct`` and/or
    ``step_settling_bound_s``, each step also adds ``STEP_WEIGHT`` times the relative
    amount by which its overshoot (% of the step) and its ±2 % settling time exceed
    those bounds (a step that does not settle within the run counts as settling at
    its end): a graded penalty that makes the step specification part of the cost.
    ``delay_margin_bound_samples``: the delay margin of the linearised loop on the
    primary stage (:func:`~pea_stage.core.margins.margins`, samples) must reach it;
    each sample short adds ``MARGIN_WEIGHT`` (a candidate whose linearised loop is not
    stable there, or has no margin, counts as 0 samples). A candidate unstable on any
    run costs UNSTABLE_COST + UNSTABLE_SPAN × the fraction of runs not passed, and
    the runs after it are skipped; the order is: the primary stage, the steps, the
    other stages.
    """

    factory: LawFactory
    stages: tuple
    reference: Reference
    period: float
    x0: float = 0.0
    v0: float = 0.0
    t_start: float = 0.2
    duration: float | None = None
    model: StageModel = StageModel()
    corner_bound_pct: float | None = None
    step_stages: tuple = ()
    step_um: float = 10.0
    step_duration: float = 1.0
    step_overshoot_bound_pct: float | None = None
    step_settling_bound_s: float | None = None
    delay_margin_bound_samples: float | None = None

    def delay_margin(self, law) -> float:
        """The delay margin (samples) of ``law`` on the primary stage; 0 when its
        linearised loop is not stable or has none."""
        found = margins(law, self.stages[0], self.model, period=self.period)
        margin = found.delay_margin_samples
        return float(margin) if found.stable and margin is not None else 0.0

    def step_penalty(self, steps) -> float:
        """STEP_WEIGHT × Σ over the steps of the relative excesses over the bounds."""
        total = 0.0
        for step in steps:
            if self.step_overshoot_bound_pct is not None:
                bound = self.step_overshoot_bound_pct
                total += max(0.0, step.overshoot_pct - bound) / bound
            if self.step_settling_bound_s is not None:
                bound = self.step_settling_bound_s
                settling = step.settling_s if math.isfinite(step.settling_s) \
                    else self.step_duration
                total += max(0.0, settling - bound) / bound
        return STEP_WEIGHT * total

    def value(self, cases, steps=()) -> float:
        """The cost of a candidate stable on every run."""
        penalty = self.step_penalty(steps)
        if self.corner_bound_pct is None:
            return min(STABLE_COST_CAP, max(c.cost for c in cases) + penalty)
        primary, corners = cases[0], cases[1:]
        chatter = max(c.cost - c.rmse_pct for c in cases)
        excess = sum(max(0.0, c.rmse_pct - self.corner_bound_pct) for c in corners)
        return min(STABLE_COST_CAP,
                   primary.rmse_pct + CORNER_WEIGHT * excess + chatter + penalty)

    @property
    def runs(self) -> int:
        return len(self.stages) + len(self.step_stages)

    def _unstable(self, params, cases, steps) -> Evaluation:
        passed = len(cases) + len(steps) - 1  # the last run made is the failing one
        failed = (self.runs - max(passed, 0)) / self.runs
        return Evaluation(params, UNSTABLE_COST + UNSTABLE_SPAN * failed, tuple(cases),
                          tuple(steps))

    def _tracking(self, law, config) -> TrackingCase:
        stage = config.build(self.model, period=self.period)
        return tracking_case(law, stage, self.reference, period=self.period, x0=self.x0,
                             v0=self.v0, t_start=self.t_start, duration=self.duration,
                             model=self.model)

    def __call__(self, params: Mapping[str, float]) -> Evaluation:
        params = dict(params)
        if not self.stages:
            raise ParameterError("stages", self.stages, "at least one stage")
        try:
            law = self.factory(params, self.period)
        except ParameterError:  # a candidate the law refuses is as bad as an unstable one
            return Evaluation(params, UNSTABLE_COST + UNSTABLE_SPAN, ())
        cases, steps = [], []
        cases.append(self._tracking(law, self.stages[0]))
        if not cases[0].stable:
            return self._unstable(params, cases, steps)
        for config in self.step_stages:
            step = step_case(law, config.build(self.model, period=self.period),
                             amplitude=self.step_um, period=self.period,
                             duration=self.step_duration)
            steps.append(step)
            if not step.stable:
                return self._unstable(params, cases, steps)
        for config in self.stages[1:]:
            cases.append(self._tracking(law, config))
            if not cases[-1].stable:
                return self._unstable(params, cases, steps)
        value, margin = self.value(cases, steps), None
        if self.delay_margin_bound_samples is not None:
            margin = self.delay_margin(law)
            value = min(STABLE_COST_CAP, value + MARGIN_WEIGHT
                        * max(0.0, self.delay_margin_bound_samples - margin))
        return Evaluation(params, value, tuple(cases), tuple(steps), margin)


def tune(factory: LawFactory, space: Sequence[Parameter], stages, reference: Reference, *,
         period: float, budget: int, seed: int, initial: Mapping[str, float] | None = None,
         x0: float = 0.0, v0: float = 0.0, t_start: float = 0.2,
         duration: float | None = None, model: StageModel = StageModel(),
         corner_bound_pct: float | None = None, step_stages=(), step_um: float = 10.0,
         step_duration: float = 1.0, step_overshoot_bound_pct: float | None = None,
         step_settling_bound_s: float | None = None,
         delay_margin_bound_samples: float | None = None, workers: int = 1,
         progress=None, global_fraction: float = 0.5) -> SearchResult:
    """The whole procedure: :class:`TrackingObjective` minimised by :func:`search`
    (``global_fraction``: the budget's share of its global phase)."""
    objective = TrackingObjective(factory, tuple(stages), reference, period, x0, v0, t_start,
                                  duration, model, corner_bound_pct, tuple(step_stages),
                                  step_um, step_duration, step_overshoot_bound_pct,
                                  step_settling_bound_s, delay_margin_bound_samples)
    return search(objective, space, budget=budget, seed=seed, initial=initial,
                  workers=workers, progress=progress, global_fraction=global_fraction)


__all__ = [
    "CHATTER_CUTOFF_HZ",
    "CHATTER_FREE_RATIO",
    "CHATTER_WEIGHT",
    "CORNER_WEIGHT",
    "Chattering",
    "MARGIN_WEIGHT",
    "Evaluation",
    "Parameter",
    "STABLE_MAX_ERROR_PCT",
    "STEP_WEIGHT",
    "SearchResult",
    "StepCase",
    "TrackingCase",
    "TrackingObjective",
    "STABLE_COST_CAP",
    "UNSTABLE_COST",
    "UNSTABLE_SPAN",
    "chattering_index",
    "latin_hypercube",
    "search",
    "step_case",
    "tracking_case",
    "tune",
]
