"""The batch closed loop: :func:`~pea_stage.core.closed_loop.simulate_position_feedback`
for N runs at once, one step advancing every run.

At each t_k = k·period, for every run i: measure y_k, run law i on its own reference
sample (:func:`~pea_stage.core.kernels.step.control`: the law, its output through the
voltage rule), record, stop the run if its true position left ±limit_um or went
non-finite or the law's output did (its record is NaN from there on, as in the
single-run loop), hold u_k for a period (:func:`~pea_stage.core.kernels.stage.
stage_step`). A stopped run is skipped, so the others are not disturbed; when every run
has stopped the loop ends.

The laws and the stage are the compiled kernels of :mod:`pea_stage.core.kernels`, the
ones the law objects, the stage objects and the fast loop run: ``backend`` "numba"
compiles this loop around them, "python" runs the same code uncompiled (hundreds of
times slower: for a machine without numba). Laws: the registry's compiled laws
(:data:`LAW_KINDS`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..closed_loop import PositionRun, simulate_position_feedback
from ..errors import ParameterError
from ..jit import HAVE_NUMBA, compiled
from ..kernels.law import KERNELS
from ..kernels.hysteresis import HysteresisFeedforward
from ..kernels.learning import LearningTables
from ..kernels.stage import MEASURED, X1, X2, StageTables, stage_step
from ..kernels.step import FAULT_NONE, LawTables, control

NOISE_CHUNK = 4096  # samples of sensor noise drawn per run at a time
BACKENDS = ("numba", "python")
LAW_KINDS = KERNELS
"""The compiled laws: name → :class:`~pea_stage.core.kernels.law.LawKernel`."""


def available_backends() -> tuple[str, ...]:
    return BACKENDS if HAVE_NUMBA else BACKENDS[1:]


class BatchRun(NamedTuple("_BatchRunFields", [(name, np.ndarray) for name in PositionRun._fields])):
    """N runs: the fields of :class:`~pea_stage.core.closed_loop.PositionRun`, each an
    array: t (n+1,) s; x, y, u, xd, xd_dot, s of shape (N, n+1); diverged (N,) bool."""

    __slots__ = ()
    error = PositionRun.error  # x − xd

    def run(self, i: int) -> PositionRun:
        """Run i as the single-run loop's record."""
        return PositionRun(self.t, self.x[i], self.y[i], self.u[i], self.xd[i],
                           self.xd_dot[i], self.s[i], bool(self.diverged[i]))


def _run(kind, k0, count, limit, ref_pos, ref_vel, ref_acc, ref_row, noise, t, s_row, LP, phi,
         gamma, gain, LS, LZ, law_samples, substeps, dt, SP, SM, SS, z, history, slot_now,
         out_x, out_y, out_u, out_s, alive, stopped, QP, QS, QM, HP, HS):
    """``count`` samples from k0, runs inside samples (the module's text)."""
    n = alive.shape[0]
    rows = history.shape[0]
    remaining = 0
    for i in range(n):
        remaining += alive[i]
    inf = math.inf
    for j in range(count):
        if remaining == 0:
            return
        k = k0 + j
        first = law_samples[0] == 0
        slot = (slot_now[0] + 1) % rows
        for i in range(n):
            if not alive[i]:
                continue
            y = SS[MEASURED, i]
            r = ref_row[i]
            u, fault = control(kind, i, y, ref_pos[r, k], ref_vel[r, k], ref_acc[r, k], t, first,
                               LP, phi, gamma, gain, LS, LZ, FAULT_NONE, 0.0, 0.0, -inf, inf,
                               inf, QP, QS, QM, HP, HS)
            x = SS[X1, i] + SS[X2, i]
            out_x[k, i], out_y[k, i], out_s[k, i] = x, y, LS[s_row, i]
            out_u[k, i] = u if fault == FAULT_NONE else math.nan
            if fault != FAULT_NONE or not (math.isfinite(x) and abs(x) <= limit[i]):
                alive[i] = False
                stopped[i] = k
                remaining -= 1
                continue
            stage_step(i, u, noise[j, i], slot, substeps, dt, SP, SM, SS, z, history)
        slot_now[0] = slot
        law_samples[0] += 1


_COMPILED = compiled(_run) if HAVE_NUMBA else None


def _per_run(name: str, value, n: int, allowed: str) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        array = np.full(n, float(array))
    if array.shape != (n,):
        raise ParameterError(name, f"shape {array.shape}", f"a scalar or shape ({n},): {allowed}")
    return array


def _references(reference, n: int):
    """(unique references, row of each run)."""
    if hasattr(reference, "sample"):
        return [reference], np.zeros(n, dtype=np.int64)
    references = list(reference)
    if len(references) != n:
        raise ParameterError("reference", f"{len(references)} references",
                             f"one reference, or one per run ({n})")
    unique: dict = {}
    rows = []
    for ref in references:
        if not hasattr(ref, "sample"):
            raise ParameterError("reference", type(ref).__name__, "objects with sample(t)")
        try:
            key = ("value", ref)
            hash(key)
        except TypeError:
            key = ("id", id(ref))
        rows.append(unique.setdefault(key, (len(unique), ref))[0])
    return [ref for _, ref in unique.values()], np.array(rows, dtype=np.int64)


