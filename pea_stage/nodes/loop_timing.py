"""Loop-timing statistics of a periodic callback (pure Python, wall clock).

Fed with the monotonic time (s) at which each control callback starts and how long
it ran. Jitter is |actual period − nominal period|. An overrun is a period longer
than 1.5 nominal periods (a missed tick) or a callback that ran longer than a period.
"""

from __future__ import annotations

import numpy as np


class LoopTiming:
    def __init__(self, period: float) -> None:
        self.period = float(period)
        self.total_samples = 0
        self.total_overruns = 0
        self._first: float | None = None
        self._last: float | None = None
        self._window: list[float] = []  # periods since the last report, s
        self._window_start: float | None = None
        self._window_samples = 0
        self._all_jitter: list[float] = []

    def record(self, start: float, duration: float) -> None:
        if self._first is None:
            self._first = start
            self._window_start = start
        elif self._last is not None:
            actual = start - self._last
            self._window.append(actual)
            self._all_jitter.append(abs(actual - self.period))
            if actual > 1.5 * self.period:
                self.total_overruns += 1
        if duration > self.period:
            self.total_overruns += 1
        self._last = start
        self.total_samples += 1
        self._window_samples += 1

    def report(self, reset: bool = True) -> dict[str, float]:
        """Statistics over the window since the last report (and totals)."""
        periods = np.asarray(self._window)
        jitter = np.abs(periods - self.period) if periods.size else np.zeros(1)
        elapsed = float(periods.sum()) if periods.size else 0.0
        out = {
            "target_rate_hz": 1.0 / self.period,
            "achieved_rate_hz": periods.size / elapsed if elapsed > 0 else 0.0,
            "achieved_rate_hz_total": self.total_rate(),
            "jitter_p50_us": float(np.percentile(jitter, 50)) * 1e6,
            "jitter_p99_us": float(np.percentile(jitter, 99)) * 1e6,
            "jitter_max_us": float(np.max(jitter)) * 1e6,
            "overruns_total": float(self.total_overruns),
            "samples_total": float(self.total_samples),
        }
        if reset:
            self._window = []
        return out

    def total_rate(self) -> float:
        if self._first is None or self._last is None or self._last <= self._first:
            return 0.0
        return (self.total_samples - 1) / (self._last - self._first)

    def summary(self) -> dict[str, float]:
        """Whole-run statistics (for the run's timing file and the benchmark)."""
        jitter = np.asarray(self._all_jitter) if self._all_jitter else np.zeros(1)
        return {
            "target_rate_hz": 1.0 / self.period,
            "achieved_rate_hz": self.total_rate(),
            "jitter_p50_us": float(np.percentile(jitter, 50)) * 1e6,
            "jitter_p99_us": float(np.percentile(jitter, 99)) * 1e6,
            "jitter_max_us": float(np.max(jitter)) * 1e6,
            "overruns": self.total_overruns,
            "samples": self.total_samples,
        }
