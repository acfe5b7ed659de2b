"""irc_pi, integral resonant control of the first mode with an outer PI and static
feedforward, as one compiled step on a parameter column and a state column
(:mod:`.layout`): the single source of the law that :class:`~pea_stage.core.damping.IrcPi`,
the batch loop and the fast loop call.

The IRC integrator, trapezoidal with the prewarped step h, on d = y + scale·r′ with
r′ = xd + kp·e + ki·q (q = ∫e dt, e = xd − y):

    z_k = keep·z_{k−1} + hk·(d_k + d_{k−1})/den

(keep, hk, den from the IRC gain k and feedthrough D′: :class:`~pea_stage.core.damping.
IrcPi`). The output z passes the one voltage rule (:func:`.safety.limit`); while it acts
and the error drives further into the limit, q is held and z recomputed. Units: µm, V, s.
"""

from __future__ import annotations

from ..jit import kernel
from .safety import limit

FIELDS = ("kp", "ki", "step", "scale", "hk", "den", "keep", "u_min", "u_max", "max_step")
"""The PI gains, the prewarped step h (s), (D′ − g)/g, h·k/2, 1 + h·k·D′/2,
(1 − h·k·D′/2)/den, the output range (V) and slew per period (V; inf: none)."""
STATE_ROWS = ("z", "integral", "e", "d", "s", "saturated")
"""The output z (V, also the last output), q (µm·s), e and d of the last sample, the error
xd − y (µm), whether a limit acted (1/0)."""
KP, KI, STEP, SCALE, HK, DEN, KEEP, U_MIN, U_MAX, MAX_STEP = range(len(FIELDS))
Z, INTEGRAL, E, D, S, SATURATED = range(len(STATE_ROWS))


@kernel
def _integrate(i, P, S_, integral, e, y, r, first):
    r_prime = r + P[KP, i] * e + P[KI, i] * integral
    d = y + P[SCALE, i] * r_prime
    d_previous = d if first else S_[D, i]
    return P[KEEP, i] * S_[Z, i] + P[HK, i] * (d + d_previous) / P[DEN, i], d


@kernel
def update(i, y, position, velocity, acceleration, t, first, P, phi, gamma, gain, S_, z):
    """u (V) of run i for the measured position y (µm); velocity … z: unused."""
    r = position
    e = r - y
    S_[S, i] = e
    e_previous = e if first else S_[E, i]
    integral = S_[INTEGRAL, i] + 0.5 * P[STEP, i] * (e + e_previous)
    raw, d = _integrate(i, P, S_, integral, e, y, r, first)
    u_min, u_max, step = P[U_MIN, i], P[U_MAX, i], P[MAX_STEP, i]
    u, saturated = limit(raw, S_[Z, i], u_min, u_max, step)
    if saturated and ((u < raw and e > 0.0) or (u > raw and e < 0.0)):
        integral = S_[INTEGRAL, i]  # hold: the error drives further into the limit
        raw, d = _integrate(i, P, S_, integral, e, y, r, first)
        u, _ = limit(raw, S_[Z, i], u_min, u_max, step)
    S_[Z, i], S_[INTEGRAL, i], S_[E, i], S_[D, i] = u, integral, e, d
    S_[SATURATED, i] = 1.0 if saturated else 0.0
    return u


__all__ = ["FIELDS", "STATE_ROWS", "update"]
