"""The search of the tuning procedure (:mod:`pea_stage.core.tuning`, step 4): a
fixed-budget, seeded minimisation of any objective over declared ranges.

``search(objective, space, budget=..., seed=...)`` evaluates ``objective(params)``
exactly ``budget`` times: the hand design first, then a Latin hypercube (global
phase), then batches of Gaussian perturbations of the best point so far in the unit
cube, reflected at its faces, with a step that starts at ``LOCAL_SCALE`` of each
range and halves after a batch without improvement (local phase). The objective
returns an :class:`~pea_stage.core.tuning.Evaluation` (anything with ``params`` and
``value``); the proposals of a batch are drawn before it is evaluated, so the result
does not depend on the number of worker processes.
"""

from __future__ import annotations

import math
import multiprocessing
import traceback
from dataclasses import dataclass, field
from typing import Callable, Mapping, Protocol, Sequence

import numpy as np

from .errors import ParameterError


class Evaluation(Protocol):
    """What the search needs of an objective's result (e.g.
    :class:`pea_stage.core.tuning.Evaluation`): the candidate and its value."""

    params: dict
    value: float


LOCAL_SCALE = 0.15  # the local phase's first step, as a fraction of each range
LOCAL_SCALE_MIN = 0.01


@dataclass(frozen=True)
class Parameter:
    """A tuned parameter: its range [low, high] and whether it is searched
    log-uniformly (``log``, needs low > 0) or uniformly."""

    name: str
    low: float
    high: float
    log: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low < self.high):
            raise ParameterError(f"{self.name}.high", self.high,
                                 f"a finite bound > low = {self.low}")
        if self.log and not self.low > 0.0:
            raise ParameterError(f"{self.name}.low", self.low, "> 0 for a log-uniform range")

    def value(self, unit: float) -> float:
        """The value at ``unit`` ∈ [0, 1] of the range."""
        if self.log:
            return float(self.low * (self.high / self.low) ** unit)
        return float(self.low + (self.high - self.low) * unit)

    def unit(self, value: float) -> float:
        """The position of ``value`` in the range, in [0, 1] (clipped)."""
        if self.log:
            u = math.log(value / self.low) / math.log(self.high / self.low)
        else:
            u = (value - self.low) / (self.high - self.low)
        return min(max(u, 0.0), 1.0)


@dataclass(frozen=True)
class SearchResult:
    """The best candidate, its value, and every evaluation in order (``budget`` of
    them)."""

    best: dict
    value: float
    evaluations: tuple[Evaluation, ...]
    seed: int
    budget: int
    best_index: int = field(default=0)

    @property
    def best_evaluation(self) -> Evaluation:
        return self.evaluations[self.best_index]


def latin_hypercube(n: int, dim: int, rng: np.random.Generator) -> np.ndarray:
    """n points in [0, 1]^dim, one in each of n equal strata of every axis."""
    points = np.empty((n, dim))
    for j in range(dim):
        points[:, j] = (rng.permutation(n) + rng.random(n)) / n
    return points


def _reflect(unit: np.ndarray) -> np.ndarray:
    """Fold values into [0, 1] by reflection at the faces."""
    folded = np.mod(unit, 2.0)
    return np.where(folded > 1.0, 2.0 - folded, folded)


def _params(space: Sequence[Parameter], unit) -> dict:
    return {p.name: p.value(float(u)) for p, u in zip(space, unit)}


_WORKER_OBJECTIVE = None  # the objective in a worker process (inherited by fork, not pickled)


def _install(objective) -> None:
    global _WORKER_OBJECTIVE
    _WORKER_OBJECTIVE = objective


def _guarded_call(params):
    """The objective in a worker process: an exception comes back as its text (an
    exception that cannot be pickled would otherwise hang the pool)."""
    try:
        return _WORKER_OBJECTIVE(params)
    except Exception:  # noqa: BLE001 - re-raised in the parent with its traceback
        return _Failure(traceback.format_exc())


