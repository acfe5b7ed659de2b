"""Reference trajectories xd(t) with analytic first and second derivatives.

Every reference maps a time t (s) to a :class:`ReferenceSample` in µm, µm/s, µm/s².
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Protocol

from .errors import ParameterError


class ReferenceSample(NamedTuple):
    """xd (µm), xd' (µm/s), xd'' (µm/s²) at one instant."""

    position: float
    velocity: float
    acceleration: float


class Reference(Protocol):
    duration: float

    def sample(self, t: float) -> ReferenceSample: ...


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(name, value, "a finite number")
    return value


@dataclass(frozen=True)
class StepReference:
    """A step from ``initial`` to ``initial + amplitude`` µm at ``t_step`` s."""

    amplitude: float
    t_step: float = 0.0
    initial: float = 0.0
    duration: float = 12.0

    def __post_init__(self) -> None:
        _finite("amplitude", self.amplitude)
        if not self.duration > 0.0:
            raise ParameterError("duration", self.duration, "a time > 0 s")

    def sample(self, t: float) -> ReferenceSample:
        level = self.initial + (self.amplitude if t >= self.t_step else 0.0)
        return ReferenceSample(level, 0.0, 0.0)


@dataclass(frozen=True)
class StepSeriesReference:
    """Piecewise-constant levels (µm), each held for ``dwell`` s, starting at t = 0."""

    levels: tuple[float, ...]
    dwell: float = 12.0

    def __post_init__(self) -> None:
        if len(self.levels) == 0:
            raise ParameterError("levels", self.levels, "at least one level")
        for level in self.levels:
            _finite("levels", level)
        if not self.dwell > 0.0:
            raise ParameterError("dwell", self.dwell, "a time > 0 s")

    @property
    def duration(self) -> float:
        return self.dwell * len(self.levels)

    @property
    def step_times(self) -> tuple[float, ...]:
        return tuple(i * self.dwell for i in range(len(self.levels)))

    def sample(self, t: float) -> ReferenceSample:
        index = min(max(int(t // self.dwell), 0), len(self.levels) - 1)
        return ReferenceSample(self.levels[index], 0.0, 0.0)


@dataclass(frozen=True)
class SineSumReference:
    """Sum of sines: xd = offset + Σ amplitude_i · sin(2π f_i t + phase_i)."""

    amplitudes: tuple[float, ...]
    frequencies_hz: tuple[float, ...]
    phases: tuple[float, ...] = ()
    offset: float = 0.0
    duration: float = 16.0

    def __post_init__(self) -> None:
        if len(self.amplitudes) != len(self.frequencies_hz) or not self.amplitudes:
            raise ParameterError(
                "frequencies_hz",
                self.frequencies_hz,
                f"one frequency per amplitude ({len(self.amplitudes)} amplitudes)",
            )
        if self.phases and len(self.phases) != len(self.amplitudes):
            raise ParameterError("phases", self.phases, "empty or one per amplitude")
        for f in self.frequencies_hz:
            if not (math.isfinite(f) and f >= 0.0):
                raise ParameterError("frequencies_hz", f, "finite frequencies >= 0 Hz")

    def sample(self, t: float) -> ReferenceSample:
        position = self.offset
        velocity = 0.0
        acceleration = 0.0
        phases = self.phases or (0.0,) * len(self.amplitudes)
        for amplitude, frequency, phase in zip(self.amplitudes, self.frequencies_hz, phases):
            w = 2.0 * math.pi * frequency
            angle = w * t + phase
            s, c = math.sin(angle), math.cos(angle)
            position += amplitude * s
            velocity += amplitude * w * c
            acceleration -= amplitude * w * w * s
        return ReferenceSample(position, velocity, acceleration)


def published_complex(duration: float = 16.0) -> SineSumReference:
    """xd = 12 sin(2π·0.5 t) + 6 sin(10π·0.5 t) + sin(9π t) µm (SPEC section 3)."""
    return SineSumReference((12.0, 6.0, 1.0), (0.5, 2.5, 4.5), duration=duration)


def sine(amplitude: float, frequency_hz: float, offset: float = 0.0, duration: float = 10.0):
    return SineSumReference((amplitude,), (frequency_hz,), offset=offset, duration=duration)


def _check_wave(low: float, high: float, frequency_hz: float) -> None:
    if not high > low:
        raise ParameterError("high", high, f"a level above low = {low}")
    if not (math.isfinite(frequency_hz) and frequency_hz > 0.0):
        raise ParameterError("frequency_hz", frequency_hz, "a frequency > 0 Hz")


@dataclass(frozen=True)
class TriangleReference:
    """Symmetric triangle between ``low`` and ``high`` µm with ``frequency_hz``.

    Starts at ``low`` rising. xd'' is zero except at the corners (where it is
    an impulse and is reported as 0).
    """

    low: float
    high: float
    frequency_hz: float
    duration: float = 10.0

    def __post_init__(self) -> None:
        _check_wave(self.low, self.high, self.frequency_hz)

    def sample(self, t: float) -> ReferenceSample:
        span = self.high - self.low
        phase = (t * self.frequency_hz) % 1.0
        slope = 2.0 * span * self.frequency_hz
        if phase < 0.5:
            return ReferenceSample(self.low + 2.0 * span * phase, slope, 0.0)
        return ReferenceSample(self.high - 2.0 * span * (phase - 0.5), -slope, 0.0)


@dataclass(frozen=True)
class SawtoothReference:
    """The fast axis of a raster: a linear rise from ``low`` to ``high`` µm over
    ``rise`` of each period (1/``frequency_hz``), then a smooth flyback: the ramp's line
    plus Δ·(10σ³ − 15σ⁴ + 6σ⁵) over the rest (σ from 0 to 1), which returns to ``low``
    with the ramp's velocity and zero acceleration, so x, x' and x'' are continuous."""

    low: float
    high: float
    frequency_hz: float
    rise: float = 0.9
    duration: float = 10.0

    def __post_init__(self) -> None:
        _check_wave(self.low, self.high, self.frequency_hz)
        if not 0.5 <= self.rise < 1.0:
            raise ParameterError("rise", self.rise, "a share of the period in [0.5, 1)")

    def sample(self, t: float) -> ReferenceSample:
        period = 1.0 / self.frequency_hz
        s = (t * self.frequency_hz) % 1.0 * period
        up = self.rise * period
        slope = (self.high - self.low) / up
        if s < up:
            return ReferenceSample(self.low + slope * s, slope, 0.0)
        h = period - up
        delta = self.low - self.high - slope * h
        q = (s - up) / h
        return ReferenceSample(
            self.high + slope * (s - up) + delta * q ** 3 * (10.0 - 15.0 * q + 6.0 * q * q),
            slope + delta * 30.0 * q * q * (1.0 - q) ** 2 / h,
            delta * 60.0 * q * (1.0 - q) * (1.0 - 2.0 * q) / (h * h))


@dataclass(frozen=True)
class ShiftedReference:
    """``reference`` moved by ``offset`` µm: the same motion elsewhere in the travel."""

    reference: Reference
    offset: float

    def __post_init__(self) -> None:
        _finite("offset", self.offset)

    @property
    def duration(self) -> float:
        return self.reference.duration

    def sample(self, t: float) -> ReferenceSample:
        position, velocity, acceleration = self.reference.sample(t)
        return ReferenceSample(position + self.offset, velocity, acceleration)


PUBLISHED_STEPS_UM: tuple[float, ...] = (1, 2, 3, 5, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100)


def sample_times(duration: float, period: float) -> list[float]:
    """The sample instants k·period for k = 0 … round(duration / period)."""
    count = int(round(duration / period))
    return [k * period for k in range(count + 1)]


__all__ = [
    "PUBLISHED_STEPS_UM",
    "Reference",
    "ReferenceSample",
    "SawtoothReference",
    "ShiftedReference",
    "SineSumReference",
    "StepReference",
    "StepSeriesReference",
    "TriangleReference",
    "published_complex",
    "sample_times",
    "sine",
]
