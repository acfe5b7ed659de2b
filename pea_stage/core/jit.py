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

try:  # numba is optional
    import numba
    from numba.extending import register_jitable as kernel
except ImportError:  # pragma: no cover - exercised only where numba is missing
    numba = None

    def kernel(function):
        return function

BACKENDS = ("numpy", "numba", "numba-arrays")
_COMPILED: dict = {}


def available_backends() -> tuple[str, ...]:
    return BACKENDS if numba is not None else BACKENDS[:1]


def compiled(function):
    """The numba-compiled ``function`` (compiled once per process, cached on disk)."""
    if numba is None:
        raise RuntimeError("backend 'numba' needs the numba package: expected it importable, "
                           "found it missing (pip install numba)")
    if function not in _COMPILED:
        _COMPILED[function] = numba.njit(cache=True)(function)
    return _COMPILED[function]


__all__ = ["BACKENDS", "available_backends", "compiled", "kernel"]
