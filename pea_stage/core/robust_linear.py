"""The robust NTSMC's loop linearised: one state-transition matrix of law and plant
together, sample to sample, and its spectral radius and least damping (the margins of
docs/robust_ntsmc.md §4). The plant is :class:`TruePlant`: the true model, a second
parallel mode, a whole-sample delay on the measurement, a scaled input gain. Units:
µm, µm/s, V, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .damping import spectral_radius
from .errors import ParameterError
from .estimators import discretise_zoh
from .model import StageModel
from .robust_ntsmc import RobustNtsmc

@dataclass(frozen=True)
class TruePlant:
    """The plant of a linear analysis: the true model, a second parallel mode
    (SPEC's realistic stage: a fraction of the static gain moved to a mode at
    ``second_mode_hz`` with damping ``second_mode_damping``), and a delay of whole
    samples on the measurement. ``input_gain`` scales b0 (the incremental gain of
    the drive: ≈ 0.6 right after a reversal of Bouc–Wen hysteresis)."""

    model: StageModel = StageModel()
    input_gain: float = 1.0
    delay_samples: int = 0
    second_mode_hz: float | None = None
    second_mode_damping: float = 0.02
    second_mode_fraction: float = 0.05


def _plant_matrices(plant: TruePlant, period: float):
    m = plant.model
    b0 = m.b0 * plant.input_gain
    r = plant.second_mode_fraction if plant.second_mode_hz is not None else 0.0
    rows = [[0.0, 1.0], [-m.a0, -m.a1]]
    a = np.array(rows)
    b = np.array([0.0, (1.0 - r) * b0])
    c = np.array([1.0, 0.0])
    if plant.second_mode_hz is not None:
        w2 = 2.0 * math.pi * plant.second_mode_hz
        a2 = np.array([[0.0, 1.0], [-w2 * w2, -2.0 * plant.second_mode_damping * w2]])
        a = np.block([[a, np.zeros((2, 2))], [np.zeros((2, 2)), a2]])
        b = np.concatenate([b, [0.0, r * (b0 / m.a0) * w2 * w2]])
        c = np.array([1.0, 0.0, 1.0, 0.0])
    phi, gamma = discretise_zoh(a, b, period)
    n = phi.shape[0]
    for _ in range(plant.delay_samples):  # y_k = output_{k−d}: a chain of stores
        big = np.zeros((n + 1, n + 1))
        big[:n, :n] = phi
        big[n, :n] = c
        phi = big
        gamma = np.concatenate([gamma, [0.0]])
        c = np.zeros(n + 1)
        c[n] = 1.0
        n += 1
    return phi, gamma, c


def closed_loop_matrix(law: RobustNtsmc, plant: TruePlant = TruePlant(), *,
                       reaching_gain: float = 0.0, c1_scale: float = 1.0,
                       c2_scale: float = 1.0) -> np.ndarray:
    """The discrete closed loop of ``law`` linearised at the error scale, on ``plant``.

    Linearisation: sig^α1(e1) → c1_scale·e1·(gain at e_ref), likewise for e2 (the
    scales sweep the secant gains a nonlinear power takes at other errors); the
    implicit reaching step → Δu_r = −κ·s with κ = ``reaching_gain`` ∈ [0, 1] (its
    secant slope); no output limits. State: plant (with delay stores), observer
    estimate, u_{k−1}, u_r, e2_{k−1}, feedback_{k−1}; the matrix maps the state
    after sample k to the state after sample k+1 with the reference at 0. The loop
    is stable iff every eigenvalue lies inside the unit circle.
    """
    if not 0.0 <= reaching_gain <= 1.0:
        raise ParameterError("reaching_gain", reaching_gain, "κ in [0, 1]")
    if law.design.delay_samples:  # the predictor is not in this linearisation
        raise ParameterError("delay_samples", law.design.delay_samples, "0 for the analysis")
    if law.design.notch_hz:  # nor is the notch (pea_stage.core.margins identifies it)
        raise ParameterError("notch_hz", law.design.notch_hz, "0 for the analysis")
    if law.design.nyquist_zero and not law.quasi_static:  # its half sample: the predictor
        raise ParameterError("nyquist_zero", True, "false for the analysis of the dynamic "
                             "discretisation")
    if law.quasi_static:
        return _quasi_static_matrix(law, plant, c1_scale, c2_scale)
    design = law.design
    period = law.period
    wc = design.omega_c
    k1 = wc * wc * c1_scale          # linear c1
    k2 = 2.0 * design.damping * wc * c2_scale
    obs = law.observer
    po, go, lo = obs.phi, obs.gamma, obs.gain
    no = po.shape[0]
    pp, gp, cp = _plant_matrices(plant, period)
    npl = pp.shape[0]
    model = law.model
    b0 = law.b0
    half = 0.5 * period
    # indices of the closed-loop state
    ip = slice(0, npl)
    iz = slice(npl, npl + no)
    iu = npl + no
    ir = iu + 1
    ie = ir + 1
    ifb = ie + 1
    size = ifb + 1
    # one step, as linear maps of the previous state X (rows: new quantities)
    M = np.zeros((size, size))
    # plant: x_{k+1} = Pp x_k + Gp u_k   (u_k is stored at index iu of X)
    M[ip, ip] = pp
    M[ip, iu] = gp
    # observer prediction and correction with y_{k+1} = cp x_{k+1}
    # z_{k+1} = (I − L c)(Po z_k + Go u_k) + L cp (Pp x_k + Gp u_k)
    c0 = np.zeros(no)
    c0[0] = 1.0
    ilc = np.eye(no) - np.outer(lo, c0)
    Z = np.zeros((no, size))
    Z[:, iz] = ilc @ po
    Z[:, iu] = ilc @ go + lo * (cp @ gp)
    Z[:, ip] = np.outer(lo, cp @ pp)
    M[iz, :] = Z
    # e2 = v̂, feedback = −a with a = −k1 (x̂ + T v̂ + T²a/2) − k2 (v̂ + T a)  (implicit)
    E2 = Z[1, :]
    FB = (k1 * Z[0, :] + (k2 + k1 * period) * Z[1, :]) / _implicit_denominator(k1, k2, period)
    M[ie, :] = E2
    M[ifb, :] = FB
    # s = (e2 − e2_prev)/T + fb_prev ; u_r' = u_r − κ s
    S = (E2 - np.eye(size)[ie]) / period + np.eye(size)[ifb]
    UR = np.eye(size)[ir] - reaching_gain * S
    M[ir, :] = UR
    # u = (−fb + u_r + a0 (x̂ + T/2 v̂) + a1 v̂ − (f̂ + T/2 f̂')) / b0
    U = -FB + UR + model.a0 * (Z[0, :] + half * Z[1, :]) + model.a1 * Z[1, :] - Z[2, :]
    if no > 3:
        U = U - half * Z[3, :]
    M[iu, :] = U / b0
    return M


def _implicit_denominator(k1: float, k2: float, period: float) -> float:
    return 1.0 + k2 * period + 0.5 * k1 * period * period


def _quasi_static_matrix(law: RobustNtsmc, plant: TruePlant, c1_scale: float,
                         c2_scale: float) -> np.ndarray:
    """closed_loop_matrix for the quasi-static discretisation. State: plant,
    x_c, v_c, a_c, f̂, u_{k−1}, y_k (u_r is inert and left out). With the Nyquist zero
    f̂ integrates the averaged deviation (y_{k+1} + y_k)/2 − (x_c,k+1 + x_c,k)/2: the
    measurement averaged, the command delayed by the same half sample."""
    design, period, model = law.design, law.period, law.model
    wc = design.omega_c
    k1 = wc * wc * c1_scale
    k2 = 2.0 * design.damping * wc * c2_scale
    pp, gp, cp = _plant_matrices(plant, period)
    npl = pp.shape[0]
    ix, iv, ia, i_f, iu, iy = range(npl, npl + 6)
    size = npl + 6
    eye = np.eye(size)
    M = np.zeros((size, size))
    M[:npl, :npl] = pp
    M[:npl, iu] = gp
    XC = eye[ix] + period * eye[iv] + 0.5 * period * period * eye[ia]
    VC = eye[iv] + period * eye[ia]
    Y = np.zeros(size)
    Y[:npl] = cp @ pp
    Y[iu] = cp @ gp
    deviation = Y - XC
    if design.nyquist_zero:
        deviation = 0.5 * (deviation + eye[iy] - eye[ix])
    F = eye[i_f] + law.disturbance_gain * model.a0 * deviation
    A = -(k1 * XC + (k2 + k1 * period) * VC) / _implicit_denominator(k1, k2, period)
    half = 0.5 * period
    XM = XC + half * VC + 0.25 * half * period * A
    VM = VC + half * A
    M[ix], M[iv], M[ia], M[i_f], M[iy] = XC, VC, A, F, Y
    M[iu] = (model.a0 * XM + model.a1 * VM + A - F) / law.b0
    return M


def least_damping(matrix: np.ndarray, period: float) -> tuple[float, float]:
    """(ζ, frequency Hz) of the least damped closed-loop pole (z = exp(sT)),
    ignoring real poles; ζ < 0 means unstable."""
    best = (math.inf, 0.0)
    for z in np.linalg.eigvals(matrix):
        if abs(z.imag) < 1e-9 or abs(z) == 0.0:
            continue
        s = np.log(z) / period
        wn = abs(s)
        zeta = -s.real / wn
        if zeta < best[0]:
            best = (float(zeta), float(abs(s.imag) / (2.0 * math.pi)))
    return best


__all__ = ["TruePlant", "closed_loop_matrix", "least_damping", "spectral_radius"]
