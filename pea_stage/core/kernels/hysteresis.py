"""Rate-independent Bouc–Wen hysteresis (n = 1), integrated over input increments.

    h' = A·d·u' − β|u'|h − γ u'|h|        (h in V, u in V)

Because the law is rate-independent, h depends only on the path of u, not on time:
:func:`bouc_wen_increment` advances h over one monotone increment of u exactly. Both
functions are kernels (:func:`~pea_stage.core.jit.kernel`): plain Python from Python,
compiled inside the stage's compiled step (:mod:`.stage`).

The same model, fitted (identify's stage file), runs in the loop as its inverse
(:class:`HysteresisFeedforward`, :func:`compensate`): the output is (v + ĥ)/d for the
law's v, ĥ driven by the output, so that the stage's drive d·u − h is v where ĥ = h (the
inverse multiplicative structure): the law sees the linear stage of its model. The law
keeps its own state on v (its observer's input: a law told of the compensation as part
of its own input would take the cancelled h for an input gain error); the output passes
the voltage rule again, from the last output. An option of every loop, with or without
learning (:func:`~.step.control`).
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import kernel
from .safety import limit


@kernel
def _bw_evolve(h: float, a: float, k: float, q: float) -> float:
    """h after progress q along dh/dq = a − k·h (exact)."""
    if k == 0.0:
        return h + a * q
    return h + (a - k * h) * (-math.expm1(-k * q)) / k


@kernel
def bouc_wen_increment(h: float, du: float, A: float, beta: float, gamma: float,
                       d: float = 1.0) -> float:
    """Exact Bouc–Wen state after the input moves monotonically by ``du`` (V).

    Along a monotone path the rate-independent law dh = A·d·du − β|du|h − γ du|h|
    is a linear ODE in q = |du| on each side of h = 0: dh/dq = s·A·d − k·h with
    s = sign(du), k = β + γ·s·sign(h). It is solved in closed form, switching
    region where h crosses zero, so the result does not depend on how the
    increment is split.
    """
    if du == 0.0:
        return h
    if du > 0.0:
        s, q = 1.0, du
    else:
        s, q = -1.0, -du
    a = s * A * d
    if h * s < 0.0:  # h moves towards zero first (k = β − γ >= 0 there)
        k = beta - gamma
        magnitude = abs(h)
        q0 = magnitude / (A * d) if k == 0.0 else math.log1p(k * magnitude / (A * d)) / k
        if q0 >= q:
            return _bw_evolve(h, a, k, q)
        h, q = 0.0, q - q0
    return _bw_evolve(h, a, beta + gamma, q)




# -- the inverse in the loop: a feedforward from a fitted Bouc–Wen ---------------------
FF_FIELDS = ("on", "A", "beta", "gamma", "d")
"""The feedforward's parameter rows: on (1/0), then the fitted Bouc–Wen's A, β (1/V),
γ (1/V), d (identify's fit, a stage file's ``hysteresis``)."""
FF_ON, FF_A, FF_BETA, FF_GAMMA, FF_D = range(len(FF_FIELDS))
FF_STATE = ("h", "u")
"""Its state rows: the model's h (V) and the output it has followed (V)."""
FF_H, FF_U = range(len(FF_STATE))
SOLVE_ITERATIONS = 5
"""Fixed-point steps of u = (v + h(u))/d per sample: each divides the error of h taken
one sample late (A·d·Δu) by about 1/A (a contraction: |∂h/∂u|/d <= A)."""


@kernel
def compensate(i, v, u_min, u_max, max_step, HP, HS):
    """Run i's output (V) for the law's output v: u = (v + ĥ(u))/d (ĥ at the output
    itself, solved by SOLVE_ITERATIONS fixed-point steps), within [u_min, u_max] and
    ``max_step`` of the last output, the model following it (the stage's drive d·u − h is
    then v where ĥ = h); v itself when off."""
    if HP[FF_ON, i] == 0.0:
        return v
    h, last, d = HS[FF_H, i], HS[FF_U, i], HP[FF_D, i]
    u = (v + h) / d
    for _ in range(SOLVE_ITERATIONS):  # u = (v + h(u))/d: h where the output goes
        u = (v + bouc_wen_increment(h, u - last, HP[FF_A, i], HP[FF_BETA, i],
                                    HP[FF_GAMMA, i], d)) / d
    u, _ = limit(u, last, u_min, u_max, max_step)
    follow(i, u, HP, HS)
    return u


@kernel
def follow(i, u, HP, HS):
    """The model's h after run i's output moved to u (V)."""
    if HP[FF_ON, i] == 0.0:
        return
    HS[FF_H, i] = bouc_wen_increment(HS[FF_H, i], u - HS[FF_U, i], HP[FF_A, i],
                                     HP[FF_BETA, i], HP[FF_GAMMA, i], HP[FF_D, i])
    HS[FF_U, i] = u


class HysteresisFeedforward:
    """N runs' hysteresis feedforward: ``HP`` (FF_FIELDS, N) from their fitted parts
    (:class:`~pea_stage.core.stage.Hysteresis`, None: off for that run), ``HS``
    (FF_STATE, N) from h = 0 at u = 0 (:meth:`reset`)."""

    def __init__(self, parts) -> None:
        parts = list(parts)
        self.n = len(parts)
        self.HP = np.zeros((len(FF_FIELDS), self.n))
        for i, part in enumerate(parts):
            if part is not None:
                self.HP[:, i] = (1.0, part.A, part.beta, part.gamma, part.d)
        self.HS = np.zeros((len(FF_STATE), self.n))

    @classmethod
    def off(cls, n: int) -> "HysteresisFeedforward":
        return cls([None] * n)

    @property
    def on(self) -> bool:
        return bool(np.any(self.HP[FF_ON] != 0.0))

    def reset(self) -> None:
        """h = 0 at u = 0 (the stage's own start), in place."""
        self.HS[:] = 0.0
