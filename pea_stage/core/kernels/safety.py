"""The one voltage rule: the drive's slew limit, then its range. Every voltage on its way
to a stage passes :func:`limit` once: the compiled laws call it for their own output
(its result is what their anti-windup sees), the fast loop and the batch loop through
them, the fast loop's fault ramp and the plant's :class:`~pea_stage.backends.safety.
SafetyLayer` directly (the controller node too, for ntsmc, a law without output limits:
the range alone, ``max_step`` inf). Plain Python when called from Python, compiled
inside a compiled caller (:func:`~pea_stage.core.jit.kernel`). Units: V.
"""

from __future__ import annotations

from ..jit import kernel


@kernel
def limit(u, last, u_min, u_max, max_step, slack=0.0):
    """(the output, whether a limit acted): ``u`` moved at most ``max_step`` (V; inf:
    no slew limit) from ``last``, then held within [u_min, u_max]. A step within
    ``max_step·(1 + slack)`` is taken whole (the safety layer's slack for sums of
    floating-point times; the laws pass 0)."""
    saturated = True
    if u > last + max_step * (1.0 + slack):
        u = last + max_step
    elif u < last - max_step * (1.0 + slack):
        u = last - max_step
    else:
        saturated = False
    if u > u_max:
        saturated, u = True, u_max
    elif u < u_min:
        saturated, u = True, u_min
    return u, saturated


__all__ = ["limit"]
