"""The robust NTSMC (both discretisations) as one compiled step function on a parameter
column and a state column (:mod:`.layout`): the single source of the law that the
single-run object (:class:`~pea_stage.core.robust_ntsmc.RobustNtsmc`, through
:func:`.law.law_step`), the batch loop and the fast loop all call (numba's
register_jitable: plain Python when called from Python, compiled inside a compiled
caller). Units: µm, µm/s, µm/s², V, s.
"""

from __future__ import annotations

import math

import numpy as np

from ..estimators import discretise_zoh
from ..gain_adaptation import GAIN_STATE_ROWS, THETA, adaptation_rows, adapt_input_gain
from ..jit import kernel
from .layout import parameter_column as _column
from .observer import observer_step
from .safety import limit

ROBUST_FIELDS = ("c1", "c2", "alpha1", "alpha2", "k1", "k2", "beta1", "beta2", "eta2",
                 "reaching", "b0", "a0", "a1", "u_min", "u_max", "max_step", "quasi_static",
                 "disturbance_gain", "delay_samples", "adaptation_rate", "adaptation_band",
                 "adaptation_high_pass", "adaptation_floor")
"""The parameter rows: the NTSMC gains, the reaching switch, the assumed input gain
b0·b0_scale, the law's model a0, a1, the output limits (V), the slew per period, the
discretisation (1: quasi-static), the quasi-static observer's gain ω_o·T, the known
loop delay d (samples, 0: none; with the Nyquist zero its half sample added) and the
input-gain adaptation (:func:`~pea_stage.core.gain_adaptation.adaptation_rows`: its rate
T/τ, 0: off; its band's low-pass and high-pass; its floor). After them, PREDICTOR_ROWS
rows of the delay's predictor (:func:`predictor_rows`): Γa (4), φ(δ) (4 × 4), Γ(δ) (4);
then NOTCH_ROWS rows of the measurement's filter (:func:`notch_rows`): b0, b1, b2, a1, a2
(all 0: none)."""
MAX_DELAY_SAMPLES = 8.0
"""The largest known loop delay the law compensates (the input ring holds 9 samples)."""
RING = 9
ROBUST_STATE_ROWS = ("u_held", "u_r", "s", "e2", "feedback", "acceleration", "last",
                     "saturated") + tuple(f"past_{j + 1}" for j in range(RING)) + \
    ("notch_in_1", "notch_in_2", "notch_out_1", "notch_out_2") + GAIN_STATE_ROWS
"""The state rows: the observer's held input, u_r, the sliding variable, e2, the
feedback and xd'' of the last sample, the last output (V), saturated (1/0); the ring of
the last RING outputs (past_1 = u_{k−1} …; quasi-static, with a delay: of x_c); the
notch's last two inputs and outputs (µm); the input-gain adaptation's θ̂ (the input
gain is b0·b0_scale·(1 + θ̂)) and its filters (pea_stage.core.gain_adaptation)."""
(C1, C2, ALPHA1, ALPHA2, K1, K2, BETA1, BETA2, ETA2, REACHING, B0, A0, A1, U_MIN, U_MAX,
 MAX_STEP, QUASI_STATIC, DISTURBANCE_GAIN, DELAY, ADAPTATION_RATE, ADAPTATION_BAND,
 ADAPTATION_HIGH_PASS, ADAPTATION_FLOOR) = range(len(ROBUST_FIELDS))
GAMMA_A = len(ROBUST_FIELDS)
PHI_D, GAMMA_D = GAMMA_A + 4, GAMMA_A + 20
PREDICTOR_ROWS = 24
NOTCH = GAMMA_A + PREDICTOR_ROWS
NOTCH_ROWS = 5
U_HELD, U_R, S_ROBUST, E2, FEEDBACK, ACCELERATION, LAST, SATURATED, PAST = range(9)
NOTCH_STATE = PAST + RING
GAIN_STATE = NOTCH_STATE + 4
GAIN_ERROR = GAIN_STATE + THETA


