"""The controller's store of reference points received ahead of time (pure Python).

Points are keyed by their ROS time in integer nanoseconds, in µm, µm/s, µm/s².
``exact(t)`` is what lockstep uses (the point for that very sample, or None: wait);
``at(t)`` is for real time (linear interpolation; before the first and after the last point, that
point's position at rest).
"""

from __future__ import annotations

import bisect

from ..core.reference import ReferenceSample


class ReferenceBuffer:
    def __init__(self, keep_ns: int = 2_000_000_000) -> None:
        self._times: list[int] = []
        self._points: dict[int, ReferenceSample] = {}
        self._keep_ns = keep_ns

    def __len__(self) -> int:
        return len(self._times)

    @property
    def last_time(self) -> int | None:
        return self._times[-1] if self._times else None

    def add(self, t_ns: int, sample: ReferenceSample) -> None:
        if t_ns not in self._points:
            bisect.insort(self._times, t_ns)
        self._points[t_ns] = sample

    def prune(self, before_ns: int) -> None:
        """Forget points older than ``before_ns − keep`` (keeps the newest one)."""
        limit = before_ns - self._keep_ns
        cut = bisect.bisect_left(self._times, limit)
        cut = min(cut, len(self._times) - 1)
        if cut > 0:
            for t in self._times[:cut]:
                del self._points[t]
            del self._times[:cut]

    def exact(self, t_ns: int) -> ReferenceSample | None:
        return self._points.get(t_ns)

    def at(self, t_ns: int) -> ReferenceSample | None:
        if not self._times:
            return None
        point = self._points.get(t_ns)
        if point is not None:
            return point
        i = bisect.bisect_left(self._times, t_ns)
        if i == 0:  # before the first point: hold its position, at rest
            first = self._points[self._times[0]]
            return ReferenceSample(first.position, 0.0, 0.0)
        if i == len(self._times):
            last = self._points[self._times[-1]]
            return ReferenceSample(last.position, 0.0, 0.0)  # hold after the end
        t0, t1 = self._times[i - 1], self._times[i]
        p0, p1 = self._points[t0], self._points[t1]
        f = (t_ns - t0) / (t1 - t0)
        return ReferenceSample(*(a + f * (b - a) for a, b in zip(p0, p1)))
