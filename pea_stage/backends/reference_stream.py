"""Streamed reference chunks into the fast loop's reference ring (ROS-free).

A chunk is what the ``reference`` topic carries (trajectory_msgs/JointTrajectory, as
the trajectory node sends it, or any application): a stamp (ns, the time base of the
loop's epoch) and points at stamp + offset (ns) with position, velocity and
acceleration (µm, µm/s, µm/s² here; the node converts from SI). Points are linearly
interpolated onto the loop's sample grid, so a publisher need not run at the loop's
rate; a chunk that continues the last one (its first point within 1.5 point spacings
after the last point received) is joined to it without a gap.

The rules, as the loop and :class:`ReferenceStream` apply them:

* **a trajectory** is a run of contiguous chunks. A chunk that does not continue the
  open trajectory starts a new one (counted); ``experiment_done`` (:meth:`end`) closes
  the open one.
* **late points** (for samples the loop has already passed, or will pass before
  Python can write them: ``lead`` samples) are dropped and counted; **early points**
  beyond the ring's horizon wait here (:meth:`service` writes them as the loop
  advances). The loop starts a trajectory at the sample its first point's time maps
  to.
* **between trajectories** the loop holds the last point's position at rest
  (REF_HOLD); before any, the first measured position.
* **a watch** (:attr:`ReferenceStream.watch`, e.g. a
  :class:`~.streamed_learning.StreamedLearning`) is told of each trajectory's start
  (the sample of its first point), of every point interpolated onto the grid (late ones
  too) and of its end.
* **a buffer that runs dry** (an open trajectory with no point for the sample, longer
  than the loop's grace, ``grace_s``) holds the last point too and is a reference
  fault: each such sample is flagged REF_DRY in the records and counted. The
  trajectory is broken there: the rest of it, should its publisher resume, is ignored
  (counted) rather than jumped to. The samples stay flagged until its
  ``experiment_done``, a new trajectory, or ``timeout_s`` after its last point, when
  it is abandoned (counted): the loop keeps holding, no longer flagged.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from .fastloop_kernels import C_REF_FROM, C_REF_LAST, C_REF_OPEN

HORIZON_MARGIN = 1024  # samples of the ring never written ahead (the slot the loop reads)


@dataclass
class StreamCounts:
    """What the stream did: trajectories started, points written / late / ignored
    (the rest of an abandoned trajectory), trajectories abandoned."""

    trajectories: int = 0
    samples_written: int = 0
    late_samples: int = 0
    ignored_points: int = 0
    abandoned: int = 0


class ReferenceStream:
    """Chunks → ``loop``'s reference ring (a continuous :class:`~.fastloop.FastLoop`).

    ``timeout_s``: s without a point after which an open trajectory is abandoned;
    ``lead``: samples ahead of the loop's count below which a point is late.
    """

    def __init__(self, loop, *, timeout_s: float = 1.0, lead: int = 20) -> None:
        self.loop = loop
        self.period_ns = int(round(loop.period * 1e9))
        self.timeout_samples = max(1, int(round(timeout_s / loop.period)))
        self.lead = int(lead)
        self.epoch_ns: int | None = None
        self.counts = StreamCounts()
        self._last: tuple[int, float, float, float] | None = None  # the open trajectory's
        self._spacing_ns = self.period_ns
        self._abandoned_last_ns: int | None = None
        self._deferred: deque[tuple[int, np.ndarray]] = deque()
        self._early: list[tuple[int, list]] = []
        self.last_k = -1  # the last sample written of the open trajectory
        self._dry_before = 0  # the loop's dry count when the open trajectory started
        self.ended_at_k: int | None = None  # the sample the last closed trajectory ended at
        self.started_at: int | None = None  # the open trajectory's first sample written
        self.origin: int | None = None  # the open trajectory's first point's sample
        self.watch = None  # told of each trajectory and its points (a StreamedLearning)

    # -- time base -------------------------------------------------------------
    def bind(self, epoch_ns: int) -> None:
        """Sample 0 is at ``epoch_ns`` (the chunks' time base); chunks received before
        are mapped now."""
        self.epoch_ns = int(epoch_ns)
        early, self._early = self._early, []
        for stamp, points in early:
            self.add(stamp, points)

    def sample_of(self, t_ns: int) -> float:
        return (t_ns - self.epoch_ns) / self.period_ns

    # -- chunks ---------------------------------------------------------------
    def add(self, stamp_ns: int, points) -> str | None:
        """A chunk: ``points`` (offset ns, position µm, velocity µm/s, acceleration
        µm/s²). Returns "new" when it started a trajectory, "ignored" for the rest of an
        abandoned one, else None."""
        if not points:
            return None
        if self.epoch_ns is None:
            self._early.append((stamp_ns, list(points)))
            return None
        self._check_broken()
        array = np.asarray(points, dtype=float)
        order = np.argsort(array[:, 0], kind="stable")
        array = array[order]
        times = stamp_ns + array[:, 0].astype(np.int64)
        if array.shape[0] > 1:
            self._spacing_ns = max(self.period_ns, int(np.median(np.diff(times))))
        event = None
        if self._continues(self._abandoned_last_ns, times[0]):
            self._abandoned_last_ns = int(times[-1])
            self.counts.ignored_points += len(times)
            return "ignored"
        if self._last is not None and self._continues(self._last[0], times[0]):
            times = np.concatenate([[self._last[0]], times])
            array = np.vstack([[0.0, *self._last[1:]], array])
        else:
            self.counts.trajectories += 1
            self._abandoned_last_ns = None
            self.started_at = None
            event = "new"
        self._last = (int(times[-1]), *map(float, array[-1, 1:]))
        f = (times - self.epoch_ns) / self.period_ns
        first, last = math.ceil(f[0] - 1e-9), math.floor(f[-1] + 1e-9)
        if event == "new":
            self.origin = int(first)
            if self.watch is not None:
                self.watch.started(self.origin)
        if last < first:
            return event
        ks = np.arange(first, last + 1)
        values = np.column_stack([np.interp(ks, f, array[:, c]) for c in (1, 2, 3)])
        if self.watch is not None:  # every point of the trajectory, late ones too
            self.watch.points(int(first), values)
        start = self._write(int(first), values)
        if start > last:  # every point late: nothing to follow yet
            return event
        if self.started_at is None:  # the trajectory's first point written
            self.started_at = start
            self.loop.ctrl[C_REF_FROM] = start  # dry is counted from its first point on
            self._dry_before = self.loop.dry_samples
        self.loop.ctrl[C_REF_OPEN] = 1
        return event

    def end(self, stamp_ns: int) -> None:
        """``experiment_done``: the open trajectory (or a broken one) ends (at
        ``stamp_ns``)."""
        if self._last is None and not self.loop.ctrl[C_REF_OPEN]:
            return
        self.loop.ctrl[C_REF_OPEN] = 0
        self._last = None
        if self.epoch_ns is not None:
            self.ended_at_k = max(self.last_k, int(round(self.sample_of(stamp_ns))))
        if self.watch is not None:
            self.watch.ended()

    def _check_broken(self) -> None:
        """An open trajectory that ran dry is broken: what continues it is ignored."""
        if self._last is not None and self.loop.dry_samples > self._dry_before:
            self._abandoned_last_ns = self._last[0]
            self._last = None

    def _continues(self, last_ns: int | None, first_ns: int) -> bool:
        return last_ns is not None and 0 < first_ns - last_ns <= 1.5 * self._spacing_ns

    def _write(self, k0: int, values: np.ndarray) -> int:
        """Samples k0… now, the late ones dropped, those beyond the horizon deferred;
        the first sample kept."""
        written = self.loop.written
        floor = written + self.lead
        if k0 < floor:
            late = min(floor - k0, values.shape[0])
            self.counts.late_samples += late
            values, k0 = values[late:], k0 + late
        if values.shape[0] == 0:
            return k0
        self.last_k = max(self.last_k, k0 + values.shape[0] - 1)
        horizon = written + self.loop.ref_index.size - HORIZON_MARGIN
        now = max(0, min(values.shape[0], horizon - k0))
        self.loop.write_reference(k0, values[:now])
        self.counts.samples_written += now
        if now < values.shape[0]:
            self._deferred.append((k0 + now, values[now:]))
        return k0

    # -- upkeep ------------------------------------------------------------------
    def service(self) -> str | None:
        """Write deferred points that are now within the horizon; abandon an open
        trajectory that has had no point for ``timeout_s``. Returns "abandoned" when it
        did."""
        while self._deferred:
            k0, values = self._deferred.popleft()
            before = len(self._deferred)
            self._write(k0, values)
            if len(self._deferred) > before:  # still beyond the horizon: the rest waits
                self._deferred.rotate(1)
                break
        self._check_broken()
        ctrl = self.loop.ctrl
        if ctrl[C_REF_OPEN] and self.loop.written - max(ctrl[C_REF_LAST], self.last_k) \
                > self.timeout_samples:
            ctrl[C_REF_OPEN] = 0
            self.counts.abandoned += 1
            if self._last is not None:
                self._abandoned_last_ns = self._last[0]
            self._last = None
            if self.watch is not None:
                self.watch.ended()
            return "abandoned"
        return None

    @property
    def pending(self) -> int:
        """Samples waiting beyond the ring's horizon."""
        return sum(values.shape[0] for _, values in self._deferred)


__all__ = ["ReferenceStream", "StreamCounts"]
