"""Latency statistics of the plant's loop: the age of each command when it arrives and
the time from the measurement it used to its write, p50/p99/max since the last look."""

from __future__ import annotations

import bisect
from collections import deque

import numpy as np

LATENCY_WINDOW = 100_000  # latency samples kept between two take_latency() calls


def _percentiles(x: np.ndarray) -> tuple[float, float, float]:
    return float(np.percentile(x, 50)), float(np.percentile(x, 99)), float(x.max())


class LatencyStats:
    """The latency record of a loop (:class:`~.loop.HardwareLoop` is one): stamps in
    ns of one clock (the stamps' clock)."""

    def __init__(self) -> None:
        self._published: deque[int] = deque(maxlen=256)   # measurement stamps, ns
        self._latency: deque[tuple[int, int]] = deque(maxlen=LATENCY_WINDOW)

    def note_published(self, stamp_ns: int) -> None:
        """A measurement was published with this stamp (ns)."""
        self._published.append(stamp_ns)

    def note_command(self, stamp_ns: int, arrival_ns: int, done_ns: int) -> None:
        """A command stamped ``stamp_ns`` arrived at ``arrival_ns`` and was written by
        ``done_ns`` (ns, the stamps' clock): its age at arrival, and the time from the
        measurement it used (the newest published before its stamp) to the write."""
        published = self._published
        i = bisect.bisect_right(published, stamp_ns) if published else 0
        used = published[i - 1] if i else None
        self._latency.append((arrival_ns - stamp_ns, done_ns - used if used is not None
                              else -1))

    def take_latency(self) -> dict[str, float]:
        """p50/p99/max (µs) of the command age and of measurement→write since the last
        call, and the number of samples; empty if none."""
        if not self._latency:
            return {}
        data = np.array(self._latency, dtype=float) / 1e3
        self._latency.clear()
        out: dict[str, float] = {}
        for column, key in ((0, "command_age_us"), (1, "measurement_to_write_us")):
            x = data[:, column]
            x = x[x >= 0]
            if x.size:
                out[f"{key}_p50"], out[f"{key}_p99"], out[f"{key}_max"] = _percentiles(x)
        out["latency_samples"] = len(data)
        return out


__all__ = ["LATENCY_WINDOW", "LatencyStats"]
