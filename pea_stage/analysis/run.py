"""A recorded closed-loop run as arrays in core units (µm, µm/s, V, s)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class RecordedRun:
    """One sample per control period, aligned on the sample instants.

    t: s from the first sample, shape (n,); x, xd: µm; v, xd_dot: µm/s; u: V (the
    command computed at t[k]); s: sliding variable (µm/s²) or None when the law has
    none. ``experiment`` describes what ran (kind, amplitudes, …); ``timing`` holds
    the last loop-timing diagnostics (key → value) when the run had them.
    """

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    xd: np.ndarray
    xd_dot: np.ndarray
    u: np.ndarray
    s: np.ndarray | None = None
    experiment: dict = field(default_factory=dict)
    timing: dict[str, str] = field(default_factory=dict)
    source: str = ""

    def __post_init__(self) -> None:
        n = np.shape(self.t)[0]
        for name in ("x", "v", "xd", "xd_dot", "u") + (("s",) if self.s is not None else ()):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (n,):
                raise ValueError(f"{name}: expected shape ({n},) like t, found {value.shape}")
            setattr(self, name, value)
        self.t = np.asarray(self.t, dtype=float)

    @property
    def error(self) -> np.ndarray:
        return self.x - self.xd

    @property
    def error_rate(self) -> np.ndarray:
        return self.v - self.xd_dot

    @classmethod
    def from_simulation(cls, run, experiment: dict | None = None) -> "RecordedRun":
        """From a :class:`pea_stage.core.simulate.Run` (for tests and comparisons)."""
        return cls(run.t, run.x, run.v, run.xd, run.xd_dot, run.u, run.s,
                   experiment=dict(experiment or {}))