@kernel
def notch_step(i, y, first, P, S):
    """The measurement through the notch (the biquad of :func:`notch_rows`, direct form
    I; its state starts at rest at the first y): the filtered y (µm). No notch: y."""
    b0 = P[NOTCH, i]
    if b0 == 0.0:
        return y
    if first:
        for j in range(4):
            S[NOTCH_STATE + j, i] = y
    x1, x2 = S[NOTCH_STATE, i], S[NOTCH_STATE + 1, i]
    y1, y2 = S[NOTCH_STATE + 2, i], S[NOTCH_STATE + 3, i]
    out = b0 * y + P[NOTCH + 1, i] * x1 + P[NOTCH + 2, i] * x2 \
        - P[NOTCH + 3, i] * y1 - P[NOTCH + 4, i] * y2
    S[NOTCH_STATE, i], S[NOTCH_STATE + 1, i] = y, x1
    S[NOTCH_STATE + 2, i], S[NOTCH_STATE + 3, i] = out, y1
    return out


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
def robust_update(i, y, position, velocity, acceleration, t, first, P, phi, gamma, gain, S, z,
                  ff=0.0):
    """One sample of the robust NTSMC for run (column) i: u (V). ``ff``: a feedforward
    (V) added inside the voltage rule (learned, :mod:`.learning`); the ESO is told the
    sum applied.

    P: the parameters (rows ROBUST_FIELDS); phi (4, 4, N), gamma, gain (4, N): the
    observer, zero-padded for one extended state; S: the state (rows
    ROBUST_STATE_ROWS); z (4, N): x̂, x̂', f̂, f̂' (quasi-static: x_c, v_c, a_c, f̂);
    ``first``: no sample since reset."""
    y = notch_step(i, y, first, P, S)
    if P[QUASI_STATIC, i] != 0.0:
        return _quasi_static_update(i, y, position, velocity, acceleration, t, first, P, S, z,
                                    ff)
    scale = gain_factor(i, P, S)
    if P[DELAY, i] == 0.0:
        observer_step(i, y, scale * S[U_HELD, i], first, phi, gamma, gain, z)
        xh, vh, fh, dfh = z[0, i], z[1, i], z[2, i], z[3, i]
    else:
        xh, vh, fh, dfh = _predicted_estimate(i, y, first, P, phi, gamma, gain, S, z, scale)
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
    u = (commanded + P[A0, i] * (xh + half * vh) + P[A1, i] * vh - (fh + half * dfh)) \
        / (scale * P[B0, i])
    u = _limit(i, u + ff, P, S)
    if S[SATURATED, i] == 0.0:
        S[U_R, i] = u_r
    S[U_HELD, i] = u
    if P[ADAPTATION_RATE, i] != 0.0:
        m = int(P[DELAY, i])  # the input over the observer's last period
        held = S[PAST + m, i]
        if P[DELAY, i] > m:
            held += (P[DELAY, i] - m) * (S[PAST + m + 1, i] - held)
        z[2, i] -= adapt_input_gain(
            i, first, S[SATURATED, i] != 0.0, P[ADAPTATION_RATE, i], P[ADAPTATION_BAND, i],
            P[ADAPTATION_HIGH_PASS, i], P[ADAPTATION_FLOOR, i], P[B0, i] * held, z[2, i],
            P[A0, i] * position + P[A1, i] * velocity + acceleration, S, GAIN_STATE)
    _remember(i, u, S)  # kept at every delay: a live change of it finds the past inputs
    return u


@kernel
def gain_factor(i, P, S):
    """The input gain run i assumes now over b0·b0_scale: 1 + θ̂ with the adaptation on;
    1 with it off, also when a live change turned it off (the fast loop keeps a law's
    state across one): the gain is then b0·b0_scale again."""
    return 1.0 + S[GAIN_ERROR, i] if P[ADAPTATION_RATE, i] != 0.0 else 1.0


