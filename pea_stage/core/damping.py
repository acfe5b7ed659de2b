"""Damping plus tracking: integral resonant control (IRC) of the first mode inside an
outer PI loop, from the measured position alone; and the linear analysis of any
linear sampled law against the stage (closed-loop eigenvalues, damping, bandwidth).

The design (continuous time): integral resonant control (Aphale, Fleming and
Moheimani, Smart Mater. Struct. 16, 2007) with the tracking input applied at the
input of the IRC integrator, so that the damped loop itself tracks. G(s) = g·ωn²/(s² + 2ζωn s + ωn²) is the stage (g = b0/a0 = 5.46 µm/V,
fn = 522 Hz, ζ = 0.028). Adding a feedthrough −D' (D' > g, µm/V) to it gives
G̃ = G − D', whose zeros lie below the resonance, at ωn·√(1 − g/D'): the pole and
zero interlace, and the integrator in positive feedback around G̃ moves the poles
deep into the left half-plane (a root locus that cannot leave it). The law, with
u = z the integrator's output (the voltage), e = xd − y:

    q' = e                                       outer integral, µm·s
    r' = xd + kp·e + ki·q                        the PI-corrected reference, µm
    z' = k·(y − D'·z + σ·r'),  σ = (D' − g)/g    IRC integrator, V/s

At rest y − D'·u + σ·r' = 0 and y = g·u give u = r'/g and y = r': the scale σ of
the reference makes the inner loop's static gain exactly 1 on the nominal model
(it is the static feedforward), and the outer PI removes what the model misses
(gain error, hysteresis, creep). The price of the damping: y is fed back
positively at low frequency, so the inner loop amplifies a slow disturbance at
the plant input (hysteresis, creep) by D'/(D' − g) (3× for D' = 1.5 g) before the
outer PI acts on it.

Tuned quantities (:class:`IrcGains`): k (V/(µm·s)), D' (µm/V), kp (1), ki (1/s).

Discretisation: the bilinear (Tustin) map with prewarping at the first mode,
s → (ωp / tan(ωp T/2))·(z − 1)/(z + 1), applied to both integrators: the
trapezoidal rule with the step h = 2·tan(ωp T/2)/ωp instead of T, which makes the
discrete compensator's frequency response equal the continuous one at ωp = 2π·fn.
The implicit term D'·z is solved exactly (the update is linear in z_k). When fn
is not below 95 % of the Nyquist frequency (1 kHz: 522 Hz > 500 Hz) prewarping at
fn is impossible and h = T (plain Tustin). The output depends on y_k (direct
feedthrough), as the bilinear map of a strictly proper integrator does.

Anti-windup: z is the voltage itself, so it is clamped to [u_min, u_max] (exact
back-calculation); the outer integral is held while the output is clamped and
the error would drive it further (conditional integration, as in :mod:`pid`).

The update is the compiled kernel :mod:`pea_stage.core.kernels.irc`; :class:`IrcPi`
holds its parameters and state.

Units: µm, µm/s, V, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from .errors import ParameterError
from .kernels import irc as kernel
from .kernels.law import KERNELS, KernelLaw
from .kernels.layout import parameter_column
from .model import StageModel, ZohModel
from .position_pid import _from_mapping, _limits
from .reference import ReferenceSample


def _positive(name: str, value: float, unit: str, *, allow_zero: bool = False) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(name, value, f"a number ({unit})")
    if not math.isfinite(value) or value < 0.0 or (value == 0.0 and not allow_zero):
        raise ParameterError(name, value,
                             f"a finite number {'>=' if allow_zero else '>'} 0 ({unit})")


@dataclass(frozen=True)
class IrcGains:
    """irc_gain k (V/(µm·s)), feedthrough D' (µm/V, > the static gain b0/a0),
    kp (dimensionless) and ki (1/s) of the outer PI.

    The defaults are a hand design at 10 kHz (not the tuned values, which live in
    config/controller/irc_pi_*.yaml): D' = 1.5 g puts the zero at 0.58 fn and k ≈ 0.9 ωn/g
    gives the largest damping of the first mode for that D' (ζ ≈ 0.4, continuous
    time); ki = 300 /s, kp = 0.
    """

    irc_gain: float = 540.0
    feedthrough: float = 8.19
    kp: float = 0.0
    ki: float = 300.0

    def __post_init__(self) -> None:
        _positive("irc_gain", self.irc_gain, "V/(µm·s)")
        _positive("feedthrough", self.feedthrough, "µm/V")
        _positive("kp", self.kp, "dimensionless", allow_zero=True)
        _positive("ki", self.ki, "1/s", allow_zero=True)

    @classmethod
    def from_mapping(cls, gains: Mapping[str, float]) -> "IrcGains":
        return _from_mapping(cls, gains)


PREWARP_LIMIT = 0.95  # prewarp only at frequencies below this fraction of Nyquist


def prewarped_step(period: float, frequency_hz: float | None) -> float:
    """h = 2·tan(ωp T/2)/ωp, the trapezoidal step of Tustin's map prewarped at
    ``frequency_hz`` (T itself for None or a frequency not below PREWARP_LIMIT of
    Nyquist)."""
    if frequency_hz is None or frequency_hz >= PREWARP_LIMIT * 0.5 / period:
        return period
    w = 2.0 * math.pi * frequency_hz
    return 2.0 * math.tan(0.5 * w * period) / w


class IrcPi(KernelLaw):
    """IRC damping of the first mode + outer PI with static feedforward, sampled.

    ``update(x, v, reference)`` uses the measured position ``x`` (µm) only (``v``
    may be NaN). ``model``: the nominal model (its static gain scales the
    reference; its fn is the prewarp frequency). ``sliding_variable``: the error
    xd − y (µm), for logging. Output limits ``u_min``, ``u_max`` (V) and ``slew_rate``
    (V/s, inf: none), through the one voltage rule.
    """

    KERNEL = KERNELS["irc_pi"]

    def __init__(self, gains: IrcGains = IrcGains(), *, period: float,
                 model: StageModel = StageModel(), u_min: float = -4.0, u_max: float = 20.0,
                 prewarp_hz: float | None | str = "first_mode",
                 slew_rate: float = math.inf) -> None:
        _limits(period, u_min, u_max, slew_rate)
        g = model.static_gain
        if not gains.feedthrough > g:
            raise ParameterError("feedthrough", gains.feedthrough,
                                 f"> the static gain b0/a0 = {g:.4g} µm/V (else the IRC "
                                 "zeros are not below the resonance and the loop is unstable)")
        self.gains = gains
        self.period = float(period)
        self.model = model
        self.u_min = float(u_min)
        self.u_max = float(u_max)
        self.slew_rate = float(slew_rate)
        self.max_step = self.slew_rate * self.period  # V per period
        if prewarp_hz == "first_mode":
            prewarp_hz = model.natural_frequency_hz
        self.prewarp_hz = prewarp_hz
        self.step = prewarped_step(self.period, prewarp_hz)
        k, dp = gains.irc_gain, gains.feedthrough
        half = 0.5 * self.step
        den = 1.0 + half * k * dp
        self._load(parameter_column(kernel.FIELDS, dict(
            kp=gains.kp, ki=gains.ki, step=self.step, scale=(dp - g) / g, hk=half * k,
            den=den, keep=(1.0 - half * k * dp) / den, u_min=self.u_min, u_max=self.u_max,
            max_step=self.max_step)))

    z = KernelLaw.state_row(kernel.Z, "the integrator's output: the voltage (V)")
    integral = KernelLaw.state_row(kernel.INTEGRAL, "q, the outer integral (µm·s)")

    @property
    def state(self) -> tuple[float, ...]:
        """(z, q, e and d of the last sample, NaN before the first)."""
        nan = math.nan
        started = self.started
        return (self.z, self.integral, self._row(kernel.E) if started else nan,
                self._row(kernel.D) if started else nan)

    def set_state(self, state) -> None:
        """Continue from ``state`` (as :attr:`state` gives it) at the next update."""
        z, integral, e, d = (float(s) for s in state)
        if math.isnan(e) != math.isnan(d):
            raise ParameterError("state", state, "e and d both numbers (after a sample) or "
                                 "both NaN (before the first)")
        self.z, self.integral = z, integral
        self._set_started(not math.isnan(e))
        self._state[kernel.E, 0] = 0.0 if math.isnan(e) else e
        self._state[kernel.D, 0] = 0.0 if math.isnan(d) else d

    def unsaturated(self) -> "IrcPi":
        return IrcPi(self.gains, period=self.period, model=self.model, u_min=-1e12,
                     u_max=1e12, prewarp_hz=self.prewarp_hz)


# -- linear analysis of a sampled law against the stage ---------------------------

INPUTS = ("y", "xd", "xd_dot", "xd_ddot")


def compensator_matrices(law) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C, D) of a linear sampled law, read off its own ``update``:
    state_{k+1} = A state_k + B w_k, u_k = C state_k + D w_k, w = (y, xd, xd', xd'').

    ``law`` needs ``unsaturated()``, ``state`` and ``set_state`` (IrcPi,
    PositionPid). The law is probed with unit states and inputs, so the matrices are
    exactly what ``update`` computes (affine maps are probed about zero).
    """
    probe = law.unsaturated()
    n = len(probe.state)
    columns_state, columns_u = [], []

    def run(state, w):
        probe.set_state(state)
        u = probe.update(w[0], math.nan, ReferenceSample(w[1], w[2], w[3]))
        return np.array(probe.state, dtype=float), u

    zero_state, zero_w = np.zeros(n), np.zeros(len(INPUTS))
    s0, u0 = run(zero_state, zero_w)
    if np.any(s0 != 0.0) or u0 != 0.0:
        raise ParameterError("law", type(law).__name__, "a law that is linear (zero in, zero out)")
    for i in range(n):
        s, u = run(np.eye(n)[i], zero_w)
        columns_state.append(s)
        columns_u.append(u)
    a = np.array(columns_state).T
    c = np.array(columns_u)
    columns_state, columns_u = [], []
    for j in range(len(INPUTS)):
        s, u = run(zero_state, np.eye(len(INPUTS))[j])
        columns_state.append(s)
        columns_u.append(u)
    return a, np.array(columns_state).T, c, np.array(columns_u)


