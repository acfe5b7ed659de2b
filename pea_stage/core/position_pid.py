"""The PID baseline from the measured position alone.

:class:`~pea_stage.core.pid.Pid` (static feedforward, clamping anti-windup) takes a
velocity; a capacitive sensor gives none. :class:`PositionPid` feeds it a filtered
backward difference of the measured position, so the derivative term acts on

    v̂_k = a·v̂_{k−1} + (1 − a)·(y_k − y_{k−1})/T,   a = exp(−2π f_d T)

(a first-order low-pass with cut-off f_d, pole matched exactly, unit gain on a
ramp). With kd = 0 the estimate is still computed but multiplies nothing. Units:
µm, µm/s, V, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

from .errors import ParameterError
from .model import StageModel
from .pid import Pid, PidGains
from .reference import ReferenceSample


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


class PositionPid:
    """PID + static feedforward + anti-windup (:class:`Pid`) on the measured position.

    ``update(x, v, reference)``: ``x`` is the measured position (µm); ``v`` is ignored
    (it may be NaN). Limits ``u_min``, ``u_max`` (V) as for :class:`Pid`.
    """

    def __init__(self, gains: PositionPidGains = PositionPidGains(), *, period: float,
                 u_min: float = -4.0, u_max: float = 20.0, feedforward: bool = True,
                 model: StageModel = StageModel()) -> None:
        self.gains = gains
        self.pid = Pid(PidGains(gains.kp, gains.ki, gains.kd), period=period, u_min=u_min,
                       u_max=u_max, feedforward=feedforward, model=model)
        self.period = self.pid.period
        nyquist = 0.5 / self.period
        if gains.derivative_cutoff_hz >= nyquist:
            raise ParameterError("derivative_cutoff_hz", gains.derivative_cutoff_hz,
                                 f"below the Nyquist frequency {nyquist:g} Hz")
        self._a = math.exp(-2.0 * math.pi * gains.derivative_cutoff_hz * self.period)
        self.model = model
        self.feedforward = feedforward
        self.reset()

    @property
    def u_min(self) -> float:
        return self.pid.u_min

    @property
    def u_max(self) -> float:
        return self.pid.u_max

    def reset(self) -> None:
        self.pid.reset()
        self.velocity = 0.0  # v̂, µm/s
        self._y: float | None = None

    @property
    def sliding_variable(self) -> float:
        return self.pid.sliding_variable

    @property
    def saturated(self) -> bool:
        return self.pid.saturated

    # state access, for the linear analysis (damping.compensator_matrices)
    @property
    def state(self) -> tuple[float, ...]:
        return (self.pid.integral, self.velocity, math.nan if self._y is None else self._y)

    def set_state(self, state) -> None:
        self.pid.integral, self.velocity, y = (float(s) for s in state)
        self._y = None if math.isnan(y) else y

    def unsaturated(self) -> "PositionPid":
        """The same law with limits far out of reach (for the linear analysis)."""
        return PositionPid(self.gains, period=self.period, u_min=-1e12, u_max=1e12,
                           feedforward=self.feedforward, model=self.model)

    def update(self, x: float, v: float, reference: ReferenceSample) -> float:
        y = float(x)
        if not math.isfinite(y):
            raise ParameterError("x", x, "a finite measured position (µm)")
        previous = self._y
        if previous is not None:
            a = self._a
            self.velocity = a * self.velocity + (1.0 - a) * (y - previous) / self.period
        self._y = y
        return self.pid.update(y, self.velocity, reference)


__all__ = ["PositionPid", "PositionPidGains"]
