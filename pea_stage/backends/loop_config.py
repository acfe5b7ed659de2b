"""How the plant's hardware loop runs (:class:`LoopConfig`); the safety layer has its
own :class:`~.safety_config.SafetyConfig`."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..core.errors import ParameterError


@dataclass(frozen=True)
class LoopConfig:
    """How the loop runs (the safety layer has its own :class:`~.safety_config.SafetyConfig`).

    rate_hz: the loop rate. realtime: wall-clock loop (else lockstep simulation).
    recovery_backoff_s, recovery_backoff_max_s: on_error retries (s, wall).
    threaded_recovery: real time: on_error in a worker thread (lockstep: always inline).
    close_ramp_max_s: on stop, the longest ramp to the safe voltage before deactivate.
    join_timeout_s: on stop, the longest wait for an on_error still running.
    """

    rate_hz: float
    realtime: bool = True
    recovery_backoff_s: float = 0.1
    recovery_backoff_max_s: float = 5.0
    threaded_recovery: bool = True
    close_ramp_max_s: float = 1.5
    join_timeout_s: float = 15.0

    def __post_init__(self) -> None:
        for name, low in (("rate_hz", 0.0), ("recovery_backoff_s", -1.0),
                          ("recovery_backoff_max_s", -1.0), ("close_ramp_max_s", -1.0),
                          ("join_timeout_s", -1.0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not math.isfinite(value) or value <= low or (low < 0 and value < 0):
                raise ParameterError(name, value, "a finite number > 0" if low == 0
                                     else "a finite number >= 0")
        if self.recovery_backoff_max_s < self.recovery_backoff_s:
            raise ParameterError("recovery_backoff_max_s", self.recovery_backoff_max_s,
                                 f">= recovery_backoff_s = {self.recovery_backoff_s:g} s")

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz


__all__ = ["LoopConfig"]
