"""Identification of a stage model from open-loop data (numpy and scipy, no ROS).

Sampling convention (the one of :func:`pea_stage.core.stage.openloop.measure_loop`):
``u[k]`` is held over [kT, (k+1)T] and ``y[k]`` is the position measured after it,
so an ideal sensor gives ``y[k] = x((k+1)T)``; the delay reported is the extra delay
on top of that (a sensor delay of one sample: 1.0).

Linear part (small signal, around a bias): a periodic multisine (:func:`multisine`),
its frequency response at the excited bins averaged over whole periods
(:func:`frequency_response`), then a fit (:func:`fit_linear`) of

    H(s) = K·[(1 − r)·ω1²/(s² + 2ζ1ω1 s + ω1²) + r·ω2²/(s² + 2ζ2ω2 s + ω2²)]·e^{−sτ}

or, the second mode in series with the first (a sensor that sees it),

    H(s) = K·ω1²/(s² + 2ζ1ω1 s + ω1²)·ω2²/(s² + 2ζ2ω2 s + ω2²)·e^{−sτ}

(the second mode only when it is found; of the two, the one that fits better), compared with the data through its exact
zero-order-hold discretisation (fractional delay included), so nothing is lost to
aliasing up to the Nyquist frequency. Poles: Sanathanan–Koerner iterations of a
discrete rational fit (linear least squares), then a bounded nonlinear least-squares
polish of (ω, ζ, τ) (``scipy.optimize.least_squares``, trust region reflective) with the
gains K, r solved linearly at every step. a0 = ω1², a1 = 2ζ1ω1,
b0 = K·a0 (the small-signal gain; the large-signal b0 is the chord gain of the
hysteresis loop times a0, see :mod:`.identification_nonlinear`).
Units: µm, V, s, Hz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm
from scipy.optimize import least_squares


@dataclass(frozen=True)
class Multisine:
    """One period of a multisine: ``u`` (V, zero mean), ``bins`` (excited DFT bins of
    a period of ``len(u)`` samples), ``rate_hz``."""

    u: np.ndarray
    bins: np.ndarray
    rate_hz: float

    @property
    def frequencies(self) -> np.ndarray:
        return self.bins * self.rate_hz / len(self.u)


def multisine(rate_hz: float, period: int, f_min: float, f_max: float, *, peak_v: float,
              max_slew_v_per_s: float, tones: int = 240) -> Multisine:
    """Schroeder-phased multisine with about ``tones`` log-spaced bins in [f_min, f_max],
    scaled to a peak of ``peak_v`` or a slew of ``max_slew_v_per_s`` (the smaller)."""
    resolution = rate_hz / period
    low = max(1, int(math.ceil(f_min / resolution)))
    high = min(period // 2 - 1, int(f_max / resolution))
    bins = np.unique(np.round(np.geomspace(low, high, tones)).astype(int))
    n = np.arange(period)
    phases = -np.pi * np.arange(len(bins)) * (np.arange(len(bins)) + 1) / len(bins)
    u = np.cos(2.0 * np.pi * np.outer(n, bins) / period + phases).sum(axis=1)
    u -= u.mean()
    slew = np.max(np.abs(np.diff(np.concatenate([u, u[:1]])))) * rate_hz
    scale = min(peak_v / np.max(np.abs(u)), max_slew_v_per_s / slew)
    return Multisine(u * scale, bins, float(rate_hz))


@dataclass(frozen=True)
class FrequencyResponse:
    """Measured response at the excited frequencies: ``H`` (µm/V), its standard error
    ``sigma`` from the spread over periods, ``noise_rms_um`` (the position noise)."""

    frequencies: np.ndarray
    H: np.ndarray
    sigma: np.ndarray
    noise_rms_um: float
    periods: int


def frequency_response(u: np.ndarray, y: np.ndarray, excitation: Multisine,
                       skip: int = 1) -> FrequencyResponse:
    """The response over the whole periods of ``u``/``y`` after ``skip`` transient ones."""
    period = len(excitation.u)
    count = len(u) // period - skip
    if count < 2:
        raise ValueError(f"need at least {skip + 2} periods of {period} samples, "
                         f"found {len(u)} samples")
    shape = (count, period)
    us = np.asarray(u, float)[skip * period:(skip + count) * period].reshape(shape)
    ys = np.asarray(y, float)[skip * period:(skip + count) * period].reshape(shape)
    uf = np.fft.rfft(us, axis=1)[:, excitation.bins]
    yf = np.fft.rfft(ys, axis=1)[:, excitation.bins]
    per_period = yf / uf
    H = yf.mean(axis=0) / uf.mean(axis=0)
    sigma = per_period.std(axis=0, ddof=1) / math.sqrt(count)
    residual = ys - ys.mean(axis=0)
    residual -= residual.mean(axis=1, keepdims=True)  # drift (creep) between periods
    noise = float(np.sqrt(np.sum(residual**2) / (residual.size - period)))
    return FrequencyResponse(excitation.frequencies, H, sigma, noise, count)


# -- the model's exact sampled response -------------------------------------------------
def series_response(omega1: float, zeta1: float, omega2: float, zeta2: float,
                    frequencies: np.ndarray, rate_hz: float,
                    delay_samples: float) -> np.ndarray:
    """Sampled response (unit static gain) of the first mode seen through a second in
    series, ω1²/(s² + 2ζ1ω1 s + ω1²) · ω2²/(s² + 2ζ2ω2 s + ω2²) · e^{−sτ} (a
    non-collocated sensor, :class:`~pea_stage.core.stage.parts.SecondMode` "series"),
    ZOH input, output one period after the input, as :func:`mode_response`."""
    period = 1.0 / rate_hz
    whole = math.floor(delay_samples)
    fraction = delay_samples - whole
    a = np.zeros((5, 5))  # x1, x1', x2, x2' and the held input
    a[0, 1], a[1, 0], a[1, 1], a[1, 4] = 1.0, -omega1**2, -2.0 * zeta1 * omega1, omega1**2
    a[2, 3], a[3, 0], a[3, 2], a[3, 3] = 1.0, omega2**2, -omega2**2, -2.0 * zeta2 * omega2
    e_late = expm(a * (1.0 - fraction) * period)
    e_early = expm(a * fraction * period)
    phi = e_late[:4, :4] @ e_early[:4, :4]
    gamma0 = e_late[:4, 4]
    gamma1 = e_late[:4, :4] @ e_early[:4, 4]
    q = np.exp(-2j * np.pi * np.asarray(frequencies) * period)  # z^-1
    matrices = np.eye(4)[None, :, :] - q[:, None, None] * phi[None, :, :]
    inputs = gamma0[None, :] + q[:, None] * gamma1[None, :]
    states = np.linalg.solve(matrices, inputs[:, :, None])[:, :, 0]
    return states[:, 2] * q**whole


def mode_response(omega: float, zeta: float, frequencies: np.ndarray, rate_hz: float,
                  delay_samples: float) -> np.ndarray:
    """Sampled response (unit static gain) of ω²/(s² + 2ζωs + ω²)·e^{−sτ}, ZOH input,
    τ = ``delay_samples``/rate_hz, output one period after the input (see the module)."""
    period = 1.0 / rate_hz
    whole = math.floor(delay_samples)
    fraction = delay_samples - whole
    a = np.array([[0.0, 1.0, 0.0], [-omega**2, -2.0 * zeta * omega, omega**2],
                  [0.0, 0.0, 0.0]])
    e_late = expm(a * (1.0 - fraction) * period)  # the part held after the delay
    e_early = expm(a * fraction * period)
    phi = e_late[:2, :2] @ e_early[:2, :2]
    gamma0 = e_late[:2, 2]
    gamma1 = e_late[:2, :2] @ e_early[:2, 2]
    q = np.exp(-2j * np.pi * np.asarray(frequencies) * period)  # z^-1
    v1 = gamma0[0] + gamma1[0] * q
    v2 = gamma0[1] + gamma1[1] * q
    det = (1.0 - phi[0, 0] * q) * (1.0 - phi[1, 1] * q) - phi[0, 1] * phi[1, 0] * q * q
    return ((1.0 - phi[1, 1] * q) * v1 + phi[0, 1] * q * v2) / det * q**whole


FIT_BAND_HZ = 3500.0
"""The top of the fit's band (Hz): above the second modes of a flexure stage (1.5-3 kHz)
and far above the loop's crossover, where the delay matters. Above it the response
is 60-80 dB down at the noise, and a sensor's demodulation filter, a DAC's
reconstruction or a fractional delay's all-pass add phase that a pure delay e^{−sτ}
does not model (the presets' first-order Thiran of 0.5 samples at 10 kHz: 0.5 at 0 Hz,
0.57 fitted up to 3 kHz, 0.73 up to 5 kHz)."""
INFORMATIVE_SIGMA = 0.1  # a bin whose standard error is below this × |H| is resolved
MIN_INFORMATIVE_BINS = 10  # fewer resolved bins than this: the residual over every bin


@dataclass(frozen=True)
class LinearFit:
    """The fitted linear model: first mode (a0, a1), small-signal static gain K (µm/V),
    delay (samples), optional second mode (frequency Hz, damping, topology, in
    parallel its gain fraction r), and the relative RMS and largest residual of the
    fit over the excited bins the data resolve (standard error < INFORMATIVE_SIGMA ×
    |H|)."""

    a0: float
    a1: float
    static_gain: float
    delay_samples: float
    second_mode: dict | None
    residual_rms: float
    residual_max: float
    model_H: np.ndarray = field(repr=False)
    model_hz: np.ndarray = field(repr=False, default=None)  # the frequencies of model_H

    @property
    def b0(self) -> float:
        return self.static_gain * self.a0


def _modal_basis(theta: np.ndarray, fr: FrequencyResponse, rate_hz: float,
                 series: bool = False) -> np.ndarray:
    """Columns: the unit-gain sampled responses of each mode; theta = (ω1, ζ1[, ω2, ζ2], τ).
    ``series``: one column, the first mode through the second (:func:`series_response`)."""
    tau = theta[-1]
    if series:
        return series_response(*theta[:4], fr.frequencies, rate_hz, tau)[:, None]
    modes = (len(theta) - 1) // 2
    return np.stack([mode_response(theta[2 * i], theta[2 * i + 1], fr.frequencies, rate_hz, tau)
                     for i in range(modes)], axis=1)


def _solve_gains(theta, fr, rate_hz, weight, series=False) -> tuple[np.ndarray, np.ndarray]:
    """Gains of the modes (linear least squares) and the weighted residual."""
    basis = _modal_basis(theta, fr, rate_hz, series) * weight[:, None]
    target = fr.H * weight
    stacked = np.concatenate([basis.real, basis.imag])
    gains, *_ = np.linalg.lstsq(stacked, np.concatenate([target.real, target.imag]), rcond=None)
    residual = target - basis @ gains
    return gains, np.concatenate([residual.real, residual.imag])


def _sk_poles(fr: FrequencyResponse, rate_hz: float, order: int, shift: int,
              weight: np.ndarray, iterations: int = 8) -> np.ndarray:
    """Continuous poles of a discrete rational fit N(q)/D(q) of H (q = z^-1) by
    Sanathanan–Koerner iterations (numerator q^shift·(n0 + … + n_{order+1} q^{order+1}))."""
    q = np.exp(-2j * np.pi * fr.frequencies / rate_hz)
    H = fr.H
    numerator = np.stack([q**(shift + j) for j in range(order + 2)], axis=1)
    denominator = np.stack([-H * q**i for i in range(1, order + 1)], axis=1)
    design = np.concatenate([numerator, denominator], axis=1)
    d_prev = np.ones_like(H)
    coefficients = None
    for _ in range(iterations):
        w = weight / np.abs(d_prev)
        a = design * w[:, None]
        b = H * w
        coefficients, *_ = np.linalg.lstsq(np.concatenate([a.real, a.imag]),
                                           np.concatenate([b.real, b.imag]), rcond=None)
        d = coefficients[order + 2:]
        d_prev = 1.0 + sum(d[i] * q**(i + 1) for i in range(order))
    roots = np.roots(np.concatenate([[1.0], coefficients[order + 2:]]))
    return np.log(roots.astype(complex)) * rate_hz


def _pairs(poles: np.ndarray) -> list[tuple[float, float]]:
    """(ω, ζ) of the complex pole pairs (upper half plane), slowest first."""
    found = [(abs(p), -p.real / abs(p)) for p in poles if p.imag > 1e-6 and abs(p) > 0]
    return sorted(found)


def _fit_order(fr: FrequencyResponse, rate_hz: float, order: int, weight: np.ndarray,
               max_delay: float, series: bool = False):
    """Best (theta, gains, cost) of a model with ``order // 2`` modes (``series``: two,
    the second in series with the first), or None."""
    best = None
    for shift in range(int(max_delay) + 1):
        pairs = _pairs(_sk_poles(fr, rate_hz, order, shift, weight))
        if len(pairs) < order // 2:
            continue
        start = [v for pair in pairs[:order // 2] for v in pair]
        for tau in np.arange(0.0, max_delay + 1e-9, 0.25):
            theta = np.array(start + [tau])
            cost = float(np.sum(_solve_gains(theta, fr, rate_hz, weight, series)[1] ** 2))
            if best is None or cost < best[2]:
                best = (theta, None, cost)
    if best is None:
        return None
    theta = best[0]
    nyquist = math.pi * rate_hz
    lower = np.array([1.0, 1e-4] * (order // 2) + [0.0])
    upper = np.array([2.0 * nyquist, 2.0] * (order // 2) + [max_delay])
    # the polish: scipy's bounded trust-region least squares (numerical Jacobian), the
    # gains solved linearly inside every residual (variable projection); at most 40
    # evaluations of it besides the Jacobian's: a 4th-order fit to data without a second
    # mode wanders for hundreds otherwise
    polished = least_squares(lambda t: _solve_gains(t, fr, rate_hz, weight, series)[1],
                             np.clip(theta, lower, upper), bounds=(lower, upper),
                             method="trf", x_scale="jac", ftol=1e-12, xtol=1e-12,
                             gtol=1e-12, max_nfev=40)
    theta = polished.x
    gains, residual = _solve_gains(theta, fr, rate_hz, weight, series)
    return theta, gains, float(residual @ residual)


def band(fr: FrequencyResponse, max_hz: float) -> FrequencyResponse:
    """``fr`` at its frequencies up to ``max_hz``."""
    keep = fr.frequencies <= max_hz
    return FrequencyResponse(fr.frequencies[keep], fr.H[keep], fr.sigma[keep],
                             fr.noise_rms_um, fr.periods)


def fit_linear(fr: FrequencyResponse, rate_hz: float, *, max_delay: float = 4.0,
               allow_second_mode: bool = True,
               max_hz: float | None = FIT_BAND_HZ) -> LinearFit:
    """Fit one mode, and two when the second is clearly there (see the module), to the
    bins up to ``max_hz`` (None: every bin)."""
    if max_hz is not None:
        fr = band(fr, max_hz)
    weight = 1.0 / np.maximum(np.abs(fr.H), 1e-12)  # relative error at every frequency
    one = _fit_order(fr, rate_hz, 2, weight, max_delay)
    if one is None:
        raise ValueError("no lightly damped mode found in the frequency response")
    chosen, series = one, False
    if allow_second_mode:  # in parallel (a modal sum) or in series: the better that is real
        for topology in (False, True):
            two = _fit_order(fr, rate_hz, 4, weight, max_delay, topology)
            if two is not None and _second_mode_is_real(two, one, fr, topology) \
                    and two[2] < chosen[2]:
                chosen, series = two, topology
    theta, gains, _ = chosen
    model = _modal_basis(theta, fr, rate_hz, series) @ gains
    relative = np.abs(model - fr.H) * weight
    # the residual over the bins the data resolve: far above the modes, |H| falls under
    # the sensor noise, and there a perfect model is off by the noise
    measured = fr.sigma < INFORMATIVE_SIGMA * np.abs(fr.H)
    if np.count_nonzero(measured) < MIN_INFORMATIVE_BINS:
        measured = np.ones_like(measured)
    static = float(np.sum(gains))
    second = None
    if len(theta) == 5:
        second = {"frequency_hz": float(theta[2] / (2 * math.pi)), "damping": float(theta[3]),
                  "topology": "series" if series else "parallel"}
        if not series:
            second["gain_fraction"] = float(gains[1] / static)
    return LinearFit(a0=float(theta[0] ** 2), a1=float(2 * theta[0] * theta[1]),
                     static_gain=static, delay_samples=float(theta[-1]), second_mode=second,
                     residual_rms=float(np.sqrt(np.mean(relative[measured]**2))),
                     residual_max=float(np.max(relative[measured])), model_H=model,
                     model_hz=fr.frequencies)


def _second_mode_is_real(two, one, fr: FrequencyResponse, series: bool = False) -> bool:
    """A second mode counts if it is lightly damped, above the first, inside the excited
    band, in parallel carries ≥ 0.5 % of the static gain, and at least halves the fit's
    residual."""
    theta, gains, cost = two
    frequency = theta[2] / (2 * math.pi)
    fraction = 0.5 if series else gains[1] / np.sum(gains)
    inside = fr.frequencies[0] < frequency < fr.frequencies[-1]
    return bool(inside and theta[3] < 0.2 and theta[2] > theta[0] and 0.005 < fraction < 1.0
                and cost < 0.25 * one[2])
