"""One closed-loop sample, shared by every loop that runs the compiled kernels: the law on
the measurement, then the safety rule, then the write (the stage's, or the device's).

:func:`control` is law → safety for run i: the law's output (which has passed the one
voltage rule, :func:`.safety.limit`, with the limits the loop wrote into its rows), or on
a fault the ramp to the safe voltage under the same rule. The batch loop
(:mod:`pea_stage.core.batch`) calls it and then :func:`.stage.stage_step`; the fast loop
(:mod:`pea_stage.backends.fastloop_kernels`) calls it between its clock and its write, on
the simulated stage or a DAQ. Each loop keeps only its clock and its records.

:class:`LawTables` stacks N single-run laws of one kind (each a
:class:`~.law.KernelLaw`) into the kernel's tables, as :class:`~.stage.StageTables`
stacks stages. Units: µm, µm/s, µm/s², V, s.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..errors import ParameterError
from ..jit import kernel
from .law import KERNELS, law_limits, law_saturated, law_update
from .hysteresis import compensate, follow
from .layout import Z_WORDS, stack
from .learning import MODE, correction, learn
from .safety import limit

FAULT_NONE, FAULT_ESTOP, FAULT_REFERENCE, FAULT_OUTPUT, FAULT_DAQ = 0, 1, 2, 3, 4
"""Why a sample did not run the law: none, an e-stop, no reference, a non-finite law output,
a device error."""


@kernel(inline=True)
def control(kind, i, y, position, velocity, acceleration, t, first, P, phi, gamma, gain, S, z,
            fault, u_last, safe, u_min, u_max, max_step, LP, LS, LM, HP, HS):
    """Sample i's (u, fault): without a fault the law's output with run i's learned
    feedforward inside its voltage rule (LP, LS, LM: :mod:`.learning`'s tables, mode 0:
    none), then one step of the learning, then the hysteresis inverse on it (HP, HS:
    :func:`.hysteresis.compensate`, off: none; a non-finite output is the fault
    FAULT_OUTPUT); with one, ``safe`` approached from ``u_last`` under the voltage rule
    (the law and the learning are not run; the hysteresis model follows the output)."""
    if fault == FAULT_NONE:
        ff, dx, dv, da = correction(i, t, LP, LS, LM)
        u = law_update(kind, i, y, position + dx, velocity + dv, acceleration + da, t, first,
                       P, phi, gamma, gain, S, z, ff)
        if math.isfinite(u):
            lo, hi, step = law_limits(kind, i, P)
            if LP[MODE, i] != 0.0:
                learn(i, y, position, law_saturated(kind, i, S), u <= lo or u >= hi,
                      LP, LS, LM)
            return compensate(i, u, lo, hi, step, HP, HS), fault
        fault = FAULT_OUTPUT
    u, _ = limit(safe, u_last, u_min, u_max, max_step)
    follow(i, u, HP, HS)
    return u, fault


class LawTables:
    """N single-run laws of one kind (KernelLaw objects: the registry's compiled laws) as
    the kernel's tables: ``P`` (p_rows, N), ``phi`` (4, 4, N), ``gamma``, ``gain`` (4, N);
    :meth:`reset` zeroes the state ``S`` (s_rows, N), ``z`` (4, N) and ``samples`` (1,).
    The law objects are read, not modified."""

    def __init__(self, laws: Sequence) -> None:
        laws = list(laws)
        if not laws:
            raise ParameterError("laws", "[]", "at least one law")
        kernel_ = getattr(laws[0], "KERNEL", None)
        if kernel_ not in KERNELS.values():
            raise ParameterError("laws", type(laws[0]).__name__,
                                 f"a law with a compiled kernel ({', '.join(KERNELS)})")
        for law in laws:
            if getattr(law, "KERNEL", None) is not kernel_:
                raise ParameterError("laws", type(law).__name__,
                                     f"laws of one kind ({kernel_.name})")
        periods = sorted({law.period for law in laws})
        if len(periods) > 1:
            raise ParameterError("laws' period", periods, "one period shared by every law")
        self.kernel = kernel_
        self.kind = kernel_.name
        self.n = len(laws)
        self.period = float(periods[0])
        self.P, self.phi, self.gamma, self.gain = stack(
            [law.parameter_column() for law in laws], kernel_.p_rows)
        self.reset()

    def reset(self) -> None:
        self.S = np.zeros((self.kernel.s_rows, self.n))
        self.z = np.zeros((Z_WORDS, self.n))
        self.samples = np.zeros(1, dtype=np.int64)

    def set_limits(self, u_min: float, u_max: float, max_step: float) -> None:
        """Narrow every run's limit rows to the safety rule's (V, V per period): the law's
        one clamp is then the safety layer's, and its anti-windup sees it."""
        lo, hi, step = self.kernel.limit_rows
        self.P[lo] = np.maximum(self.P[lo], u_min)
        self.P[hi] = np.minimum(self.P[hi], u_max)
        self.P[step] = np.minimum(self.P[step], max_step)


__all__ = ["FAULT_DAQ", "FAULT_ESTOP", "FAULT_NONE", "FAULT_OUTPUT", "FAULT_REFERENCE",
           "LawTables", "control"]
