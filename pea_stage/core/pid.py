"""A PID baseline with output limits and clamping anti-windup.

Same shape as :class:`~pea_stage.core.ntsmc.SampledNtsmc` (``update(x, v, reference)
-> u``, ``reset()``, ``sliding_variable``), so the controller node and
:func:`~pea_stage.core.simulate.simulate_sampled` run either.

    e = xd − x (µm),  ė = xd' − x' (µm/s)
    u = u_ff + kp·e + ki·∫e dt + kd·ė,  clamped to [u_min, u_max] V

u_ff = xd / (b0/a0) is an optional static feedforward (``feedforward=True``; off by
default: a step of u_ff rings the resonance, ≈ 94 % overshoot on a 10 µm step).
Anti-windup by clamping: the integral is not advanced during a sample in which the
output saturates and the error would drive it further into saturation.

The stage is lightly damped (ζ ≈ 0.028): integral action is stable only up to a loop
bandwidth of ≈ 2ζ·fn ≈ 29 Hz (SPEC section 5), and proportional action multiplies the
resonance peak of ≈ 18. The defaults (ki = 10 V/(µm·s) → crossover ≈ 9 Hz, kp = kd = 0)
are the integral controller of that section: the baseline to beat.

``sliding_variable`` is the tracking error e (µm), for logging.

``update(..., dt)`` integrates the elapsed time dt, but at most ``MAX_STEP_PERIODS``
periods: after a gap (a wall-clock loop that stalled) the error during the gap was
not measured, and integrating the error seen after it over the whole gap would kick
the output (0.3 s × 2 µm × ki = 10 V/(µm·s) = 6 V).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import ParameterError, check_fields
from .model import StageModel
from .reference import ReferenceSample

MAX_STEP_PERIODS = 2.0  # the integral advances by at most this many periods per update

@dataclass(frozen=True)
class PidGains:
    """kp: V/µm, ki: V/(µm·s), kd: V·s/µm."""

    kp: float = 0.0
    ki: float = 10.0
    kd: float = 0.0

    def __post_init__(self) -> None:
        check_fields(self, "a finite number >= 0", lambda v: v >= 0.0)


class Pid:
    """Sampled PID at a fixed ``period`` (s) with output limits (V)."""

    def __init__(
        self,
        gains: PidGains = PidGains(),
        *,
        period: float,
        u_min: float = -5.0,
        u_max: float = 20.0,
        feedforward: bool = False,
        model: StageModel = StageModel(),
    ) -> None:
        if not (math.isfinite(period) and period > 0.0):
            raise ParameterError("period", period, "a finite time > 0 s")
        if not (math.isfinite(u_min) and math.isfinite(u_max) and u_min < u_max):
            raise ParameterError("u_max", u_max, f"a finite voltage > u_min = {u_min}")
        self.gains = gains
        self.period = float(period)
        self.u_min = float(u_min)
        self.u_max = float(u_max)
        self.feedforward_gain = 1.0 / model.static_gain if feedforward else 0.0
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0  # ∫e dt, µm·s
        self.sliding_variable = 0.0
        self.saturated = False

    def update(self, x: float, v: float, reference: ReferenceSample,
               dt: float | None = None) -> float:
        """u (V); ``dt`` is the time since the previous update (default: ``period``;
        integrated up to MAX_STEP_PERIODS periods)."""
        g = self.gains
        e = reference.position - x
        e_dot = reference.velocity - v
        self.sliding_variable = e
        base = self.feedforward_gain * reference.position + g.kp * e + g.kd * e_dot
        step = self.period if dt is None else min(dt, MAX_STEP_PERIODS * self.period)
        if not (math.isfinite(step) and step >= 0.0):
            raise ParameterError("dt", dt, "a finite time >= 0 s")
        candidate = self.integral + step * e
        u = base + g.ki * candidate
        if u > self.u_max:
            self.saturated = True
            if e < 0.0:  # the error pulls back out of saturation: integrate
                self.integral = candidate
            return self.u_max
        if u < self.u_min:
            self.saturated = True
            if e > 0.0:
                self.integral = candidate
            return self.u_min
        self.saturated = False
        self.integral = candidate
        return u
