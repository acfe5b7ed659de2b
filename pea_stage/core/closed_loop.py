"""The sampled closed loop with position-only feedback, on any stage.

:func:`~pea_stage.core.simulate.simulate_sampled` hands the controller the true
(x, x') of the nominal stage. Here the controller sees what a capacitive sensor
gives: the stage's ``measure()`` (noise, ADC, delay included), and a velocity only
if a differentiator is given (else NaN: the law must estimate it itself, as
:class:`~pea_stage.core.robust_ntsmc.RobustNtsmc` does).

The stage is anything with ``reset(x0, v0)``, ``advance(u)`` (hold u for one
period), ``measure()`` (the position the controller may read now) and ``x``, ``v``
(the true state, for the record): :class:`~pea_stage.core.stage.RealisticStage`,
or :class:`MeasuredStage` around the nominal :class:`~pea_stage.core.model.
SimulatedStage`.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

import numpy as np

from .errors import ParameterError
from .model import SimulatedStage, TrigDisturbance


class PositionRun(NamedTuple):
    """One run, arrays of shape (n,): t (s), x (true position, µm), y (measured
    position, µm), u (V, held from t[k] to t[k+1]), xd (µm), xd_dot (µm/s),
    s (the law's sliding_variable). ``diverged``: the run was stopped because the
    true position left ±``limit_um`` or became non-finite (the rest is NaN)."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    xd: np.ndarray
    xd_dot: np.ndarray
    s: np.ndarray
    diverged: bool

    @property
    def error(self) -> np.ndarray:
        return self.x - self.xd


class Stage(Protocol):
    x: float
    v: float

    def reset(self, x0: float = 0.0, v0: float = 0.0) -> None: ...

    def advance(self, u: float): ...

    def measure(self) -> float: ...


class MeasuredStage:
    """A :class:`SimulatedStage` whose ``measure()`` is its exact position."""

    def __init__(self, stage: SimulatedStage) -> None:
        self.stage = stage
        self.period = stage.period

    @property
    def x(self) -> float:
        return self.stage.x

    @property
    def v(self) -> float:
        return self.stage.v

    def reset(self, x0: float = 0.0, v0: float = 0.0) -> None:
        self.stage.reset(x0, v0)

    def advance(self, u: float):
        return self.stage.advance(u)

    def measure(self) -> float:
        return self.stage.x

    def kernel_coefficients(self) -> dict:
        """The published model's exact ZOH form for the compiled step
        (:func:`~pea_stage.core.kernels.stage.run_coefficients`): no part, exact sensor."""
        s = self.stage
        if type(s.disturbance) is not TrigDisturbance:
            raise ParameterError("stage.disturbance", type(s.disturbance).__name__,
                                 "a TrigDisturbance (the kernel evaluates p = a·cos x + b·sin x')")
        return dict(p11=s._p11, p12=s._p12, p21=s._p21, p22=s._p22, gw1=s._g1, gw2=s._g2,
                    gp1=s._g1 * s._inv_b0, gp2=s._g2 * s._inv_b0, r1=0.0, r2=0.0, modes=[],
                    mode2=None, dac=False, dac_lo=0.0, dac_lsb=1.0, dac_max=0.0,
                    amp_lo=-math.inf, amp_hi=math.inf, max_move=math.inf, hyst=None,
                    sigma=0.0, adc=False, adc_lo=0.0, adc_lsb=1.0, adc_max=0.0, delay=0,
                    seed=0, substeps=s.substeps, period=s.period, series=(0.0,) * 6, eta=None,
                    cos_gain=s.disturbance.cos_gain, sin_gain=s.disturbance.sin_gain)


def simulate_position_feedback(
    controller,
    reference,
    stage: Stage,
    *,
    period: float,
    duration: float | None = None,
    x0: float = 0.0,
    v0: float = 0.0,
    differentiator=None,
    limit_um: float = 1e4,
) -> PositionRun:
    """At each t_k = k·period: measure y_k, update the law, hold u_k for a period.

    ``differentiator``: an object with ``update(y) -> (z0, z1, …)`` whose z1 is
    passed to the law as velocity (e.g. a RobustExactDifferentiator); None passes
    NaN. ``controller``: ``reset()``, ``update(x, v, reference) -> u``,
    ``sliding_variable``.
    """
    duration = reference.duration if duration is None else duration
    if not (math.isfinite(duration) and duration > 0.0):
        raise ParameterError("duration", duration, "a finite time > 0 s")
    if not (math.isfinite(period) and 0.0 < period <= duration):
        raise ParameterError("period", period, f"a time in (0, {duration}] s")
    if not limit_um > 0.0:
        raise ParameterError("limit_um", limit_um, "> 0 µm")
    n = int(round(duration / period))
    stage.reset(x0, v0)
    controller.reset()
    if differentiator is not None:
        differentiator.reset()
    sample = reference.sample
    update = controller.update
    advance = stage.advance
    measure = stage.measure
    out = np.full((7, n + 1), np.nan)
    diverged = False
    nan = math.nan
    for k in range(n + 1):
        t = k * period
        ref = sample(t)
        y = measure()
        v = differentiator.update(y)[1] if differentiator is not None else nan
        u = update(y, v, ref)
        x = stage.x
        out[:, k] = (t, x, y, u, ref.position, ref.velocity, controller.sliding_variable)
        if not (math.isfinite(x) and abs(x) <= limit_um and math.isfinite(u)):
            diverged = True
            out[0, k:] = np.arange(k, n + 1) * period
            out[1:, k:] = np.nan
            break
        advance(u)
    return PositionRun(*out, diverged)


__all__ = ["MeasuredStage", "PositionRun", "simulate_position_feedback"]
