"""The robust NTSMC against one baseline over the benchmark grid's rows
(:mod:`pea_stage.analysis.benchmark`): wins, losses and ties on one metric, the median
ratio, the cases lost. The report's comparison lines are made from these."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .benchmark import ROBUST_LAW


def index(rows) -> dict:
    """{(law, stage, reference, rate_hz): row}."""
    return {(r["law"], r["stage"], r["reference"], float(r["rate_hz"])): r for r in rows}


def _score(row, key):
    """The value to compare (lower is better): an unstable case is worse than any."""
    if row is None:
        return None
    if not row["stable"] or row[key] is None:
        return math.inf
    return float(row[key])


class Comparison(NamedTuple):
    """Robust vs one baseline on one metric over the cases both ran: wins, losses and
    ties (both unstable or equal), the median ratio robust/baseline over the cases
    where both are stable with a baseline value > 0, and the lost cases."""

    metric: str
    wins: int
    losses: int
    ties: int
    median_ratio: float | None
    lost: list  # (stage, reference, robust value, baseline value)


def compare(rows, baseline: str, rate_hz: float, metric: str, families) -> Comparison:
    rows_by = index(rows)
    wins = losses = ties = 0
    ratios, lost = [], []
    for (law, stage, reference, rate), row in sorted(rows_by.items()):
        if law != ROBUST_LAW or rate != float(rate_hz) or row["family"] not in families:
            continue
        other = rows_by.get((baseline, stage, reference, rate))
        if other is None:
            continue
        a, b = _score(row, metric), _score(other, metric)
        if a == b:
            ties += 1
        elif a < b:
            wins += 1
        else:
            losses += 1
            lost.append((stage, reference, row[metric] if row["stable"] else None,
                         other[metric] if other["stable"] else None))
        if math.isfinite(a) and math.isfinite(b) and b > 0:
            ratios.append(a / b)
    median = float(np.median(ratios)) if ratios else None
    return Comparison(metric, wins, losses, ties, median, lost)


__all__ = ["Comparison", "compare", "index"]