@kernel
def _remember(i, value, S):
    """Push ``value`` into the ring: past_1 = value, past_j = the former past_(j−1)."""
    for j in range(RING - 1, 0, -1):
        S[PAST + j, i] = S[PAST + j - 1, i]
    S[PAST, i] = value


@kernel
def _predicted_estimate(i, y, first, P, phi, gamma, gain, S, z, scale):
    """The ESO across a known loop delay d = m + δ (0 <= δ < 1): y_k = x(t_k − dT);
    ``scale``: the adapted input gain's factor, applied to every stored input.

    z is the ESO's estimate at t_k − dT, corrected with y_k; over its last period the
    input was u_{k−m−2} for δT, then u_{k−m−1}: Γ = Γa + Γb, Γa = φ(1−δ)Γ(δ). It is then
    predicted to t_k through the ESO's own model with the stored inputs: a sub-sample
    step φ(δ), Γ(δ) with u_{k−m−1}, then m periods with u_{k−m} … u_{k−1}; returns
    (x̂, x̂', f̂, f̂') at t_k."""
    m = int(P[DELAY, i])
    fraction = P[DELAY, i] - m
    if first:
        z[0, i], z[1, i], z[2, i], z[3, i] = y, 0.0, 0.0, 0.0
    else:
        u_b = scale * S[PAST + m, i]
        u_a = scale * S[PAST + m + 1, i] if fraction > 0.0 else 0.0
        z0, z1, z2, z3 = z[0, i], z[1, i], z[2, i], z[3, i]
        p0 = _input_row(0, i, u_a, u_b, P, gamma) + _phi_row(phi, 0, i, z0, z1, z2, z3)
        p1 = _input_row(1, i, u_a, u_b, P, gamma) + _phi_row(phi, 1, i, z0, z1, z2, z3)
        p2 = _input_row(2, i, u_a, u_b, P, gamma) + _phi_row(phi, 2, i, z0, z1, z2, z3)
        p3 = _input_row(3, i, u_a, u_b, P, gamma) + _phi_row(phi, 3, i, z0, z1, z2, z3)
        innovation = y - p0
        z[0, i], z[1, i] = p0 + gain[0, i] * innovation, p1 + gain[1, i] * innovation
        z[2, i], z[3, i] = p2 + gain[2, i] * innovation, p3 + gain[3, i] * innovation
    w0, w1, w2, w3 = z[0, i], z[1, i], z[2, i], z[3, i]
    if fraction > 0.0:
        u = scale * S[PAST + m, i]
        w0, w1, w2, w3 = (
            _stored_row(P, PHI_D, i, w0, w1, w2, w3) + P[GAMMA_D, i] * u,
            _stored_row(P, PHI_D + 4, i, w0, w1, w2, w3) + P[GAMMA_D + 1, i] * u,
            _stored_row(P, PHI_D + 8, i, w0, w1, w2, w3) + P[GAMMA_D + 2, i] * u,
            _stored_row(P, PHI_D + 12, i, w0, w1, w2, w3) + P[GAMMA_D + 3, i] * u)
    for j in range(m - 1, -1, -1):
        u = scale * S[PAST + j, i]
        w0, w1, w2, w3 = (_phi_row(phi, 0, i, w0, w1, w2, w3) + gamma[0, i] * u,
                          _phi_row(phi, 1, i, w0, w1, w2, w3) + gamma[1, i] * u,
                          _phi_row(phi, 2, i, w0, w1, w2, w3) + gamma[2, i] * u,
                          _phi_row(phi, 3, i, w0, w1, w2, w3) + gamma[3, i] * u)
    return w0, w1, w2, w3


@kernel
def _phi_row(phi, r, i, w0, w1, w2, w3):
    return phi[r, 0, i] * w0 + phi[r, 1, i] * w1 + phi[r, 2, i] * w2 + phi[r, 3, i] * w3


