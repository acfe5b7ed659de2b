"""Metrics of a recorded run, in the published style, plus control-signal measures.

The experiment is recognised from the reference: a reference that is piecewise
constant (xd' = 0 everywhere, jumps between levels) is a step experiment, one row
per jump; anything else is a tracking run (max error, RMSE, MAE over a window).
"""

from __future__ import annotations

import math

import numpy as np

from ..core.experiments import complex_metrics
from ..core.metrics import step_metrics
from ..core.simulate import Run
from .learning_passes import pass_rows
from .run import RecordedRun
from .steady import tracking_windows

CHATTER_CUTOFF_HZ = 100.0  # content of u above this is counted as chattering


def step_segments(run: RecordedRun, *, tolerance: float = 1e-9) -> list[tuple[int, int]]:
    """Index ranges [start, stop) of constant reference after each jump (and from t = 0
    when the reference starts away from the initial position)."""
    if np.any(np.abs(run.xd_dot) > tolerance):
        return []
    jumps = np.nonzero(np.abs(np.diff(run.xd)) > tolerance)[0] + 1
    starts = [0] + jumps.tolist()
    stops = jumps.tolist() + [run.t.size]
    return [(a, b) for a, b in zip(starts, stops) if b - a > 1]


def step_rows(run: RecordedRun) -> list[dict]:
    rows = []
    for start, stop in step_segments(run):
        final = float(run.xd[start])
        initial = float(run.x[start]) if start == 0 else float(run.xd[start - 1])
        if abs(final - initial) < 1e-6:
            continue
        m = step_metrics(run.t[start:stop], run.x[start:stop], initial=initial, final=final,
                         t_step=float(run.t[start]))
        rows.append({"t_step_s": float(run.t[start]), "initial_um": initial, "step_um": final - initial,
                     "rise_s": m.rise_time, "settling_s": m.settling_time,
                     "overshoot_pct": m.overshoot_pct, "final_error_um": m.final_error})
    return rows


def tracking_summary(run: RecordedRun) -> dict:
    as_run = Run(run.t, run.x, run.v, run.u, run.xd, run.xd_dot,
                 run.s if run.s is not None else np.zeros_like(run.t))
    result = complex_metrics(as_run)
    out = {}
    for name in result._fields:
        m = getattr(result, name)
        out[name] = {"t_start_s": m.t_start, "t_end_s": m.t_end, "max_error_um": m.max_error,
                     "max_error_pct": m.max_error_pct, "rmse_um": m.rmse, "rmse_pct": m.rmse_pct,
                     "mae_um": m.mae, "mae_pct": m.mae_pct, "peak_to_peak_um": m.peak_to_peak}
    return out


def control_summary(run: RecordedRun, *, cutoff_hz: float = CHATTER_CUTOFF_HZ) -> dict:
    """Effort and chattering of u: RMS, peak, total variation, content above cutoff."""
    u = run.u
    duration = float(run.t[-1] - run.t[0]) if run.t.size > 1 else 0.0
    period = duration / (run.t.size - 1) if run.t.size > 1 else math.nan
    total_variation = float(np.sum(np.abs(np.diff(u))))
    spectrum = np.fft.rfft(u - np.mean(u))
    freqs = np.fft.rfftfreq(u.size, d=period) if run.t.size > 1 else np.zeros(1)
    power = np.abs(spectrum) ** 2
    high = power[freqs > cutoff_hz].sum()
    total = power[1:].sum()
    # Parseval: RMS of the part of u above the cutoff
    high_rms = math.sqrt(2.0 * high) / u.size if u.size else math.nan
    return {
        "u_rms_V": float(np.sqrt(np.mean(u**2))),
        "u_peak_V": float(np.max(np.abs(u))),
        "u_total_variation_V": total_variation,
        "u_total_variation_per_s_V": total_variation / duration if duration else math.nan,
        "chatter_cutoff_Hz": cutoff_hz,
        "u_rms_above_cutoff_V": high_rms,
        "u_energy_fraction_above_cutoff": float(high / total) if total > 0 else 0.0,
        "effort_integral_V2s": float(np.sum(u[:-1] ** 2 * np.diff(run.t))) if u.size > 1 else 0.0,
    }


def report(run: RecordedRun, *, steady_from_s: float | None = None,
           noise_rms_nm: float | None = None) -> dict:
    """Everything the metrics tool prints for one run. A tracking run's ``windows``: the
    steady-state (from ``steady_from_s``, default :func:`~.steady.default_steady_from`)
    and whole-run figures of the true position where the bag has it (the simulated
    stage's), else of the measured one; ``noise_rms_nm``: the sensor's noise (the
    stage's), for the figures in its multiples."""
    rows = step_rows(run)
    out = {
        "source": run.source,
        "experiment": run.experiment,
        "samples": int(run.t.size),
        "duration_s": float(run.t[-1] - run.t[0]) if run.t.size else 0.0,
        "kind": "step" if rows else "tracking",
        "complete": run.completeness.complete if run.completeness else True,
        "control": control_summary(run),
        "timing": run.timing,
    }
    if run.completeness is not None:
        out["completeness"] = run.completeness.as_dict()
    if rows:
        out["steps"] = rows
    else:
        out["tracking"] = tracking_summary(run)
        true = run.x_true is not None
        out["windows"] = tracking_windows(
            run.t, run.x_true if true else run.x, run.xd, kind="tracking",
            experiment=(run.experiment or {}).get("experiment"),
            position="true" if true else "measured", steady_from_s=steady_from_s,
            noise_rms_nm=noise_rms_nm)
    passes = pass_rows(run)
    if passes:
        out["learning_passes"] = passes
    return out
