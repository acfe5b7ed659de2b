"""Open-loop characterisation of a stage: the hysteresis loop and the creep after a step.

Pure numpy. The figures are computed from the sensor chain's output (what a lab
measures), against the commanded voltage:

* loop width: drive a periodic triangle or sine between ``low`` and ``high`` V;
  on the last cycle, the largest vertical distance between the falling and the
  rising branch at the same voltage, in % of the cycle's position range;
* creep per decade: after a voltage step at t = 0, the least-squares slope of
  y(t)/y(t0) − 1 against log10(t/t0) over [t0, end], with t0 = 0.1 s (SPEC section 5:
  ΔL(t) ≈ ΔL(t0)·[1 + γc·log10(t/t0)]), fitted on log-spaced samples so that every
  decade weighs the same.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..model import NO_DISTURBANCE, StageModel
from .plant import RealisticStage, StageConfig

CREEP_T0_S = 0.1
WAVEFORMS = ("triangle", "sine")


def _stage(config: StageConfig, model: StageModel, rate_hz: float) -> RealisticStage:
    return RealisticStage(model, period=1.0 / rate_hz, config=config,
                          disturbance=NO_DISTURBANCE)


def periodic_drive(low: float, high: float, frequency_hz: float, rate_hz: float,
                   cycles: int, waveform: str = "triangle") -> tuple[np.ndarray, int]:
    """Commanded voltages: a half-cosine lead-in from 0 V to ``low``, then ``cycles``
    periods low → high → low. Returns (u per sample, index of the first cycle)."""
    if waveform not in WAVEFORMS:
        raise ParameterError("waveform", waveform, f"one of {', '.join(WAVEFORMS)}")
    if not high > low:
        raise ParameterError("high", high, f"> low = {low} V")
    if int(cycles) != cycles or cycles < 1:
        raise ParameterError("cycles", cycles, "an integer >= 1")
    per_cycle = int(round(rate_hz / frequency_hz))
    if per_cycle < 8 or per_cycle % 2:
        raise ParameterError("rate_hz", rate_hz,
                             f"an even number >= 8 of samples per cycle at {frequency_hz} Hz")
    lead = per_cycle // 2
    lead_in = low * 0.5 * (1.0 - np.cos(np.pi * np.arange(lead) / lead))
    phase = np.arange(per_cycle * int(cycles)) / per_cycle % 1.0
    if waveform == "triangle":
        shape = 1.0 - np.abs(1.0 - 2.0 * phase)
    else:
        shape = 0.5 * (1.0 - np.cos(2.0 * np.pi * phase))
    return np.concatenate([lead_in, low + (high - low) * shape]), lead


@dataclass(frozen=True)
class Loop:
    """One measured loop. u: commanded V; y: measured µm (the whole run);
    first: index where the last cycle starts; per_cycle: samples per cycle."""

    u: np.ndarray
    y: np.ndarray
    first: int
    per_cycle: int

    @property
    def cycle(self) -> tuple[np.ndarray, np.ndarray]:
        end = self.first + self.per_cycle + 1
        return self.u[self.first:end], self.y[self.first:end]

    @property
    def range_um(self) -> tuple[float, float]:
        _, y = self.cycle
        return float(np.min(y)), float(np.max(y))

    @property
    def width_um(self) -> float:
        return loop_width(*self.cycle)

    @property
    def width_pct(self) -> float:
        low, high = self.range_um
        return 100.0 * self.width_um / (high - low) if high > low else 0.0


def loop_width(u: np.ndarray, y: np.ndarray, grid: int = 2001) -> float:
    """Largest |falling − rising| branch distance of one cycle that starts at its
    lowest voltage (rising half, then falling half), at equal voltage."""
    u, y = np.asarray(u, float), np.asarray(y, float)
    top = int(np.argmax(u))
    rise_u, rise_y = u[:top + 1], y[:top + 1]
    fall_u, fall_y = u[top:][::-1], y[top:][::-1]
    low, high = max(rise_u[0], fall_u[0]), min(rise_u[-1], fall_u[-1])
    if not high > low:
        return 0.0
    points = np.linspace(low, high, grid)
    rising = np.interp(points, *_increasing(rise_u, rise_y))
    falling = np.interp(points, *_increasing(fall_u, fall_y))
    return float(np.max(np.abs(falling - rising)))


def _increasing(u: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Keep the samples where u strictly increases (np.interp needs that)."""
    keep = np.concatenate([[True], np.diff(u) > 0])
    return u[keep], y[keep]


