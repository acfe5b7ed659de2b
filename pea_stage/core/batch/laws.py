"""N laws of one kind, each with its own gains and limits, updated together.

* :class:`BatchRobust` — :class:`~pea_stage.core.robust_ntsmc.RobustNtsmc` with the
  dynamic discretisation (the 10 kHz law): ESO, implicit feedback, implicit reaching
  step, slew and range limits with anti-windup. The two implicit equations are solved
  per run by the same safeguarded Newton iterations as the single-run law (each run
  stops on its own criterion; the others wait masked).
* :class:`BatchPid` — :class:`~pea_stage.core.position_pid.PositionPid` (pid_ff):
  filtered backward difference, PID + static feedforward, clamping anti-windup.

Each is built from the N single-run law objects, whose gains it reads, so both share
one definition. Arrays have shape (N,); the observer's matrices (4, 4, N). Units:
µm, µm/s, µm/s², V, s. The per-run (compiled) form of these kernels: scalar.py.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np

from ..errors import ParameterError
from ..position_pid import PositionPid
from ..gain_adaptation import adaptation_rows
from ..robust_kernel import ROBUST_FIELDS, ROBUST_STATE_ROWS, notch_rows, predictor_rows
from ..robust_ntsmc import RobustNtsmc
from ..jit import kernel


def _column(laws, get) -> np.ndarray:
    return np.array([float(get(law)) for law in laws])


def _check(laws: Sequence, cls, name: str) -> list:
    laws = list(laws)
    if not laws:
        raise ParameterError("laws", "[]", "at least one law")
    for law in laws:
        if type(law) is not cls:
            raise ParameterError("laws", type(law).__name__, f"{cls.__name__} objects ({name})")
    periods = sorted({law.period for law in laws})
    if len(periods) > 1:
        raise ParameterError("laws' period", periods, "one period shared by every law")
    return laws


def observer_arrays(laws) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The laws' ESOs (``law.observer``) as φ (4, 4, N), Γ (4, N), L (4, N), zero-padded
    for one extended state (the padding adds exact zeros to every sum)."""
    n = len(laws)
    phi, gamma, gain = np.zeros((4, 4, n)), np.zeros((4, n)), np.zeros((4, n))
    for i, law in enumerate(laws):
        k = law.observer.order
        phi[:k, :k, i] = law.observer._phi
        gamma[:k, i] = law.observer._gamma
        gain[:k, i] = law.observer._gain
    return phi, gamma, gain


# -- robust NTSMC ---------------------------------------------------------------

class RobustArrays(NamedTuple):
    c1: np.ndarray
    c2: np.ndarray
    alpha1: np.ndarray
    alpha2: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    beta1: np.ndarray
    beta2: np.ndarray
    eta2: np.ndarray
    reaching: np.ndarray  # bool
    b0: np.ndarray        # assumed input gain b0·b0_scale
    a0: np.ndarray        # the law's model
    a1: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    max_step: np.ndarray  # V per period (inf: no slew limit)
    quasi_static: np.ndarray      # 1: the quasi-static discretisation (per-run kernel only)
    disturbance_gain: np.ndarray  # its observer's ω_o·T
    delay_samples: np.ndarray     # the known loop delay (per-run kernel only)
    adaptation_rate: np.ndarray   # the input-gain adaptation: T/τ (per-run kernel only),
    adaptation_band: np.ndarray   # its band's low-pass and high-pass, its floor
    adaptation_high_pass: np.ndarray
    adaptation_floor: np.ndarray
    phi: np.ndarray       # (4, 4, N) observer, zero-padded for one extended state
    gamma: np.ndarray     # (4, N)
    gain: np.ndarray      # (4, N)
    period: float


class RobustState(NamedTuple):
    z: np.ndarray         # (4, N) x̂, x̂', f̂, f̂'
    u_held: np.ndarray    # the observer's held input, V
    u_r: np.ndarray
    s: np.ndarray         # sliding variable
    e2: np.ndarray        # e2, feedback and xd'' of the last sample
    feedback: np.ndarray
    acceleration: np.ndarray
    last: np.ndarray      # the last output, V
    samples: np.ndarray   # (1,) int64: updates since reset
    table: np.ndarray     # ROBUST_STATE_ROWS as rows (N columns), one memory


