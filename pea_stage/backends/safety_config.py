"""The safety layer's configuration and value types: :class:`SafetyConfig` (the
configured limits and checks, each checked when made), the effective limits
(:func:`effective_limits`: configured ∩ device), the states and what the layer
reports (:class:`Transition`, :class:`Decision`, :class:`SafetyStatus`).
Units: V, V/s, µm, µm/s, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import NamedTuple

from ..core.errors import ParameterError
from .base import BackendInfo
from .field_options import option


class SafetyStateError(RuntimeError):
    """A life-cycle call in a state that does not allow it (e.g. activate twice)."""


class State(str, Enum):
    INACTIVE = "inactive"  # backend not taking commands; output ramps to the safe voltage
    ACTIVE = "active"      # commands are applied (clamped, slew-limited)
    SAFE = "safe"          # watchdog: no fresh command; ramp to the safe voltage
    ESTOP = "estop"        # e-stop latched; ramp to the safe voltage; only reset() resumes
    FAULT = "fault"        # bad measurement or backend fault; ramp to the safe voltage

    def __str__(self) -> str:
        return self.value


# diagnostic_msgs/DiagnosticStatus levels: OK 0, WARN 1, ERROR 2
DIAGNOSTIC_LEVEL = {State.INACTIVE: 0, State.ACTIVE: 0, State.SAFE: 1, State.ESTOP: 2,
                    State.FAULT: 2}


def _finite(name: str, value, allowed: str = "a finite number") -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value):
        raise ParameterError(name, value, allowed)
    return float(value)


def _count(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ParameterError(name, value, f"an integer >= {minimum}")
    return value


@dataclass(frozen=True)
class SafetyConfig:
    """The configured limits and checks (the device's limits are intersected later).

    period: s, the plant's loop period (the watchdog and the slew step count in it).
    u_min, u_max: V, the configured command range. safe_voltage: V, where every
    safe state ramps to (must lie within the effective limits). slew_rate: V/s.
    watchdog_periods: no fresh command for this many periods → ``safe``.
    position_min, position_max: µm, the configured sensor range (±inf: only the
    device's). max_speed: µm/s, a measurement farther than ``max_speed·Δt +
    jump_tolerance`` from the last good one is implausible (None: no check).
    measurement_timeout_periods: no measurement for this many periods → fault (0: off).
    stuck_periods: this many identical positions in a row → fault "sensor stuck"
    (0: off; use it only with a noisy sensor, whose readings never repeat that long).
    resume_periods: consecutive good measurements that clear a fault when auto_resume.
    The fast loop (:class:`~.fastloop.FastLoop`) takes one too, at its law's period: its
    range, safe voltage and slew rate (the other checks are the plant's).
    """

    period: float
    u_min: float = -5.0
    u_max: float = 20.0
    safe_voltage: float = 0.0
    slew_rate: float = option(
        1.0e4, "V/s", "largest rate of change of the voltage the backend gets (the default "
        "lets the published 10 kHz runs through unchanged: ≤ 25 V per 0.1 ms; set your "
        "amplifier's for hardware)", 0.0, 1e9, gt=True, parameter_default=1.0e6)
    watchdog_periods: int = option(
        10, "periods", "no fresh command for this many periods (default: 0.5 s at 1 kHz, "
        "longer than the stalls a loaded machine gives) → state safe, ramp to safe_voltage; "
        "the next command resumes from the present output (lockstep: simulated time, which "
        "only advances with commands; realtime: the plant's loop time, its own stalls "
        "counted as 10 periods at most)", 1, 10_000_000,
        parameter_default=500)
    position_min: float = option(
        -math.inf, "µm", "lowest plausible measured position (intersected with the "
        "backend's sensor range); outside → fault", -1e9, 1e9, name="position_min_um",
        parameter_default=-1e6)
    position_max: float = option(
        math.inf, "µm", "highest plausible measured position (intersected with the "
        "backend's sensor range); outside → fault", -1e9, 1e9, name="position_max_um",
        parameter_default=1e6)
    max_speed: float | None = option(
        None, "µm/s", "a measurement farther than max_speed·Δt + jump_tolerance from the "
        "last good one → fault (0: no check)", 0.0, 1e12, name="max_speed_um_s",
        parameter_default=0.0)
    jump_tolerance: float = option(0.0, "µm", "see safety.max_speed_um_s (noise margin)",
                                   0.0, 1e6, name="jump_tolerance_um")
    measurement_timeout_periods: int = option(
        0, "periods", "realtime: no measurement for this many periods → fault (0: off)", 0,
        10_000_000)
    stuck_periods: int = option(
        0, "periods", "this many identical positions in a row → fault \"sensor stuck\" "
        "(0: off; only for a noisy sensor; ≥ 2)", 0, 10_000_000)
    resume_periods: int = option(
        10, "periods", "with safety.auto_resume: consecutive good measurements that clear "
        "a fault", 1, 10_000_000)
    auto_resume: bool = option(True, "-", "a fault clears by itself after "
                               "safety.resume_periods good measurements (false: it needs "
                               "~/reset)")

    def __post_init__(self) -> None:
        period = _finite("period", self.period, "a finite period > 0 s")
        if period <= 0:
            raise ParameterError("period", self.period, "a finite period > 0 s")
        u_min = _finite("u_min", self.u_min, "a finite voltage (V)")
        u_max = _finite("u_max", self.u_max, "a finite voltage (V)")
        if not u_min < u_max:
            raise ParameterError("u_max", self.u_max, f"> u_min = {u_min:g} V")
        safe = _finite("safe_voltage", self.safe_voltage, "a finite voltage (V)")
        if not u_min <= safe <= u_max:
            raise ParameterError("safe_voltage", self.safe_voltage,
                                 f"within [u_min, u_max] = [{u_min:g}, {u_max:g}] V")
        slew = _finite("slew_rate", self.slew_rate, "a finite rate > 0 V/s")
        if slew <= 0:
            raise ParameterError("slew_rate", self.slew_rate, "a finite rate > 0 V/s")
        for name in ("position_min", "position_max"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    math.isnan(value):
                raise ParameterError(name, value, "a number of µm (±inf: no limit)")
        if not self.position_min < self.position_max:
            raise ParameterError("position_max", self.position_max,
                                 f"> position_min = {self.position_min:g} µm")
        if self.max_speed is not None:
            speed = _finite("max_speed", self.max_speed, "a finite speed > 0 µm/s, or None")
            if speed <= 0:
                raise ParameterError("max_speed", self.max_speed,
                                     "a finite speed > 0 µm/s, or None")
        tolerance = _finite("jump_tolerance", self.jump_tolerance, "a finite length >= 0 µm")
        if tolerance < 0:
            raise ParameterError("jump_tolerance", self.jump_tolerance,
                                 "a finite length >= 0 µm")
        _count("watchdog_periods", self.watchdog_periods, 1)
        _count("measurement_timeout_periods", self.measurement_timeout_periods, 0)
        _count("stuck_periods", self.stuck_periods, 0)
        if self.stuck_periods == 1:
            raise ParameterError("stuck_periods", 1, "0 (off) or an integer >= 2")
        _count("resume_periods", self.resume_periods, 1)
        if not isinstance(self.auto_resume, bool):
            raise ParameterError("auto_resume", self.auto_resume, "true or false")


class Limits(NamedTuple):
    """The effective limits: the configured ones intersected with the device's."""

    u_min: float
    u_max: float
    safe_voltage: float
    position_min: float
    position_max: float


def _overlap(config: SafetyConfig, device: BackendInfo, low: str, high: str, noun: str,
             unit: str) -> tuple[float, float]:
    """The configured range ``low``..``high`` ∩ the device's; a clear error if empty."""
    lo = max(getattr(config, low), getattr(device, low))
    hi = min(getattr(config, high), getattr(device, high))
    if not lo < hi:
        raise ParameterError(
            f"{low}/{high}", (getattr(config, low), getattr(config, high)),
            f"a range overlapping the device {device.name!r}'s {noun}"
            f"[{getattr(device, low):g}, {getattr(device, high):g}] {unit}")
    return lo, hi


def effective_limits(config: SafetyConfig, device: BackendInfo | None = None) -> Limits:
    """Intersect the configured limits with the device's; a clear error if empty."""
    u_min, u_max = config.u_min, config.u_max
    p_min, p_max = config.position_min, config.position_max
    if device is not None:
        for name in ("u_min", "u_max", "position_min", "position_max"):
            value = getattr(device, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    math.isnan(value):
                raise ParameterError(f"device {device.name!r} {name}", value,
                                     "a number (±inf: no limit)")
        u_min, u_max = _overlap(config, device, "u_min", "u_max", "", "V")
        p_min, p_max = _overlap(config, device, "position_min", "position_max",
                                "sensor range ", "µm")
    if not u_min <= config.safe_voltage <= u_max:
        raise ParameterError("safe_voltage", config.safe_voltage,
                             f"within the effective limits [{u_min:g}, {u_max:g}] V "
                             f"(configured ∩ device)")
    return Limits(u_min, u_max, config.safe_voltage, p_min, p_max)


class Transition(NamedTuple):
    time: float
    old: State
    new: State
    reason: str


class Decision(NamedTuple):
    """What :meth:`SafetyLayer.step` decided for one period."""

    u: float        # V, the voltage to hand to the backend
    state: State
    reason: str


class SafetyStatus(NamedTuple):
    state: State
    reason: str
    since: float          # s, time of the last state change
    u: float              # V, the last output
    target: float         # V, where the output is heading
    limits: Limits
    slew_rate: float      # V/s
    estop_latched: bool
    counters: dict        # commands, rejected, clamped, ignored, watchdog, faults, estops, resets
    last_rejected: str    # why the last command was rejected ("" if none)
    last_fault: str       # the last fault's reason ("" if none)

    @property
    def level(self) -> int:
        """The diagnostic_msgs level of the state (OK 0, WARN 1, ERROR 2)."""
        return DIAGNOSTIC_LEVEL[self.state]

    def key_values(self) -> list[tuple[str, str]]:
        """(key, value) strings for a diagnostic_msgs/DiagnosticStatus."""
        limits = self.limits
        pairs = [("state", str(self.state)), ("reason", self.reason),
                 ("since_s", f"{self.since:.6f}"), ("u_V", f"{self.u:.6g}"),
                 ("target_V", f"{self.target:.6g}"),
                 ("u_min_V", f"{limits.u_min:.6g}"), ("u_max_V", f"{limits.u_max:.6g}"),
                 ("safe_voltage_V", f"{limits.safe_voltage:.6g}"),
                 ("slew_rate_V_per_s", f"{self.slew_rate:.6g}"),
                 ("estop_latched", str(self.estop_latched).lower())]
        pairs += [(name, str(value)) for name, value in self.counters.items()]
        pairs += [("last_rejected", self.last_rejected), ("last_fault", self.last_fault)]
        return pairs


__all__ = ["DIAGNOSTIC_LEVEL", "Decision", "Limits", "SafetyConfig", "SafetyStateError",
           "SafetyStatus", "State", "Transition", "effective_limits"]
