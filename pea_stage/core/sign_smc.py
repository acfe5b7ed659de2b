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
``sliding_variable``: s (µm/s). The update is the compiled kernel
:mod:`pea_stage.core.kernels.sign`; :class:`SignSmc` holds its parameters and state.
Units: µm, µm/s, µm/s², V, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

from .errors import ParameterError
from .estimators import EsoEstimate, ExtendedStateObserver
from .kernels import sign as kernel
from .kernels.law import KERNELS, KernelLaw
from .kernels.layout import parameter_column
from .model import StageModel
from .position_pid import _from_mapping, _limits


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


class SignSmc(KernelLaw):
    """The sampled sign SMC at a fixed ``period`` (s) from the measured position.

    ``update(x, v, reference)``: ``x`` is the measured position (µm), ``v`` is not
    used (it may be NaN). ``observer``: the ESO's design (its φ, Γ, L are the kernel's;
    its estimate is the kernel state's, :attr:`estimate`).
    """

    KERNEL = KERNELS["sign_smc"]

    def __init__(self, gains: SignSmcGains = SignSmcGains(), *, period: float,
                 model: StageModel = StageModel(), u_min: float = -4.0,
                 u_max: float = 20.0, equivalent: str = "reference",
                 slew_rate: float = math.inf) -> None:
        if equivalent not in EQUIVALENT_FORMS:
            raise ParameterError("equivalent", equivalent, f"one of {', '.join(EQUIVALENT_FORMS)}")
        _limits(period, u_min, u_max, slew_rate)
        self.equivalent = equivalent
        self.gains = gains
        self.period = float(period)
        self.slew_rate = float(slew_rate)
        self.max_step = self.slew_rate * self.period  # V per period
        self.model = model
        self.u_min = float(u_min)
        self.u_max = float(u_max)
        self.observer = ExtendedStateObserver(
            period=self.period, bandwidth_hz=gains.observer_bandwidth_hz, b0=model.b0,
            a0=model.a0, a1=model.a1, extended_states=1)
        self._load(parameter_column(kernel.FIELDS, dict(
            lam=gains.lam, k_switch=gains.k_switch, a0=model.a0, a1=model.a1, b0=model.b0,
            state_form=1.0 if equivalent == "state" else 0.0, u_min=self.u_min,
            u_max=self.u_max, max_step=self.max_step), observer=self.observer))

    held_voltage = KernelLaw.state_row(kernel.U_HELD, "the voltage the observer was told "
                                       "was applied (V)")

    @property
    def estimate(self) -> EsoEstimate:
        """The observer's (x̂, x̂', f̂, 0) (NaN before the first sample)."""
        if not self.started:
            return EsoEstimate(math.nan, math.nan, math.nan, math.nan)
        return EsoEstimate(*(float(v) for v in self._z[:3, 0]), 0.0)


__all__ = ["SignSmc", "SignSmcGains"]
