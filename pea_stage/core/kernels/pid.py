"""pid_ff, the PID baseline from the measured position, as one compiled step on a
parameter column and a state column (:mod:`.layout`): the single source of the law that
:class:`~pea_stage.core.position_pid.PositionPid`, the batch loop and the fast loop call.

    v̂_k = a·v̂_{k−1} + (1 − a)·(y_k − y_{k−1})/T       (a = exp(−2π f_d T))
    e = xd − y,   u = ff·xd + kp·e + kd·(xd' − v̂) + ki·∫e dt

The output passes the one voltage rule (:func:`.safety.limit`); while it acts, the
integral advances only when the error pulls back out of the limit (clamping anti-windup).
Units: µm, µm/s, V, s.
"""

from __future__ import annotations

from ..jit import kernel
from .safety import limit

FIELDS = ("kp", "ki", "kd", "feedforward", "pole", "u_min", "u_max", "max_step")
"""kp (V/µm), ki (V/(µm·s)), kd (V·s/µm), the static feedforward 1/(b0/a0) or 0 (V/µm),
the derivative filter's pole a, the output range (V) and slew per period (V; inf: none)."""
STATE_ROWS = ("integral", "velocity", "y_last", "s", "last", "saturated")
"""∫e dt (µm·s), v̂ (µm/s), the last measurement (µm), the error e (µm), the last output
(V), whether a limit acted (1/0)."""
KP, KI, KD, FEEDFORWARD, POLE, U_MIN, U_MAX, MAX_STEP = range(len(FIELDS))
INTEGRAL, VELOCITY, Y_LAST, S, LAST, SATURATED = range(len(STATE_ROWS))


@kernel
def update(i, y, position, velocity, acceleration, t, first, P, phi, gamma, gain, S_, z,
           ff=0.0):
    """u (V) of run i for the measured position y (µm), ``ff`` (V) added inside the
    voltage rule; phi … z: unused (the kernels' shared signature)."""
    if not first:
        a = P[POLE, i]
        S_[VELOCITY, i] = a * S_[VELOCITY, i] + (1.0 - a) * (y - S_[Y_LAST, i]) / t
    S_[Y_LAST, i] = y
    e = position - y
    S_[S, i] = e
    candidate = S_[INTEGRAL, i] + t * e
    raw = P[FEEDFORWARD, i] * position + P[KP, i] * e + P[KD, i] * (velocity - S_[VELOCITY, i]) \
        + P[KI, i] * candidate + ff
    u, saturated = limit(raw, S_[LAST, i], P[U_MIN, i], P[U_MAX, i], P[MAX_STEP, i])
    if not saturated or (u < raw and e < 0.0) or (u > raw and e > 0.0):
        S_[INTEGRAL, i] = candidate
    S_[LAST, i] = u
    S_[SATURATED, i] = 1.0 if saturated else 0.0
    return u


__all__ = ["FIELDS", "STATE_ROWS", "update"]