@kernel
def _input_row(r, i, u_a, u_b, P, gamma):
    """Row r of the ESO's input over its last period: Γa u_a + (Γ − Γa) u_b."""
    return P[GAMMA_A + r, i] * u_a + (gamma[r, i] - P[GAMMA_A + r, i]) * u_b


@kernel
def _stored_row(P, row, i, w0, w1, w2, w3):
    return P[row, i] * w0 + P[row + 1, i] * w1 + P[row + 2, i] * w2 + P[row + 3, i] * w3


@kernel
def _limit(i, u, P, S):
    """The one voltage rule (:func:`.safety.limit`) with the law's limits; the output and
    S[SATURATED] (1 if a limit acted)."""
    u, saturated = limit(u, S[LAST, i], P[U_MIN, i], P[U_MAX, i], P[MAX_STEP, i])
    S[SATURATED, i] = 1.0 if saturated else 0.0
    S[LAST, i] = u
    return u


@kernel
def _delayed_command(i, x_c, first, P, S):
    """x_c at t_k − dT, interpolated linearly in the ring of past commands (the static
    model's Smith predictor: y_k is compared with the command it answers); pushes x_c."""
    if first:
        for j in range(RING):
            S[PAST + j, i] = x_c
    m = int(P[DELAY, i])
    fraction = P[DELAY, i] - m
    near = x_c if m == 0 else S[PAST + m - 1, i]
    value = near if fraction == 0.0 else (1.0 - fraction) * near + fraction * S[PAST + m, i]
    _remember(i, x_c, S)
    return value


@kernel
def _quasi_static_update(i, y, position, velocity, acceleration, t, first, P, S, z, ff):
    """The quasi-static discretisation (RobustNtsmc's text): an NTSMC command (x_c, v_c)
    started at the measured position, the static inverse of the model along it at the
    middle of the hold, a one-state observer f̂ of the disturbance; s is y − x_c."""
    if first:
        x_c, v_c = y, 0.0
    else:
        x_c, v_c, a_c = z[0, i], z[1, i], z[2, i]
        x_c, v_c = x_c + t * v_c + 0.5 * t * t * a_c, v_c + t * a_c
    deviation = y - (x_c if P[DELAY, i] == 0.0 else _delayed_command(i, x_c, first, P, S))
    S[S_ROBUST, i] = deviation
    disturbance = z[3, i] + P[DISTURBANCE_GAIN, i] * P[A0, i] * deviation
    feedback = -implicit_feedback(x_c - position, v_c - velocity, t, P[C1, i], P[ALPHA1, i],
                                  P[C2, i], P[ALPHA2, i])
    a_c = acceleration - feedback + S[U_R, i]
    z[0, i], z[1, i], z[2, i] = x_c, v_c, a_c
    half = 0.5 * t
    x_mid = x_c + half * v_c + 0.25 * half * t * a_c
    v_mid = v_c + half * a_c
    u = _limit(i, (P[A0, i] * x_mid + P[A1, i] * v_mid + a_c - disturbance) / P[B0, i] + ff,
               P, S)
    if S[SATURATED, i] == 0.0:  # anti-windup: hold the integral while saturated
        z[3, i] = disturbance
    if P[REACHING, i] != 0.0:  # the command's sliding variable is u_r: driven to 0
        S[U_R, i] = implicit_reaching_step(S[U_R, i], t, P[K1, i], P[BETA1, i], P[K2, i],
                                           P[BETA2, i], P[ETA2, i])
    return u


P_ROWS, S_ROWS = len(ROBUST_FIELDS) + PREDICTOR_ROWS + NOTCH_ROWS, len(ROBUST_STATE_ROWS)
"""The parameter rows (ROBUST_FIELDS, the predictor's, the notch's) and the state rows."""