if RobustArrays._fields[:len(ROBUST_FIELDS)] != ROBUST_FIELDS or \
        RobustState._fields[1:8] != ROBUST_STATE_ROWS[:7]:  # the kernel's rows, by name
    raise RuntimeError("BatchRobust's fields do not match robust_kernel's rows")


@kernel
def implicit_feedback(e1, e2, t, c1, a1, c2, a2, active):
    """:func:`~pea_stage.core.robust_ntsmc.implicit_feedback` elementwise: the root
    a of a + c1 sig^α1(e1 + T e2 + T²a/2) + c2 sig^α2(e2 + T a) = 0 (runs with
    ``active`` False are left at 0)."""
    q1 = 0.5 * t * t
    p1 = e1 + t * e2
    m1, m2 = np.abs(p1), np.abs(e2)
    f1 = np.where(m1 != 0.0, c1 * m1 ** a1, 0.0)
    f2 = np.where(m2 != 0.0, c2 * m2 ** a2, 0.0)
    explicit = -(np.copysign(f1, p1) + np.copysign(f2, e2))
    lo = np.minimum(explicit, 0.0)
    hi = np.maximum(explicit, 0.0)
    k1 = np.where(m1 != 0.0, f1 / np.where(m1 != 0.0, m1, 1.0), 0.0)
    k2 = np.where(m2 != 0.0, f2 / np.where(m2 != 0.0, m2, 1.0), 0.0)
    a = explicit / (1.0 + k2 * t + k1 * q1)
    result = np.zeros_like(a)
    todo = active & (explicit != 0.0)
    for _ in range(60):
        if not todo.any():
            break
        r1, r2 = p1 + q1 * a, e2 + t * a
        n1, n2 = np.abs(r1), np.abs(r2)
        s1 = np.where(n1 != 0.0, c1 * n1 ** a1, 0.0)
        s2 = np.where(n2 != 0.0, c2 * n2 ** a2, 0.0)
        value = a + np.copysign(s1, r1) + np.copysign(s2, r2)
        root = todo & (value == 0.0)
        result = np.where(root, a, result)
        todo = todo & ~root
        hi = np.where(value > 0.0, a, hi)
        lo = np.where(value < 0.0, a, lo)
        slope = (1.0 + np.where(n1 != 0.0, a1 * s1 / np.where(n1 != 0.0, n1, 1.0) * q1, 0.0)
                 + np.where(n2 != 0.0, a2 * s2 / np.where(n2 != 0.0, n2, 1.0) * t, 0.0))
        candidate = a - value / slope
        candidate = np.where((lo < candidate) & (candidate < hi), candidate, 0.5 * (lo + hi))
        done = todo & ((np.abs(candidate - a) <= 1e-14 * np.abs(a))
                       | (hi - lo <= 1e-15 * np.abs(a)))
        result = np.where(done, candidate, result)
        todo = todo & ~done
        a = np.where(todo, candidate, a)
    return np.where(todo, a, result)


@kernel
def implicit_reaching_step(s, t, k1, b1, k2, b2, eta, active):
    """:func:`~pea_stage.core.robust_ntsmc.implicit_reaching_step` elementwise: z with
    z + T(k1|z|^β1 + k2|z|^β2 + η2) sgn z ∋ s (0 where ``active`` is False)."""
    target = np.abs(s) - t * eta
    todo = active & (target > 0.0)
    target = np.where(todo, target, 0.0)
    lo = np.zeros_like(s)
    hi = target.copy()
    m = target / (1.0 + t * (k1 + k2))
    result = np.zeros_like(s)
    for _ in range(100):
        if not todo.any():
            break
        m = np.where((m <= 0.0) | ~((lo <= m) & (m <= hi)), 0.5 * (lo + hi), m)
        m_safe = np.where(m > 0.0, m, 1.0)
        p1, p2 = m_safe ** b1, m_safe ** b2
        phi = m + t * (k1 * p1 + k2 * p2) - target
        hi = np.where(phi > 0.0, m, hi)
        lo = np.where(phi > 0.0, lo, m)
        dphi = 1.0 + t * (k1 * b1 * p1 + k2 * b2 * p2) / m_safe
        step = phi / dphi
        m_new = m - step
        done = todo & ((np.abs(step) <= 1e-14 * np.maximum(m, 1e-300)) | (hi - lo <= 1e-14 * hi))
        result = np.where(done, np.minimum(np.maximum(m_new, lo), hi), result)
        todo = todo & ~done
        m = m_new
    return np.copysign(np.where(todo, m, result), s)


