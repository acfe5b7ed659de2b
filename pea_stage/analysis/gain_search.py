"""A gain search over a Monte Carlo set of plants (``tune``), with optuna.

The pure part: no files. :func:`search_space` declares the ranges a law is searched
over, :class:`MonteCarloObjective` scores one gain set on a fixed Monte Carlo set and
:func:`gain_search` runs optuna's seeded TPE sampler over the space for a fixed number
of trials, the starting gains first. The caller (the ``tune`` command) picks the
executor that runs the Monte Carlo chunks (local processes or a Dask cluster), writes
the parameter file and evaluates the result.

**The objective** (:meth:`MonteCarloObjective.value`, % of the reference's
peak-to-peak) of a gain set on the N plants of the set (drawn once, by
:func:`~pea_stage.analysis.monte_carlo.draw_plants`, seeded):

    p95(complex RMSE %)
    + CHATTER_WEIGHT × max(0, p95(TV(u)) / TV(feedforward) − CHATTER_FREE_RATIO)
    + STEP_WEIGHT × (max(0, p95(overshoot) / 2 % − 1) + max(0, p95(settling) / 20 ms − 1))

(+ ``worst_weight`` × the worst complex RMSE, 0 by default) over the complex signal
(``settings.complex_duration_s``, errors after the suite's
window) and the 10 µm step from rest (``settings.step_duration_s``, ±2 % settling),
with the constants of :mod:`pea_stage.core.tuning` (the same chattering penalty and
step specification as the 9-stage objective of scripts/tune_baselines.py, here on
percentiles of the distribution instead of named corners). TV(feedforward) is the
total variation per second of xd / (b0/a0) over the same window: the least variation
that tracks the reference. A gain set with a run that is not stable, or a step that
does not settle, on a fraction f > 0 of the runs costs UNSTABLE_COST + UNSTABLE_SPAN ×
f: worse than every gain set that is stable on every plant, and graded.

**Over a family** (``family``, :mod:`.families`): the N plants are the family's draw
with ``seed`` (drawn once), each reference moved into its plant's reach. With
``delay_margin_bound`` B, a trial whose linearised delay margin on ``margin_stage``
(:mod:`pea_stage.core.margins`, the law told nothing) is m < B costs UNSTABLE_COST +
UNSTABLE_SPAN × (1 + (B − m)/B) without running the plants.

**The search.** optuna's TPESampler seeded with ``seed``, one trial at a time, so the
trials, and the best, are the same for the same seed whatever runs the chunks (the Monte
Carlo results do not depend on it either: tested). The first trial is the starting gains
(the shipped preset, clipped into the ranges), so the result is never worse than the
start on the objective. Log-uniform ranges are searched on a log scale.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Mapping, NamedTuple, Sequence

import numpy as np

from ..core.errors import ParameterError
from ..core.model import StageModel
from ..core.robust_ntsmc import QUASI_STATIC_ZERO_LIMIT_FRACTION
from ..core.stage import StageConfig
from ..core.tuning import (CHATTER_FREE_RATIO, CHATTER_WEIGHT, STEP_WEIGHT, UNSTABLE_COST,
                           UNSTABLE_SPAN, Parameter, chattering_index)
from . import benchmark as bm
from . import monte_carlo as mc

REFERENCES = ("complex", "step_10um")
STEP_OVERSHOOT_BOUND_PCT = 2.0  # the step specification (settle within ±2 %)
STEP_SETTLING_BOUND_S = 0.02
QUANTILE = 95.0
TUNING_SETTINGS = bm.Settings(complex_duration_s=3.0, step_duration_s=0.5)
G = StageModel().static_gain


BLIND_NOTCH_LOW_HZ = 800.0  # a blind notch's lowest centre (the first mode is at 522 Hz)


def search_space(law: str, rate_hz: float, *, blind_notch: bool = False
                 ) -> tuple[Parameter, ...]:
    """The declared search ranges of ``law`` at ``rate_hz`` (log-uniform unless said).
    Frequencies that must stay below Nyquist are capped at 0.4·fs (derivative filter)
    or 0.3·fs (observer). ``blind_notch`` (the robust law at 10 kHz and above): also the
    measurement notch's centre, BLIND_NOTCH_LOW_HZ ... 0.44·fs, and its width
    notch_damping 0.3 ... 3: a wide notch over the band a family's second mode is drawn
    in, where no ``identify`` has told the law where the mode is."""
    fs = float(rate_hz)
    spaces = {
        "pid_ff": (
            Parameter("kp", 1e-3, 1.0),                       # V/µm
            Parameter("ki", 1.0, 3000.0),                     # V/(µm·s)
            Parameter("kd", 1e-8, 3e-4),                      # V·s/µm
            Parameter("derivative_cutoff_hz", 50.0, 0.4 * fs),
        ),
        "irc_pi": (
            Parameter("irc_gain", 3.0, 6000.0),               # V/(µm·s); ωn/g ≈ 600
            Parameter("feedthrough", 1.05 * G, 8.0 * G),      # µm/V
            # the outer PI acts on the damped loop (static gain 1): the same loop-gain
            # ranges as the PID's kp·g and ki·g
            Parameter("kp", 1e-3 * G, 1.0 * G),               # 1
            Parameter("ki", 1.0 * G, 3000.0 * G),             # 1/s
        ),
        "sign_smc": (
            Parameter("lam", 10.0, 1e4),                      # 1/s
            # V: from a tenth of the matched disturbance it must dominate to slide (the
            # drive's gain is 0.85-1.43 x nominal with the hysteresis, so |Δ|/b0 is
            # up to ≈ 0.43 x 3.8 V ≈ 1.6 V on the complex signal, ≈ 2 V with b0 ± 10 %)
            Parameter("k_switch", 0.2, 5.0),
            Parameter("observer_bandwidth_hz", 20.0, 0.3 * fs),
        ),
        # the robust NTSMC's design parameters (RobustDesign; the discretisation, the
        # observer's order and the reaching law's shape stay those of the preset)
        "robust_ntsmc": ((
            Parameter("control_bandwidth_hz", 50.0, 1500.0),  # Hz, ω_c/2π
            Parameter("damping", 0.5, 5.0),                   # ζ
            Parameter("exponent_n", 0.5, 1.0, log=False),     # N = α1 (< 1: finite time)
            Parameter("error_scale_um", 0.01, 10.0),          # µm
            Parameter("observer_bandwidth_hz", 100.0, 0.3 * fs),
            Parameter("b0_scale", 0.7, 2.5),                  # assumed b0 / nominal b0
        ) if fs >= 5000.0 else (  # quasi-static (1 kHz) with the Nyquist zero of its
            # preset: the observer up to the design's bound, 0.1·fs (without the zero it
            # must stay <= 29 Hz)
            Parameter("control_bandwidth_hz", 5.0, 200.0),
            Parameter("damping", 0.5, 5.0),
            Parameter("exponent_n", 0.5, 1.0, log=False),
            Parameter("error_scale_um", 0.01, 10.0),
            Parameter("observer_bandwidth_hz", 1.0, QUASI_STATIC_ZERO_LIMIT_FRACTION * fs),
            Parameter("b0_scale", 0.7, 1.5),
        )),
    }
    if law not in spaces:
        raise ParameterError("law", law, f"one of {', '.join(spaces)}")
    if blind_notch:
        if law != "robust_ntsmc" or fs < 5000.0:
            raise ParameterError("blind_notch", True, "only for robust_ntsmc at 5 kHz and above "
                                 "(the dynamic discretisation's measurement notch)")
        return (*spaces[law], Parameter("notch_hz", BLIND_NOTCH_LOW_HZ, 0.44 * fs),
                Parameter("notch_damping", 0.3, 3.0))
    return spaces[law]


def feedforward_tv(settings: bm.Settings = TUNING_SETTINGS, rate_hz: float = 10_000.0) -> float:
    """TV per second (V/s) of the static feedforward xd/(b0/a0) of the complex signal
    over the suite's error window (the least variation that tracks it)."""
    spec = bm.reference_spec("complex", settings)
    period = 1.0 / rate_hz
    t = np.arange(int(round(spec.duration_s * rate_hz)) + 1) * period
    xd = np.array([spec.reference.sample(tk).position for tk in t])
    window = t >= spec.window_start_s - 1e-12
    return chattering_index(xd[window] / G, period).tv_per_s


