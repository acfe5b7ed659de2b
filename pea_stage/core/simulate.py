"""Offline closed-loop simulation of the stage, with no ROS graph.

Two loops:

* :func:`simulate_continuous` — the published continuous-time law and the plant as
  one ODE, integrated with fixed-step RK4 (the closed loop is not stiff: the law
  cancels a0·x exactly in continuous time).
* :func:`simulate_sampled` — a sampled-data controller (anything with
  ``update(x, v, reference) -> u`` and ``reset()``) against
  :class:`~pea_stage.core.model.SimulatedStage`, integrated exactly between samples.
  This is the loop the ROS nodes run in lockstep.
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple, Protocol

import numpy as np

from .errors import ParameterError
from .gains import NtsmcGains
from .model import SimulatedStage, StageModel, TrigDisturbance
from .ntsmc import ContinuousNtsmc
from .reference import Reference


class Run(NamedTuple):
    """Samples of one closed-loop run; every field is an array of shape (n,).

    t: s; x, xd: µm; v, xd_dot: µm/s; u: V (held from t[k] to t[k+1]);
    s: sliding variable, µm/s².
    """

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    u: np.ndarray
    xd: np.ndarray
    xd_dot: np.ndarray
    s: np.ndarray

    @property
    def error(self) -> np.ndarray:
        return self.x - self.xd


class SampledController(Protocol):
    sliding_variable: float

    def reset(self) -> None: ...

    def update(self, x: float, v: float, reference) -> float: ...


def _sample_count(duration: float, period: float) -> int:
    if not (math.isfinite(duration) and duration > 0.0):
        raise ParameterError("duration", duration, "a finite time > 0 s")
    if not (math.isfinite(period) and 0.0 < period <= duration):
        raise ParameterError("period", period, f"a time in (0, {duration}] s")
    return int(round(duration / period))


def simulate_continuous(
    gains: NtsmcGains,
    reference: Reference,
    *,
    model: StageModel = StageModel(),
    disturbance: TrigDisturbance = TrigDisturbance(),
    duration: float | None = None,
    step: float = 1e-4,
    x0: float = 0.0,
    v0: float = 0.0,
) -> Run:
    """RK4 integration of plant + continuous NTSMC with a fixed ``step`` (s)."""
    duration = reference.duration if duration is None else duration
    n = _sample_count(duration, step)
    law = ContinuousNtsmc(gains, model)
    sample = reference.sample
    control = law.control
    accel = model.acceleration
    sliding = law.sliding_variable
    rate = law.u_r_rate

    def field(t, x, v, u_r):
        ref = sample(t)
        u = control(x, v, u_r, ref)
        a = accel(x, v, u, disturbance(x, v))
        s = sliding(x, v, a, ref)
        return a, rate(s), u, s, ref

    out = np.empty((7, n + 1))
    x, v, u_r = float(x0), float(v0), 0.0
    half = 0.5 * step
    for k in range(n + 1):
        t = k * step
        a1, r1, u, s, ref = field(t, x, v, u_r)
        out[:, k] = (t, x, v, u, ref.position, ref.velocity, s)
        if k == n:
            break
        a2, r2, *_ = field(t + half, x + half * v, v + half * a1, u_r + half * r1)
        v2 = v + half * a1
        a3, r3, *_ = field(t + half, x + half * v2, v + half * a2, u_r + half * r2)
        v3 = v + half * a2
        a4, r4, *_ = field(t + step, x + step * v3, v + step * a3, u_r + step * r3)
        v4 = v + step * a3
        x += step / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4)
        v += step / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        u_r += step / 6.0 * (r1 + 2.0 * r2 + 2.0 * r3 + r4)
    return Run(*out)


def simulate_sampled(
    controller: SampledController,
    reference: Reference,
    *,
    period: float,
    model: StageModel = StageModel(),
    disturbance: TrigDisturbance = TrigDisturbance(),
    substeps: int = 2,
    duration: float | None = None,
    x0: float = 0.0,
    v0: float = 0.0,
    limit: Callable[[float], float] | None = None,
) -> Run:
    """Sampled-data loop: at each t_k = k·period measure, update, hold u for a period."""
    duration = reference.duration if duration is None else duration
    n = _sample_count(duration, period)
    stage = SimulatedStage(model, period=period, substeps=substeps, disturbance=disturbance,
                           x0=x0, v0=v0)
    controller.reset()
    sample = reference.sample
    update = controller.update
    advance = stage.advance
    out = np.empty((7, n + 1))
    x, v = stage.x, stage.v
    for k in range(n + 1):
        t = k * period
        ref = sample(t)
        u = update(x, v, ref)
        if limit is not None:
            u = limit(u)
        out[:, k] = (t, x, v, u, ref.position, ref.velocity, controller.sliding_variable)
        x, v = advance(u)
    return Run(*out)
