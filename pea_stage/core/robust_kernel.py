"""The robust NTSMC (both discretisations) as one compiled step function on a parameter column and
a state column: the single source of the law that the single-run object
(:class:`~pea_stage.core.robust_ntsmc.RobustNtsmc`), the batch loop and the fast
loop all call (numba's register_jitable: plain Python when called from Python,
compiled inside a compiled caller; :func:`robust_step` is the compiled entry point
for one run). Units: µm, µm/s, µm/s², V, s.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import compiled, kernel, numba

ROBUST_FIELDS = ("c1", "c2", "alpha1", "alpha2", "k1", "k2", "beta1", "beta2", "eta2",
                 "reaching", "b0", "a0", "a1", "u_min", "u_max", "max_step", "quasi_static",
                 "disturbance_gain")
"""The parameter rows: the NTSMC gains, the reaching switch, the assumed input gain
b0·b0_scale, the law's model a0, a1, the output limits (V), the slew per period, the
discretisation (1: quasi-static) and the quasi-static observer's gain ω_o·T."""
ROBUST_STATE_ROWS = ("u_held", "u_r", "s", "e2", "feedback", "acceleration", "last",
                     "saturated")
"""The state rows: the observer's held input, u_r, the sliding variable, e2, the
feedback and xd'' of the last sample, the last output (V), saturated (1/0)."""
(C1, C2, ALPHA1, ALPHA2, K1, K2, BETA1, BETA2, ETA2, REACHING, B0, A0, A1, U_MIN, U_MAX,
 MAX_STEP, QUASI_STATIC, DISTURBANCE_GAIN) = range(len(ROBUST_FIELDS))
U_HELD, U_R, S_ROBUST, E2, FEEDBACK, ACCELERATION, LAST, SATURATED = range(
    len(ROBUST_STATE_ROWS))


@kernel
def implicit_feedback(e1, e2, t, c1, a1, c2, a2):
    """The error feedback a = −c1 sig^α1(e1⁺) − c2 sig^α2(e2⁺) at the errors one
    period later under the held a (e1⁺ = e1 + t e2 + t² a/2, e2⁺ = e2 + t a): the
    unique root, by safeguarded Newton iterations to machine precision
    (:func:`pea_stage.core.robust_ntsmc.implicit_feedback` says why)."""
    q1 = 0.5 * t * t
    p1 = e1 + t * e2
    m1, m2 = abs(p1), abs(e2)
    f1 = c1 * m1 ** a1 if m1 else 0.0
    f2 = c2 * m2 ** a2 if m2 else 0.0
    explicit = -(math.copysign(f1, p1) + math.copysign(f2, e2))
    if explicit == 0.0:
        return 0.0
    lo, hi = (explicit, 0.0) if explicit < 0.0 else (0.0, explicit)
    k1 = f1 / m1 if m1 else 0.0
    k2 = f2 / m2 if m2 else 0.0
    a = explicit / (1.0 + k2 * t + k1 * q1)
    for _ in range(60):
        r1, r2 = p1 + q1 * a, e2 + t * a
        n1, n2 = abs(r1), abs(r2)
        s1 = c1 * n1 ** a1 if n1 else 0.0
        s2 = c2 * n2 ** a2 if n2 else 0.0
        value = a + math.copysign(s1, r1) + math.copysign(s2, r2)
        if value > 0.0:
            hi = a
        elif value < 0.0:
            lo = a
        else:
            return a
        slope = 1.0 + (a1 * s1 / n1 * q1 if n1 else 0.0) + (a2 * s2 / n2 * t if n2 else 0.0)
        candidate = a - value / slope
        if not lo < candidate < hi:
            candidate = 0.5 * (lo + hi)
        if abs(candidate - a) <= 1e-14 * abs(a) or hi - lo <= 1e-15 * abs(a):
            return candidate
        a = candidate
    return a


@kernel
def implicit_reaching_step(s, t, k1, b1, k2, b2, eta):
    """The z of z + t(k1|z|^b1 + k2|z|^b2 + eta)·sgn z ∋ s: backward Euler of the
    reaching law (:func:`pea_stage.core.robust_ntsmc.implicit_reaching_step`)."""
    a = abs(s)
    if a <= t * eta:
        return 0.0
    target = a - t * eta
    lo, hi = 0.0, target
    m = target / (1.0 + t * (k1 + k2))
    for _ in range(100):
        if m <= 0.0 or not lo <= m <= hi:
            m = 0.5 * (lo + hi)
        p1, p2 = m ** b1, m ** b2
        phi = m + t * (k1 * p1 + k2 * p2) - target
        if phi > 0.0:
            hi = m
        else:
            lo = m
        dphi = 1.0 + t * (k1 * b1 * p1 + k2 * b2 * p2) / m
        step = phi / dphi
        m_new = m - step
        if abs(step) <= 1e-14 * max(m, 1e-300) or hi - lo <= 1e-14 * hi:
            m = min(max(m_new, lo), hi)
            break
        m = m_new
    return math.copysign(m, s)