def plant_matrices(model: StageModel, period: float, delay_samples: int = 0):
    """(Φ, Γ, c): the exact ZOH model x_{k+1} = Φ x_k + Γ u_k, y_k = c x_k, with
    ``delay_samples`` stores on the measurement (y_k = x_{k−d})."""
    zoh = ZohModel.of(model, period)
    phi, gamma, c = zoh.phi.copy(), zoh.gamma.copy(), np.array([1.0, 0.0])
    for _ in range(int(delay_samples)):
        n = phi.shape[0]
        big = np.zeros((n + 1, n + 1))
        big[:n, :n] = phi
        big[n, :n] = c
        phi, gamma = big, np.concatenate([gamma, [0.0]])
        c = np.zeros(n + 1)
        c[n] = 1.0
    return phi, gamma, c


def closed_loop_matrices(law, model: StageModel = StageModel(), *, period: float | None = None,
                         delay_samples: int = 0, disturbance: bool = False):
    """(M, N, c_y): the closed loop X_{k+1} = M X_k + N w_k, y_k = c_y X_k, of the
    linear ``law`` on the linear stage ``model`` (X = plant, then law states;
    w = (xd, xd', xd'')). ``disturbance``: N has a fourth column, the input of a
    disturbance d added to the measurement the law reads (y_meas = y + d)."""
    period = law.period if period is None else period
    a, b, c, d = compensator_matrices(law)
    phi, gamma, cp = plant_matrices(model, period, delay_samples)
    npl, nc = phi.shape[0], a.shape[0]
    by, br = b[:, 0], b[:, 1:]
    dy, dr = d[0], d[1:]
    m = np.zeros((npl + nc, npl + nc))
    m[:npl, :npl] = phi + np.outer(gamma, dy * cp)
    m[:npl, npl:] = np.outer(gamma, c)
    m[npl:, :npl] = np.outer(by, cp)
    m[npl:, npl:] = a
    n = np.vstack([np.outer(gamma, dr), br])
    if disturbance:
        n = np.hstack([n, np.concatenate([gamma * dy, by])[:, np.newaxis]])
    cy = np.concatenate([cp, np.zeros(nc)])
    return m, n, cy