@kernel
def robust_update(y, position, velocity, acceleration, alive, P, S):
    """u (V) for the measured positions y (µm); ``alive`` masks the iterations."""
    t = P.period
    z = S.z
    if S.samples[0] == 0:  # the first sample sets x̂
        z[0] = y
        z[1] = 0.0
        z[2] = 0.0
        z[3] = 0.0
    else:
        u = S.u_held
        pred = np.empty_like(z)
        for i in range(4):
            pred[i] = (P.phi[i, 0] * z[0] + P.phi[i, 1] * z[1] + P.phi[i, 2] * z[2]
                       + P.phi[i, 3] * z[3] + P.gamma[i] * u)
        innovation = y - pred[0]
        for i in range(4):
            z[i] = pred[i] + P.gain[i] * innovation
    xh, vh, fh, dfh = z[0], z[1], z[2], z[3]
    e1 = xh - position
    e2 = vh - velocity
    feedback = -implicit_feedback(e1, e2, t, P.c1, P.alpha1, P.c2, P.alpha2, alive)
    if S.samples[0] == 0:
        s = np.zeros_like(y)
        reference_acceleration = acceleration
    else:
        s = (e2 - S.e2) / t + S.feedback
        reference_acceleration = 1.5 * acceleration - 0.5 * S.acceleration
    step = implicit_reaching_step(s, t, P.k1, P.beta1, P.k2, P.beta2, P.eta2, alive & P.reaching)
    u_r = np.where(P.reaching, S.u_r + (step - s), S.u_r)
    S.s[:] = s
    S.e2[:] = e2
    S.feedback[:] = feedback
    S.acceleration[:] = acceleration
    half = 0.5 * t
    commanded = reference_acceleration - feedback + u_r
    u = (commanded + P.a0 * (xh + half * vh) + P.a1 * vh - (fh + half * dfh)) / P.b0
    last = S.last
    up = u > last + P.max_step
    down = ~up & (u < last - P.max_step)
    u = np.where(up, last + P.max_step, np.where(down, last - P.max_step, u))
    saturated = up | down | (u > P.u_max) | (u < P.u_min)
    u = np.where(u > P.u_max, P.u_max, np.where(u < P.u_min, P.u_min, u))
    S.u_r[:] = np.where(saturated, S.u_r, u_r)
    S.last[:] = u
    S.u_held[:] = u
    S.samples[0] += 1
    return u


class BatchRobust:
    """N :class:`RobustNtsmc` laws (dynamic discretisation, one period)."""

    kind = "robust_ntsmc"

    def __init__(self, laws: Sequence[RobustNtsmc]) -> None:
        laws = _check(laws, RobustNtsmc, "robust_ntsmc")
        self.quasi_static = any(law.quasi_static for law in laws)
        self.n = len(laws)
        phi, gamma, gain = observer_arrays(laws)
        g = lambda name: _column(laws, lambda law: getattr(law.gains, name))  # noqa: E731
        self.arrays = RobustArrays(
            g("c1"), g("c2"), g("alpha1"), g("alpha2"), g("k1"), g("k2"), g("beta1"),
            g("beta2"), g("eta2"), np.array([law._reaching for law in laws], dtype=bool),
            _column(laws, lambda law: law.b0), _column(laws, lambda law: law.model.a0),
            _column(laws, lambda law: law.model.a1), _column(laws, lambda law: law.u_min),
            _column(laws, lambda law: law.u_max), _column(laws, lambda law: law.max_step),
            _column(laws, lambda law: law.quasi_static),
            _column(laws, lambda law: law.disturbance_gain),
            _column(laws, lambda law: law.design.compensated_delay_samples),
            *(np.array(column) for column in zip(*(adaptation_rows(law) for law in laws))),
            phi, gamma, gain, float(laws[0].period))
        # a delay, a filter or the gain adaptation: the per-run kernel only (the array
        # kernel has none of them)
        self.delayed = bool(np.any(self.arrays.delay_samples != 0.0)) or \
            bool(np.any(self.arrays.adaptation_rate != 0.0)) or \
            any(law.design.notch_hz != 0.0 or law.design.nyquist_zero for law in laws)
        self.period = self.arrays.period
        self.table = np.concatenate([
            np.array([np.asarray(getattr(self.arrays, f), dtype=float) for f in ROBUST_FIELDS]),
            np.array([predictor_rows(law) for law in laws]).T,
            np.array([notch_rows(law) for law in laws]).T])

    def reset(self) -> None:
        table = np.zeros((len(ROBUST_STATE_ROWS), self.n))
        self.state = RobustState(np.zeros((4, self.n)), *table[:7],
                                 np.zeros(1, dtype=np.int64), table)

    def scalar_args(self):
        """(table, φ, Γ, L, state table, z, samples) for the per-run kernel."""
        a, s = self.arrays, self.state
        return self.table, a.phi, a.gamma, a.gain, s.table, s.z, s.samples


