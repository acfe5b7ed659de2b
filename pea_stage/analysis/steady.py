"""Tracking figures over stated windows: steady state (from a stated time on) and the
whole run, in nm and in % of the reference's peak-to-peak, and as a multiple of the
sensor's noise floor where the stage states one.

:func:`steady_rmse_pct` is the one formula of the steady-state RMSE that ``make run``
(scripts/bench_fastloop.py) prints and the run report's headline shows: the RMS of
x − xd over t ≥ ``window_start_s`` in % of ``peak_to_peak_um``. The default window
starts at the benchmark's periodic one (:data:`~pea_stage.analysis.benchmark.PERIODIC_WINDOW_S`,
0.5 s, also the fast loop's); a step run's at the second half of its record
(:data:`~pea_stage.analysis.benchmark.STEP_WINDOW_FRACTION`). The benchmark's complex
cases start at :data:`~pea_stage.analysis.benchmark.COMPLEX_WINDOW_S` (1 s): give it as
``steady_from_s`` to compare with those.
"""

from __future__ import annotations

import math

import numpy as np

from .benchmark import COMPLEX_WINDOW_S, PEAK_TO_PEAK_UM, PERIODIC_WINDOW_S, STEP_WINDOW_FRACTION

MIN_WINDOW_SAMPLES = 3
NM_PER_UM = 1e3

__all__ = ["COMPLEX_WINDOW_S", "PEAK_TO_PEAK_UM", "PERIODIC_WINDOW_S", "default_steady_from",
           "steady_rmse_pct", "tracking_windows", "window_metrics"]


def steady_rmse_pct(t, x, xd, *, window_start_s: float = PERIODIC_WINDOW_S,
                    peak_to_peak_um: float = PEAK_TO_PEAK_UM) -> float:
    """RMS of x − xd over t ≥ ``window_start_s`` (s), in % of ``peak_to_peak_um``: the
    figure ``make run`` prints (the complex signal's 38 µm p-p by default)."""
    t, x, xd = (np.asarray(a, dtype=float) for a in (t, x, xd))
    window = t >= window_start_s - 1e-12
    return float(100.0 * np.sqrt(np.mean((x[window] - xd[window]) ** 2)) / peak_to_peak_um)


def default_steady_from(kind: str, duration_s: float) -> tuple[float, str]:
    """(start s, why) of the steady-state window of a ``kind`` run ("step" or
    "tracking") that lasts ``duration_s``."""
    if kind == "step":
        return STEP_WINDOW_FRACTION * duration_s, \
            "the second half of the record (the benchmark's step window)"
    if duration_s >= PERIODIC_WINDOW_S + 0.1:
        return PERIODIC_WINDOW_S, (f"from {PERIODIC_WINDOW_S:g} s (the benchmark's periodic "
                                   "window, the one make run prints)")
    return 0.5 * duration_s, (f"the second half of the record (the run is shorter than "
                              f"{PERIODIC_WINDOW_S + 0.1:g} s)")


def _ratio(value: float, noise_rms_nm: float | None) -> float | None:
    if noise_rms_nm is None or not noise_rms_nm > 0 or not math.isfinite(value):
        return None
    return value * NM_PER_UM / noise_rms_nm


def window_metrics(t, x, xd, *, t_start: float, peak_to_peak_um: float,
                   noise_rms_nm: float | None = None) -> dict:
    """RMSE, MAE and max |e| over t ≥ ``t_start`` in nm and in % of ``peak_to_peak_um``,
    the RMSE also in multiples of the sensor's noise (None when it has none)."""
    t, x, xd = (np.asarray(a, dtype=float) for a in (t, x, xd))
    window = t >= t_start - 1e-12
    error = (x - xd)[window]
    if error.size < MIN_WINDOW_SAMPLES:
        raise ValueError(f"the window from {t_start:g} s holds {error.size} samples "
                         f"(the run ends at {t[-1]:g} s)")
    rmse = float(np.sqrt(np.mean(error ** 2)))
    mae = float(np.mean(np.abs(error)))
    peak = float(np.max(np.abs(error)))
    pct = lambda v: 100.0 * v / peak_to_peak_um  # noqa: E731
    return {"t_start_s": float(t[window][0]), "t_end_s": float(t[-1]),
            "samples": int(error.size), "peak_to_peak_um": float(peak_to_peak_um),
            "rmse_nm": rmse * NM_PER_UM, "rmse_pct": pct(rmse),
            "mae_nm": mae * NM_PER_UM, "mae_pct": pct(mae),
            "max_error_nm": peak * NM_PER_UM, "max_error_pct": pct(peak),
            "rmse_over_noise": _ratio(rmse, noise_rms_nm)}


def tracking_windows(t, x, xd, *, kind: str, experiment: str | None,
                     position: str, steady_from_s: float | None = None,
                     noise_rms_nm: float | None = None) -> dict:
    """The steady-state and whole-run figures of one run (x: the position they are of,
    ``position`` says which: "true" or "measured"), with their windows and why."""
    t = np.asarray(t, dtype=float)
    duration = float(t[-1] - t[0]) if t.size else 0.0
    if steady_from_s is None:
        steady_from_s, why = default_steady_from(kind, duration)
    else:
        why = "as asked (--steady-from)"
    reference = np.asarray(xd, dtype=float)
    if experiment in ("complex", "sine", "triangle"):
        peak_to_peak = PEAK_TO_PEAK_UM
        pp_from = f"the {experiment} signal's {PEAK_TO_PEAK_UM:g} µm"
    else:
        peak_to_peak = float(np.ptp(reference)) if reference.size else math.nan
        pp_from = f"the recorded reference's {peak_to_peak:.4g} µm"
    if not peak_to_peak > 0:
        peak_to_peak, pp_from = 1.0, "no reference swing: % of 1 µm"
    common = dict(peak_to_peak_um=peak_to_peak, noise_rms_nm=noise_rms_nm)
    return {"position": position, "peak_to_peak_from": pp_from, "noise_rms_nm": noise_rms_nm,
            "steady_from": why,
            "steady": window_metrics(t, x, xd, t_start=steady_from_s, **common),
            "whole": window_metrics(t, x, xd, t_start=float(t[0]), **common)}