@kernel
def observer_step(i, y, u, first, phi, gamma, gain, z):
    """One sample of a 4-state current estimator (the ESO, zero-padded for 3 states) for
    run i: predict with the held input u, correct with the measured y; the first sample
    sets x̂ = y and the rest 0."""
    if first:
        z[0, i], z[1, i], z[2, i], z[3, i] = y, 0.0, 0.0, 0.0
        return
    z0, z1, z2, z3 = z[0, i], z[1, i], z[2, i], z[3, i]
    p0 = phi[0, 0, i] * z0 + phi[0, 1, i] * z1 + phi[0, 2, i] * z2 + phi[0, 3, i] * z3 \
        + gamma[0, i] * u
    innovation = y - p0
    for r in range(1, 4):
        z[r, i] = (phi[r, 0, i] * z0 + phi[r, 1, i] * z1 + phi[r, 2, i] * z2
                   + phi[r, 3, i] * z3 + gamma[r, i] * u) + gain[r, i] * innovation
    z[0, i] = p0 + gain[0, i] * innovation


@kernel
def robust_update(i, y, position, velocity, acceleration, t, first, P, phi, gamma, gain, S, z):
    """One sample of the robust NTSMC for run (column) i: u (V).

    P: the parameters (rows ROBUST_FIELDS); phi (4, 4, N), gamma, gain (4, N): the
    observer, zero-padded for one extended state; S: the state (rows
    ROBUST_STATE_ROWS); z (4, N): x̂, x̂', f̂, f̂' (quasi-static: x_c, v_c, a_c, f̂);
    ``first``: no sample since reset."""
    if P[QUASI_STATIC, i] != 0.0:
        return _quasi_static_update(i, y, position, velocity, acceleration, t, first, P, S, z)
    observer_step(i, y, S[U_HELD, i], first, phi, gamma, gain, z)
    xh, vh, fh, dfh = z[0, i], z[1, i], z[2, i], z[3, i]
    e1 = xh - position
    e2 = vh - velocity
    feedback = -implicit_feedback(e1, e2, t, P[C1, i], P[ALPHA1, i], P[C2, i], P[ALPHA2, i])
    if first:
        s = 0.0
        reference_acceleration = acceleration
    else:
        s = (e2 - S[E2, i]) / t + S[FEEDBACK, i]
        reference_acceleration = 1.5 * acceleration - 0.5 * S[ACCELERATION, i]
    S[S_ROBUST, i] = s
    u_r = S[U_R, i]
    if P[REACHING, i] != 0.0:
        u_r = u_r + (implicit_reaching_step(s, t, P[K1, i], P[BETA1, i], P[K2, i], P[BETA2, i],
                                            P[ETA2, i]) - s)
    S[E2, i], S[FEEDBACK, i], S[ACCELERATION, i] = e2, feedback, acceleration
    half = 0.5 * t
    commanded = reference_acceleration - feedback + u_r
    u = (commanded + P[A0, i] * (xh + half * vh) + P[A1, i] * vh - (fh + half * dfh)) / P[B0, i]
    u = _limit(i, u, P, S)
    if S[SATURATED, i] == 0.0:
        S[U_R, i] = u_r
    S[U_HELD, i] = u
    return u


@kernel
def _limit(i, u, P, S):
    """The drive's limits: the slew from the last output, then the range; the output
    and S[SATURATED] (1 if either limit acted)."""
    last, step = S[LAST, i], P[MAX_STEP, i]
    saturated = True
    if u > last + step:
        u = last + step
    elif u < last - step:
        u = last - step
    else:
        saturated = False
    if u > P[U_MAX, i]:
        saturated, u = True, P[U_MAX, i]
    elif u < P[U_MIN, i]:
        saturated, u = True, P[U_MIN, i]
    S[SATURATED, i] = 1.0 if saturated else 0.0
    S[LAST, i] = u
    return u


