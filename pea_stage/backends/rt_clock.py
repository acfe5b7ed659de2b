"""CLOCK_MONOTONIC and absolute sleeps for compiled loops.

A compiled loop paces itself on absolute deadlines: ``clock_nanosleep(
CLOCK_MONOTONIC, TIMER_ABSTIME)`` to a margin before each deadline, then a short
spin on ``clock_gettime``. A spinning SCHED_FIFO thread is throttled by the kernel
(sched_rt_runtime_us), so the loop sleeps through most of each period and spins
only the margin, :func:`spin_ns_for` the period.

:func:`monotonic_ns` and :func:`sleep_until_ns` call libc's functions directly from
numba-compiled code (numba intrinsics: a call to the C symbol, no GIL, and unlike a
ctypes pointer they let numba cache the compiled loop on disk). Without numba
they are plain Python (time.monotonic_ns and an absolute sleep through ctypes),
which keeps the loop correct but paces it only as well as Python can. Both take a
2-element int64 array as the ``struct timespec`` buffer. Linux.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import time

from ..core.errors import ParameterError
from ..core.jit import key_numba_cache

CLOCK_MONOTONIC = 1
TIMER_ABSTIME = 1
SPIN_MAX_NS = 50_000
"""The longest spin before a deadline (the 10 kHz loop's, measured since it was written)."""
SPIN_PERIOD_FRACTION = 0.7
"""The longest spin as a share of the period: the rest (30 %) is slept through."""


def spin_ns_for(period_ns: int) -> int:
    """How long before each deadline a loop of period ``period_ns`` stops sleeping and
    spins: ``min(SPIN_MAX_NS, SPIN_PERIOD_FRACTION × period)`` (50 µs at 10 kHz and
    below, 35 µs at 20 kHz).

    Why both bounds. The spin absorbs the absolute sleep's wake-up latency, a few µs to
    tens of µs (on the 2-core VM it was tuned on, 20-30 µs typical from an idle CPU:
    the 20 kHz bare loop with a 20 µs spin woke 8-12 µs late at the median, with
    35 µs not at all), so it must be longer than that. But it must stay shorter than the
    period with room left: a SCHED_FIFO thread that spins the whole period never
    sleeps, and the kernel throttles a real-time class that runs 95 % of each second
    (sched_rt_runtime_us = 950000 of 1000000, the default): where it does, the loop
    stops for 50 ms each second (lateness p99 39 ms at 20 kHz with a 50 µs spin). Sleeping 30 %
    of each period keeps the thread well under that with the loop's own work (the law
    step, a few µs) on top. 50 µs is enough for the wake-up latency at every rate and
    is what the 10 kHz loop has always used. ``period_ns`` > 0 (ParameterError
    otherwise)."""
    if isinstance(period_ns, bool) or not period_ns > 0:
        raise ParameterError("period_ns", period_ns, "a period > 0 ns")
    return int(min(SPIN_MAX_NS, SPIN_PERIOD_FRACTION * period_ns))


key_numba_cache()  # before numba's import (pea_stage.core.jit)
try:
    from llvmlite import ir
    from numba.core import cgutils, types
    from numba.extending import intrinsic
except ImportError:  # pragma: no cover - exercised only where numba is missing
    intrinsic = None


def _libc_call(name: str, flags: int | None):
    """An intrinsic ``f(clock, timespec array) -> int32`` calling libc's ``name``
    (with ``flags`` and a NULL remainder: clock_nanosleep's form)."""

    @intrinsic
    def call(typingctx, clock, timespec):  # noqa: ARG001
        def codegen(context, builder, signature, args):
            i32, i8p = ir.IntType(32), ir.IntType(8).as_pointer()
            params = [i32, i8p] if flags is None else [i32, i32, i8p, i8p]
            function = cgutils.get_or_insert_function(
                builder.module, ir.FunctionType(i32, params), name)
            data = context.make_array(signature.args[1])(context, builder, args[1]).data
            pointer = builder.bitcast(data, i8p)
            clock_id = builder.trunc(args[0], i32)
            if flags is None:
                return builder.call(function, [clock_id, pointer])
            return builder.call(function, [clock_id, ir.Constant(i32, flags), pointer,
                                           ir.Constant(i8p, None)])

        return types.int32(types.int64, timespec), codegen

    return call


if intrinsic is not None:
    _gettime = _libc_call("clock_gettime", None)
    _nanosleep = _libc_call("clock_nanosleep", TIMER_ABSTIME)
    from numba.extending import register_jitable

    @register_jitable
    def monotonic_ns(ts):
        """CLOCK_MONOTONIC in ns (``ts``: the timespec buffer)."""
        _gettime(CLOCK_MONOTONIC, ts)
        return ts[0] * 1_000_000_000 + ts[1]

    @register_jitable
    def sleep_until_ns(deadline, ts):
        """Sleep until CLOCK_MONOTONIC reaches ``deadline`` ns (absolute)."""
        ts[0] = deadline // 1_000_000_000
        ts[1] = deadline % 1_000_000_000
        _nanosleep(CLOCK_MONOTONIC, ts)
else:  # pragma: no cover
    _libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    _libc.clock_nanosleep.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_void_p,
                                      ctypes.c_void_p]

    def monotonic_ns(ts):  # noqa: ARG001
        return time.monotonic_ns()

    def sleep_until_ns(deadline, ts):
        ts[0] = deadline // 1_000_000_000
        ts[1] = deadline % 1_000_000_000
        _libc.clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, ts.ctypes.data, None)

__all__ = ["CLOCK_MONOTONIC", "SPIN_MAX_NS", "SPIN_PERIOD_FRACTION", "TIMER_ABSTIME",
           "monotonic_ns", "sleep_until_ns", "spin_ns_for"]
