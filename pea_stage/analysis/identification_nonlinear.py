"""Identification of the large-signal parts of a stage: creep and Bouc–Wen hysteresis
(pure numpy, no ROS). The linear small-signal part is :mod:`.identification`.

Model (that of :mod:`pea_stage.core.stage.plant`): the static position is
x = K·(W + Σ z_i), W = d·u − h, h' = A·d·u' − β|u'|h − γ u'|h|, and creep modes
z_i' = (w·W − z_i)/τ_i with τ_i log-spaced one per decade from 0.03 to 3000 s and
equal weights w (the preset's ``per_decade``).

* Creep (:func:`fit_creep_step`): after a voltage step W is constant, so
  y(t) = P + Q·S(t) with S(t) = Σ_i (1 − e^{−t/τ_i}): linear least squares for P, Q,
  and w = Q/P. Fitted from ``t_start`` (the first mode has rung down) to the end.
* Hysteresis (:func:`fit_bouc_wen`): h/d = g does not depend on d, so for each (A, β)
  on a grid (β = γ, the symmetric choice of the presets) g is simulated along the
  whole commanded path, and y − creep(y) ≈ K·d·(u − g) + c is solved linearly for
  K·d and c on the loop's samples; the best grid point is refined on a finer grid.
  Only the product K·d shapes the loop; the caller splits it (the chord gain K of
  the 0–100 µm loop the fitted model makes gives b0 = K·a0, as in the presets).
  The creep correction uses the measured y as the creep modes' input (first order
  in w).
Units: µm, V, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.stage import Creep

CREEP_STRUCTURE = Creep()  # time constants 0.03 … 3000 s, one per decade


@dataclass(frozen=True)
class CreepStepFit:
    """per_decade: the modes' weight w; position_um: P (the step's response without
    creep); rms_um: RMS residual of the fit."""

    per_decade: float
    position_um: float
    rms_um: float


def creep_shape(t: np.ndarray, structure: Creep = CREEP_STRUCTURE) -> np.ndarray:
    """S(t) = Σ_i (1 − e^{−t/τ_i}) for a step at t = 0."""
    t = np.asarray(t, float)[:, None]
    return np.sum(-np.expm1(-t / np.asarray(structure.time_constants)[None, :]), axis=1)


def fit_creep_step(t: np.ndarray, y: np.ndarray, y_before: float, t_start: float = 0.06,
                   structure: Creep = CREEP_STRUCTURE) -> CreepStepFit:
    """Creep weight from the response ``y`` at times ``t`` after a step at t = 0 from a
    rest position ``y_before``."""
    t, y = np.asarray(t, float), np.asarray(y, float) - y_before
    keep = t >= t_start
    design = np.stack([np.ones(int(keep.sum())), creep_shape(t[keep], structure)], axis=1)
    (p, q), *_ = np.linalg.lstsq(design, y[keep], rcond=None)
    residual = y[keep] - design @ np.array([p, q])
    return CreepStepFit(float(q / p), float(p), float(np.sqrt(np.mean(residual**2))))


def creep_of(y: np.ndarray, rate_hz: float, per_decade: float,
             structure: Creep = CREEP_STRUCTURE) -> np.ndarray:
    """Σ z_i driven by ``y`` from rest (exact first-order filters, input held per sample)."""
    taus = np.asarray(structure.time_constants)
    keep = np.exp(-1.0 / (rate_hz * taus))
    z = np.zeros_like(taus)
    out = np.empty(len(y))
    gain = per_decade * (1.0 - keep)
    for k, value in enumerate(np.asarray(y, float).tolist()):
        out[k] = z.sum()
        z = keep * z + gain * value
    return out


def bouc_wen_paths(u: np.ndarray, A: np.ndarray, beta: np.ndarray, gamma: np.ndarray,
                   max_step: float = 0.02) -> np.ndarray:
    """g = h/d along the path ``u`` (from g = 0) for every (A, β, γ) at once:
    rows of the result are samples, columns parameter sets. Increments above
    ``max_step`` V are split (first-order steps of the rate-independent law)."""
    g = np.zeros(len(A))
    out = np.empty((len(u), len(A)))
    previous = float(u[0])
    for k, value in enumerate(np.asarray(u, float).tolist()):
        du = value - previous
        previous = value
        if du != 0.0:
            pieces = max(1, int(math.ceil(abs(du) / max_step)))
            step = du / pieces
            for _ in range(pieces):
                g = g + A * step - beta * abs(step) * g - gamma * step * np.abs(g)
        out[k] = g
    return out


@dataclass(frozen=True)
class BoucWenFit:
    """Bouc–Wen parameters (β = γ assumed), the drive's gain K·d (µm/V), the offset c
    (µm) and the RMS residual (µm) over the fitted samples."""

    A: float
    beta: float
    gamma: float
    drive_gain: float
    rms_um: float
    offset_um: float


def _grid_costs(u: np.ndarray, target: np.ndarray, fit_rows: np.ndarray, A: np.ndarray,
                beta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Residual RMS and the linear coefficients (K·d, c) of every grid point."""
    g = bouc_wen_paths(u, A, beta, beta)[fit_rows]
    drive = u[fit_rows][:, None] - g
    y = target[fit_rows][:, None]
    mean_d, mean_y = drive.mean(axis=0), y.mean(axis=0)
    slope = np.sum((drive - mean_d) * (y - mean_y), axis=0) / np.sum((drive - mean_d) ** 2,
                                                                      axis=0)
    offset = mean_y - slope * mean_d
    rms = np.sqrt(np.mean((y - (slope * drive + offset)) ** 2, axis=0))
    return rms, np.stack([slope, offset], axis=1)