def poles(matrix: np.ndarray, period: float) -> list[tuple[float, float, float]]:
    """(|z|, frequency Hz, damping ratio) of every eigenvalue z = exp(sT); a real
    negative z is reported at the Nyquist frequency."""
    out = []
    for z in np.linalg.eigvals(matrix):
        if abs(z) < 1e-300:
            out.append((0.0, 0.0, 1.0))
            continue
        s = np.log(complex(z)) / period
        wn = abs(s)
        out.append((float(abs(z)), float(abs(s.imag) / (2.0 * math.pi)),
                    float(-s.real / wn) if wn > 0.0 else 1.0))
    return out


def least_damped(matrix: np.ndarray, period: float) -> tuple[float, float]:
    """(ζ, frequency Hz) of the least damped oscillatory pole pair (ζ < 0: unstable)."""
    pairs = [(zeta, f) for _, f, zeta in poles(matrix, period) if f > 0.0]
    if not pairs:
        return 1.0, 0.0
    return min(pairs)


def spectral_radius(matrix: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(matrix))))


def _response(a, b, c, d, period: float, omega: np.ndarray) -> np.ndarray:
    """(inputs, len(omega)): the response of the sampled system (a, b, c, d) at ω rad/s,
    python-control's frequency response (imported here, see :func:`_first_exit`)."""
    import control

    system = control.ss(a, b, c[np.newaxis, :], np.full((1, b.shape[1]), d), dt=period)
    return system(np.exp(1j * omega * period), squeeze=False)[0]


