"""identify's open-loop experiment: the voltage sequences (rest, step, multisine, ramp,
1 Hz loop; :mod:`pea_stage.tools.identify` says why each) played through a backend's
:class:`~pea_stage.backends.loop.HardwareLoop`, in lockstep for a simulation and one
period of wall time per sample otherwise, with what was applied and measured recorded.
Units: V, µm, s, Hz.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..analysis import identification as lin
from ..backends.errors import BackendError
from ..backends.loop import HardwareLoop
from ..backends.loop_config import LoopConfig
from ..backends.safety_config import SafetyConfig


class IdentifyError(ValueError):
    """Bad input: an unknown stage, an out dir in the way, an impossible experiment."""


@dataclass
class Options:
    rate_hz: float = 10_000.0
    bias_v: float | None = None
    range_um: tuple[float, float] = (0.0, 100.0)
    creep_s: float = 1.2
    loop_hz: float = 1.0
    cycles: int = 3
    multisine_periods: int = 5
    multisine_peak_v: float = 0.5
    slew_v_per_s: float = 1.0e4
    u_limits: tuple[float, float] = (-5.0, 20.0)  # intersected with the device's


@dataclass
class Record:
    """The experiment as run: applied u, the measured y after it, the reading's stamp
    (the backend's time, s), segment ids."""

    u: list = field(default_factory=list)
    y: list = field(default_factory=list)
    t: list = field(default_factory=list)
    segment: list = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        return {"u": np.array(self.u), "y": np.array(self.y), "t": np.array(self.t),
                "segment": np.array(self.segment, dtype=int)}


class Runner:
    """Plays voltage sequences through a HardwareLoop (lockstep for a simulation,
    one tick a period of wall time otherwise) and records what was applied."""

    def __init__(self, backend, options: Options, simulated: bool) -> None:
        period = 1.0 / options.rate_hz
        self.period, self.simulated = period, simulated
        safety = SafetyConfig(period=period, slew_rate=options.slew_v_per_s,
                              u_min=options.u_limits[0], u_max=options.u_limits[1],
                              watchdog_periods=1000)
        self.loop = HardwareLoop(backend, safety,
                                 LoopConfig(rate_hz=options.rate_hz, realtime=not simulated),
                                 name="identify")
        self.info = self.loop.configure()  # shuts the backend down if it fails
        self.limits = self.loop.safety.limits
        self.record = Record()
        self.now = 0.0
        try:
            self._start(options)
        except BaseException:
            self.loop.stop(self.now)
            raise

    def _start(self, options: Options) -> None:
        self.loop.activate(self.now)
        self._deadline = time.monotonic()
        self._pending = self.limits.safe_voltage
        if not self.simulated:  # the loop's ramp from the device's voltage, then a reading
            for _ in range(int(options.rate_hz * 2.0)):
                if self.loop.tick(self.now, self.period) is not None:
                    break
                self._wait()
            else:
                raise BackendError(f"identify: no reading from the backend after 2 s "
                                   f"({self.loop.last_fault or 'ramping in'})")

    def _wait(self) -> None:
        self._deadline += self.period
        delay = self._deadline - time.monotonic()
        if delay > 0:
            time.sleep(delay)

    def _tick(self):
        self._wait()
        m = self.loop.tick(self.now, self.period)
        if m is None:
            raise BackendError(f"identify: the backend failed: {self.loop.last_fault}")
        return m

    def play(self, u: np.ndarray, segment: int) -> np.ndarray:
        """Apply ``u`` one sample a period; the measurement after each (µm). In real
        time a tick reads the position the previous voltage made, then writes the
        next: the pairs are (voltage of the previous tick, this reading)."""
        record, loop, safety = self.record, self.loop, self.loop.safety
        out = np.empty(len(u))
        for k, value in enumerate(np.asarray(u, float).tolist()):
            if self.simulated:
                m = loop.step_lockstep(self.now, value, self.period)
                if m is None:
                    raise BackendError(f"identify: the backend failed: {loop.last_fault}")
                applied = loop.u
                self.now += self.period
            else:
                self.now += self.period
                safety.command(value, self.now)
                applied = self._pending
                m = self._tick()
                self._pending = safety.u
            record.u.append(applied)
            record.t.append(m.stamp if math.isfinite(m.stamp) else self.now)
            record.y.append(m.position)
            record.segment.append(segment)
            out[k] = m.position
        return out

    def stop(self) -> None:
        self.loop.stop(self.now)


def _half_cosine(start: float, end: float, samples: int) -> np.ndarray:
    shape = 0.5 * (1.0 - np.cos(np.pi * np.arange(1, samples + 1) / samples))
    return start + (end - start) * shape


REACHED_INSET = 0.01  # a loop the limits cut short spans its reach less this × it, each end


def _triangle(low: float, high: float, per_cycle: int) -> np.ndarray:
    phase = np.arange(per_cycle) / per_cycle
    return low + (high - low) * (1.0 - np.abs(1.0 - 2.0 * phase))


def run_experiment(runner: Runner, opts: Options) -> dict:
    """Rest, step, multisine, ramp and loop (see the module); what was chosen."""
    rate, limits = opts.rate_hz, runner.limits
    bias = opts.bias_v if opts.bias_v is not None else 0.3 * min(limits.u_max, 20.0)
    if not limits.u_min < bias < limits.u_max:
        raise IdentifyError(f"--bias-v {bias:g} V is outside the safety limits "
                            f"[{limits.u_min:g}, {limits.u_max:g}] V")
    rest = runner.play(np.full(int(0.05 * rate), limits.safe_voltage), 0)
    step = runner.play(np.full(int(opts.creep_s * rate), bias), 1)
    period = int(round(rate / 5.0))  # 5 Hz resolution
    peak = min(opts.multisine_peak_v, bias - limits.u_min, limits.u_max - bias)
    excitation = lin.multisine(rate, period, 20.0, min(5000.0, 0.45 * rate), peak_v=peak,
                               max_slew_v_per_s=0.5 * opts.slew_v_per_s)
    runner.play(np.tile(excitation.u, opts.multisine_periods) + bias, 2)
    gain = (np.mean(step[-int(0.1 * rate):]) - np.mean(rest)) / (bias - limits.safe_voltage)
    if not gain > 0:
        raise IdentifyError(f"the step to {bias:g} V moved the stage by a gain of {gain:g} "
                            "µm/V: no positive response to drive a loop with")
    y_bias = float(np.mean(step[-int(0.1 * rate):]))
    low_um, high_um = opts.range_um
    low, high = bias + (low_um - y_bias) / gain, bias + (high_um - y_bias) / gain
    per_cycle = int(round(rate / opts.loop_hz))
    for cycle in range(opts.cycles):
        low, high = max(low, limits.u_min), min(high, limits.u_max)
        if cycle == 0:
            runner.play(_half_cosine(bias, low, per_cycle // 2), 3)
        y = runner.play(_triangle(low, high, per_cycle), 4)
        if cycle < opts.cycles - 2:  # the chord correction of characterize's calibration;
            #                            the last two cycles (fitted) at the same voltages
            slope = (y.max() - y.min()) / (high - low)
            low, high = low + (low_um - y.min()) / slope, high + (high_um - y.max()) / slope
    runner.play(np.array([low]), 4)  # close the last cycle
    range_um, note = tuple(opts.range_um), None
    if low <= limits.u_min or high >= limits.u_max:  # the drive's limits do not reach the range: the loop spans what they do
        inset = REACHED_INSET * (y.max() - y.min())
        range_um = (float(max(low_um, y.min() + inset)), float(min(high_um, y.max() - inset)))
        note = (f"the drive's limits [{limits.u_min:g}, {limits.u_max:g}] V reach only "
                f"{y.min():.1f}-{y.max():.1f} µm, not {low_um:g}-{high_um:g} µm: the loop "
                f"width and the chord gain are over {range_um[0]:.1f}-{range_um[1]:.1f} µm "
                "(--range-um chooses the range)")
    return {"bias_v": float(bias), "excitation": excitation, "loop_v": (float(low), float(high)),
            "per_cycle": per_cycle, "rate_hz": rate, "range_um": range_um, "range_note": note,
            "loop_hz": opts.loop_hz, "limits_v": (limits.u_min, limits.u_max)}


__all__ = ["IdentifyError", "Options", "Record", "Runner", "run_experiment"]
