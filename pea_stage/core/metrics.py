"""Step-response and tracking metrics on sampled signals.

All functions take 1-D arrays of equal length: ``t`` in s (strictly increasing) and
signals in µm (or any one unit). Crossing instants are linearly interpolated
between samples.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .errors import ShapeError


def _signals(t, *signals) -> tuple[np.ndarray, ...]:
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ShapeError(f"t must be a 1-D array of at least 2 samples, found shape {t.shape}")
    out = [t]
    for signal in signals:
        signal = np.asarray(signal, dtype=float)
        if signal.shape != t.shape:
            raise ShapeError(f"expected a signal of shape {t.shape} like t, found {signal.shape}")
        out.append(signal)
    if not np.all(np.diff(t) > 0):
        raise ShapeError("t must be strictly increasing")
    return tuple(out)


def _crossing(t: np.ndarray, y: np.ndarray, level: float, start: int = 0) -> float:
    """First instant at or after index ``start`` at which y reaches ``level`` upward."""
    above = np.nonzero(y[start:] >= level)[0]
    if above.size == 0:
        return math.nan
    i = start + int(above[0])
    if i == 0 or y[i - 1] >= level:
        return float(t[i])
    fraction = (level - y[i - 1]) / (y[i] - y[i - 1])
    return float(t[i - 1] + fraction * (t[i] - t[i - 1]))


class StepMetrics(NamedTuple):
    """Rise time (s), settling time (s, from the step instant), overshoot (% of step)."""

    rise_time: float
    settling_time: float
    overshoot_pct: float
    final_error: float


def step_metrics(
    t,
    y,
    *,
    initial: float,
    final: float,
    t_step: float = 0.0,
    band: float = 0.02,
    rise_low: float = 0.1,
    rise_high: float = 0.9,
) -> StepMetrics:
    """Metrics of a step response y(t) from ``initial`` to ``final`` at ``t_step``.

    rise time: from the first crossing of rise_low to the first crossing of rise_high
    of the step (10–90 % by default); settling time: from t_step to the last instant
    |y − final| > band·|final − initial| (±2 % by default); overshoot: the largest
    excursion beyond ``final`` in % of the step; final error: y at the end − final.
    """
    t, y = _signals(t, y)
    amplitude = final - initial
    if amplitude == 0.0:
        raise ShapeError("step_metrics needs final != initial")
    if not 0.0 < band < 1.0:
        raise ShapeError(f"band must be in (0, 1), found {band}")
    start = int(np.searchsorted(t, t_step))
    normalised = (y - initial) / amplitude  # rises from 0 to 1
    t_low = _crossing(t, normalised, rise_low, start)
    t_high = _crossing(t, normalised, rise_high, start)
    rise = t_high - t_low
    outside = np.nonzero(np.abs(normalised[start:] - 1.0) > band)[0]
    if outside.size == 0:
        settling = 0.0
    else:
        i = start + int(outside[-1])
        if i == t.size - 1:
            settling = math.nan  # never settled within the record
        else:
            # interpolate the instant the error enters the band for the last time
            d0 = abs(normalised[i] - 1.0) - band
            d1 = abs(normalised[i + 1] - 1.0) - band
            fraction = d0 / (d0 - d1) if d0 != d1 else 1.0
            settling = float(t[i] + fraction * (t[i + 1] - t[i]) - t_step)
    overshoot = max(0.0, float(np.max(normalised[start:])) - 1.0) * 100.0
    return StepMetrics(rise, settling, overshoot, float(y[-1] - final))


class TrackingMetrics(NamedTuple):
    """Errors over [t_start, t_end]: absolute (µm) and in % of the reference p-p."""

    t_start: float
    t_end: float
    max_error: float
    rmse: float
    mae: float
    peak_to_peak: float

    @property
    def max_error_pct(self) -> float:
        return 100.0 * self.max_error / self.peak_to_peak

    @property
    def rmse_pct(self) -> float:
        return 100.0 * self.rmse / self.peak_to_peak

    @property
    def mae_pct(self) -> float:
        return 100.0 * self.mae / self.peak_to_peak


def tracking_metrics(
    t, y, reference, *, t_start: float = -math.inf, t_end: float = math.inf,
    peak_to_peak: float | None = None,
) -> TrackingMetrics:
    """Max |e|, RMSE and MAE of e = y − reference over t_start ≤ t ≤ t_end.

    ``peak_to_peak`` defaults to max − min of the reference over the whole record.
    """
    t, y, reference = _signals(t, y, reference)
    window = (t >= t_start) & (t <= t_end)
    if np.count_nonzero(window) < 1:
        raise ShapeError(f"no samples in the window [{t_start}, {t_end}] s")
    error = (y - reference)[window]
    if peak_to_peak is None:
        peak_to_peak = float(np.max(reference) - np.min(reference))
    if not peak_to_peak > 0.0:
        raise ShapeError("the reference must have a peak-to-peak > 0")
    return TrackingMetrics(
        float(t[window][0]),
        float(t[window][-1]),
        float(np.max(np.abs(error))),
        float(np.sqrt(np.mean(error**2))),
        float(np.mean(np.abs(error))),
        float(peak_to_peak),
    )
