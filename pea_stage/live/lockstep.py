"""The lockstep graph's samples for the live view: ``measured_state`` (y, and the
voltage u the stage held) and ``controller_state`` (xd, xd', s) paired by their stamp
into the records :meth:`pea_stage.live.server.LiveServer.publish_samples` takes.

k is the sample's index from the first one seen, from its stamp over the loop's period
(the smallest stamp step paired so far), so a lost message leaves a gap instead of
shifting the samples after it; t_s is the stamp less the first stamp (simulated time
in lockstep). A state that no law sample follows (the fast
loop's measured_state, or a lost message) is dropped once a later stamp pairs, or
when more than ``keep`` wait.
"""

from __future__ import annotations

import numpy as np

from .server import SAMPLE_COLUMNS


class LockstepPairer:
    def __init__(self, keep: int = 10_000) -> None:
        self.keep = keep
        self.first_ns: int | None = None
        self._states: dict[int, tuple[float, float]] = {}
        self._rows: list[tuple] = []
        self._last_ns: int | None = None
        self.period_ns: int | None = None  # the smallest stamp step seen

    def state(self, ns: int, y: float, u: float) -> None:
        self._states[ns] = (y, u)  # in stamp order: the graph publishes them in order
        while len(self._states) > self.keep:
            del self._states[next(iter(self._states))]

    def law(self, ns: int, xd: float, xd_dot: float, s: float) -> bool:
        """Pair the law's sample at ``ns`` with the state of that stamp (False: none)."""
        found = self._states.pop(ns, None)
        while self._states and next(iter(self._states)) < ns:
            del self._states[next(iter(self._states))]
        if found is None:
            return False
        if self.first_ns is None:
            self.first_ns = ns
        if self._last_ns is not None and ns > self._last_ns:
            step = ns - self._last_ns
            self.period_ns = step if self.period_ns is None else min(self.period_ns, step)
        self._last_ns = ns
        y, u = found
        self._rows.append((ns, (ns - self.first_ns) / 1e9, y, xd, xd_dot, u, s, 0.0))
        return True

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
