"""Rate-independent Bouc–Wen hysteresis (n = 1), integrated over input increments.

    h' = A·d·u' − β|u'|h − γ u'|h|        (h in V, u in V)

Because the law is rate-independent, h depends only on the path of u, not on time:
:func:`bouc_wen_increment` advances h over one monotone increment of u exactly. Both
functions are kernels (:func:`~pea_stage.core.jit.kernel`): plain Python from Python,
compiled inside the stage's compiled step (:mod:`.stage`).
"""

from __future__ import annotations

import math

from ..jit import kernel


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


