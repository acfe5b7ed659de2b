"""The compiled kernels' decorator, and the batch loop's backends.

* ``numpy``: the array kernels (stage.py, laws.py, baselines.py) run as numpy, a
  Python loop over samples with every operation across all runs at once.
* ``numba``: the per-run kernels (scalar.py, baselines.py) compiled, the loop over
  runs inside the loop over samples (the fast one, see scripts/bench_batch.py).
* ``numba-arrays``: the array kernels compiled as they are (for the benchmark: the
  temporaries they write keep them several times slower than ``numba``).

Kernels are decorated with :func:`kernel` (numba's register_jitable: plain Python
when called from Python, compiled when called from a compiled driver);
:func:`compiled` compiles a driver. numba is optional: without it only ``numpy``.
"""

from __future__ import annotations

import importlib.util

BACKENDS = ("numpy", "numba", "numba-arrays")
HAVE_NUMBA = importlib.util.find_spec("numba") is not None
"""numba is optional; it is imported only when a driver is first compiled (its import
takes ≈ 0.25 s, a third of a node's start, and most processes never compile)."""
_KERNELS: list = []
_registered = 0
_COMPILED: dict = {}


def kernel(function):
    """A kernel: plain Python when called from Python; registered with numba
    (``register_jitable``, which returns the function itself) before the next driver is
    compiled, so that a compiled driver calls it compiled."""
    _KERNELS.append(function)
    return function


def numba_module():
    """numba, imported now, with every kernel defined so far registered."""
    global _registered
    import numba
    from numba.extending import register_jitable

    for function in _KERNELS[_registered:]:
        register_jitable(function)
    _registered = len(_KERNELS)
    return numba


def available_backends() -> tuple[str, ...]:
    return BACKENDS if HAVE_NUMBA else BACKENDS[:1]


class _Compiled:
    """A driver compiled at its first call (numba.njit, cached on disk)."""

    def __init__(self, function) -> None:
        self.function = function
        self._dispatcher = None

    @property
    def signatures(self) -> list:
        """The argument types it is compiled for (none before its first call)."""
        return [] if self._dispatcher is None else list(self._dispatcher.signatures)

    def __call__(self, *args, **kwargs):
        if self._dispatcher is None:
            self._dispatcher = numba_module().njit(cache=True)(self.function)
        return self._dispatcher(*args, **kwargs)


def compiled(function):
    """The numba-compiled ``function`` (compiled once per process at its first call,
    cached on disk); call it from Python only."""
    if not HAVE_NUMBA:
        raise RuntimeError("backend 'numba' needs the numba package: expected it importable, "
                           "found it missing (pip install numba)")
    if function not in _COMPILED:
        _COMPILED[function] = _Compiled(function)
    return _COMPILED[function]


__all__ = ["BACKENDS", "HAVE_NUMBA", "available_backends", "compiled", "kernel",
           "numba_module"]