@kernel
def _quasi_static_update(i, y, position, velocity, acceleration, t, first, P, S, z):
    """The quasi-static discretisation (RobustNtsmc's text): an NTSMC command (x_c, v_c)
    started at the measured position, the static inverse of the model along it at the
    middle of the hold, a one-state observer f̂ of the disturbance; s is y − x_c."""
    if first:
        x_c, v_c = y, 0.0
    else:
        x_c, v_c, a_c = z[0, i], z[1, i], z[2, i]
        x_c, v_c = x_c + t * v_c + 0.5 * t * t * a_c, v_c + t * a_c
    deviation = y - x_c
    S[S_ROBUST, i] = deviation
    disturbance = z[3, i] + P[DISTURBANCE_GAIN, i] * P[A0, i] * deviation
    feedback = -implicit_feedback(x_c - position, v_c - velocity, t, P[C1, i], P[ALPHA1, i],
                                  P[C2, i], P[ALPHA2, i])
    a_c = acceleration - feedback + S[U_R, i]
    z[0, i], z[1, i], z[2, i] = x_c, v_c, a_c
    half = 0.5 * t
    x_mid = x_c + half * v_c + 0.25 * half * t * a_c
    v_mid = v_c + half * a_c
    u = _limit(i, (P[A0, i] * x_mid + P[A1, i] * v_mid + a_c - disturbance) / P[B0, i], P, S)
    if S[SATURATED, i] == 0.0:  # anti-windup: hold the integral while saturated
        z[3, i] = disturbance
    if P[REACHING, i] != 0.0:  # the command's sliding variable is u_r: driven to 0
        S[U_R, i] = implicit_reaching_step(S[U_R, i], t, P[K1, i], P[BETA1, i], P[K2, i],
                                           P[BETA2, i], P[ETA2, i])
    return u


P_ROWS, S_ROWS = len(ROBUST_FIELDS), len(ROBUST_STATE_ROWS)
PARAMETER_SIZE = P_ROWS + 16 + 4 + 4  # P, φ (4 × 4), Γ, L
STATE_SIZE = S_ROWS + 4 + 1  # the state rows, z (4), the sample count


def parameter_column(law) -> np.ndarray:
    """The kernel's parameters of a RobustNtsmc as one flat array
    (PARAMETER_SIZE: P, then φ, Γ, L zero-padded to 4 states); :func:`columns` views it."""
    g = law.gains
    values = (g.c1, g.c2, g.alpha1, g.alpha2, g.k1, g.k2, g.beta1, g.beta2, g.eta2,
              1.0 if law.reaching else 0.0, law.b0, law.model.a0, law.model.a1, law.u_min,
              law.u_max, law.max_step, 1.0 if law.quasi_static else 0.0, law.disturbance_gain)
    out = np.zeros(PARAMETER_SIZE)
    out[:P_ROWS] = values
    phi, gamma, gain = _observer(out)
    order = law.observer.order
    phi[:order, :order, 0] = law.observer.phi
    gamma[:order, 0] = law.observer.gamma
    gain[:order, 0] = law.observer.gain
    return out


@kernel
def _observer(parameters):
    phi = parameters[P_ROWS:P_ROWS + 16].reshape(4, 4, 1)
    gamma = parameters[P_ROWS + 16:P_ROWS + 20].reshape(4, 1)
    gain = parameters[P_ROWS + 20:P_ROWS + 24].reshape(4, 1)
    return phi, gamma, gain


@kernel
def columns(parameters, state):
    """Views of the flat arrays as the kernel's tables of one run: (P, φ, Γ, L, S, z)."""
    phi, gamma, gain = _observer(parameters)
    return (parameters[:P_ROWS].reshape(P_ROWS, 1), phi, gamma, gain,
            state[:S_ROWS].reshape(S_ROWS, 1), state[S_ROWS:S_ROWS + 4].reshape(4, 1))


def _step(y, position, velocity, acceleration, t, parameters, state):
    P, phi, gamma, gain, S, z = columns(parameters, state)
    u = robust_update(0, y, position, velocity, acceleration, t, state[STATE_SIZE - 1] == 0.0,
                      P, phi, gamma, gain, S, z)
    state[STATE_SIZE - 1] += 1.0
    return u


robust_step = compiled(_step) if numba is not None else _step
"""One sample of a single run: (y, xd, xd', xd'', T, parameters, state) -> u (V), on the
flat arrays of :func:`parameter_column` and a zeroed STATE_SIZE state (updated in place;
its last word counts the samples since reset)."""

__all__ = ["observer_step", "PARAMETER_SIZE", "ROBUST_FIELDS", "ROBUST_STATE_ROWS", "STATE_SIZE", "S_ROBUST",
           "columns", "implicit_feedback", "implicit_reaching_step", "parameter_column",
           "robust_step", "robust_update"]
