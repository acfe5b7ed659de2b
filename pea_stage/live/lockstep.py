"""The lockstep graph's samples for the live view: ``measured_state`` (y, and the
voltage u the stage held) and ``controller_state`` (xd, xd', s) paired by their stamp
into the records :meth:`pea_stage.live.server.LiveServer.publish_samples` takes.

k is the sample's index from the first one seen, from its stamp over the loop's period
(the smallest stamp step paired so far), so a lost message leaves a gap instead of
shifting the samples after it; t_s is the stamp less the first stamp (simulated time
in lockstep). Either message of a stamp may come first: the node's executor takes the
two topics' queues in turns, and when one of them lags (a loaded machine) the law's
sample can arrive before its state. Each waits for the other; since each topic arrives
in stamp order, a waiting message older than a stamp that pairs has lost its partner
and is dropped then, or once more than ``keep`` wait (the fast loop's
measured_state, which no law sample follows).
"""

from __future__ import annotations

import numpy as np

from .server import SAMPLE_COLUMNS


class LockstepPairer:
    def __init__(self, keep: int = 10_000) -> None:
        self.keep = keep
        self.first_ns: int | None = None
        self._states: dict[int, tuple[float, float]] = {}  # (y, u) waiting for their law
        self._laws: dict[int, tuple[float, float, float]] = {}  # (xd, xd', s) waiting
        self._rows: list[tuple] = []
        self._last_ns: int | None = None
        self.period_ns: int | None = None  # the smallest stamp step seen
        self.paired = 0  # samples paired so far
        self.unpaired = 0  # messages dropped: their partner lost, or too many waiting

    def state(self, ns: int, y: float, u: float) -> bool:
        """The stage's sample at ``ns``: paired if its law's sample is here (True), else
        kept until it comes."""
        law = self._laws.pop(ns, None)
        if law is None:
            self.unpaired += _wait(self._states, ns, (y, u), self.keep)
            return False
        self._pair(ns, (y, u), law)
        return True

    def law(self, ns: int, xd: float, xd_dot: float, s: float) -> bool:
        """The law's sample at ``ns``: paired if its state is here (True), else kept
        until it comes."""
        state = self._states.pop(ns, None)
        if state is None:
            self.unpaired += _wait(self._laws, ns, (xd, xd_dot, s), self.keep)
            return False
        self._pair(ns, state, (xd, xd_dot, s))
        return True

    def _pair(self, ns: int, state: tuple[float, float], law: tuple[float, float, float]
              ) -> None:
        for waiting in (self._states, self._laws):  # older: their partner was lost
            while waiting and next(iter(waiting)) < ns:
                del waiting[next(iter(waiting))]
                self.unpaired += 1
        self.paired += 1
        if self.first_ns is None:
            self.first_ns = ns
        if self._last_ns is not None and ns > self._last_ns:
            step = ns - self._last_ns
            self.period_ns = step if self.period_ns is None else min(self.period_ns, step)
        self._last_ns = ns
        (y, u), (xd, xd_dot, s) = state, law
        self._rows.append((ns, (ns - self.first_ns) / 1e9, y, xd, xd_dot, u, s, 0.0))

    @property
    def pending(self) -> int:
        """Rows paired since the last drain."""
        return len(self._rows)

    def drain(self) -> dict[str, np.ndarray] | None:
        """The rows paired since the last drain, as columns (None: none, or the
        period not known yet)."""
        if not self._rows or self.period_ns is None:
            return None
        data = np.array(self._rows, dtype=float)
        data[:, 0] = np.rint((data[:, 0] - self.first_ns) / self.period_ns)
        self._rows = []
        return {name: data[:, i] for i, name in enumerate(SAMPLE_COLUMNS)}


def _wait(waiting: dict, ns: int, value: tuple, keep: int) -> int:
    """Keep ``value`` at ``ns``; the number of the oldest dropped to keep ``keep``."""
    waiting[ns] = value  # in stamp order: the graph publishes each topic in order
    dropped = 0
    while len(waiting) > keep:
        del waiting[next(iter(waiting))]
        dropped += 1
    return dropped