@dataclass(frozen=True)
class _Failure:
    text: str


def _evaluate(objective, candidates: list[dict], pool) -> list[Evaluation]:
    if pool is None:
        return [objective(c) for c in candidates]
    results = pool.map(_guarded_call, candidates, chunksize=1)
    for params, result in zip(candidates, results):
        if isinstance(result, _Failure):
            raise RuntimeError(f"the objective failed in a worker process for {params}:\n"
                               f"{result.text}")
    return results


def search(objective: Callable[[Mapping[str, float]], Evaluation], space: Sequence[Parameter],
           *, budget: int, seed: int, initial: Mapping[str, float] | None = None,
           global_fraction: float = 0.5, batch: int = 4, workers: int = 1,
           progress: Callable[[int, Evaluation], None] | None = None) -> SearchResult:
    """Minimise ``objective`` over ``space`` with exactly ``budget`` evaluations.

    ``initial`` (the hand design; its missing names take the middle of their range)
    is the first evaluation. ``workers`` > 1 evaluates each batch in that many
    processes; the result does not depend on it. ``progress(i, evaluation)`` is
    called after every evaluation.
    """
    space = tuple(space)
    names = [p.name for p in space]
    if len(set(names)) != len(names) or not names:
        raise ParameterError("space", names, "at least one parameter, names unique")
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 2:
        raise ParameterError("budget", budget, "an integer >= 2 (evaluations)")
    if not 0.0 < global_fraction <= 1.0:
        raise ParameterError("global_fraction", global_fraction, "in (0, 1]")
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
        raise ParameterError("batch", batch, "an integer >= 1")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ParameterError("workers", workers, "an integer >= 1")
    if initial is not None:
        unknown = sorted(set(initial) - set(names))
        if unknown:
            raise ParameterError("initial", unknown[0], f"one of {', '.join(names)}")
    rng = np.random.default_rng(seed)
    n_global = min(budget, max(1, int(round(global_fraction * budget))))
    dim = len(space)
    start = np.array([p.unit(initial[p.name]) if initial and p.name in initial else 0.5
                      for p in space])
    global_units = np.vstack([start[np.newaxis, :],
                              latin_hypercube(n_global - 1, dim, rng)]) if n_global > 1 \
        else start[np.newaxis, :]
    evaluations: list[Evaluation] = []
    units: list[np.ndarray] = []

    def record(batch_units, pool):
        results = _evaluate(objective, [_params(space, u) for u in batch_units], pool)
        for u, evaluation in zip(batch_units, results):
            units.append(np.asarray(u))
            evaluations.append(evaluation)
            if progress is not None:
                progress(len(evaluations) - 1, evaluation)

    pool = (multiprocessing.get_context("fork").Pool(workers, initializer=_install,
                                                     initargs=(objective,))
            if workers > 1 else None)
    try:
        record(list(global_units), pool)
        scale = LOCAL_SCALE
        best = min(range(len(evaluations)), key=lambda i: (evaluations[i].value, i))
        while len(evaluations) < budget:
            size = min(batch, budget - len(evaluations))
            proposals = [_reflect(units[best] + scale * rng.standard_normal(dim))
                         for _ in range(size)]
            before = evaluations[best].value
            record(proposals, pool)
            best = min(range(len(evaluations)), key=lambda i: (evaluations[i].value, i))
            if not evaluations[best].value < before:
                scale = max(LOCAL_SCALE_MIN, 0.5 * scale)
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    best = min(range(len(evaluations)), key=lambda i: (evaluations[i].value, i))
    return SearchResult(dict(evaluations[best].params), evaluations[best].value,
                        tuple(evaluations), seed, budget, best)


__all__ = ["LOCAL_SCALE", "LOCAL_SCALE_MIN", "Parameter", "SearchResult", "latin_hypercube",
           "search"]