def frequency_response(law, frequencies_hz, model: StageModel = StageModel(), *,
                       delay_samples: int = 0) -> np.ndarray:
    """y/xd of the closed loop at ``frequencies_hz`` for xd = e^{jωt} (xd' = jω xd,
    xd'' = −ω² xd, as the trajectory publishes them)."""
    m, n, cy = closed_loop_matrices(law, model, delay_samples=delay_samples)
    w = 2.0 * math.pi * np.atleast_1d(np.asarray(frequencies_hz, dtype=float))
    response = _response(m, n, cy, 0.0, law.period, w)  # (inputs xd, xd', xd'', ω)
    return response[0] + 1j * w * response[1] - w * w * response[2]


def _first_exit(response, nyquist: float, lowest_hz: float, margin) -> float:
    """The lowest frequency (Hz) at which ``margin(response(f))`` (> 0 inside) falls
    below 0: found on a log grid from ``lowest_hz`` to Nyquist, then by Brent's method
    (scipy.optimize.brentq) between the grid points around it; Nyquist if never.
    scipy.optimize and python-control are imported where used: the laws of this module
    run in the nodes, which need not load them."""
    from scipy.optimize import brentq

    grid = np.logspace(math.log10(lowest_hz), math.log10(0.999 * nyquist), 400)
    outside = np.nonzero(margin(response(grid)) < 0.0)[0]
    if outside.size == 0:
        return float(nyquist)
    i = int(outside[0])
    if i == 0:
        return float(grid[0])
    return float(brentq(lambda f: margin(response([f]))[0], grid[i - 1], grid[i]))


def closed_loop_bandwidth(law, model: StageModel = StageModel(), *, delay_samples: int = 0,
                          level_db: float = 3.0) -> float:
    """The lowest frequency (Hz) at which |y/xd| leaves 1 ± ``level_db`` dB (the −3 dB
    bandwidth, or the first +3 dB peak if that comes first)."""
    limit = 10.0 ** (abs(level_db) / 20.0)
    return _first_exit(lambda f: frequency_response(law, f, model, delay_samples=delay_samples),
                       0.5 / law.period, 0.1,
                       lambda h: np.minimum(np.abs(h) - 1.0 / limit, limit - np.abs(h)))


def sensitivity(law, frequencies_hz, model: StageModel = StageModel(), *,
                delay_samples: int = 0) -> np.ndarray:
    """S = y_meas/d at ``frequencies_hz``: how much of a disturbance d added to the
    measured position the loop leaves in it (|S| < 1: feedback suppresses it)."""
    m, n, cy = closed_loop_matrices(law, model, delay_samples=delay_samples, disturbance=True)
    w = 2.0 * math.pi * np.atleast_1d(np.asarray(frequencies_hz, dtype=float))
    return _response(m, n[:, 3:], cy, 1.0, law.period, w)[0]


def feedback_bandwidth(law, model: StageModel = StageModel(), *, delay_samples: int = 0,
                       level_db: float = -3.0) -> float:
    """The lowest frequency (Hz) at which |S| rises to ``level_db`` (−3 dB): below
    it the feedback suppresses disturbances, whatever any feedforward does."""
    limit = 10.0 ** (level_db / 20.0)
    return _first_exit(lambda f: sensitivity(law, f, model, delay_samples=delay_samples),
                       0.5 / law.period, 0.01, lambda s: limit - np.abs(s))


__all__ = [
    "INPUTS",
    "IrcGains",
    "IrcPi",
    "closed_loop_bandwidth",
    "closed_loop_matrices",
    "compensator_matrices",
    "feedback_bandwidth",
    "frequency_response",
    "least_damped",
    "plant_matrices",
    "poles",
    "prewarped_step",
    "sensitivity",
    "spectral_radius",
]
