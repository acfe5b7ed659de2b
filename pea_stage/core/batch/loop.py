"""The batch closed loop: :func:`~pea_stage.core.closed_loop.simulate_position_feedback`
for N runs at once, one step advancing every run.

At each t_k = k·period, for every run i: measure y_k, update law i with its own
reference sample, record, stop the run if its true position left ±limit_um or went
non-finite (its record is NaN from there on, as in the single-run loop), hold u_k
for a period. A stopped run is skipped (per-run kernels) or stepped with u = 0 and
masked out of the laws' iterations (array kernels), so the others are not
disturbed; when every run has stopped the loop ends.

``backend``: "numpy" (the array kernels of stage.py, laws.py, baselines.py),
"numba" (the per-run kernels of scalar.py and baselines.py, compiled) or
"numba-arrays" (the array kernels compiled); see jit.py. All give the same runs to
rounding (tested). Laws: :data:`LAW_KINDS`.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np

from ..closed_loop import PositionRun
from ..damping import IrcPi
from ..errors import ParameterError
from ..laws import COMPILED_LAWS
from ..position_pid import PositionPid
from ..robust_ntsmc import RobustNtsmc
from ..sign_smc import SignSmc
from . import scalar
from .baselines import (IRC_S, SG_S, BatchIrc, BatchSign, irc_update, irc_update_run,
                        sign_update, sign_update_run)
from ..jit import available_backends, compiled, kernel
from .laws import BatchPid, BatchRobust, pid_update, robust_update
from .stage import BatchStage, stage_advance

NOISE_CHUNK = 4096  # samples of sensor noise drawn per run at a time


class BatchRun(NamedTuple("_BatchRunFields", [(name, np.ndarray) for name in PositionRun._fields])):
    """N runs: the fields of :class:`~pea_stage.core.closed_loop.PositionRun`, each an
    array: t (n+1,) s; x, y, u, xd, xd_dot, s of shape (N, n+1); diverged (N,) bool."""

    __slots__ = ()
    error = PositionRun.error  # x − xd

    def run(self, i: int) -> PositionRun:
        """Run i as the single-run loop's record."""
        return PositionRun(self.t, self.x[i], self.y[i], self.u[i], self.xd[i],
                           self.xd_dot[i], self.s[i], bool(self.diverged[i]))


def _driver(update):
    """The loop over ``count`` samples from k0 for the law kernel ``update``."""

    def run(k0, count, limit, ref_pos, ref_vel, ref_acc, ref_row, noise, LP, LS, SP, SS,
            out_x, out_y, out_u, out_s, alive, stopped):
        for j in range(count):
            if not alive.any():
                return
            k = k0 + j
            y = SS.measured.copy()
            u = update(y, ref_pos[ref_row, k], ref_vel[ref_row, k], ref_acc[ref_row, k],
                       alive, LP, LS)
            x = SS.x1 + SS.x2
            out_x[k] = x
            out_y[k] = y
            out_u[k] = u
            out_s[k] = LS.s
            dead = alive & ~(np.isfinite(x) & (np.abs(x) <= limit) & np.isfinite(u))
            stopped[:] = np.where(dead, k, stopped)
            alive[:] = alive & ~dead
            stage_advance(np.where(alive, u, 0.0), noise[j], SP, SS)

    return kernel(run)


_KERNELS = {
    "robust_ntsmc": (RobustNtsmc, BatchRobust, robust_update, scalar.robust_update,
                     scalar.S_ROBUST),
    "pid_ff": (PositionPid, BatchPid, pid_update, scalar.pid_update, scalar.S_PID),
    "irc_pi": (IrcPi, BatchIrc, irc_update, irc_update_run, IRC_S),
    "sign_smc": (SignSmc, BatchSign, sign_update, sign_update_run, SG_S),
}
LAW_KINDS = {name: _KERNELS[name] for name in COMPILED_LAWS}
"""The registry's compiled laws (core.laws.COMPILED_LAWS): name → (single-run class,
batch class, array kernel, per-run kernel, row of s)."""
BATCH_CLASSES = tuple(entry[1] for entry in LAW_KINDS.values())
_ARRAY_DRIVERS = {kind: _driver(entry[2]) for kind, entry in LAW_KINDS.items()}
_KIND_INDEX = {kind: index for index, kind in enumerate(LAW_KINDS)}


