"""The compiled laws by kind, and the thin object that holds one run of one.

:data:`KERNELS` names each law's kernel: its kind (the index :func:`law_update`
dispatches on), its table sizes and the rows every loop reads (s, the last output, the
saturation flag, the limits the safety rule writes). :func:`law_update` is the one entry
every loop calls for sample k of run i: the batch loop, the fast loop, and (through
:func:`law_step`, compiled for one run) the law objects themselves.

:class:`KernelLaw` is what a law class is: its parameters and state as the kernel's flat
columns (:mod:`.layout`), an ``update(x, v, reference)`` that runs one step, and named
views of the state rows. Units: µm, µm/s, µm/s², V, s.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..errors import ParameterError
from ..jit import HAVE_NUMBA, compiled, kernel
from . import irc, pid, robust, sign
from .layout import Z_WORDS, columns, parameter_size, state_size


class LawKernel(NamedTuple):
    """A compiled law: its name, kind, P rows, S rows, and the rows of s (the recorded
    sliding variable or error), the saturation flag, and u_min, u_max, max_step in P."""

    name: str
    kind: int
    p_rows: int
    s_rows: int
    s_row: int
    saturated_row: int
    limit_rows: tuple[int, int, int]

    @property
    def parameter_size(self) -> int:
        return parameter_size(self.p_rows)

    @property
    def state_size(self) -> int:
        return state_size(self.s_rows)


def _simple(name, kind, module) -> LawKernel:
    return LawKernel(name, kind, len(module.FIELDS), len(module.STATE_ROWS), module.S,
                     module.SATURATED, (module.U_MIN, module.U_MAX, module.MAX_STEP))


KERNELS = {kernel_.name: kernel_ for kernel_ in (
    LawKernel("robust_ntsmc", 0, robust.P_ROWS, robust.S_ROWS, robust.S_ROBUST,
              robust.SATURATED, (robust.U_MIN, robust.U_MAX, robust.MAX_STEP)),
    _simple("pid_ff", 1, pid), _simple("irc_pi", 2, irc), _simple("sign_smc", 3, sign))}
"""law name → :class:`LawKernel` (the registry's compiled laws, pea_stage.core.laws)."""


@kernel(inline=True)
def law_update(kind, i, y, position, velocity, acceleration, t, first, P, phi, gamma, gain, S,
               z, ff=0.0):
    """u (V) of run i of a law of ``kind`` for the measured position y (µm) and the
    reference point (µm, µm/s, µm/s²), one period t (s) after the last; ``first``: no
    sample since reset. P, φ, Γ, L: its parameter tables; S, z: its state. ``ff``: a
    feedforward (V) added inside the voltage rule (robust_ntsmc and pid_ff; irc_pi and
    sign_smc ignore it: :data:`LEARNING_KINDS`)."""
    if kind == 0:
        return robust.robust_update(i, y, position, velocity, acceleration, t, first, P, phi,
                                    gamma, gain, S, z, ff)
    if kind == 1:
        return pid.update(i, y, position, velocity, acceleration, t, first, P, phi, gamma,
                          gain, S, z, ff)
    if kind == 2:
        return irc.update(i, y, position, velocity, acceleration, t, first, P, phi, gamma,
                          gain, S, z)
    return sign.update(i, y, position, velocity, acceleration, t, first, P, phi, gamma, gain,
                       S, z)


@kernel(inline=True)
def law_saturated(kind, i, S):
    """Whether run i's last output hit a limit (range or slew)."""
    if kind == 0:
        return S[robust.SATURATED, i] != 0.0
    if kind == 1:
        return S[pid.SATURATED, i] != 0.0
    if kind == 2:
        return S[irc.SATURATED, i] != 0.0
    return S[sign.SATURATED, i] != 0.0


@kernel(inline=True)
def law_limits(kind, i, P):
    """Run i's (u_min, u_max, max_step) (V, V, V per period): its voltage rule's rows."""
    if kind == 0:
        return P[robust.U_MIN, i], P[robust.U_MAX, i], P[robust.MAX_STEP, i]
    if kind == 1:
        return P[pid.U_MIN, i], P[pid.U_MAX, i], P[pid.MAX_STEP, i]
    if kind == 2:
        return P[irc.U_MIN, i], P[irc.U_MAX, i], P[irc.MAX_STEP, i]
    return P[sign.U_MIN, i], P[sign.U_MAX, i], P[sign.MAX_STEP, i]


LEARNING_KINDS = ("robust_ntsmc", "pid_ff")
"""The laws that take a learned feedforward: irc_pi's output is its integrator's state
and sign_smc is a relay, so neither has an input a feedforward adds to."""

def _law_step(kind, y, position, velocity, acceleration, t, parameters, state, p_rows, s_rows,
              ff):
    P, phi, gamma, gain, S, z = columns(parameters, state, p_rows, s_rows)
    n = state.size - 1
    u = law_update(kind, 0, y, position, velocity, acceleration, t, state[n] == 0.0, P, phi,
                   gamma, gain, S, z, ff)
    state[n] += 1.0
    return u


law_step = compiled(_law_step) if HAVE_NUMBA else _law_step
"""One sample of one run: (kind, y, xd, xd', xd'', T, parameters, state, P rows, S rows,
u_ff) -> u (V), on flat columns (:mod:`.layout`; the state's last word counts the samples since
reset, updated in place)."""


class KernelLaw:
    """One run of a compiled law: its flat parameter and state columns and one step.

    A subclass sets ``KERNEL`` (a :data:`KERNELS` entry) and ``period`` (s) and calls
    :meth:`_load` with its parameter column (:func:`.layout.parameter_column`).
    ``FINITE_ONLY``: refuse a non-finite measurement (the robust law's dynamic form
    lets it through, and the loop faults on the NaN output)."""

    KERNEL: LawKernel
    FINITE_ONLY = True
    period: float

    def _load(self, parameters: np.ndarray) -> None:
        if parameters.shape != (self.KERNEL.parameter_size,):
            raise ParameterError("parameters", parameters.shape,
                                 f"({self.KERNEL.parameter_size},) for {self.KERNEL.name}")
        self._parameters = parameters
        self.reset()
        law_step(self.KERNEL.kind, 0.0, 0.0, 0.0, 0.0, self.period, parameters,
                 np.zeros(self.KERNEL.state_size), self.KERNEL.p_rows, self.KERNEL.s_rows, 0.0)

    def reset(self) -> None:
        k = self.KERNEL
        self._flat_state = np.zeros(k.state_size)
        self._state = self._flat_state[:k.s_rows].reshape(-1, 1)
        self._z = self._flat_state[k.s_rows:k.s_rows + Z_WORDS].reshape(Z_WORDS, 1)

    def parameter_column(self) -> np.ndarray:
        """A copy of the flat parameters (the batch and fast loops stack them)."""
        return self._parameters.copy()

    def _row(self, index: int) -> float:
        return float(self._state[index, 0])

    @staticmethod
    def state_row(index: int, doc: str, *, flag: bool = False) -> property:
        """A property on state row ``index`` of the law's kernel: a float (``flag``: a
        bool stored as 1/0), settable (what the next update continues from)."""
        if flag:
            return property(lambda self: bool(self._state[index, 0]),
                            lambda self, value: self._state.__setitem__(
                                (index, 0), 1.0 if value else 0.0), doc=doc)
        return property(lambda self: float(self._state[index, 0]),
                        lambda self, value: self._state.__setitem__((index, 0), float(value)),
                        doc=doc)

    @property
    def started(self) -> bool:
        """Whether a sample ran since reset (before it, the kernel's next update is its
        first: it starts its filters at the measurement)."""
        return bool(self._flat_state[-1] != 0.0)

    def _set_started(self, started: bool) -> None:
        """Mark the state as after (True) or before (False) the first sample, for a
        ``set_state`` that loads a state tuple."""
        self._flat_state[-1] = 1.0 if started else 0.0

    @property
    def sliding_variable(self) -> float:
        """The last sample's sliding variable (or error), as recorded in s."""
        return self._row(self.KERNEL.s_row)

    @property
    def saturated(self) -> bool:
        """Whether the last output was at a limit (range or slew)."""
        return bool(self._state[self.KERNEL.saturated_row, 0])

    def update(self, x: float, v: float, reference, ff: float = 0.0) -> float:
        """u (V) for the measured position ``x`` (µm); ``v`` is not used (it may be NaN);
        ``ff`` (V): a feedforward added inside the law's voltage rule."""
        y = float(x)
        if self.FINITE_ONLY and not math.isfinite(y):
            raise ParameterError("x", x, "a finite measured position (µm)")
        k = self.KERNEL
        return law_step(k.kind, y, reference.position, reference.velocity,
                        reference.acceleration, self.period, self._parameters,
                        self._flat_state, k.p_rows, k.s_rows, float(ff))


__all__ = ["KERNELS", "KernelLaw", "LEARNING_KINDS", "LawKernel", "law_limits", "law_saturated",
           "law_step", "law_update"]
