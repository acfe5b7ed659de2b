"""Learning offline: passes of a periodic reference on the batch loop, and the RMS error
of each pass (whole, and over the linear part of each ramp, where a scan takes its
image). The fast loop runs the same kernels on the same samples
(:class:`~pea_stage.backends.fastloop.FastLoop` ``learning=``). Units: µm, V, s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..kernels.learning import LearningTables
from .store import reference_pass

LINEAR_TRIM = 0.1
"""The share trimmed at each end of a ramp for its linear part (80 % kept)."""


@dataclass(frozen=True)
class PassMetrics:
    """One pass: its index (1: the first), RMS error over the whole pass and over the
    linear part of its ramps (µm and % of the reference's peak-to-peak), max |e| (µm),
    the samples at the range and at the slew limit."""

    index: int
    rmse_um: float
    rmse_linear_um: float
    max_um: float
    rmse_pct: float
    rmse_linear_pct: float
    range_samples: int
    slew_samples: int

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def freeze_text(status: dict, *, brief: bool = False) -> str:
    """The learning's freezes in words, from a :meth:`LearningTables.status`: "" (or
    "no" when ``brief``) for a learning never frozen; "frozen after pass 6: error grew
    (reverted to the best pass)" ("error grew" when ``brief``); then the resumes after a
    revert that no longer gave the best pass's error ("resumed 2x"), "; "-joined."""
    parts = []
    if status["frozen"]:
        reason = status["freeze_reason"]
        parts.append(reason if brief else f"frozen after pass {status['frozen_at_pass']}: "
                     + reason + (" (reverted to the best pass)" if status["reverted"] else ""))
    resumed = status.get("resumed", 0)  # files from before the resumes have none
    if resumed:
        parts.append(f"resumed {resumed}x")
    return "; ".join(parts) or ("no" if brief else "")


def linear_mask(reference_pass: np.ndarray, trim: float = LINEAR_TRIM) -> np.ndarray:
    """The samples of one pass on the linear part of a ramp: each run of samples with
    one sign of the reference's slope, less ``trim`` of its length at each end."""
    slope = np.sign(np.diff(reference_pass, append=reference_pass[0]))
    mask = np.zeros(reference_pass.size, dtype=bool)
    edges = np.flatnonzero(np.diff(slope) != 0) + 1
    for start, end in zip(np.r_[0, edges], np.r_[edges, reference_pass.size]):
        cut = int(round(trim * (end - start)))
        if slope[start] != 0 and end - start > 2 * cut:
            mask[start + cut:end - cut] = True
    return mask


def pass_metrics(x: np.ndarray, xd: np.ndarray, u: np.ndarray, pass_samples: int, *,
                 u_limits: tuple[float, float], max_step: float) -> list[PassMetrics]:
    """The metrics of each whole pass of the records x (true or measured position), xd,
    u (one run, sampled from the first pass's start)."""
    passes = x.size // pass_samples
    if passes < 1:
        raise ParameterError("records", x.size, f"at least one pass ({pass_samples} samples)")
    span = float(np.max(xd) - np.min(xd))
    e = (x - xd)[:passes * pass_samples].reshape(passes, pass_samples)
    mask = linear_mask(xd[:pass_samples])
    steps = np.abs(np.diff(u, prepend=u[0]))[:passes * pass_samples].reshape(passes, -1)
    u_p = u[:passes * pass_samples].reshape(passes, -1)
    at_range = (u_p <= u_limits[0]) | (u_p >= u_limits[1])
    out = []
    for p in range(passes):
        rmse = float(np.sqrt(np.mean(e[p] ** 2)))
        linear = float(np.sqrt(np.mean(e[p, mask] ** 2)))
        out.append(PassMetrics(p + 1, rmse, linear, float(np.max(np.abs(e[p]))),
                               100.0 * rmse / span, 100.0 * linear / span,
                               int(at_range[p].sum()),
                               int(((steps[p] >= max_step * (1 - 1e-9)) & ~at_range[p]).sum())))
    return out


@dataclass(frozen=True)
class LearningRun:
    """An offline learning run: the batch record, the metrics of each pass, the
    learning's status and its learned pass (what a file keeps)."""

    record: object
    passes: list
    status: dict
    learned: np.ndarray


def learn_offline(law, stage, reference, design, *, passes: int, period: float,
                  learned: np.ndarray | None = None, hysteresis=None,
                  **options) -> LearningRun:
    """``passes`` passes of the periodic ``reference`` (TriangleReference-like: its
    ``frequency_hz`` sets the pass) with ``law`` on ``stage`` and the learning of
    ``design`` (:class:`~.design.LearningDesign`; None: the law alone), from rest at the
    reference's start; ``learned``: a learned pass to start from (a file's);
    ``hysteresis``: a fitted part whose inverse the loop adds (None: none).
    ``options``: the kernel's (growth, max_saturated, floor, …)."""
    from ..batch import simulate_batch
    from ..kernels.hysteresis import HysteresisFeedforward
    n = int(round(1.0 / (reference.frequency_hz * period)))
    tables = LearningTables([None if design is None else design.parameter_column(
        n, reference_pass(reference, n, period), **options)])
    if learned is not None:
        tables.load(learned)
    x0 = reference.sample(0.0).position
    record = simulate_batch([law], reference, [stage], period=period,
                            duration=(passes * n - 1) * period, x0=x0, learning=tables,
                            hysteresis=HysteresisFeedforward([hysteresis]))
    metrics = pass_metrics(record.x[0], record.xd[0], record.u[0], n,
                           u_limits=(law.u_min, law.u_max), max_step=law.max_step)
    return LearningRun(record, metrics, tables.status(),
                       None if design is None else tables.learned_pass())


__all__ = ["LINEAR_TRIM", "LearningRun", "PassMetrics", "learn_offline", "linear_mask",
           "pass_metrics"]
