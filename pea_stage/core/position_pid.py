"""The PID baseline from the measured position alone (pid_ff).

A capacitive sensor gives no velocity; the derivative term acts on a filtered backward
difference of the measured position,

    v̂_k = a·v̂_{k−1} + (1 − a)·(y_k − y_{k−1})/T,   a = exp(−2π f_d T)

(a first-order low-pass with cut-off f_d, pole matched exactly, unit gain on a ramp),
with static feedforward and clamping anti-windup as :class:`~pea_stage.core.pid.Pid`
(the law with a measured velocity). With kd = 0 the estimate is still computed but
multiplies nothing. The update is the compiled kernel :mod:`pea_stage.core.kernels.pid`;
:class:`PositionPid` holds its parameters and state. Units: µm, µm/s, V, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

from .errors import ParameterError
from .kernels import pid as kernel
from .kernels.law import KERNELS, KernelLaw
from .kernels.layout import parameter_column
from .model import StageModel
from .pid import PidGains


@dataclass(frozen=True)
class PositionPidGains:
    """kp: V/µm, ki: V/(µm·s), kd: V·s/µm, derivative_cutoff_hz: f_d (Hz)."""

    kp: float = 0.0
    ki: float = 10.0
    kd: float = 0.0
    derivative_cutoff_hz: float = 200.0

    def __post_init__(self) -> None:
        PidGains(self.kp, self.ki, self.kd)  # validates kp, ki, kd
        f = self.derivative_cutoff_hz
        if isinstance(f, bool) or not isinstance(f, (int, float)) or not (
                math.isfinite(f) and f > 0.0):
            raise ParameterError("derivative_cutoff_hz", f, "a finite frequency > 0 Hz")

    @classmethod
    def from_mapping(cls, gains: Mapping[str, float]) -> "PositionPidGains":
        """From a mapping of gain names to values (e.g. the pid_ff.* gains of a params file)."""
        return _from_mapping(cls, gains)


def _from_mapping(cls, gains: Mapping[str, float]):
    allowed = list(cls.__dataclass_fields__)
    unknown = sorted(set(gains) - set(allowed))
    if unknown:
        raise ParameterError(unknown[0], gains[unknown[0]],
                             f"a gain of {cls.__name__}: one of {', '.join(allowed)}")
    return cls(**{k: float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                  for k, v in gains.items()})


def _limits(period, u_min, u_max, slew_rate) -> None:
    if isinstance(period, bool) or not isinstance(period, (int, float)) or not (
            math.isfinite(period) and period > 0.0):
        raise ParameterError("period", period, "a finite time > 0 s")
    if not (math.isfinite(u_min) and math.isfinite(u_max) and u_min < u_max):
        raise ParameterError("u_max", u_max, f"a finite voltage > u_min = {u_min}")
    if isinstance(slew_rate, bool) or not isinstance(slew_rate, (int, float)) or not (
            slew_rate > 0.0):
        raise ParameterError("slew_rate", slew_rate, "a rate > 0 V/s (inf: none)")


class PositionPid(KernelLaw):
    """PID + static feedforward + anti-windup on the measured position, sampled at
    ``period`` (s).

    ``update(x, v, reference)``: ``x`` is the measured position (µm); ``v`` is ignored
    (it may be NaN). Output limits ``u_min``, ``u_max`` (V) and ``slew_rate`` (V/s, inf:
    none), through the one voltage rule; the integral is held while a limit acts and
    the error drives further into it. ``feedforward``: u_ff = xd/(b0/a0) of ``model``.
    ``sliding_variable``: the error xd − y (µm).
    """

    KERNEL = KERNELS["pid_ff"]

    def __init__(self, gains: PositionPidGains = PositionPidGains(), *, period: float,
                 u_min: float = -4.0, u_max: float = 20.0, feedforward: bool = True,
                 model: StageModel = StageModel(), slew_rate: float = math.inf) -> None:
        _limits(period, u_min, u_max, slew_rate)
        self.period = float(period)
        nyquist = 0.5 / self.period
        if gains.derivative_cutoff_hz >= nyquist:
            raise ParameterError("derivative_cutoff_hz", gains.derivative_cutoff_hz,
                                 f"below the Nyquist frequency {nyquist:g} Hz")
        self.gains = gains
        self.model = model
        self.feedforward = feedforward
        self.u_min = float(u_min)
        self.u_max = float(u_max)
        self.slew_rate = float(slew_rate)
        self.max_step = self.slew_rate * self.period  # V per period
        self.feedforward_gain = 1.0 / model.static_gain if feedforward else 0.0  # V/µm
        self.pole = math.exp(-2.0 * math.pi * gains.derivative_cutoff_hz * self.period)
        self._load(parameter_column(kernel.FIELDS, dict(
            kp=gains.kp, ki=gains.ki, kd=gains.kd, feedforward=self.feedforward_gain,
            pole=self.pole, u_min=self.u_min, u_max=self.u_max, max_step=self.max_step)))

    integral = KernelLaw.state_row(kernel.INTEGRAL, "∫e dt (µm·s)")
    velocity = KernelLaw.state_row(kernel.VELOCITY, "v̂, the filtered velocity (µm/s)")

    # state access, for the linear analysis (damping.compensator_matrices)
    @property
    def state(self) -> tuple[float, ...]:
        """(∫e dt, v̂, the last measurement or NaN before the first sample)."""
        y = self._row(kernel.Y_LAST) if self.started else math.nan
        return (self.integral, self.velocity, y)

    def set_state(self, state) -> None:
        """Continue from ``state`` (as :attr:`state` gives it) at the next update."""
        self.integral, self.velocity, y = (float(s) for s in state)
        self._set_started(not math.isnan(y))
        self._state[kernel.Y_LAST, 0] = 0.0 if math.isnan(y) else y

    def unsaturated(self) -> "PositionPid":
        """The same law with limits far out of reach (for the linear analysis)."""
        return PositionPid(self.gains, period=self.period, u_min=-1e12, u_max=1e12,
                           feedforward=self.feedforward, model=self.model)


__all__ = ["PositionPid", "PositionPidGains"]