class Figures(NamedTuple):
    """The distribution figures the objective is made of (None: the percentile falls
    on a plant without the figure)."""

    rmse_p95_pct: float | None
    tv_p95_v_per_s: float | None
    overshoot_p95_pct: float | None
    settling_p95_s: float | None
    unstable_fraction: float
    rmse_worst_pct: float | None = None
    delay_margin_samples: float | None = None  # on the margin stage (when bounded)


@dataclass
class MonteCarloObjective:
    """The cost of a law's gains on a fixed Monte Carlo set (see the module text).

    ``base_gains`` are the law's full gain mapping (for robust_ntsmc every RobustDesign
    field); a trial's searched values replace the fields they name. ``executor``: as
    for :func:`~pea_stage.analysis.monte_carlo.monte_carlo` (None: this process)."""

    law: str
    rate_hz: float
    base_gains: Mapping[str, float]
    base: StageConfig
    plants: int
    seed: int = 1
    settings: bm.Settings = TUNING_SETTINGS
    chunk: int = mc.DEFAULT_CHUNK
    backend: str = "auto"
    executor: object = None
    family: object = None  # a plant family (analysis.families.Family): its draws, not base's
    worst_weight: float = 0.0  # × the worst complex RMSE, added to the p95
    margin_stage: StageConfig | None = None  # with delay_margin_bound: the stage on which
    delay_margin_bound: float | None = None  # the linearised delay margin must reach it
    tv_feedforward: float = field(init=False)
    drawn: list | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        if self.law not in bm.LAWS:
            raise ParameterError("law", self.law, f"one of {', '.join(bm.LAWS)}")
        if int(self.plants) != self.plants or self.plants < 1:
            raise ParameterError("plants", self.plants, "an integer >= 1")
        if not (np.isfinite(self.worst_weight) and self.worst_weight >= 0):
            raise ParameterError("worst_weight", self.worst_weight, "a finite weight >= 0")
        if (self.margin_stage is None) != (self.delay_margin_bound is None):
            raise ParameterError("delay_margin_bound", self.delay_margin_bound,
                                 "given together with margin_stage")
        self.tv_feedforward = feedforward_tv(self.settings, self.rate_hz)
        mc.check_law(self.spec({}))
        if self.family is not None:  # drawn once: every trial on the same plants
            from .families import draw_family

            self.drawn = draw_family(self.family, self.plants, self.seed)

    def spec(self, params: Mapping[str, float]) -> bm.LawSpec:
        return bm.LawSpec(self.law, float(self.rate_hz), {**self.base_gains, **params},
                          "gain search trial")

    def run(self, params: Mapping[str, float]) -> mc.MonteCarloResult:
        return mc.monte_carlo(self.base, [self.spec(params)], self.plants, seed=self.seed,
                              references=REFERENCES, settings=self.settings, chunk=self.chunk,
                              backend=self.backend, executor=self.executor, plants=self.drawn)

    def delay_margin(self, params: Mapping[str, float]) -> float | None:
        """The linearised delay margin (samples) of the trial's law on ``margin_stage``
        (0.0 if that loop is unstable; None without a bound)."""
        if self.margin_stage is None:
            return None
        from ..core import margins as mg

        law, _ = bm.build_law(self.spec(params))
        try:
            found = mg.margins(law, self.margin_stage, period=1.0 / float(self.rate_hz),
                               name=self.law)
        except ParameterError:
            return 0.0
        if not found.stable or found.delay_margin_samples is None:
            return 0.0
        return float(found.delay_margin_samples)

    def figures(self, result: mc.MonteCarloResult) -> Figures:
        by_reference = result.distributions[self.law]
        complex_, step = by_reference["complex"], by_reference["step_10um"]
        q = f"p{QUANTILE:g}"
        unsettled = sum(1 for row in result.rows
                        if row["reference"] == "step_10um" and row["stable"]
                        and row["settling_s"] is None)
        runs = complex_["n"] + step["n"]
        unstable = (complex_["unstable_fraction"] * complex_["n"]
                    + step["unstable_fraction"] * step["n"] + unsettled) / runs
        return Figures(complex_["rmse_pct"][q], complex_["tv_u_per_s"][q],
                       step["overshoot_pct"][q], step["settling_s"][q], unstable,
                       complex_["rmse_pct"]["worst"])

    def value(self, figures: Figures) -> float:
        """The objective of a set's figures (module text)."""
        bound = self.delay_margin_bound
        if bound is not None and (figures.delay_margin_samples or 0.0) < bound:
            short = (bound - (figures.delay_margin_samples or 0.0)) / bound
            return UNSTABLE_COST + UNSTABLE_SPAN * (1.0 + short)
        if figures.unstable_fraction > 0.0:
            return UNSTABLE_COST + UNSTABLE_SPAN * figures.unstable_fraction
        if None in figures[:4]:  # a percentile on an unstable plant: cannot happen above
            return UNSTABLE_COST + UNSTABLE_SPAN
        chatter = CHATTER_WEIGHT * max(0.0, figures.tv_p95_v_per_s / self.tv_feedforward
                                       - CHATTER_FREE_RATIO)
        step = STEP_WEIGHT * (max(0.0, figures.overshoot_p95_pct / STEP_OVERSHOOT_BOUND_PCT - 1)
                              + max(0.0, figures.settling_p95_s / STEP_SETTLING_BOUND_S - 1))
        worst = self.worst_weight * (figures.rmse_worst_pct or 0.0)
        return figures.rmse_p95_pct + worst + chatter + step

    def __call__(self, params: Mapping[str, float]) -> tuple[float, Figures]:
        margin = self.delay_margin(params)
        if margin is not None and margin < self.delay_margin_bound:  # no runs needed
            figures = Figures(None, None, None, None, 1.0, None, margin)
            return self.value(figures), figures
        figures = self.figures(self.run(params))._replace(delay_margin_samples=margin)
        return self.value(figures), figures


