"""The nominal one-axis stage model of SPEC section 1 and its exact sampling.

    x'' + a1 x' + a0 x = b0 u + p(x, x')

x in µm, u in V, p in µm/s². The linear part is integrated exactly between samples
with a zero-order hold on ``u`` (the matrix exponential: ``scipy.linalg.expm``); the
nonlinear disturbance is held over ``substeps`` sub-intervals of each period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from .errors import ParameterError


@dataclass(frozen=True)
class StageModel:
    """Coefficients of the second-order stage model (published values by default).

    a1: damping, 1/s. a0: stiffness, 1/s². b0: input gain, µm/(V·s²).
    """

    a1: float = 183.7
    a0: float = 1.076e7
    b0: float = 5.876e7

    def __post_init__(self) -> None:
        for name in ("a1", "a0", "b0"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ParameterError(name, value, "a finite number > 0")

    @property
    def static_gain(self) -> float:
        """Steady-state displacement per volt, µm/V."""
        return self.b0 / self.a0

    @property
    def natural_frequency_hz(self) -> float:
        return math.sqrt(self.a0) / (2.0 * math.pi)

    @property
    def damping_ratio(self) -> float:
        return self.a1 / (2.0 * math.sqrt(self.a0))

    def acceleration(self, x: float, v: float, u: float, p: float = 0.0) -> float:
        """x'' in µm/s² for position x (µm), velocity v (µm/s), input u (V)."""
        return self.b0 * u + p - self.a1 * v - self.a0 * x


@dataclass(frozen=True)
class TrigDisturbance:
    """The published lumped disturbance p = cos_gain·cos(x) + sin_gain·sin(x'), µm/s².

    ``TrigDisturbance()`` is the published one; ``scaled(100)`` the 100× test.
    """

    cos_gain: float = 0.2
    sin_gain: float = 0.1

    def __call__(self, x: float, v: float) -> float:
        return self.cos_gain * math.cos(x) + self.sin_gain * math.sin(v)

    def scaled(self, factor: float) -> "TrigDisturbance":
        return TrigDisturbance(self.cos_gain * factor, self.sin_gain * factor)


NO_DISTURBANCE = TrigDisturbance(0.0, 0.0)


@dataclass(frozen=True)
class ZohModel:
    """Exact zero-order-hold discretisation over ``period`` seconds.

    [x, v]_{k+1} = phi @ [x, v]_k + gamma · (u_k + p_k / b0)
    phi: (2, 2) array; gamma: (2,) array in µm/V and µm/(V·s).
    """

    model: StageModel
    period: float
    phi: np.ndarray
    gamma: np.ndarray

    @classmethod
    def of(cls, model: StageModel, period: float) -> "ZohModel":
        if not (math.isfinite(period) and period > 0.0):
            raise ParameterError("period", period, "a finite number of seconds > 0")
        augmented = np.zeros((3, 3))
        augmented[0, 1] = 1.0
        augmented[1, 0] = -model.a0
        augmented[1, 1] = -model.a1
        augmented[1, 2] = model.b0
        exponential = expm(augmented * period)
        return cls(model, period, exponential[:2, :2].copy(), exponential[:2, 2].copy())


class SimulatedStage:
    """The nominal stage integrated exactly between control samples.

    ``advance(u)`` holds ``u`` (V) for one ``period`` and returns the new (x, v).
    The disturbance is re-evaluated at the start of each of ``substeps`` equal
    sub-intervals and held over it; the linear dynamics are exact.
    """

    def __init__(
        self,
        model: StageModel = StageModel(),
        *,
        period: float,
        substeps: int = 2,
        disturbance: TrigDisturbance = TrigDisturbance(),
        x0: float = 0.0,
        v0: float = 0.0,
    ) -> None:
        if int(substeps) != substeps or substeps < 1:
            raise ParameterError("substeps", substeps, "an integer >= 1")
        self.model = model
        self.period = float(period)
        self.substeps = int(substeps)
        self.disturbance = disturbance
        zoh = ZohModel.of(model, self.period / self.substeps)
        (self._p11, self._p12), (self._p21, self._p22) = zoh.phi.tolist()
        self._g1, self._g2 = zoh.gamma.tolist()
        self._inv_b0 = 1.0 / model.b0
        self.x = float(x0)
        self.v = float(v0)

    def reset(self, x0: float = 0.0, v0: float = 0.0) -> None:
        self.x = float(x0)
        self.v = float(v0)

    def advance(self, u: float) -> tuple[float, float]:
        x, v = self.x, self.v
        disturbance = self.disturbance
        for _ in range(self.substeps):
            w = u + disturbance(x, v) * self._inv_b0
            x, v = (
                self._p11 * x + self._p12 * v + self._g1 * w,
                self._p21 * x + self._p22 * v + self._g2 * w,
            )
        self.x, self.v = x, v
        return x, v
