"""The parts of a realistic stage and their parameters (each part optional).

Every parameter is validated on construction; an error names the parameter, the
value found and what is allowed (:class:`~pea_stage.core.errors.ParameterError`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError, check_fields, check_number
from ..model import StageModel


_number = check_number


def _span(name: str, value, allowed: str = "[low, high] with low < high, finite"):
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise ParameterError(name, value, allowed)
    low = _number(name, value[0], allowed, lambda v: True)
    high = _number(name, value[1], allowed, lambda v: True)
    if not low < high:
        raise ParameterError(name, value, allowed)
    return (low, high)


def _bits(name: str, value) -> int:
    allowed = "an integer number of bits in 2..32, or null (no quantisation)"
    if isinstance(value, bool) or not isinstance(value, (int, float)) or int(value) != value:
        raise ParameterError(name, value, allowed)
    if not 2 <= int(value) <= 32:
        raise ParameterError(name, value, allowed)
    return int(value)

TOPOLOGIES = ("parallel", "series")
DELAY_ALLOWED = "a number of samples in 0..100 (a fraction: a first-order Thiran all-pass)"


def _check_topology(value) -> None:
    if value not in TOPOLOGIES:
        raise ParameterError("second_mode.topology", value, f"one of {', '.join(TOPOLOGIES)}")


def _delay(value) -> int | float:
    """A sensor delay in samples: an int when whole, else a float in (0, 100)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not (math.isfinite(value) and 0 <= value <= 100):
        raise ParameterError("sensor.delay_samples", value, DELAY_ALLOWED)
    return int(value) if float(value).is_integer() else float(value)


def thiran_split(delay: float) -> tuple[int, float | None]:
    """(whole samples of the delay line, the all-pass coefficient η or None).

    A whole delay is the delay line alone. A fractional delay D keeps
    n = max(0, floor(D − 1/2)) samples in the line and gives the rest, d = D − n
    (in [1/2, 3/2) from D = 1/2 on), to the first-order Thiran all-pass
    (η + z⁻¹)/(1 + η z⁻¹), η = (1 − d)/(1 + d): unit gain at every frequency (the
    sensor's noise keeps its RMS, a resonance its height), phase delay d at low
    frequency (maximally flat group delay), stable for d > 0. For d in [1/2, 3/2]
    its phase delay is within 2.5 % of d up to ωT = 0.5 (800 Hz at 10 kHz) and
    within 18 % at a quarter of the sampling rate. Linear interpolation between
    two samples would have the same low-frequency delay but a low-pass gain
    (cos(ωT/2) at d = 1/2) that hides part of the noise and of a resonance.
    """
    if float(delay).is_integer():
        return int(delay), None
    whole = max(0, math.floor(delay - 0.5))
    d = delay - whole
    return whole, (1.0 - d) / (1.0 + d)



@dataclass(frozen=True)
class Hysteresis:
    """Bouc–Wen hysteresis (n = 1) on the drive, h in V.

    A: dimensionless loop gain; beta, gamma: 1/V, shape (beta + gamma > 0 and
    beta >= gamma, the bounded class); d: linear gain of the hysteretic drive
    W = d·u − h relative to the nominal model (d > 1 restores the mean slope that
    h takes away).
    """

    A: float = 0.406
    beta: float = 0.045
    gamma: float = 0.045
    d: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "A", _number("hysteresis.A", self.A, "a finite number > 0",
                                              lambda v: v > 0))
        object.__setattr__(self, "d", _number("hysteresis.d", self.d, "a finite number > 0",
                                              lambda v: v > 0))
        beta = _number("hysteresis.beta", self.beta, "a finite number (1/V)", lambda v: True)
        gamma = _number("hysteresis.gamma", self.gamma, "a finite number (1/V)", lambda v: True)
        if not beta + gamma > 0:
            raise ParameterError("hysteresis.gamma", gamma, f"> -beta = {-beta} (beta + gamma > 0)")
        if not beta >= gamma:
            raise ParameterError("hysteresis.gamma", gamma, f"<= beta = {beta} (bounded class)")
        object.__setattr__(self, "beta", beta)
        object.__setattr__(self, "gamma", gamma)


@dataclass(frozen=True)
class Creep:
    """Logarithmic creep as a sum of first-order modes (a finite linear system).

    Mode time constants are log-spaced from tau_min_s to tau_max_s with
    modes_per_decade per decade, each with weight per_decade / modes_per_decade of
    the hysteretic drive: a step then grows by ≈ per_decade per decade of time
    between the shortest and the longest time constant.
    """

    per_decade: float = 0.015
    tau_min_s: float = 0.03
    tau_max_s: float = 3000.0
    modes_per_decade: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "per_decade", _number(
            "creep.per_decade", self.per_decade, "a finite fraction in (0, 0.5]",
            lambda v: 0 < v <= 0.5))
        object.__setattr__(self, "tau_min_s", _number(
            "creep.tau_min_s", self.tau_min_s, "a finite time > 0 s", lambda v: v > 0))
        object.__setattr__(self, "tau_max_s", _number(
            "creep.tau_max_s", self.tau_max_s, f"a finite time >= tau_min_s = {self.tau_min_s} s",
            lambda v: v >= self.tau_min_s))
        object.__setattr__(self, "modes_per_decade", _number(
            "creep.modes_per_decade", self.modes_per_decade, "a finite number in (0, 10]",
            lambda v: 0 < v <= 10))

    @property
    def time_constants(self) -> tuple[float, ...]:
        decades = math.log10(self.tau_max_s / self.tau_min_s)
        count = max(1, int(round(decades * self.modes_per_decade)) + 1)
        if count == 1:
            return (self.tau_min_s,)
        return tuple(float(t) for t in np.logspace(math.log10(self.tau_min_s),
                                                   math.log10(self.tau_max_s), count))

    @property
    def weights(self) -> tuple[float, ...]:
        w = self.per_decade / self.modes_per_decade
        return (w,) * len(self.time_constants)


