"""A first-order sliding mode controller with a sign switching term, sampled.

The textbook law for x'' = −a1 x' − a0 x + b0 u (Utkin), on the nominal model:

    e = x̂ − xd,   s = e' + λ·e
    u = u_eq − K·sgn(s),   u_eq = (a0 x̂ + a1 x̂' + xd'' − λ·e') / b0

u_eq makes s' = 0 on the nominal model; the switching term −K·sgn(s) gives
s·s' ≤ −b0·K·|s| + |s|·|Δ| (Δ: what the model misses, as an acceleration), so
sliding is reached and held while b0·K exceeds |Δ|. Sampled with a zero-order
hold, sgn(s) flips from one sample to the next once s is near zero: u jumps by
2K every period or so. That is chattering, and this law is in the package to
measure it (:func:`~pea_stage.core.tuning.chattering_index`) against laws with a
continuous control.

Position only: x̂ and x̂' come from an extended state observer on the nominal
model (:class:`~pea_stage.core.estimators.ExtendedStateObserver`, one extended
state, all poles at exp(−ω_o T)) fed the measured position and the applied
voltage; its disturbance estimate is *not* used (this is the plain sign SMC, not
a disturbance-observer design). The observer makes the velocity unbiased under a
constant disturbance, so the comparison is about the switching, not about a bad
velocity.

Output limits [u_min, u_max] (V) and an optional slew limit (V/s, the drive's:
the switching then moves u by at most slew_rate·T per period, and the observer is
told the voltage the drive can actually follow); the observer is told the limited
value.
``sliding_variable``: s (µm/s). Units: µm, µm/s, µm/s², V, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

from .errors import ParameterError
from .estimators import ExtendedStateObserver
from .model import StageModel
from .position_pid import _from_mapping
from .reference import ReferenceSample


EQUIVALENT_FORMS = ("reference", "state")


@dataclass(frozen=True)
class SignSmcGains:
    """lam: λ (1/s) of s = e' + λe; k_switch: K (V) of the switching term;
    observer_bandwidth_hz: ω_o/2π of the velocity observer (Hz)."""

    lam: float = 500.0
    k_switch: float = 0.05
    observer_bandwidth_hz: float = 300.0

    def __post_init__(self) -> None:
        for name, unit in (("lam", "1/s"), ("k_switch", "V"), ("observer_bandwidth_hz", "Hz")):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    math.isfinite(value) and value > 0.0):
                raise ParameterError(name, value, f"a finite number > 0 ({unit})")

    @classmethod
    def from_mapping(cls, gains: Mapping[str, float]) -> "SignSmcGains":
        return _from_mapping(cls, gains)


class SignSmc:
    """The sampled sign SMC at a fixed ``period`` (s) from the measured position.

    ``update(x, v, reference)``: ``x`` is the measured position (µm), ``v`` is not
    used (it may be NaN).
    """

    def __init__(self, gains: SignSmcGains = SignSmcGains(), *, period: float,
                 model: StageModel = StageModel(), u_min: float = -4.0,
                 u_max: float = 20.0, equivalent: str = "reference",
                 slew_rate: float = math.inf) -> None:
        if equivalent not in EQUIVALENT_FORMS:
            raise ParameterError("equivalent", equivalent, f"one of {', '.join(EQUIVALENT_FORMS)}")
        self.equivalent = equivalent
        if isinstance(period, bool) or not isinstance(period, (int, float)) or not (
                math.isfinite(period) and period > 0.0):
            raise ParameterError("period", period, "a finite time > 0 s")
        if not (math.isfinite(u_min) and math.isfinite(u_max) and u_min < u_max):
            raise ParameterError("u_max", u_max, f"a finite voltage > u_min = {u_min}")
        if isinstance(slew_rate, bool) or not isinstance(slew_rate, (int, float)) or not (
                slew_rate > 0.0):
            raise ParameterError("slew_rate", slew_rate, "a rate > 0 V/s (inf: none)")
        self.gains = gains
        self.period = float(period)
        self.max_step = float(slew_rate) * float(period)  # V per period
        self.model = model
        self.u_min = float(u_min)
        self.u_max = float(u_max)
        self.observer = ExtendedStateObserver(
            period=self.period, bandwidth_hz=gains.observer_bandwidth_hz, b0=model.b0,
            a0=model.a0, a1=model.a1, extended_states=1)
        self.reset()

    def reset(self) -> None:
        self.observer.reset()
        self.sliding_variable = 0.0
        self.saturated = False
        self._last = 0.0  # the last output, V (the drive starts at 0 V)

    def update(self, x: float, v: float, reference: ReferenceSample) -> float:
        y = float(x)
        if not math.isfinite(y):
            raise ParameterError("x", x, "a finite measured position (µm)")
        g, m = self.gains, self.model
        xh, vh, _, _ = self.observer.update(y)
        e = xh - reference.position
        e_dot = vh - reference.velocity
        s = e_dot + g.lam * e
        self.sliding_variable = s
        if self.equivalent == "state":
            spring = m.a0 * xh + m.a1 * vh
        else:
            spring = m.a0 * reference.position + m.a1 * reference.velocity
        u_eq = (spring + reference.acceleration - g.lam * e_dot) / m.b0
        u = u_eq - (g.k_switch if s > 0.0 else (-g.k_switch if s < 0.0 else 0.0))
        last, step = self._last, self.max_step
        limited = min(max(u, last - step, self.u_min), last + step, self.u_max)
        self.saturated = limited != u
        self._last = limited
        self.observer.hold(limited)
        return limited


__all__ = ["SignSmc", "SignSmcGains"]
