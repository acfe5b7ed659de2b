"""How the plant's hardware loop runs (:class:`LoopConfig`) and the states it goes
through (:class:`LoopState`, :data:`TRANSITIONS`); the safety layer has its own
:class:`~.safety_config.SafetyConfig`."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from ..core.errors import ParameterError
from .errors import BackendError


class LoopState(enum.Enum):
    """The hardware loop's state (:class:`~.loop.HardwareLoop`).

    ``inactive``: configured or not, not activated yet. ``active``: the safety layer's
    output goes to the backend. ``emergency_ramp``: after a backend fault, steps to the
    safe voltage sent with ``emergency_write``. ``recovering``: after a fault, on_error
    tried (back-off; real time: in a worker thread). ``ramp_in``: from the voltage the
    device holds to the safe voltage (after an activation or a reconnection), before
    the safety layer takes over. ``finalized``: stopped, the backend shut down.
    """

    INACTIVE = "inactive"
    ACTIVE = "active"
    EMERGENCY_RAMP = "emergency_ramp"
    RECOVERING = "recovering"
    RAMP_IN = "ramp_in"
    FINALIZED = "finalized"

    def __str__(self) -> str:
        return self.value


S = LoopState
TRANSITIONS: dict[LoopState, frozenset[LoopState]] = {
    # activate (ramp_in: the device holds another voltage); a read failed before it
    S.INACTIVE: frozenset({S.ACTIVE, S.RAMP_IN, S.RECOVERING, S.FINALIZED}),
    # a fault: emergency_ramp if the backend has emergency_write and is off safe
    S.ACTIVE: frozenset({S.EMERGENCY_RAMP, S.RECOVERING, S.FINALIZED}),
    # the safe voltage reached, or a step could not be sent
    S.EMERGENCY_RAMP: frozenset({S.RECOVERING, S.FINALIZED}),
    # on_error succeeded (ramp_in: the device holds another voltage)
    S.RECOVERING: frozenset({S.ACTIVE, S.RAMP_IN, S.FINALIZED}),
    # the safe voltage reached; a fault
    S.RAMP_IN: frozenset({S.ACTIVE, S.EMERGENCY_RAMP, S.RECOVERING, S.FINALIZED}),
    S.FINALIZED: frozenset(),  # stop() leads here from every other state
}
"""state → the states the loop may go to from it (every other change is refused)."""
del S


class LoopStateError(BackendError):
    """A change of the loop's state that :data:`TRANSITIONS` does not allow (a bug in
    the caller or the loop, e.g. activate() twice)."""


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


__all__ = ["LoopConfig", "LoopState", "LoopStateError", "TRANSITIONS"]
