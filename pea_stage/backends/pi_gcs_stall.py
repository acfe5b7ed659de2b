"""A stalled sensor, told from its readings: a real capacitive sensor's value always
moves by a few LSB of noise, so a position that has not changed for a time-out and a
number of reads means the sensor (or the controller's sampling of it) has stopped.

Units: µm, s.
"""

from __future__ import annotations

import math
import time
from typing import Callable

from .errors import BackendFault


class SensorStalled(BackendFault):
    """The position has not changed for longer than the stall time-out."""


class StallWatch:
    """Counts identical readings; :meth:`check` raises SensorStalled once a position has
    stayed the same for more than ``timeout_s`` and at least ``reads`` reads.

    ``timeout_s`` None: the check is off. ``query`` names the position query in the
    message (e.g. ``TSP?``)."""

    def __init__(self, timeout_s: float | None, reads: int, query: str) -> None:
        self.timeout_s, self.reads_needed, self.query = timeout_s, reads, query
        self.reset()

    def reset(self) -> None:
        self.value, self.since, self.reads = math.nan, math.nan, 0

    def check(self, position: float, stamp: float) -> None:
        if self.timeout_s is None:
            return
        if position != self.value:
            self.value, self.since, self.reads = position, stamp, 1
            return
        self.reads += 1
        if self.reads >= self.reads_needed and stamp - self.since > self.timeout_s:
            raise SensorStalled(
                f"pi_gcs: sensor stalled: {self.query} answered {position} µm "
                f"{self.reads} times over {stamp - self.since:.3f} s (stall_timeout_s = "
                f"{self.timeout_s} s)")

    def moves(self, read: Callable[[], float]) -> bool:
        """Call ``read`` (the position, µm) until its value changes, for up to
        2 × timeout_s; True if it did. A BackendFault from ``read`` is False."""
        self.reset()
        deadline = time.monotonic() + 2.0 * (self.timeout_s or 0.0)
        first = None
        try:
            while True:
                value = read()
                if first is None:
                    first = value
                elif value != first:
                    return True
                if time.monotonic() > deadline:
                    return False
                time.sleep(0.001)
        except BackendFault:
            return False
        finally:
            self.reset()