def predictor_rows(law) -> np.ndarray:
    """The PREDICTOR_ROWS rows of a RobustNtsmc's delay predictor, for δ = d − ⌊d⌋ of
    its delay d (zeros unless δ > 0): Γa = φ(1 − δ)Γ(δ), φ(δ), Γ(δ) of the ESO's model
    (zero-padded to 4 states; φ(τ), Γ(τ): its ZOH step over τ periods)."""
    out = np.zeros(PREDICTOR_ROWS)
    delay = float(law.design.compensated_delay_samples)
    fraction = delay - math.floor(delay)
    if fraction == 0.0 or law.quasi_static:
        return out
    obs, n = law.observer, law.observer.order
    a = np.zeros((n, n))
    a[0, 1], a[1, 0], a[1, 1], a[1, 2] = 1.0, -obs.a0, -obs.a1, 1.0
    if n == 4:
        a[2, 3] = 1.0
    b = np.zeros(n)
    b[1] = obs.b0
    phi_d, gamma_d = discretise_zoh(a, b, fraction * law.period)
    phi_rest, _ = discretise_zoh(a, b, (1.0 - fraction) * law.period)
    padded = np.zeros((4, 4))
    padded[:n, :n] = phi_d
    out[:n] = phi_rest @ gamma_d
    out[4:20] = padded.ravel()
    out[20:20 + n] = gamma_d
    return out


def notch_rows(law) -> np.ndarray:
    """The NOTCH_ROWS rows of a RobustNtsmc's measurement notch (zeros: none): b0, b1,
    b2, a1, a2 of the bilinear map, prewarped at f_n, of

        N(s) = (s² + ω_n²) / (s² + 2ζ ω_n s + ω_n²),   ω_n = 2π·notch_hz, ζ = notch_damping

    (unit gain at 0 Hz and far above f_n, a zero on the unit circle at f_n, −3 dB at
    f_n·(√(1 + ζ²) ± ζ)); with the design's nyquist_zero instead the two-sample average
    b0 = b1 = 1/2."""
    out = np.zeros(NOTCH_ROWS)
    if law.design.nyquist_zero:  # (y_k + y_{k-1})/2: RobustDesign.nyquist_zero
        out[:2] = 0.5
        return out
    frequency = float(law.design.notch_hz)
    if frequency == 0.0:
        return out
    w = 2.0 * math.pi * frequency
    k = w / math.tan(0.5 * w * law.period)
    zeta = float(law.design.notch_damping)
    a0 = k * k + 2.0 * zeta * w * k + w * w
    out[:] = ((k * k + w * w) / a0, 2.0 * (w * w - k * k) / a0, (k * k + w * w) / a0,
              2.0 * (w * w - k * k) / a0, (k * k - 2.0 * zeta * w * k + w * w) / a0)
    return out


def parameter_column(law) -> np.ndarray:
    """The kernel's parameters of a RobustNtsmc as one flat column (:mod:`.layout`: the
    ROBUST_FIELDS rows, the predictor's and the notch's rows, then the ESO's φ, Γ, L)."""
    g = law.gains
    values = (g.c1, g.c2, g.alpha1, g.alpha2, g.k1, g.k2, g.beta1, g.beta2, g.eta2,
              1.0 if law.reaching else 0.0, law.b0, law.model.a0, law.model.a1, law.u_min,
              law.u_max, law.max_step, 1.0 if law.quasi_static else 0.0, law.disturbance_gain,
              float(law.design.compensated_delay_samples), *adaptation_rows(law))
    return _column(ROBUST_FIELDS, dict(zip(ROBUST_FIELDS, values, strict=True)),
                   extra=np.concatenate([predictor_rows(law), notch_rows(law)]),
                   observer=law.observer)


__all__ = ["MAX_DELAY_SAMPLES", "NOTCH_ROWS", "PREDICTOR_ROWS", "P_ROWS", "ROBUST_FIELDS",
           "ROBUST_STATE_ROWS", "S_ROBUST", "S_ROWS", "gain_factor", "implicit_feedback",
           "implicit_reaching_step", "notch_rows", "notch_step", "observer_step",
           "parameter_column", "predictor_rows", "robust_update"]
