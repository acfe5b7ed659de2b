"""Fault recovery of the plant's loop: one ``on_error`` call off the loop's thread
(:class:`RecoveryWorker`) and the schedule of the calls (:class:`Backoff`)."""

from __future__ import annotations

import threading
from typing import Callable

from .errors import BackendError


def fault_text(error: Exception) -> str:
    """A BackendError's text; any other exception (a plugin's bug) with its type."""
    return str(error) if isinstance(error, BackendError) else f"{type(error).__name__}: {error}"


class RecoveryWorker(threading.Thread):
    """One on_error call off the loop's thread."""

    def __init__(self, backend, error: Exception) -> None:
        super().__init__(name="plant.on_error", daemon=True)
        self._backend, self._error = backend, error
        self.ok = False
        self.failure: Exception | None = None

    def run(self) -> None:
        try:
            self.ok = bool(self._backend.on_error(self._error))
        except Exception as failure:  # noqa: BLE001 - reported by the loop
            self.failure = failure


class Backoff:
    """When on_error is tried: at once after :meth:`restart`, then after ``first_s``
    doubling up to ``max_s`` (s on ``clock``, monotonic wall time)."""

    def __init__(self, first_s: float, max_s: float, clock: Callable[[], float]) -> None:
        self._first, self._max, self._clock = first_s, max_s, clock
        self.delay = first_s
        self._next_try = 0.0

    def restart(self) -> None:
        self.delay = self._first
        self._next_try = self._clock()

    def due(self) -> bool:
        return self._clock() >= self._next_try

    def failed(self) -> float:
        """A try failed: the next after :attr:`delay` s (returned), which then doubles."""
        wait = self.delay
        self._next_try = self._clock() + wait
        self.delay = min(max(2 * wait, 1e-3), self._max)
        return wait


__all__ = ["Backoff", "RecoveryWorker", "fault_text"]