class Trial(NamedTuple):
    number: int
    params: dict
    value: float
    figures: Figures


class SearchResult(NamedTuple):
    """The best gains (the full mapping), the trials in order, the budget and seed."""

    law: str
    rate_hz: float
    gains: dict
    best: Trial
    start: Trial
    trials: list
    budget: int
    seed: int


def _clip(parameter: Parameter, value: float) -> float:
    return min(max(float(value), parameter.low), parameter.high)


def gain_search(objective: MonteCarloObjective, space: Sequence[Parameter], *, budget: int,
                seed: int = 7, on_trial: Callable[[Trial], None] | None = None) -> SearchResult:
    """``budget`` trials of optuna's seeded TPE sampler over ``space`` (the module text);
    trial 0 is the objective's base gains clipped into the ranges."""
    import optuna

    if int(budget) != budget or budget < 1:
        raise ParameterError("budget", budget, "an integer >= 1 (trials)")
    names = [p.name for p in space]
    missing = [n for n in names if n not in objective.base_gains]
    if missing:
        raise ParameterError(f"base_gains.{missing[0]}", None,
                             f"a starting value for every searched gain ({', '.join(names)})")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=seed, n_startup_trials=max(1, min(10, budget // 3)))
    study = optuna.create_study(direction="minimize", sampler=sampler)
    study.enqueue_trial({p.name: _clip(p, objective.base_gains[p.name]) for p in space})
    trials: list[Trial] = []

    def run(trial) -> float:
        params = {p.name: trial.suggest_float(p.name, p.low, p.high, log=p.log) for p in space}
        value, figures = objective(params)
        trials.append(Trial(trial.number, params, value, figures))
        if on_trial is not None:
            on_trial(trials[-1])
        return value

    study.optimize(run, n_trials=int(budget))
    best = min(trials, key=lambda t: (t.value, t.number))
    return SearchResult(objective.law, float(objective.rate_hz),
                        {**objective.base_gains, **best.params}, best, trials[0], trials,
                        int(budget), int(seed))


__all__ = ["Figures", "MonteCarloObjective", "QUANTILE", "REFERENCES", "SearchResult",
           "TUNING_SETTINGS", "Trial", "feedforward_tv", "gain_search", "search_space"]
