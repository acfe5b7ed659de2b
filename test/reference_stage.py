"""The reference simulated stage of the tests: the nominal stage of SPEC section 1
behind ``apply`` / ``advance`` / ``read``, integrated exactly in steps of ``period``.

test/test_sim_backend.py compares :class:`~pea_stage.backends.sim.SimBackend` with it
(the two give bit-identical states). Units: µm, µm/s, V, s. Pure Python (no rclpy).
"""

from __future__ import annotations

import math
from typing import Protocol

from pea_stage.core.errors import ParameterError
from pea_stage.core.model import SimulatedStage, StageModel, TrigDisturbance


class SteppedStage(Protocol):
    """What :class:`SimulatedBackend` offers: a stage stepped by its caller."""

    period: float  # s, the smallest time step the backend advances by

    def reset(self, x0: float = 0.0, v0: float = 0.0) -> None:
        """Return to (x0 µm, v0 µm/s) with 0 V applied."""

    def apply(self, u: float) -> None:
        """Hold ``u`` volts from now on (already clamped by the caller)."""

    def advance(self, dt: float) -> None:
        """Let ``dt`` seconds pass (simulation: integrate; hardware: nothing to do)."""

    def read(self) -> tuple[float, float]:
        """The measured (position µm, velocity µm/s)."""


class SimulatedBackend:
    """The nominal stage of SPEC section 1, integrated exactly in steps of ``period``."""

    def __init__(self, model: StageModel, *, period: float, substeps: int,
                 disturbance: TrigDisturbance, x0: float = 0.0, v0: float = 0.0) -> None:
        self.period = float(period)
        self._stage = SimulatedStage(model, period=self.period, substeps=substeps,
                                     disturbance=disturbance, x0=x0, v0=v0)
        self._u = 0.0
        self._remainder = 0.0

    def reset(self, x0: float = 0.0, v0: float = 0.0) -> None:
        self._stage.reset(x0, v0)
        self._u = 0.0
        self._remainder = 0.0

    def apply(self, u: float) -> None:
        if not math.isfinite(u):
            raise ParameterError("u", u, "a finite voltage")
        self._u = float(u)

    def advance(self, dt: float) -> None:
        """Advance by whole periods; a fraction of a period is carried to the next call."""
        total = self._remainder + dt
        steps = int(math.floor(total / self.period + 1e-9))
        self._remainder = max(0.0, total - steps * self.period)
        for _ in range(steps):
            self._stage.advance(self._u)

    def read(self) -> tuple[float, float]:
        return self._stage.x, self._stage.v
