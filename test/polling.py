"""Waiting on a condition in tests: poll with a generous time-out (the machine is shared)."""

from __future__ import annotations

import time

WAIT_S = 20.0


def wait_for(condition, timeout: float = WAIT_S, what: str = "condition", *,
             poll_s: float = 0.005):
    """The first truthy value of ``condition()``; AssertionError after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(poll_s)
    raise AssertionError(f"timed out waiting for {what}")