# -- PID + feedforward on the measured position ------------------------------------

class PidArrays(NamedTuple):
    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    feedforward: np.ndarray  # 1/(b0/a0) or 0, V/µm
    a: np.ndarray            # derivative filter pole exp(−2π f_d T)
    u_min: np.ndarray
    u_max: np.ndarray
    period: float


class PidState(NamedTuple):
    integral: np.ndarray   # ∫e dt, µm·s
    velocity: np.ndarray   # v̂, µm/s
    y: np.ndarray          # the last measurement, µm
    s: np.ndarray          # the error e, µm
    samples: np.ndarray    # (1,) int64
    table: np.ndarray      # (4, N): integral … s as rows, one memory


PID_FIELDS = PidArrays._fields[:7]


@kernel
def pid_update(y, position, velocity, acceleration, alive, P, S):
    """u (V) for the measured positions y (µm)."""
    t = P.period
    if S.samples[0] > 0:
        S.velocity[:] = P.a * S.velocity + (1.0 - P.a) * (y - S.y) / t
    S.y[:] = y
    e = position - y
    e_dot = velocity - S.velocity
    S.s[:] = e
    base = P.feedforward * position + P.kp * e + P.kd * e_dot
    candidate = S.integral + t * e
    u = base + P.ki * candidate
    over = u > P.u_max
    under = ~over & (u < P.u_min)
    integrate = np.where(over, e < 0.0, np.where(under, e > 0.0, True))
    S.integral[:] = np.where(integrate, candidate, S.integral)
    S.samples[0] += 1
    return np.where(over, P.u_max, np.where(under, P.u_min, u))


class BatchPid:
    """N :class:`PositionPid` laws (pid_ff), one period."""

    kind = "pid_ff"

    def __init__(self, laws: Sequence[PositionPid]) -> None:
        laws = _check(laws, PositionPid, "pid_ff")
        self.n = len(laws)
        self.arrays = PidArrays(
            _column(laws, lambda law: law.pid.gains.kp),
            _column(laws, lambda law: law.pid.gains.ki),
            _column(laws, lambda law: law.pid.gains.kd),
            _column(laws, lambda law: law.pid.feedforward_gain), _column(laws, lambda law: law._a),
            _column(laws, lambda law: law.u_min), _column(laws, lambda law: law.u_max),
            float(laws[0].period))
        self.period = self.arrays.period
        self.table = np.array([getattr(self.arrays, f) for f in PID_FIELDS])
        self._unused = np.zeros((1, 1, self.n))

    def reset(self) -> None:
        table = np.zeros((4, self.n))
        self.state = PidState(*table, np.zeros(1, dtype=np.int64), table)

    def scalar_args(self):
        """As BatchRobust.scalar_args (the observer's arrays unused)."""
        s, unused = self.state, self._unused
        return self.table, unused, unused[0], unused[0], s.table, unused[0], s.samples


__all__ = ["BatchPid", "BatchRobust", "implicit_feedback", "implicit_reaching_step",
           "pid_update", "robust_update"]