def measure_loop(config: StageConfig, low: float, high: float, *, frequency_hz: float = 1.0,
                 rate_hz: float = 10_000.0, cycles: int = 3, waveform: str = "triangle",
                 model: StageModel = StageModel()) -> Loop:
    """Drive the stage open loop; y[k] is measured after u[k] was held for a period."""
    u, _ = periodic_drive(low, high, frequency_hz, rate_hz, cycles, waveform)
    stage = _stage(config, model, rate_hz)
    advance, measure = stage.advance, stage.measure
    y = np.empty(len(u))
    for k, value in enumerate(u.tolist()):
        advance(value)
        y[k] = measure()
    per_cycle = int(round(rate_hz / frequency_hz))
    return Loop(u, y, len(u) - per_cycle - 1, per_cycle)


def calibrate_loop(config: StageConfig, target_um: tuple[float, float] = (0.0, 100.0), *,
                   tolerance_um: float = 0.05, max_iterations: int = 15,
                   voltage_limits: tuple[float, float] | None = None, **loop_options) -> Loop:
    """The loop whose last cycle spans ``target_um`` (e.g. the 0–100 µm range).

    Adjusts the low and high voltages by the loop's chord slope until both ends
    are within ``tolerance_um``. Raises ParameterError if that needs voltages
    outside ``voltage_limits`` (the drive's) or does not converge.
    """
    model = loop_options.get("model", StageModel())
    span = target_um[1] - target_um[0]
    low, high = target_um[0] / model.static_gain, target_um[1] / model.static_gain
    loop = None
    for _ in range(max_iterations):
        loop = measure_loop(config, low, high, **loop_options)
        y_low, y_high = loop.range_um
        if abs(y_low - target_um[0]) <= tolerance_um and abs(y_high - target_um[1]) <= tolerance_um:
            return loop
        slope = (y_high - y_low) / (high - low)
        if not slope > 0:
            break
        wanted = (low + (target_um[0] - y_low) / slope, high + (target_um[1] - y_high) / slope)
        if voltage_limits is not None:
            clamped = (max(wanted[0], voltage_limits[0]), min(wanted[1], voltage_limits[1]))
            stuck = (clamped[0] != wanted[0] and low == clamped[0]) or \
                (clamped[1] != wanted[1] and high == clamped[1])
            if stuck:  # an end was at the drive's limit already and must go further
                raise ParameterError(
                    "voltage range", (round(wanted[0], 3), round(wanted[1], 3)),
                    f"within the drive's limits {voltage_limits} V for a loop over "
                    f"{target_um[0]:g}–{target_um[1]:g} µm")
            wanted = clamped
        low, high = wanted
    found = loop.range_um if loop is not None else None
    raise ParameterError("loop range", found,
                         f"{target_um} µm within {tolerance_um} µm after {max_iterations} "
                         f"iterations (span {span:g} µm)")


@dataclass(frozen=True)
class CreepFit:
    """Creep after a step: per_decade (fraction), the fit's intercept and its largest
    deviation (fraction of y(t0)), over [t0, end] s."""

    per_decade: float
    intercept: float
    max_deviation: float
    t0: float
    end: float


def step_response(config: StageConfig, step_v: float, *, duration: float = 100.0,
                  rate_hz: float = 1000.0, model: StageModel = StageModel()
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(t, y): the measured position after a step from 0 V to ``step_v`` at t = 0."""
    n = int(round(duration * rate_hz))
    if n < 2:
        raise ParameterError("duration", duration, f"at least 2 samples at {rate_hz} Hz")
    stage = _stage(config, model, rate_hz)
    advance, measure = stage.advance, stage.measure
    y = np.empty(n + 1)
    for k in range(n + 1):
        y[k] = measure()
        advance(step_v)
    return np.arange(n + 1) / rate_hz, y


def fit_creep(t: np.ndarray, y: np.ndarray, t0: float = CREEP_T0_S,
              points_per_decade: int = 50) -> CreepFit:
    """Least-squares γc of y(t)/y(t0) − 1 = γc·log10(t/t0) + c on log-spaced samples."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    end = float(t[-1])
    if not end >= 10.0 * t0:
        raise ParameterError("duration", end, f">= {10 * t0} s (one decade after t0 = {t0} s)")
    decades = math.log10(end / t0)
    times = t0 * np.logspace(0.0, decades, max(3, int(decades * points_per_decade)))
    values = np.interp(times, t, y)
    y0 = values[0]
    if y0 == 0.0:
        raise ParameterError("y(t0)", y0, "a non-zero position (a step)")
    relative = values / y0 - 1.0
    logs = np.log10(times / t0)
    slope, intercept = np.polyfit(logs, relative, 1)
    deviation = float(np.max(np.abs(relative - (slope * logs + intercept))))
    return CreepFit(float(slope), float(intercept), deviation, t0, end)
