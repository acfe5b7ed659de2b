"""The compiled kernels' decorator and numba's keyed disk cache.

Kernels (:mod:`pea_stage.core.kernels`) are decorated with :func:`kernel` (numba's
register_jitable: plain Python when called from Python, compiled when called from a
compiled driver); :func:`compiled` compiles a driver (the batch loop, a law's single-run
step, the fast loop). numba is optional: without it every driver runs as plain Python.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
from pathlib import Path

HAVE_NUMBA = importlib.util.find_spec("numba") is not None
"""numba is optional; it is imported only when a driver is first compiled (its import
takes ≈ 0.25 s, a third of a node's start, and most processes never compile)."""
COMPILED_SOURCES = ("core", "backends")
"""The folders of pea_stage whose functions numba compiles (kernels, drivers, the fast
loop)."""


def keyed_cache_dir() -> Path:
    """Where numba caches compiled code: a folder named by a hash of every source in
    COMPILED_SOURCES. numba checks a cache against the file of the function it compiles
    only, so a driver whose file did not change would load machine code built from the
    kernels before they changed (a law that is not the source's); a change of any
    source here starts an empty folder instead. In the package's __pycache__ where it
    can be written, else in the user's cache ($XDG_CACHE_HOME or ~/.cache)/pea_stage."""
    package = Path(__file__).resolve().parent.parent
    digest = hashlib.sha256()
    for folder in COMPILED_SOURCES:
        for path in sorted((package / folder).rglob("*.py")):
            digest.update(path.relative_to(package).as_posix().encode() + b"\0")
            digest.update(path.read_bytes())
    name = f"numba-{digest.hexdigest()[:16]}"
    if os.access(package, os.W_OK):
        return package / "__pycache__" / name
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "pea_stage" / name


def key_numba_cache() -> None:
    """Set NUMBA_CACHE_DIR to :func:`keyed_cache_dir` before numba is imported (numba
    reads it then), unless it is set (the user's choice stands) or numba is imported."""
    if "numba" not in sys.modules and "NUMBA_CACHE_DIR" not in os.environ:
        os.environ["NUMBA_CACHE_DIR"] = str(keyed_cache_dir())


_KERNELS: list = []
_registered = 0
_COMPILED: dict = {}


def kernel(function=None, *, inline: bool = False):
    """A kernel: plain Python when called from Python; registered with numba
    (``register_jitable``, which returns the function itself) before the next driver is
    compiled, so that a compiled driver calls it compiled. ``inline``: numba inlines it
    into its caller (a dispatcher on a law's kind: each branch then calls its law as
    directly as the caller would, measured in scripts/bench_batch_vs.py)."""
    if function is None:
        return lambda f: kernel(f, inline=inline)
    _KERNELS.append((function, inline))
    return function


def numba_module():
    """numba, imported now, with every kernel defined so far registered."""
    global _registered
    key_numba_cache()
    import numba
    from numba.extending import register_jitable

    for function, inline in _KERNELS[_registered:]:
        register_jitable(inline="always" if inline else "never")(function)
    _registered = len(_KERNELS)
    return numba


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


__all__ = ["COMPILED_SOURCES", "HAVE_NUMBA", "compiled",
           "keyed_cache_dir", "key_numba_cache", "kernel", "numba_module"]