def simulate_batch(
    laws,
    reference,
    stages,
    *,
    period: float,
    duration: float | None = None,
    x0=0.0,
    v0=0.0,
    limit_um=1e4,
    backend: str = "auto",
    learning: LearningTables | None = None,
    hysteresis: HysteresisFeedforward | None = None,
) -> BatchRun:
    """Run N closed loops together; run i equals ``simulate_position_feedback(laws[i],
    reference[i], stages[i], ...)`` to rounding.

    ``laws``: N single-run laws of one kind (:data:`LAW_KINDS`), or their
    :class:`~pea_stage.core.kernels.step.LawTables`. ``stages``: N RealisticStage /
    MeasuredStage objects, or their StageTables. ``reference``: one reference shared by
    all runs, or N of them. ``x0`` (µm), ``v0`` (µm/s), ``limit_um``: scalars or shape
    (N,). ``backend``: "numba", "python" (module text); "auto": numba if it is
    installed. ``learning``: N runs' learned feedforward
    (:class:`~pea_stage.core.kernels.learning.LearningTables`, continued from its state;
    None: none). ``hysteresis``: N runs' hysteresis feedforward
    (:class:`~pea_stage.core.kernels.hysteresis.HysteresisFeedforward`, reset here; None:
    none). The single-run objects are not modified.
    """
    if backend == "auto":
        backend = available_backends()[0]
    if backend not in available_backends():
        raise ParameterError("backend", backend,
                             f"auto or one of {', '.join(available_backends())}")
    batch = laws if isinstance(laws, LawTables) else LawTables(laws)
    stage = stages if isinstance(stages, StageTables) else StageTables(stages)
    n = batch.n
    if stage.n != n:
        raise ParameterError("stages", f"{stage.n} stages", f"one per law ({n})")
    references, ref_row = _references(reference, n)
    if duration is None:
        durations = sorted({ref.duration for ref in references})
        if len(durations) > 1:
            raise ParameterError("duration", None, "given when the references' durations "
                                 f"differ ({durations})")
        duration = durations[0]
    if not (math.isfinite(duration) and duration > 0.0):
        raise ParameterError("duration", duration, "a finite time > 0 s")
    if not (math.isfinite(period) and 0.0 < period <= duration):
        raise ParameterError("period", period, f"a time in (0, {duration}] s")
    for name, value in (("laws' period", batch.period), ("stages' period", stage.period)):
        if value != period:
            raise ParameterError(name, value, f"the loop's period {period} s")
    if learning is None:
        learning = LearningTables.off(n)
    elif learning.n != n:
        raise ParameterError("learning", f"{learning.n} runs", f"one per law ({n})")
    if hysteresis is None:
        hysteresis = HysteresisFeedforward.off(n)
    elif hysteresis.n != n:
        raise ParameterError("hysteresis", f"{hysteresis.n} runs", f"one per law ({n})")
    hysteresis.reset()
    limit = _per_run("limit_um", limit_um, n, "> 0 µm")
    if not np.all(limit > 0.0):
        raise ParameterError("limit_um", limit_um, "> 0 µm")
    steps = int(round(duration / period))
    t = np.arange(steps + 1) * period
    samples = np.array([[tuple(ref.sample(k * period)) for k in range(steps + 1)]
                        for ref in references]).transpose(2, 0, 1)  # (3, R, n+1)
    ref_pos, ref_vel, ref_acc = (np.ascontiguousarray(a) for a in samples)
    stage.reset(_per_run("x0", x0, n, "µm"), _per_run("v0", v0, n, "µm/s"))
    batch.reset()
    out = np.empty((4, steps + 1, n))  # every entry is written, or masked below
    alive = np.ones(n, dtype=bool)
    stopped = np.full(n, steps + 1, dtype=np.int64)
    loop = _COMPILED if backend == "numba" else _run
    law = batch.kernel
    for k0 in range(0, steps + 1, NOISE_CHUNK):
        count = min(NOISE_CHUNK, steps + 1 - k0)
        noise = np.ascontiguousarray(stage.draw_noise(count).T)
        with np.errstate(all="ignore"):  # only stopped runs produce NaN/inf
            loop(law.kind, k0, count, limit, ref_pos, ref_vel, ref_acc, ref_row, noise, period,
                 law.s_row, batch.P, batch.phi, batch.gamma, batch.gain, batch.S, batch.z,
                 batch.samples, *stage.kernel_args(), out[0], out[1], out[2], out[3], alive,
                 stopped, learning.LP, learning.LS, learning.LM, hysteresis.HP, hysteresis.HS)
        if not alive.any():
            break
    x, y, u, s = out.transpose(0, 2, 1)  # (N, n+1) views of the time-major record
    xd, xd_dot = ref_pos[ref_row], ref_vel[ref_row]
    if np.any(stopped <= steps):
        after = np.arange(steps + 1)[None, :] >= stopped[:, None]
        for array in (x, y, u, s, xd, xd_dot):
            array[after] = np.nan
    return BatchRun(t, x, y, u, xd, xd_dot, s, stopped <= steps)


def simulate_run(law, reference, stage, *, period: float, duration: float | None = None,
                 x0: float = 0.0, v0: float = 0.0, limit_um: float = 1e4) -> PositionRun:
    """:func:`~pea_stage.core.closed_loop.simulate_position_feedback` of one run, on the
    compiled loop when numba is installed and both the law and the stage have kernels
    (the same samples: the same kernels, the same noise stream; the objects are then
    not modified), else on the Python loop."""
    if HAVE_NUMBA and getattr(law, "KERNEL", None) in KERNELS.values() \
            and hasattr(stage, "kernel_coefficients"):
        return simulate_batch([law], reference, [stage], period=period, duration=duration,
                              x0=x0, v0=v0, limit_um=limit_um).run(0)
    return simulate_position_feedback(law, reference, stage, period=period, duration=duration,
                                      x0=x0, v0=v0, limit_um=limit_um)


__all__ = ["BACKENDS", "BatchRun", "LAW_KINDS", "NOISE_CHUNK", "available_backends",
           "simulate_batch", "simulate_run"]