@dataclass(frozen=True)
class SecondMode:
    """A second, lightly damped mode above the first.

    topology "parallel" (the default): in parallel with the first (modal sum);
    gain_fraction r of the static gain moves from the first mode to this one, so
    the total static gain stays b0/a0. topology "series": in series with the first,
    between it and the sensor (a non-collocated sensor: the position the sensor sees
    is the first mode's through ω2²/(s² + 2ζ2ω2 s + ω2²), unit static gain);
    gain_fraction is not used.
    """

    frequency_hz: float = 2000.0
    damping: float = 0.02
    gain_fraction: float = 0.05
    topology: str = "parallel"

    def __post_init__(self) -> None:
        _check_topology(self.topology)
        object.__setattr__(self, "frequency_hz", _number(
            "second_mode.frequency_hz", self.frequency_hz, "a finite frequency > 0 Hz",
            lambda v: v > 0))
        object.__setattr__(self, "damping", _number(
            "second_mode.damping", self.damping, "a finite damping ratio > 0", lambda v: v > 0))
        object.__setattr__(self, "gain_fraction", _number(
            "second_mode.gain_fraction", self.gain_fraction, "a finite fraction in (0, 1)",
            lambda v: 0 < v < 1))


@dataclass(frozen=True)
class Sensor:
    """Position sensor chain: white noise, ADC (bits over range_um), delay in samples.

    noise_rms_nm = 0: no noise. adc_bits = None: no quantisation and no clipping.
    delay_samples: the measurement at t_k is the sensor's value at t_(k−delay); a
    fractional delay is a delay line of whole samples followed by a first-order
    Thiran all-pass (:func:`thiran_split`).
    seed: the noise generator's seed (reset() restarts the same sequence).
    """

    noise_rms_nm: float = 0.0
    adc_bits: int | None = None
    range_um: tuple[float, float] = (-25.0, 125.0)
    delay_samples: int | float = 0
    seed: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "noise_rms_nm", _number(
            "sensor.noise_rms_nm", self.noise_rms_nm, "a finite RMS >= 0 nm", lambda v: v >= 0))
        if self.adc_bits is not None:
            object.__setattr__(self, "adc_bits", _bits("sensor.adc_bits", self.adc_bits))
        object.__setattr__(self, "range_um", _span("sensor.range_um", self.range_um))
        object.__setattr__(self, "delay_samples", _delay(self.delay_samples))
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError("sensor.seed", self.seed, "an integer >= 0")

    @property
    def lsb_um(self) -> float | None:
        if self.adc_bits is None:
            return None
        low, high = self.range_um
        return (high - low) / (2**self.adc_bits - 1)


@dataclass(frozen=True)
class Drive:
    """Drive chain: DAC (bits over range_v), amplifier limits (V) and slew rate (V/s).

    Each is off when None. The DAC clips to its range and rounds to its nearest
    level; the amplifier clips its output and moves it at most slew_rate_v_per_s.
    """

    dac_bits: int | None = None
    dac_range_v: tuple[float, float] = (-5.0, 20.0)
    amplifier_limits_v: tuple[float, float] | None = None
    slew_rate_v_per_s: float | None = None

    def __post_init__(self) -> None:
        if self.dac_bits is not None:
            object.__setattr__(self, "dac_bits", _bits("drive.dac_bits", self.dac_bits))
        object.__setattr__(self, "dac_range_v", _span("drive.dac_range_v", self.dac_range_v))
        if self.amplifier_limits_v is not None:
            object.__setattr__(self, "amplifier_limits_v",
                               _span("drive.amplifier_limits_v", self.amplifier_limits_v))
        if self.slew_rate_v_per_s is not None:
            object.__setattr__(self, "slew_rate_v_per_s", _number(
                "drive.slew_rate_v_per_s", self.slew_rate_v_per_s, "a finite rate > 0 V/s, or null",
                lambda v: v > 0))

    @property
    def dac_lsb_v(self) -> float | None:
        if self.dac_bits is None:
            return None
        low, high = self.dac_range_v
        return (high - low) / (2**self.dac_bits - 1)


@dataclass(frozen=True)
class ModelError:
    """Factors on the plant's a0, a1, b0 that the controller does not know."""

    a0: float = 1.0
    a1: float = 1.0
    b0: float = 1.0

    def __post_init__(self) -> None:
        check_fields(self, "a finite factor in (0, 10]", lambda v: 0 < v <= 10, "model_error.")

    def apply(self, model: StageModel) -> StageModel:
        return StageModel(model.a1 * self.a1, model.a0 * self.a0, model.b0 * self.b0)
