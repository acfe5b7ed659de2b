"""Estimators that rebuild velocity (and more) from a sampled position alone.

A capacitive sensor measures position only; the laws need velocity, and the robust
NTSMC needs the lumped disturbance too. Two estimators, both pure Python scalar math
per sample (no numpy in the per-sample path):

* :class:`RobustExactDifferentiator` — Levant's robust exact differentiator of order
  n (1 or 2: position and velocity, plus acceleration for n = 2), for signals whose
  n-th derivative is L-Lipschitz (``|f^(n+1)| <= L``). Discretised *implicitly*:
  the chain of integrators is propagated exactly (Taylor matrix, as in Livne and
  Levant's homogeneous discrete differentiator) and the output-injection terms,
  including the set-valued sign of the last one, are evaluated at the new sample
  (the implicit scheme of Acary, Brogliato and Mojallizadeh). Each step solves one
  scalar monotone equation exactly. Consequences, tested: exact on polynomials of
  degree <= n once converged; no discretisation chattering on clean signals (the
  sign term is a multiplier in [−1, 1], not ±1); the top output z_n changes by at
  most ``T·λ_n·L`` per sample, which bounds the noise amplification.
* :class:`ExtendedStateObserver` — a linear ESO for ``x'' = −a0 x − a1 x' + b0 u + f``
  (``a0 = a1 = 0`` by default: the pure form x'' = b0·u + f, f holding spring,
  damping, hysteresis, creep and model error), with one or two extended states
  (f, or f and f'). Discretised exactly: the extended model is sampled with a
  zero-order hold on u (matrix exponential) and the observer is the *current*
  estimator x̂_k = x̄_k + L (y_k − x̄_0,k), whose gain L places every pole of the
  estimation error at z = exp(−ω_o T), the exact image of (s + ω_o)^n.

Units: µm, µm/s, µm/s², µm/s³, V, s.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.linalg import expm

from .errors import ParameterError
from .kernels.observer import observer_step

# Levant's gains for the non-recursive form, λ_0 … λ_n (λ_i multiplies L^((i+1)/(n+1))
# in the equation of z_i). Levant 2003 (IJC 76), as tabulated for the non-recursive
# form by Mojallizadeh, Brogliato and Acary 2021 (the λ_i of the recursive form
# 1.1, 1.5, 2, 3 multiplied out).
LEVANT_GAINS: dict[int, tuple[float, ...]] = {
    1: (1.5, 1.1),
    2: (2.0, 2.12, 1.1),
}


def _positive(name: str, value: float, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(name, value, f"a number ({unit})")
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ParameterError(name, value, f"a finite number > 0 ({unit})")
    return value


def _finite(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(name, value, "a finite number")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(name, value, "a finite number")
    return value


class RobustExactDifferentiator:
    """Levant's differentiator of order ``order`` with an implicit discretisation.

    Continuous form (non-recursive, e = z_0 − f):
        z_i' = z_{i+1} − λ_i L^((i+1)/(n+1)) |e|^((n−i)/(n+1)) sgn(e),  i < n
        z_n' = − λ_n L sgn(e)
    Discrete form, T the period, Φ = exp(T·shift) the exact propagation of the
    chain of integrators (Φ_ij = T^(j−i)/(j−i)!, Livne–Levant's Taylor terms):
        z_{k+1} = Φ (z_k − T g(e_{k+1})) − a_n ξ v,   e_{k+1} = z_0,k+1 − f_{k+1}
    with g_i(e) = λ_i L^((i+1)/(n+1)) |e|^((n−i)/(n+1)) sgn(e) for i < n (g_n = 0),
    and the set-valued last term a_n ξ v, ξ ∈ Sgn(e_{k+1}) (ξ = sgn e if e ≠ 0, any
    value in [−1, 1] if e = 0), a_n = λ_n L T^(n+1)/n!, v_0 = 1 and v_n = n!/T^n (so
    z_n moves by T λ_n L ξ, as in continuous time; v_1 for n = 2 is chosen below).
    Eliminating z_{k+1}, e_{k+1} solves the scalar inclusion
        e + Σ_{i<n} a_i |e|^((n−i)/(n+1)) sgn(e) + a_n ξ = w,
        a_i = λ_i L^((i+1)/(n+1)) T^(i+1)/i!,   w = (Φ z_k)_0 − f_{k+1}:
    e = 0 with ξ = w/a_n when |w| <= a_n, otherwise sgn e = sgn w and
    r = |e|^(1/(n+1)) is the unique positive root of a polynomial with positive
    coefficients (closed form for n = 1, Newton for n = 2, to machine precision).
    On a signal with |f^(n+1)| <= L the Taylor remainder |w| <= L T^(n+1)/(n+1)! stays
    below a_n (λ_n > 1/(n+1)), so once e = 0 it stays 0: the sign term is a
    multiplier in [−1, 1], not ±1 — no discretisation chattering.

    Parameters: ``period`` T (s); ``lipschitz`` L, the bound on |f^(n+1)| (signal
    units/s^(n+1): µm/s² for order 1, µm/s³ for order 2); ``order`` n ∈ {1, 2};
    ``gains`` λ_0 … λ_n (default :data:`LEVANT_GAINS`). Accuracy (Levant): with
    noise of amplitude ε the error of z_i is of order λ L^(i/(n+1)) ε^((n+1−i)/(n+1)),
    so a larger L follows faster signals and amplifies noise more.
    """

    def __init__(self, *, period: float, lipschitz: float, order: int = 2,
                 gains: tuple[float, ...] | None = None) -> None:
        self.period = _positive("period", period, "s")
        self.lipschitz = _positive("lipschitz", lipschitz, "signal units per s^(order+1)")
        if isinstance(order, bool) or order not in LEVANT_GAINS:
            raise ParameterError("order", order, f"one of {sorted(LEVANT_GAINS)}")
        self.order = int(order)
        if gains is None:
            gains = LEVANT_GAINS[self.order]
        gains = tuple(gains)
        if len(gains) != self.order + 1:
            raise ParameterError("gains", gains,
                                 f"{self.order + 1} gains λ_0 … λ_{self.order} for order {self.order}")
        self.gains = tuple(_positive(f"gains[{i}]", g, "dimensionless") for i, g in enumerate(gains))
        if self.gains[-1] <= 1.0 / (self.order + 1):
            # below this the discrete sliding set e = 0 cannot hold on a signal with
            # |f^(n+1)| = L: the Taylor remainder L T^(n+1)/(n+1)! exceeds a_n
            raise ParameterError(f"gains[{self.order}]", self.gains[-1],
                                 f"> 1/(order + 1) = {1.0 / (self.order + 1):.4g}")
        n, T, L = self.order, self.period, self.lipschitz
        # a_i: weight of the i-th injection in the equation of e
        self._a = tuple(lam * L ** ((i + 1) / (n + 1)) * T ** (i + 1) / math.factorial(i)
                        for i, lam in enumerate(self.gains))
        # T·λ_i·L^((i+1)/(n+1)): the injection into z_i per unit of |e|^((n−i)/(n+1))
        self._k = tuple(T * lam * L ** ((i + 1) / (n + 1)) for i, lam in enumerate(self.gains))
        self._powers = tuple((n - i) / (n + 1) for i in range(n + 1))
        # Direction v of the set-valued injection a_n·ξ (v_0 = 1, so that it enters
        # the equation of e as a_n ξ). Its last entry is n!/T^n, the magnitude of the
        # continuous law (z_n moves by T·λ_n·L·ξ): halving it would break Levant's
        # condition λ_n L > sup|f^(n+1)|. On the sliding set e = 0 the update is the
        # linear z' = (I − v c) Φ z + v f: for n = 1, v = (1, 1/T) is deadbeat; for
        # n = 2, v = (1, (2√2 − 1)/T, 2/T²) gives the smallest spectral radius with
        # v_2 = 2/T², √2 − 1 ≈ 0.41 (v_1 = 2/T, the direction of a backward-Euler step
        # Φ e_n, leaves an undamped (−1)^k mode).
        self._v = (1.0, 1.0 / T) if n == 1 else (1.0, (2.0 * math.sqrt(2.0) - 1.0) / T, 2.0 / (T * T))
        self.reset()

    def reset(self, state: tuple[float, ...] | None = None) -> None:
        """Forget the past; ``state`` (z_0 … z_n) starts the estimate, else the
        first sample sets z_0 and the derivatives start at 0."""
        if state is None:
            self.z: tuple[float, ...] | None = None
            return
        state = tuple(_finite(f"state[{i}]", s) for i, s in enumerate(state))
        if len(state) != self.order + 1:
            raise ParameterError("state", state, f"{self.order + 1} values z_0 … z_{self.order}")
        self.z = state

    @property
    def position(self) -> float:
        return math.nan if self.z is None else self.z[0]

    @property
    def velocity(self) -> float:
        return math.nan if self.z is None else self.z[1]

    @property
    def acceleration(self) -> float:
        """z_2 (order 2 only; NaN for order 1)."""
        return math.nan if self.z is None or self.order < 2 else self.z[2]

    def _solve(self, w: float) -> tuple[float, float]:
        """(e, ξ) solving e + Σ a_i |e|^p_i sgn e + a_n ξ = w."""
        a = self._a
        n = self.order
        threshold = a[n]
        if abs(w) <= threshold:
            return 0.0, w / threshold
        target = abs(w) - threshold
        # p(r) = r^(n+1) + Σ_{i<n} a_i r^(n−i) − target, increasing and convex on r >= 0
        if n == 1:
            # r² + a_0 r − target = 0
            a0 = a[0]
            r = 2.0 * target / (a0 + math.sqrt(a0 * a0 + 4.0 * target))
        else:
            a0, a1 = a[0], a[1]
            # start above the root (p convex and increasing: Newton from above is monotone)
            r = max(target ** (1.0 / 3.0), target / a1 if a1 > 0 else 0.0,
                    math.sqrt(target / a0) if a0 > 0 else 0.0)
            for _ in range(60):
                p = r * r * r + a0 * r * r + a1 * r - target
                dp = 3.0 * r * r + 2.0 * a0 * r + a1
                step = p / dp
                r -= step
                if step <= 1e-15 * r:
                    break
        e = r ** (n + 1)
        return math.copysign(e, w), math.copysign(1.0, w)

    def update(self, measurement: float) -> tuple[float, ...]:
        """Feed the sample f_k; returns (z_0, …, z_n) at that instant."""
        f = float(measurement)
        if not math.isfinite(f):
            raise ParameterError("measurement", measurement, "a finite number")
        z = self.z
        if z is None:
            self.z = (f,) + (0.0,) * self.order
            return self.z
        T = self.period
        k, powers = self._k, self._powers
        if self.order == 1:
            z0, z1 = z
            w = z0 + T * z1 - f
            e, xi = self._solve(w)
            m = abs(e)
            c0 = k[0] * (math.copysign(m ** powers[0], e) if e != 0.0 else 0.0)
            y0 = z0 - c0  # z_k − T g(e), the single-valued part
            jump = self._a[1] * xi  # a_n ξ along the deadbeat direction v
            v0, v1 = self._v
            self.z = (y0 + T * z1 - jump * v0, z1 - jump * v1)
        else:
            z0, z1, z2 = z
            half_t2 = 0.5 * T * T
            w = z0 + T * z1 + half_t2 * z2 - f
            e, xi = self._solve(w)
            m = abs(e)
            if e != 0.0:
                c0 = k[0] * math.copysign(m ** powers[0], e)
                c1 = k[1] * math.copysign(m ** powers[1], e)
            else:
                c0 = c1 = 0.0
            y0, y1 = z0 - c0, z1 - c1
            jump = self._a[2] * xi
            v0, v1, v2 = self._v
            self.z = (y0 + T * y1 + half_t2 * z2 - jump * v0, y1 + T * z2 - jump * v1,
                      z2 - jump * v2)
        return self.z


class EsoEstimate(NamedTuple):
    """x̂ (µm), x̂' (µm/s), f̂ (µm/s²), f̂' (µm/s³; 0 with one extended state)."""

    position: float
    velocity: float
    disturbance: float
    disturbance_rate: float


def discretise_zoh(a: np.ndarray, b: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """(Φ, Γ) of x' = a x + b u sampled with a zero-order hold on u over ``period``."""
    n = a.shape[0]
    augmented = np.zeros((n + 1, n + 1))
    augmented[:n, :n] = a
    augmented[:n, n] = b
    exponential = expm(augmented * period)
    return exponential[:n, :n], exponential[:n, n]


def current_estimator_gain(phi: np.ndarray, poles: list[complex] | np.ndarray) -> np.ndarray:
    """Gain L of the current estimator x̂ = x̄ + L (y − x̄_0), x̄ = Φ x̂_prev + Γ u,
    so that the estimation error e_{k+1} = (I − L C) Φ e_k has the given poles.

    C = [1, 0, …, 0]. Ackermann's formula on the dual pair (Φᵀ, (CΦ)ᵀ), computed in
    coordinates scaled so that the matrices are well conditioned. Raises
    :class:`ParameterError` if the pair is not observable.
    """
    phi = np.asarray(phi, dtype=float)
    n = phi.shape[0]
    # x = D x_s with D = diag(T^−i), T ≈ Φ_01: the scaled state i is the i-th
    # derivative times T^i (the change per sample), all of one order of magnitude
    scale_step = abs(phi[0, 1]) if n > 1 and phi[0, 1] != 0.0 else 1.0
    d = np.array([scale_step ** -i for i in range(n)])
    phi_s = (phi * d[np.newaxis, :]) / d[:, np.newaxis]  # D⁻¹ Φ D with x = D x_s
    c = np.zeros(n)
    c[0] = 1.0
    a_dual = phi_s.T
    b_dual = (c @ phi_s).reshape(n, 1)
    controllability = np.hstack([np.linalg.matrix_power(a_dual, i) @ b_dual for i in range(n)])
    if np.linalg.matrix_rank(controllability) < n:
        raise ParameterError("model", "unobservable", "a model observable from the position")
    coefficients = np.real(np.poly(np.asarray(poles)))
    char = sum(coefficients[i] * np.linalg.matrix_power(a_dual, n - i) for i in range(n + 1))
    last = np.zeros((1, n))
    last[0, -1] = 1.0
    gain_dual = last @ np.linalg.solve(controllability, char)
    gain_scaled = gain_dual.ravel()  # L_s with e_s' = (I − L_s c) Φ_s e_s
    return gain_scaled * d  # back to unscaled states: L = D L_s (c D = c as d_0 = 1)


class ExtendedStateObserver:
    """Linear ESO, discretised exactly, with all poles at exp(−ω_o T).

    Model: x'' = −a0 x − a1 x' + b0 u + f, with f' = 0 (``extended_states=1``) or
    f'' = 0 (``extended_states=2``: f and f' are estimated, a ramp of f is tracked
    without lag). ``a0``, ``a1`` (1/s², 1/s) are the part of the dynamics the
    observer knows (default 0: x'' = b0 u + f, f lumps spring, damping, hysteresis,
    creep and model error); ``b0`` (µm/(V·s²)) the assumed input gain.
    ``bandwidth_hz``: ω_o/2π. ``period``: T (s).

    Per sample: :meth:`update` with the measured position y_k returns the estimate
    at t_k (x̄ predicted from the last estimate with the input held since, then
    corrected by L (y_k − x̄_0)); :meth:`hold` records the input applied from t_k
    on (call it with the voltage actually applied, after any limit).
    """

    def __init__(self, *, period: float, bandwidth_hz: float, b0: float, a0: float = 0.0,
                 a1: float = 0.0, extended_states: int = 1) -> None:
        self.period = _positive("period", period, "s")
        self.bandwidth_hz = _positive("bandwidth_hz", bandwidth_hz, "Hz")
        nyquist = 0.5 / self.period
        if self.bandwidth_hz >= nyquist:
            raise ParameterError("bandwidth_hz", bandwidth_hz,
                                 f"below the Nyquist frequency {nyquist:g} Hz")
        self.b0 = _positive("b0", b0, "µm/(V·s²)")
        self.a0 = _finite("a0", a0)
        self.a1 = _finite("a1", a1)
        if isinstance(extended_states, bool) or extended_states not in (1, 2):
            raise ParameterError("extended_states", extended_states, "1 (f) or 2 (f and f')")
        self.extended_states = int(extended_states)
        n = 2 + self.extended_states
        a = np.zeros((n, n))
        a[0, 1] = 1.0
        a[1, 0] = -self.a0
        a[1, 1] = -self.a1
        a[1, 2] = 1.0
        if n == 4:
            a[2, 3] = 1.0
        b = np.zeros(n)
        b[1] = self.b0
        self.phi, self.gamma = discretise_zoh(a, b, self.period)
        self.pole = math.exp(-2.0 * math.pi * self.bandwidth_hz * self.period)
        self.gain = current_estimator_gain(self.phi, [self.pole] * n)
        self._table = np.zeros((4, 4, 1))  # φ, Γ, L zero-padded to 4 states: the kernel's
        self._table[:n, :n, 0] = self.phi
        self._gamma = np.zeros((4, 1))
        self._gamma[:n, 0] = self.gamma
        self._gain = np.zeros((4, 1))
        self._gain[:n, 0] = self.gain
        self.reset()

    @property
    def order(self) -> int:
        return 2 + self.extended_states

    def reset(self, position: float | None = None, velocity: float = 0.0,
              disturbance: float = 0.0) -> None:
        """Forget the past. With ``position`` None the first sample sets x̂."""
        self._u = 0.0
        self._z = np.zeros((4, 1))
        self._started = position is not None
        if self._started:
            self._z[:3, 0] = (_finite("position", position), _finite("velocity", velocity),
                              _finite("disturbance", disturbance))

    def hold(self, u: float) -> None:
        """The voltage applied from the last sample to the next one."""
        self._u = float(u)

    @property
    def estimate(self) -> EsoEstimate:
        if not self._started:
            return EsoEstimate(math.nan, math.nan, math.nan, math.nan)
        return EsoEstimate(*(float(value) for value in self._z[:, 0]))

    def update(self, measurement: float) -> EsoEstimate:
        """The estimate at this sample: one step of the laws' observer kernel
        (:func:`~pea_stage.core.kernels.observer.observer_step`, run as plain Python)."""
        y = float(measurement)
        if not math.isfinite(y):
            raise ParameterError("measurement", measurement, "a finite number")
        observer_step(0, y, self._u, not self._started, self._table, self._gamma, self._gain,
                      self._z)
        self._started = True
        return self.estimate


__all__ = [
    "EsoEstimate",
    "discretise_zoh",
    "ExtendedStateObserver",
    "LEVANT_GAINS",
    "RobustExactDifferentiator",
    "current_estimator_gain",
]
