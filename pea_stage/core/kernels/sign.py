"""sign_smc, the first-order sign-switching SMC, as one compiled step on a parameter
column and a state column (:mod:`.layout`): the single source of the law that
:class:`~pea_stage.core.sign_smc.SignSmc`, the batch loop and the fast loop call.

x̂, x̂′ from the ESO (:func:`.observer.observer_step`, one extended state, told the applied
voltage), e = x̂ − xd, s = e′ + λe,

    u = u_eq − K·sgn(s),   u_eq = (a0·p + a1·p′ + xd″ − λe′)/b0

with p = xd (``state_form`` 0) or x̂ (1); the output passes the one voltage rule
(:func:`.safety.limit`). Units: µm, µm/s, µm/s², V, s.
"""

from __future__ import annotations

from ..jit import kernel
from .observer import observer_step
from .safety import limit

FIELDS = ("lam", "k_switch", "a0", "a1", "b0", "state_form", "u_min", "u_max", "max_step")
"""λ (1/s), K (V), the nominal model a0 (1/s²), a1 (1/s), b0 (µm/(V·s²)), u_eq on the
estimated state (1) or the reference (0), the output range (V), slew per period (V)."""
STATE_ROWS = ("u_held", "s", "last", "saturated")
"""The voltage the observer was told (V), s (µm/s), the last output (V), whether a limit
acted (1/0)."""
LAM, K_SWITCH, A0, A1, B0, STATE_FORM, U_MIN, U_MAX, MAX_STEP = range(len(FIELDS))
U_HELD, S, LAST, SATURATED = range(len(STATE_ROWS))


@kernel
def update(i, y, position, velocity, acceleration, t, first, P, phi, gamma, gain, S_, z):
    """u (V) of run i for the measured position y (µm); phi, gamma, gain: the ESO; z its
    estimate."""
    observer_step(i, y, S_[U_HELD, i], first, phi, gamma, gain, z)
    xh, vh = z[0, i], z[1, i]
    lam, k = P[LAM, i], P[K_SWITCH, i]
    e = xh - position
    e_dot = vh - velocity
    s = e_dot + lam * e
    S_[S, i] = s
    if P[STATE_FORM, i] != 0.0:
        spring = P[A0, i] * xh + P[A1, i] * vh
    else:
        spring = P[A0, i] * position + P[A1, i] * velocity
    u_eq = (spring + acceleration - lam * e_dot) / P[B0, i]
    raw = u_eq - (k if s > 0.0 else (-k if s < 0.0 else 0.0))
    u, saturated = limit(raw, S_[LAST, i], P[U_MIN, i], P[U_MAX, i], P[MAX_STEP, i])
    S_[LAST, i] = u
    S_[U_HELD, i] = u
    S_[SATURATED, i] = 1.0 if saturated else 0.0
    return u


__all__ = ["FIELDS", "STATE_ROWS", "update"]