def fit_bouc_wen(u: np.ndarray, y: np.ndarray, fit_rows: np.ndarray, *, rate_hz: float,
                 creep_per_decade: float | None = None,
                 decimate: int = 10) -> BoucWenFit:
    """Bouc–Wen fit of the whole run ``u``/``y`` (from rest), scored on ``fit_rows``
    (indexes of the loop's samples). ``decimate``: keep every n-th sample of the path
    where the voltage moves slowly (the multisine's reversals are kept)."""
    u, y = np.asarray(u, float), np.asarray(y, float)
    target = y - creep_of(y, rate_hz, creep_per_decade) if creep_per_decade else y
    keep = _path_samples(u, fit_rows, decimate)
    index = np.searchsorted(keep, fit_rows[np.isin(fit_rows, keep)])
    u_path, target_path = u[keep], target[keep]
    a_grid = np.linspace(0.05, 0.95, 13)
    b_grid = np.geomspace(2e-3, 0.5, 13)
    best = None
    for _ in range(3):
        A, beta = (m.ravel() for m in np.meshgrid(a_grid, b_grid))
        rms, coefficients = _grid_costs(u_path, target_path, index, A, beta)
        i = int(np.argmin(rms))
        best = (A[i], beta[i], rms[i], coefficients[i])
        a_step, b_ratio = a_grid[1] - a_grid[0], b_grid[1] / b_grid[0]
        a_grid = np.linspace(max(1e-3, best[0] - a_step), best[0] + a_step, 9)
        b_grid = np.geomspace(best[1] / b_ratio, best[1] * b_ratio, 9)
    A_best, beta_best, rms_best, (slope, offset) = best
    return BoucWenFit(float(A_best), float(beta_best), float(beta_best), float(slope),
                      float(rms_best), float(offset))


def _path_samples(u: np.ndarray, fit_rows: np.ndarray, decimate: int) -> np.ndarray:
    """Indexes of the samples the path keeps: every turning point of u, every
    ``decimate``-th sample and every fitted row (a rate-independent law only needs the
    turning points; the others are where the fit looks)."""
    du = np.diff(u)
    turning = np.nonzero(np.sign(du[1:]) * np.sign(du[:-1]) < 0)[0] + 1
    regular = np.arange(0, len(u), decimate)
    return np.unique(np.concatenate([[0, len(u) - 1], turning, regular, fit_rows]))


def predict_bouc_wen(u: np.ndarray, rows: np.ndarray, fit: BoucWenFit,
                     decimate: int = 10) -> np.ndarray:
    """The fitted K·d·(u − g) + c at ``rows`` of the run ``u`` (no creep)."""
    u = np.asarray(u, float)
    keep = _path_samples(u, rows, decimate)
    g = bouc_wen_paths(u[keep], np.array([fit.A]), np.array([fit.beta]),
                       np.array([fit.gamma]))[:, 0]
    index = np.searchsorted(keep, rows)
    return fit.drive_gain * (u[rows] - g[index]) + fit.offset_um


def fit_static_line(u: np.ndarray, y: np.ndarray, rows: np.ndarray, *, rate_hz: float,
                    creep_per_decade: float | None = None) -> tuple[float, float]:
    """(gain µm/V, offset µm) of y − creep(y) ≈ gain·u + offset on ``rows`` (no hysteresis)."""
    y = np.asarray(y, float)
    target = y - creep_of(y, rate_hz, creep_per_decade) if creep_per_decade else y
    gain, offset = np.polyfit(np.asarray(u, float)[rows], target[rows], 1)
    return float(gain), float(offset)
