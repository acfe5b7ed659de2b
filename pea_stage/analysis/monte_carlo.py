"""Monte Carlo robustness: N plants drawn from a stage preset's uncertainty,
every law of the suite on each, the distribution of the figures per law.

The pure part: no files, no processes of its own. :func:`draw_plants` draws the plants,
:func:`chunk_tasks` splits the work, :func:`run_chunk` runs one chunk through the batch
loop (:func:`~pea_stage.core.batch.simulate_batch`), :func:`distributions` summarises
the rows and :func:`monte_carlo` does all of it, in this process or through any
executor with ``submit(fn, arg)`` (a ``concurrent.futures`` pool, a
``distributed.Client``); the caller (``benchmark --monte-carlo``) builds the executor.

**The draws.** ``numpy.random.default_rng(seed).spawn(n)`` gives plant i its own
generator; from it, in this order, one uniform factor per entry of the uncertainty
(:data:`UNCERTAINTY`, each factor multiplies the preset's value; an entry whose part
the preset does not have is drawn and not used, so the draws do not depend on the
preset) and the plant's sensor-noise seed (an integer in [0, 2**32)). Plant i is the
same for every N ≥ i + 1, and all plants are drawn before the work is split, so the
chunking and whatever runs the chunks (this process, local processes, a Dask cluster)
do not change the results (tested bit for bit).

Default ranges (:data:`UNCERTAINTY`), factors on the preset's value, uniform:

* ``model_error.a0``, ``.a1``, ``.b0``: 0.9-1.1 (±10 %, the suite's corners); the
  controllers keep the nominal model;
* ``hysteresis.A``: 0.9-1.1; ``hysteresis.beta`` and ``.gamma``: one factor 0.8-1.2
  for both (beta = gamma stays in the bounded class; the loop width scales with
  beta + gamma);
* ``creep.per_decade``: 2/3-4/3 (0.010-0.020 per decade on ``realistic``: SPEC 5's
  1-2 %);
* ``sensor.noise_rms_nm``: 0.5-1.5 (0.5-1.5 nm RMS on ``realistic``), and a seed of its
  own per plant;
* ``second_mode.frequency_hz``: 0.9-1.1 and ``.damping``: 0.7-1.3 (presets with one).

The drive (DAC, amplifier limits, slew) and the sensor's ADC and delay are not varied.

**The runs.** Each law (a :class:`~pea_stage.analysis.benchmark.LawSpec`) on each
plant on each reference, exactly as :func:`~pea_stage.analysis.benchmark.
run_reference` runs one case (same initial state, divergence limit, controller limits;
tested equal), the figures of :func:`~pea_stage.analysis.benchmark.case_metrics`.
Default references: the complex signal and the 10 µm step.

**The distributions** (:func:`distribution`), per law × reference × figure: p50, p90,
p95, p99 (linear interpolation between order statistics, numpy's default), the worst
and its plant, over all N plants, where a plant whose figure is missing (the run is
not stable, or the step never settled) counts as worse than any value: a percentile
that falls on such a plant is None, and so is the worst. ``unstable_fraction``: the
fraction of plants whose run is not stable (the suite's definition).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Callable, NamedTuple, Sequence

import numpy as np

from ..core.batch import simulate_batch
from ..core.kernels.step import LawTables
from ..core.errors import ParameterError
from ..core.model import StageModel
from ..core.reference import ShiftedReference
from ..core.robust_ntsmc import notch_for
from ..core.stage import StageConfig
from . import benchmark as bm

PERCENTILES = (50.0, 90.0, 95.0, 99.0)
DEFAULT_REFERENCES = ("complex", "step_10um")
DEFAULT_CHUNK = 25
SEED_BOUND = 2**32
FIGURES = {  # figure -> families it is computed for
    "rmse_pct": ("complex", "step", "sine", "triangle"),
    "max_pct": ("complex", "step", "sine", "triangle"),
    "settling_s": ("step",),
    "overshoot_pct": ("step",),
    "tv_u_per_s": ("complex", "step", "sine", "triangle"),
}
ROW_KEYS = ("plant", *(k for k in bm.ROW_KEYS if k not in ("stage", "seconds")), "in_reach")


@dataclass(frozen=True)
class Uncertainty:
    """One uniform factor in [low, high] on the preset's value of every field in
    ``fields`` ("part.name"; one factor shared by them all)."""

    fields: tuple[str, ...]
    low: float
    high: float

    def __post_init__(self) -> None:
        if not self.fields:
            raise ParameterError("uncertainty.fields", self.fields, "at least one 'part.name'")
        for name in self.fields:
            part, _, key = name.partition(".")
            if part not in StageConfig.PARTS or not key:
                raise ParameterError("uncertainty.fields", name,
                                     f"'part.name' with part one of {', '.join(StageConfig.PARTS)}")
        if not (math.isfinite(self.low) and math.isfinite(self.high) and 0 < self.low <= self.high):
            raise ParameterError("uncertainty", (self.low, self.high),
                                 "factors 0 < low <= high, finite")

    @property
    def label(self) -> str:
        return " = ".join(self.fields)


UNCERTAINTY = (
    Uncertainty(("model_error.a0",), 0.9, 1.1),
    Uncertainty(("model_error.a1",), 0.9, 1.1),
    Uncertainty(("model_error.b0",), 0.9, 1.1),
    Uncertainty(("hysteresis.A",), 0.9, 1.1),
    Uncertainty(("hysteresis.beta", "hysteresis.gamma"), 0.8, 1.2),
    Uncertainty(("creep.per_decade",), 2.0 / 3.0, 4.0 / 3.0),
    Uncertainty(("sensor.noise_rms_nm",), 0.5, 1.5),
    Uncertainty(("second_mode.frequency_hz",), 0.9, 1.1),
    Uncertainty(("second_mode.damping",), 0.7, 1.3),
)


class Plant(NamedTuple):
    """Plant ``index``: its stage configuration, the factors drawn (by the
    uncertainty's label) and its sensor-noise seed."""

    index: int
    config: StageConfig
    factors: dict
    sensor_seed: int

    def to_dict(self) -> dict:
        return {"plant": self.index, "sensor_seed": self.sensor_seed, "factors": dict(self.factors)}


def _check_count(name: str, value, least: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
        raise ParameterError(name, value, f"an integer >= {least}")
    return int(value)


def draw_plants(base: StageConfig, n: int, seed: int,
                uncertainty: Sequence[Uncertainty] = UNCERTAINTY) -> list[Plant]:
    """N plants around ``base`` (see the module text for the draws)."""
    n = _check_count("n", n, 1)
    seed = _check_count("seed", seed, 0)
    uncertainty = tuple(uncertainty)
    for entry in uncertainty:
        for name in entry.fields:
            part_name, _, key = name.partition(".")
            part = getattr(base, part_name)
            if part is not None and key not in {f.name for f in fields(part)}:
                raise ParameterError("uncertainty.fields", name,
                                     f"a field of {part_name} "
                                     f"({', '.join(f.name for f in fields(part))})")
    plants = []
    for index, rng in enumerate(np.random.default_rng(seed).spawn(n)):
        drawn = [float(rng.uniform(entry.low, entry.high)) for entry in uncertainty]
        sensor_seed = int(rng.integers(0, SEED_BOUND))
        changes: dict = {}
        factors = {}
        for entry, factor in zip(uncertainty, drawn):
            by_part: dict = {}
            for name in entry.fields:
                part_name, _, key = name.partition(".")
                by_part.setdefault(part_name, []).append(key)
            for part_name, keys in by_part.items():  # one replace per part: beta = gamma
                part = changes.get(part_name, getattr(base, part_name))
                if part is None:
                    continue
                try:
                    changes[part_name] = replace(part, **{k: getattr(part, k) * factor
                                                          for k in keys})
                except ParameterError as error:
                    raise ParameterError(f"plant {index}: {error.name}", error.value,
                                         f"{error.allowed} (narrow the uncertainty)") from None
                factors[entry.label] = factor
        changes["sensor"] = replace(changes.get("sensor", base.sensor), seed=sensor_seed)
        try:
            config = base.with_parts(**changes)
        except ParameterError as error:
            raise ParameterError(f"plant {index}: {error.name}", error.value,
                                 f"{error.allowed} (narrow the uncertainty)") from None
        plants.append(Plant(index, config, factors, sensor_seed))
    return plants


class ChunkTask(NamedTuple):
    """One law on a chunk of plants on one reference (the unit of work)."""

    law: bm.LawSpec
    reference: str
    settings: bm.Settings
    plants: tuple  # ((index, StageConfig), ...)
    backend: str = "auto"
    told: tuple = ()  # what the robust law is told of each plant (TELLABLE), as identify would

    @property
    def samples(self) -> int:
        duration = bm.reference_spec(self.reference, self.settings).duration_s
        return (int(round(duration * self.law.rate_hz)) + 1) * len(self.plants)


TELLABLE = ("delay", "notch")  # the plant's sensor delay (the robust law's delay_samples),
# its second mode (a notch on it, as identify places one: benchmark.known_parts)


def told_spec(spec: bm.LawSpec, config: StageConfig, told: Sequence[str]) -> bm.LawSpec:
    """``spec`` as ``identify`` would configure it on ``config`` for the parts in
    ``told``: the robust law predicts across the plant's own delay ("delay"), a notch
    sits on its second mode ("notch", where :func:`~pea_stage.analysis.benchmark.
    known_parts` puts it). Any other law, or nothing told: ``spec``."""
    if spec.law != bm.ROBUST_LAW or not told:
        return spec
    changes = {}
    delay = float(config.sensor.delay_samples)
    if "delay" in told and delay:
        changes["delay_samples"] = delay
    mode = config.second_mode
    if "notch" in told and mode is not None:
        notch = notch_for(mode.frequency_hz, float(spec.rate_hz),
                          dict(spec.gains).get("discretisation", "dynamic"))
        if notch:
            changes["notch_hz"] = notch
    return bm.robust_variant(spec, **changes) if changes else spec


def check_law(spec: bm.LawSpec) -> None:
    """Raise ParameterError if the batch loop cannot run ``spec`` (the published ntsmc,
    state feedback; both discretisations of the robust law run, 10 kHz and 1 kHz)."""
    if spec.law == bm.REFERENCE_LAW:
        raise ParameterError("law", spec.law, f"one of {', '.join(bm.LAWS)} (the published "
                             f"{bm.REFERENCE_LAW} is state feedback on the nominal stage only)")
    controller, _ = bm.build_law(spec)
    LawTables([controller])


def chunk_tasks(plants: Sequence[Plant], laws: Sequence[bm.LawSpec],
                references: Sequence[str] = DEFAULT_REFERENCES,
                settings: bm.Settings = bm.Settings(), *, chunk: int = DEFAULT_CHUNK,
                backend: str = "auto", told: Sequence[str] = ()) -> list[ChunkTask]:
    """The work, law by law, reference by reference, ``chunk`` plants at a time."""
    chunk = _check_count("chunk", chunk, 1)
    unknown = [t for t in told if t not in TELLABLE]
    if unknown:
        raise ParameterError("told", unknown[0], f"one of {', '.join(TELLABLE)}")
    if not laws:
        raise ParameterError("laws", list(laws), "at least one law")
    if not references:
        raise ParameterError("references", list(references), "at least one reference")
    for name in references:
        bm.reference_spec(name, settings)
    for spec in laws:
        check_law(spec)
    pairs = tuple((p.index, p.config) for p in plants)
    return [ChunkTask(spec, reference, settings, pairs[start:start + chunk], backend,
                      tuple(told))
            for spec in laws for reference in references
            for start in range(0, len(pairs), chunk)]


def reference_range(spec: bm.ReferenceSpec) -> tuple[float, float]:
    """(lowest, highest) of the reference (sampled every 0.1 ms) and its initial position,
    as :func:`~pea_stage.analysis.benchmark.within_travel` sees it."""
    t = np.arange(int(spec.duration_s * 1e4) + 1) * 1e-4
    xd = [spec.reference.sample(tk).position for tk in t]
    return min(*xd, spec.x0), max(*xd, spec.x0)


def reach_offset(span: tuple[float, float], travel_um) -> float | None:
    """The least offset that keeps ``span`` inside ``travel_um`` (0.0 without a travel;
    None when the span is longer than the travel): :func:`~pea_stage.analysis.
    benchmark.within_travel`'s offset."""
    if travel_um is None:
        return 0.0
    low, high = span
    if high - low > travel_um[1] - travel_um[0]:
        return None
    return max(travel_um[0] - low, 0.0) + min(travel_um[1] - high, 0.0)


def run_chunk(task: ChunkTask) -> list[dict]:
    """The rows (:data:`ROW_KEYS`) of one chunk, plant by plant. Each plant's reference
    is moved into its own ``travel_um`` (a family's plants each have their reach; the
    plants of a preset share its travel); ``in_reach`` is false for a plant whose travel
    is shorter than the reference (run as it is, counted as failed by
    :func:`distribution`)."""
    spec = bm.reference_spec(task.reference, task.settings)
    travels = [config.travel_um for _, config in task.plants]
    span = reference_range(spec) if any(t is not None for t in travels) else (0.0, 0.0)
    offsets = [reach_offset(span, travel) for travel in travels]
    references = [spec.reference if not offset else ShiftedReference(spec.reference, offset)
                  for offset in offsets]
    x0 = np.array([spec.x0 + (offset or 0.0) for offset in offsets])
    rate = float(task.law.rate_hz)
    period = 1.0 / rate
    model = StageModel()
    stages = [config.build(model, period=period) for _, config in task.plants]
    laws = [bm.build_law(told_spec(task.law, config, task.told), model)[0]
            for _, config in task.plants]
    run = simulate_batch(laws, references, stages, period=period, duration=spec.duration_s,
                         x0=x0, v0=spec.v0, limit_um=spec.divergence_limit_um,
                         backend=task.backend)
    rows = []
    for i, (index, _) in enumerate(task.plants):
        x, xd, u = (np.ascontiguousarray(a[i]) for a in (run.x, run.xd, run.u))
        metrics = bm.case_metrics(run.t, x, xd, u, spec, period=period,
                                  diverged=bool(run.diverged[i]))
        row = dict(plant=index, law=task.law.law, reference=spec.name, family=spec.family,
                   rate_hz=rate, **metrics, window_start_s=spec.window_start_s,
                   duration_s=spec.duration_s, peak_to_peak_um=spec.peak_to_peak_um,
                   reference_offset_um=offsets[i], samples=int(run.t.size),
                   in_reach=offsets[i] is not None)
        rows.append({key: row[key] for key in ROW_KEYS})
    return rows


# -- the distributions ----------------------------------------------------------------

def percentile(values: Sequence, q: float) -> float | None:
    """The q-th percentile (linear between order statistics, numpy's default method)
    where None or non-finite values rank above every number; None if it falls on one."""
    if not 0.0 <= q <= 100.0:
        raise ParameterError("q", q, "a percentile in [0, 100]")
    ranked = sorted(math.inf if v is None or not math.isfinite(v) else float(v) for v in values)
    if not ranked:
        raise ParameterError("values", [], "at least one value")
    h = (len(ranked) - 1) * q / 100.0
    lo, hi = math.floor(h), math.ceil(h)
    if not math.isfinite(ranked[hi]):
        return None
    if lo == hi:
        return ranked[lo]
    return ranked[lo] + (h - lo) * (ranked[hi] - ranked[lo])


def distribution(rows: Sequence[dict], figure: str) -> dict:
    """p50 ... p99, worst and worst_plant, missing (plants without the figure) of
    ``figure`` over ``rows`` (see the module text)."""
    values = [row[figure] if row["stable"] and row.get("in_reach", True) else None
              for row in rows]
    out = {f"p{q:g}": percentile(values, q) for q in PERCENTILES}
    missing = [row["plant"] for row, v in zip(rows, values) if v is None]
    if missing:
        out["worst"], out["worst_plant"] = None, missing[0]
    else:
        worst = max(range(len(rows)), key=lambda i: values[i])
        out["worst"], out["worst_plant"] = float(values[worst]), rows[worst]["plant"]
    out["missing"] = len(missing)
    return out


def distributions(rows: Sequence[dict]) -> dict:
    """{law: {reference: {"n", "unstable_fraction", "unstable_plants", figure: ...}}}
    in the order the rows come."""
    groups: dict = {}
    for row in rows:
        groups.setdefault(row["law"], {}).setdefault(row["reference"], []).append(row)
    out: dict = {}
    for law, by_reference in groups.items():
        for reference, group in by_reference.items():
            unstable = [r["plant"] for r in group if not r["stable"]]
            moved = [r for r in group if r.get("reference_offset_um")]
            outside = [r["plant"] for r in group if not r.get("in_reach", True)]
            entry = {"n": len(group), "unstable_fraction": len(unstable) / len(group),
                     "unstable_plants": unstable,
                     "moved_fraction": len(moved) / len(group),  # reference moved into reach
                     "outside_reach_plants": outside}  # could not be: counted as failed
            for figure, families in FIGURES.items():
                if group[0]["family"] in families:
                    entry[figure] = distribution(group, figure)
            out.setdefault(law, {})[reference] = entry
    return out


# -- all of it ----------------------------------------------------------------------------

@dataclass
class MonteCarloResult:
    """The plants, the rows (law, reference, plant order) and their distributions."""

    plants: list
    rows: list
    distributions: dict
    uncertainty: tuple = UNCERTAINTY
    family: dict | None = None  # a plant family's description (analysis.families)

    def document(self) -> dict:
        """The JSON-able results (no timings: equal for equal inputs)."""
        drawn = {"uncertainty": [] if self.family is not None else [
            {"fields": list(u.fields), "low": u.low, "high": u.high} for u in self.uncertainty]}
        if self.family is not None:
            drawn["family"] = self.family
        return {**drawn,
                "plants": [p.to_dict() for p in self.plants],
                "distributions": self.distributions, "rows": self.rows}


def monte_carlo(base: StageConfig, laws: Sequence[bm.LawSpec], n: int, *, seed: int = 1,
                references: Sequence[str] = DEFAULT_REFERENCES,
                settings: bm.Settings = bm.Settings(), chunk: int = DEFAULT_CHUNK,
                uncertainty: Sequence[Uncertainty] = UNCERTAINTY, backend: str = "auto",
                executor=None, on_chunk: Callable[[ChunkTask], None] | None = None,
                plants: Sequence[Plant] | None = None, family: dict | None = None,
                told: Sequence[str] = ()) -> MonteCarloResult:
    """Draw N plants around ``base`` and run every law on each on every reference.

    ``executor``: None (in this process) or an object whose ``submit(fn, task)``
    returns a future with ``result()`` (``concurrent.futures`` pools,
    ``distributed.Client``); the chunks are submitted at once and collected in order.
    ``on_chunk(task)`` is called as each chunk's rows arrive. ``plants``: run these
    instead of drawing N around ``base`` (a family's draw; ``family`` its description).
    ``told``: what the robust law is told of each plant (:func:`told_spec`).
    """
    uncertainty = tuple(uncertainty)
    plants = draw_plants(base, n, seed, uncertainty) if plants is None else list(plants)
    tasks = chunk_tasks(plants, laws, references, settings, chunk=chunk, backend=backend,
                        told=told)
    if executor is None:
        results = (run_chunk(task) for task in tasks)
    else:
        futures = [executor.submit(run_chunk, task) for task in tasks]
        results = (future.result() for future in futures)
    rows = []
    for task, chunk_rows in zip(tasks, results):
        rows.extend(chunk_rows)
        if on_chunk is not None:
            on_chunk(task)
    return MonteCarloResult(plants, rows, distributions(rows), uncertainty, family)


__all__ = ["ChunkTask", "DEFAULT_CHUNK", "DEFAULT_REFERENCES", "FIGURES", "MonteCarloResult",
           "PERCENTILES", "Plant", "ROW_KEYS", "UNCERTAINTY", "Uncertainty", "check_law",
           "chunk_tasks", "distribution", "distributions", "draw_plants", "monte_carlo",
           "percentile", "TELLABLE", "told_spec", "reach_offset", "reference_range", "run_chunk"]
