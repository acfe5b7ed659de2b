"""A recorded closed-loop run as arrays in core units (µm, µm/s, V, s).

Plain data: :mod:`pea_stage.recording.runs` fills it from a bag, the analysis
(:mod:`pea_stage.analysis`) reads it; :mod:`pea_stage.analysis.run` names it too.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Completeness:
    """Whether a bag holds the whole run, and the figures that tell.

    A bag is incomplete when its file was cut short (no MCAP footer: the recorder
    never closed it), when it holds fewer messages than its metadata.yaml counts, or
    when the run stops more than 1.5 periods before its expected end.
    ``expected_end_s`` (s from the first sample, like ``end_s``) comes from what
    ``expected_end_from`` says: the recorded experiment_done message, else the
    duration in the recorded trajectory parameters, else the last recorded
    reference point (a lower bound); None when the bag has none of them.
    """

    messages: int  # recovered from the file, all topics
    metadata_messages: int | None  # what metadata.yaml counts (None: no count)
    footer: bool  # the MCAP file ends with its summary and footer
    end_s: float  # the run's last sample
    expected_end_s: float | None
    expected_end_from: str
    period_s: float  # the median sample period (the tolerance on the end)

    @property
    def problems(self) -> list[str]:
        found = []
        if not self.footer:
            found.append("the file has no footer (the recorder did not close it)")
        if self.metadata_messages is not None and self.metadata_messages > self.messages:
            found.append(f"metadata.yaml counts {self.metadata_messages} messages")
        if self.expected_end_s is not None and \
                self.end_s < self.expected_end_s - 1.5 * self.period_s:
            found.append("the run stops before its expected end")
        return found

    @property
    def complete(self) -> bool:
        return not self.problems

    def summary(self) -> str:
        """``recovered N messages, the run ends at t = … s of … s (…)``"""
        if self.expected_end_s is None:
            end = f"t = {self.end_s:.6g} s (expected end unknown: {self.expected_end_from})"
        else:
            end = (f"t = {self.end_s:.6g} s of {self.expected_end_s:.6g} s "
                   f"(expected end: {self.expected_end_from})")
        return f"recovered {self.messages} messages, the run ends at {end}"

    def line(self, source: str) -> str:
        """The one line that says a bag is incomplete, and why."""
        return f"bag {source} is incomplete: {self.summary()}; {'; '.join(self.problems)}"

    def as_dict(self) -> dict:
        return {"complete": self.complete, "messages": self.messages,
                "metadata_messages": self.metadata_messages, "footer": self.footer,
                "end_s": self.end_s, "expected_end_s": self.expected_end_s,
                "expected_end_from": self.expected_end_from, "problems": self.problems}


@dataclass
class RecordedRun:
    """One sample per control period, aligned on the sample instants.

    t: s from the first sample, shape (n,); x, xd: µm; v, xd_dot: µm/s; u: V (the
    command computed at t[k]); s: sliding variable (µm/s²) or None when the law has
    none. ``experiment`` describes what ran (kind, amplitudes, …); ``timing`` holds
    the last loop-timing diagnostics (key → value) when the run had them;
    ``completeness`` whether the bag held the whole run (None: not from a bag).
    ``u_applied``: V, like t: the voltage the stage held at the first measurement
    stamped after t[k], i.e. sample k's command after the plant's safety layer (clamp,
    slew limit, ramps); lockstep: exactly that; real time: a measurement taken before
    the command arrived carries the previous one. NaN where unknown: no measurement
    follows, a bag recorded before the plant published it, or a run not from a bag.
    ``x_true``: µm, like t: the simulated stage's true position where the bag has it
    (the fast loop's x_m on its simulated stage), else None (``x`` is what was measured).
    ``learning_pass``: like t, the learning's pass of each sample (from 0; -1 where it
    did not run) where the bag has it (the fast loop's pass column), else None.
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
    completeness: Completeness | None = None
    u_applied: np.ndarray | None = None
    x_true: np.ndarray | None = None
    learning_pass: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = np.shape(self.t)[0]
        if self.u_applied is None:
            self.u_applied = np.full(n, np.nan)
        for name in ("x", "v", "xd", "xd_dot", "u", "u_applied") + \
                (("s",) if self.s is not None else ()) + \
                (("x_true",) if self.x_true is not None else ()) + \
                (("learning_pass",) if self.learning_pass is not None else ()):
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