def _run_per_run(kind, k0, count, limit, ref_pos, ref_vel, ref_acc, ref_row, noise, t, s_row,
                 LP, phi, gamma, gain, LS, LZ, law_samples, substeps, dt, SP, SM, SS, z,
                 history, slot_now, out_x, out_y, out_u, out_s, alive, stopped):
    """The compiled loop: ``count`` samples from k0, runs inside samples, the law
    kernel chosen by ``kind`` (its index in LAW_KINDS; one function, so numba's
    disk cache holds it). Tables: scalar.driver_args."""
    n = alive.shape[0]
    rows = history.shape[0]
    remaining = 0
    for i in range(n):
        remaining += alive[i]
    for j in range(count):
        if remaining == 0:
            return
        k = k0 + j
        first = law_samples[0] == 0
        slot = (slot_now[0] + 1) % rows
        for i in range(n):
            if not alive[i]:
                continue
            y = SS[scalar.MEASURED, i]
            r = ref_row[i]
            args = (i, y, ref_pos[r, k], ref_vel[r, k], ref_acc[r, k], t, first, LP, phi, gamma,
                    gain, LS, LZ)
            if kind == 0:
                u = scalar.robust_update(*args)
            elif kind == 1:
                u = scalar.pid_update(*args)
            elif kind == 2:
                u = irc_update_run(*args)
            else:
                u = sign_update_run(*args)
            x = SS[scalar.X1, i] + SS[scalar.X2, i]
            out_x[k, i], out_y[k, i], out_u[k, i], out_s[k, i] = x, y, u, LS[s_row, i]
            if not (math.isfinite(x) and abs(x) <= limit[i] and math.isfinite(u)):
                alive[i] = False
                stopped[i] = k
                remaining -= 1
                continue
            scalar.stage_step(i, u, noise[j, i], slot, substeps, dt, SP, SM, SS, z, history)
        slot_now[0] = slot
        law_samples[0] += 1


def batch_laws(laws: Sequence):
    """The batch form of N single-run laws of one kind (LAW_KINDS)."""
    laws = list(laws)
    if not laws:
        raise ParameterError("laws", "[]", "at least one law")
    for single, batch, *_ in LAW_KINDS.values():
        if type(laws[0]) is single:
            return batch(laws)
    kinds = ", ".join(f"{entry[0].__name__} ({name})" for name, entry in LAW_KINDS.items())
    raise ParameterError("laws", type(laws[0]).__name__, f"one of {kinds}")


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


def _driver_for(backend: str, batch, stage: BatchStage, period: float):
    """The chunk loop of ``backend``, called as the array drivers are."""
    if backend != "numba" and (getattr(batch, "quasi_static", False)
                               or getattr(batch, "delayed", False)):
        raise ParameterError("backend", backend, "numba: the quasi-static robust law and a "
                             "robust law with delay_samples, a notch or gain_adaptation_s "
                             "have the per-run kernel only")
    if backend == "numpy":
        return _ARRAY_DRIVERS[batch.kind]
    if backend == "numba-arrays":
        return compiled(_ARRAY_DRIVERS[batch.kind])
    per_run = compiled(_run_per_run)
    tables = scalar.driver_args(batch, stage, LAW_KINDS[batch.kind][4])
    kind = _KIND_INDEX[batch.kind]

    def driver(k0, count, limit, ref_pos, ref_vel, ref_acc, ref_row, noise, *_, out_x, out_y,
               out_u, out_s, alive, stopped):
        per_run(kind, k0, count, limit, ref_pos, ref_vel, ref_acc, ref_row, noise, period,
                *tables, out_x, out_y, out_u, out_s, alive, stopped)

    return driver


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
) -> BatchRun:
    """Run N closed loops together; run i equals ``simulate_position_feedback(laws[i],
    reference[i], stages[i], ...)`` to rounding (tested to 1e-9 µm).

    ``laws``: N single-run laws of one kind (RobustNtsmc with the dynamic
    discretisation, PositionPid, IrcPi, SignSmc), or their batch form (LAW_KINDS).
    ``stages``: N RealisticStage / MeasuredStage objects, or a BatchStage.
    ``reference``: one reference shared by all runs, or N of them.
    ``x0`` (µm), ``v0`` (µm/s), ``limit_um``: scalars or shape (N,). ``backend``:
    "numpy", "numba" or "numba-arrays" (module docstring); "auto": numba if it is
    installed (≈ 20× faster per core at N = 100, scripts/bench_batch.py), else numpy.
    The single-run objects are not modified.
    """
    if backend == "auto":
        backend = "numba" if "numba" in available_backends() else "numpy"
    if backend not in available_backends():
        raise ParameterError("backend", backend,
                             f"auto or one of {', '.join(available_backends())}")
    batch = laws if isinstance(laws, BATCH_CLASSES) else batch_laws(laws)
    stage = stages if isinstance(stages, BatchStage) else BatchStage(stages)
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
    driver = _driver_for(backend, batch, stage, period)
    for k0 in range(0, steps + 1, NOISE_CHUNK):
        count = min(NOISE_CHUNK, steps + 1 - k0)
        noise = np.ascontiguousarray(stage.draw_noise(count).T)
        with np.errstate(all="ignore"):  # only stopped runs produce NaN/inf
            driver(k0, count, limit, ref_pos, ref_vel, ref_acc, ref_row, noise, batch.arrays,
                   batch.state, stage.arrays, stage.state, out_x=out[0], out_y=out[1],
                   out_u=out[2], out_s=out[3], alive=alive, stopped=stopped)
        if not alive.any():
            break
    x, y, u, s = out.transpose(0, 2, 1)  # (N, n+1) views of the time-major record
    xd, xd_dot = ref_pos[ref_row], ref_vel[ref_row]
    if np.any(stopped <= steps):
        after = np.arange(steps + 1)[None, :] >= stopped[:, None]
        for array in (x, y, u, s, xd, xd_dot):
            array[after] = np.nan
    return BatchRun(t, x, y, u, xd, xd_dot, s, stopped <= steps)


__all__ = ["BatchRun", "LAW_KINDS", "NOISE_CHUNK", "batch_laws", "simulate_batch"]
