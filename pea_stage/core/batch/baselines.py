"""The remaining baselines in batch form: irc_pi and sign_smc.

Each law has its arrays (per-run gains, shape (N,)), its state, an array kernel
(all runs at once, numpy backend) and a per-run kernel (run i, compiled backend),
both transcriptions of the single-run ``update``:
:class:`~pea_stage.core.damping.IrcPi` (IRC damping + outer PI, static feedforward,
anti-windup) and :class:`~pea_stage.core.sign_smc.SignSmc` (ESO velocity, sign
switching, slew and range limits). Units: µm, µm/s, µm/s², V, s.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np

from ..damping import IrcPi
from ..sign_smc import SignSmc
from ..jit import kernel
from ..robust_kernel import observer_step
from .laws import _check, _column, observer_arrays
from .scalar import _rows


# -- IRC + PI ------------------------------------------------------------------------

class IrcArrays(NamedTuple):
    kp: np.ndarray
    ki: np.ndarray
    step: np.ndarray   # the prewarped trapezoidal step h, s
    scale: np.ndarray  # (D' − g)/g
    hk: np.ndarray     # h·k/2
    den: np.ndarray    # 1 + h·k·D'/2
    keep: np.ndarray   # (1 − h·k·D'/2)/den
    u_min: np.ndarray
    u_max: np.ndarray
    period: float


class IrcState(NamedTuple):
    z: np.ndarray         # the output, V
    integral: np.ndarray  # q, µm·s
    e: np.ndarray         # e_{k−1}
    d: np.ndarray         # the integrator input at k−1
    s: np.ndarray         # the error xd − y, µm
    samples: np.ndarray   # (1,) int64
    table: np.ndarray     # (5, N): z … s as rows


IRC_FIELDS = IrcArrays._fields[:9]
(IRC_KP, IRC_KI, IRC_STEP, IRC_SCALE, IRC_HK, IRC_DEN, IRC_KEEP, IRC_U_MIN,
 IRC_U_MAX) = _rows("KP KI STEP SCALE HK DEN KEEP U_MIN U_MAX", IRC_FIELDS)
IRC_Z, IRC_INTEGRAL, IRC_E, IRC_D, IRC_S = _rows("Z INTEGRAL E D S", IrcState._fields[:5])


@kernel
def _irc_integrate(P, S, integral, e, y, r, first):
    r_prime = r + P.kp * e + P.ki * integral
    d = y + P.scale * r_prime
    d_previous = d if first else S.d
    return P.keep * S.z + P.hk * (d + d_previous) / P.den, d


@kernel
def irc_update(y, position, velocity, acceleration, alive, P, S):
    """IrcPi.update for all runs: u (V)."""
    first = S.samples[0] == 0
    e = position - y
    S.s[:] = e
    e_previous = e if first else S.e
    integral = S.integral + 0.5 * P.step * (e + e_previous)
    z, d = _irc_integrate(P, S, integral, e, y, position, first)
    high = z > P.u_max
    saturated = high | (z < P.u_min)
    hold = saturated & ((high & (e > 0.0)) | (~high & (e < 0.0)))
    z_held, d_held = _irc_integrate(P, S, S.integral, e, y, position, first)
    integral = np.where(hold, S.integral, integral)
    z = np.where(hold, z_held, z)
    d = np.where(hold, d_held, d)
    z = np.where(saturated, np.minimum(np.maximum(z, P.u_min), P.u_max), z)
    S.z[:], S.integral[:], S.e[:], S.d[:] = z, integral, e, d
    S.samples[0] += 1
    return z


@kernel
def _irc_integrate_run(i, P, S, integral, e, y, r, first):
    r_prime = r + P[IRC_KP, i] * e + P[IRC_KI, i] * integral
    d = y + P[IRC_SCALE, i] * r_prime
    d_previous = d if first else S[IRC_D, i]
    return P[IRC_KEEP, i] * S[IRC_Z, i] + P[IRC_HK, i] * (d + d_previous) / P[IRC_DEN, i], d


@kernel
def irc_update_run(i, y, position, velocity, acceleration, t, first, P, phi, gamma, gain, S, z):
    """IrcPi.update for run i (the robust law's per-run signature)."""
    r = position
    e = r - y
    S[IRC_S, i] = e
    e_previous = e if first else S[IRC_E, i]
    integral = S[IRC_INTEGRAL, i] + 0.5 * P[IRC_STEP, i] * (e + e_previous)
    u, d = _irc_integrate_run(i, P, S, integral, e, y, r, first)
    u_min, u_max = P[IRC_U_MIN, i], P[IRC_U_MAX, i]
    if u > u_max or u < u_min:
        high = u > u_max
        if (high and e > 0.0) or (not high and e < 0.0):
            integral = S[IRC_INTEGRAL, i]
            u, d = _irc_integrate_run(i, P, S, integral, e, y, r, first)
        u = min(max(u, u_min), u_max)
    S[IRC_Z, i], S[IRC_INTEGRAL, i], S[IRC_E, i], S[IRC_D, i] = u, integral, e, d
    return u


class BatchIrc:
    """N :class:`IrcPi` laws, one period."""

    kind = "irc_pi"

    def __init__(self, laws: Sequence[IrcPi]) -> None:
        laws = _check(laws, IrcPi, "irc_pi")
        self.n = len(laws)
        self.arrays = IrcArrays(
            _column(laws, lambda law: law.gains.kp), _column(laws, lambda law: law.gains.ki),
            _column(laws, lambda law: law.step), _column(laws, lambda law: law._reference_scale),
            _column(laws, lambda law: law._hk), _column(laws, lambda law: law._den),
            _column(laws, lambda law: law._keep), _column(laws, lambda law: law.u_min),
            _column(laws, lambda law: law.u_max), float(laws[0].period))
        self.period = self.arrays.period
        self.table = np.array([getattr(self.arrays, f) for f in IRC_FIELDS])
        self._unused = np.zeros((1, 1, self.n))

    def reset(self) -> None:
        table = np.zeros((5, self.n))
        self.state = IrcState(*table, np.zeros(1, dtype=np.int64), table)

    def scalar_args(self):
        s, unused = self.state, self._unused
        return self.table, unused, unused[0], unused[0], s.table, unused[0], s.samples


# -- sign SMC -----------------------------------------------------------------------------

class SignArrays(NamedTuple):
    lam: np.ndarray
    k_switch: np.ndarray
    a0: np.ndarray
    a1: np.ndarray
    b0: np.ndarray
    state_form: np.ndarray  # bool: u_eq on the estimated state (else on the reference)
    u_min: np.ndarray
    u_max: np.ndarray
    max_step: np.ndarray
    phi: np.ndarray         # (4, 4, N) observer
    gamma: np.ndarray
    gain: np.ndarray
    period: float


class SignState(NamedTuple):
    z: np.ndarray       # (4, N) observer estimate
    u_held: np.ndarray
    s: np.ndarray
    last: np.ndarray
    samples: np.ndarray
    table: np.ndarray   # (3, N): u_held, s, last


SIGN_FIELDS = SignArrays._fields[:9]
(SG_LAM, SG_K, SG_A0, SG_A1, SG_B0, SG_STATE_FORM, SG_U_MIN, SG_U_MAX, SG_MAX_STEP) = _rows(
    "LAM K_SWITCH A0 A1 B0 STATE_FORM U_MIN U_MAX MAX_STEP", SIGN_FIELDS)
SG_U_HELD, SG_S, SG_LAST = _rows("U_HELD S LAST", SignState._fields[1:4])


@kernel
def sign_update(y, position, velocity, acceleration, alive, P, S):
    """SignSmc.update for all runs: u (V)."""
    z = S.z
    if S.samples[0] == 0:
        z[0] = y
        z[1] = 0.0
        z[2] = 0.0
        z[3] = 0.0
    else:
        pred = np.empty_like(z)
        for r in range(4):
            pred[r] = (P.phi[r, 0] * z[0] + P.phi[r, 1] * z[1] + P.phi[r, 2] * z[2]
                       + P.phi[r, 3] * z[3] + P.gamma[r] * S.u_held)
        innovation = y - pred[0]
        for r in range(4):
            z[r] = pred[r] + P.gain[r] * innovation
    xh, vh = z[0], z[1]
    e = xh - position
    e_dot = vh - velocity
    s = e_dot + P.lam * e
    S.s[:] = s
    spring = np.where(P.state_form, P.a0 * xh + P.a1 * vh, P.a0 * position + P.a1 * velocity)
    u_eq = (spring + acceleration - P.lam * e_dot) / P.b0
    u = u_eq - np.where(s > 0.0, P.k_switch, np.where(s < 0.0, -P.k_switch, 0.0))
    last = S.last
    limited = np.minimum(np.minimum(np.maximum(np.maximum(u, last - P.max_step), P.u_min),
                                    last + P.max_step), P.u_max)
    S.last[:] = limited
    S.u_held[:] = limited
    S.samples[0] += 1
    return limited


@kernel
def sign_update_run(i, y, position, velocity, acceleration, t, first, P, phi, gamma, gain, S, z):
    """SignSmc.update for run i."""
    observer_step(i, y, S[SG_U_HELD, i], first, phi, gamma, gain, z)
    xh, vh = z[0, i], z[1, i]
    lam, k = P[SG_LAM, i], P[SG_K, i]
    e = xh - position
    e_dot = vh - velocity
    s = e_dot + lam * e
    S[SG_S, i] = s
    if P[SG_STATE_FORM, i] != 0.0:
        spring = P[SG_A0, i] * xh + P[SG_A1, i] * vh
    else:
        spring = P[SG_A0, i] * position + P[SG_A1, i] * velocity
    u_eq = (spring + acceleration - lam * e_dot) / P[SG_B0, i]
    u = u_eq - (k if s > 0.0 else (-k if s < 0.0 else 0.0))
    last, step = S[SG_LAST, i], P[SG_MAX_STEP, i]
    limited = min(max(u, last - step, P[SG_U_MIN, i]), last + step, P[SG_U_MAX, i])
    S[SG_LAST, i] = limited
    S[SG_U_HELD, i] = limited
    return limited


class BatchSign:
    """N :class:`SignSmc` laws, one period."""

    kind = "sign_smc"

    def __init__(self, laws: Sequence[SignSmc]) -> None:
        laws = _check(laws, SignSmc, "sign_smc")
        self.n = len(laws)
        self.arrays = SignArrays(
            _column(laws, lambda law: law.gains.lam), _column(laws, lambda law: law.gains.k_switch),
            _column(laws, lambda law: law.model.a0), _column(laws, lambda law: law.model.a1),
            _column(laws, lambda law: law.model.b0),
            np.array([law.equivalent == "state" for law in laws], dtype=bool),
            _column(laws, lambda law: law.u_min), _column(laws, lambda law: law.u_max),
            _column(laws, lambda law: law.max_step), *observer_arrays(laws), float(laws[0].period))
        self.period = self.arrays.period
        self.table = np.array([np.asarray(getattr(self.arrays, f), dtype=float)
                               for f in SIGN_FIELDS])

    def reset(self) -> None:
        table = np.zeros((3, self.n))
        self.state = SignState(np.zeros((4, self.n)), *table, np.zeros(1, dtype=np.int64), table)

    def scalar_args(self):
        a, s = self.arrays, self.state
        return self.table, a.phi, a.gamma, a.gain, s.table, s.z, s.samples


__all__ = ["BatchIrc", "BatchSign", "irc_update", "irc_update_run", "sign_update",
           "sign_update_run"]
