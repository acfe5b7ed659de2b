"""Real-time options for a node's loop: SCHED_FIFO, CPU affinity, locked memory, gc.

Each option is applied only when asked for, and each outcome is reported: a refused
option (no privileges, a CPU that does not exist) is a :class:`RtOutcome` with
``applied=False`` and the reason, never an exception, so a node on a desktop runs
as it would on a tuned real-time host, only with worse jitter. Pure Python (no
rclpy), Linux system calls through :mod:`os` and libc's ``mlockall``.

* ``sched_fifo_priority`` (1–99; 0 = off): the calling thread (the one that spins
  the executor) under SCHED_FIFO. Needs CAP_SYS_NICE or an ``rtprio`` limit
  (``ulimit -r``, /etc/security/limits.conf).
* ``cpu_affinity`` (CPU numbers; empty = off): the calling thread on those CPUs,
  e.g. one isolated with ``isolcpus``.
* ``lock_memory``: ``mlockall(MCL_CURRENT | MCL_FUTURE)``, so no page of the process
  is paged out under the loop. Needs CAP_IPC_LOCK or a ``memlock`` limit.
* ``gc`` (``default`` | ``freeze`` | ``disable``): ``freeze`` collects once and
  moves every object alive at start into the permanent generation (the collector
  then scans only what the loop allocates: shorter pauses); ``disable`` switches the
  cyclic collector off (reference counting still frees; cycles leak, so only for
  bounded runs).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import gc
import os
from typing import NamedTuple, Sequence

from ..core.errors import ParameterError

GC_MODES = ("default", "freeze", "disable")
MCL_CURRENT, MCL_FUTURE = 1, 2  # <sys/mman.h> on Linux


class RtOutcome(NamedTuple):
    option: str        # "sched_fifo_priority", "cpu_affinity", "lock_memory", "gc"
    requested: str     # the value asked for, as text
    applied: bool
    detail: str        # what was done, or why it was refused

    def line(self) -> str:
        verdict = "applied" if self.applied else "REFUSED"
        return f"rt option {self.option} = {self.requested}: {verdict} ({self.detail})"


PR_SET_TIMERSLACK = 29  # <linux/prctl.h>


def tight_timer_slack() -> bool:
    """Set the calling thread's timer slack to 1 ns (the default 50 µs of a normal
    thread delays every wake-up from an absolute sleep by up to that; SCHED_FIFO
    threads have none). True if the kernel took it."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(PR_SET_TIMERSLACK, 1, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def check_options(sched_fifo_priority: int = 0, cpu_affinity: Sequence[int] = (),
                  lock_memory: bool = False, gc_mode: str = "default") -> None:
    """Raise :class:`ParameterError` (expected vs found) for a malformed request."""
    if isinstance(sched_fifo_priority, bool) or not isinstance(sched_fifo_priority, int) \
            or not 0 <= sched_fifo_priority <= 99:
        raise ParameterError("rt.sched_fifo_priority", sched_fifo_priority,
                             "an integer in [0, 99] (0: off)")
    if any(isinstance(c, bool) or not isinstance(c, int) or c < 0 for c in cpu_affinity):
        raise ParameterError("rt.cpu_affinity", list(cpu_affinity),
                             "CPU numbers >= 0 (empty: off)")
    if not isinstance(lock_memory, bool):
        raise ParameterError("rt.lock_memory", lock_memory, "true or false")
    if gc_mode not in GC_MODES:
        raise ParameterError("rt.gc", gc_mode, f"one of {', '.join(GC_MODES)}")


def _sched_fifo(priority: int) -> RtOutcome:
    asked = str(priority)
    if not hasattr(os, "sched_setscheduler"):
        return RtOutcome("sched_fifo_priority", asked, False, "not supported on this system")
    top = os.sched_get_priority_max(os.SCHED_FIFO)
    if priority > top:
        return RtOutcome("sched_fifo_priority", asked, False, f"above this system's {top}")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        return RtOutcome("sched_fifo_priority", asked, False,
                         "no privilege: needs CAP_SYS_NICE or an rtprio limit (ulimit -r) "
                         f">= {priority}")
    except OSError as error:
        return RtOutcome("sched_fifo_priority", asked, False, os.strerror(error.errno))
    return RtOutcome("sched_fifo_priority", asked, True,
                     f"this thread runs SCHED_FIFO at priority {priority}")


def _affinity(cpus: Sequence[int]) -> RtOutcome:
    asked = ",".join(map(str, cpus))
    if not hasattr(os, "sched_setaffinity"):
        return RtOutcome("cpu_affinity", asked, False, "not supported on this system")
    allowed = os.sched_getaffinity(0)
    missing = sorted(set(cpus) - allowed)
    if missing:
        return RtOutcome("cpu_affinity", asked, False,
                         f"CPU {','.join(map(str, missing))} not available to this process "
                         f"(allowed: {','.join(map(str, sorted(allowed)))})")
    try:
        os.sched_setaffinity(0, set(cpus))
    except OSError as error:
        return RtOutcome("cpu_affinity", asked, False, os.strerror(error.errno))
    return RtOutcome("cpu_affinity", asked, True, f"this thread on CPU {asked}")


def _lock_memory() -> RtOutcome:
    name = ctypes.util.find_library("c")
    if name is None:
        return RtOutcome("lock_memory", "true", False, "libc not found")
    libc = ctypes.CDLL(name, use_errno=True)
    if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
        code = ctypes.get_errno()
        why = ("no privilege: needs CAP_IPC_LOCK or a memlock limit (ulimit -l) above "
               "the process size" if code in (errno.EPERM, errno.ENOMEM)
               else os.strerror(code))
        return RtOutcome("lock_memory", "true", False, why)
    return RtOutcome("lock_memory", "true", True, "mlockall(MCL_CURRENT | MCL_FUTURE)")


def _gc(mode: str) -> RtOutcome:
    if mode == "freeze":
        gc.collect()
        gc.freeze()
        return RtOutcome("gc", mode, True,
                         f"{gc.get_freeze_count()} objects alive at start moved out of "
                         "the collector's scans")
    gc.disable()
    return RtOutcome("gc", mode, True, "cyclic collector off (reference counting still frees)")


def apply_options(sched_fifo_priority: int = 0, cpu_affinity: Sequence[int] = (),
                  lock_memory: bool = False, gc_mode: str = "default") -> list[RtOutcome]:
    """Apply the options asked for, to the calling thread/process; one outcome each.

    Options left at their defaults are not touched and not reported."""
    check_options(sched_fifo_priority, cpu_affinity, lock_memory, gc_mode)
    outcomes = []
    if cpu_affinity:
        outcomes.append(_affinity(list(cpu_affinity)))
    if sched_fifo_priority:
        outcomes.append(_sched_fifo(sched_fifo_priority))
    if lock_memory:
        outcomes.append(_lock_memory())
    if gc_mode != "default":
        outcomes.append(_gc(gc_mode))
    return outcomes


__all__ = ["GC_MODES", "RtOutcome", "apply_options", "check_options"]
