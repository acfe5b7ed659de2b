"""The signed power ``sig^a(z) = |z|^a · sgn(z)`` used throughout the NTSMC."""

from __future__ import annotations

import math


def sig(z: float, a: float) -> float:
    """Return ``|z|**a * sgn(z)`` for a scalar ``z``.

    ``a = 0`` gives ``sgn(z)`` with ``sgn(0) = 0``. The function is odd for every
    ``a`` and continuous at 0 for ``a > 0``.
    """
    if z == 0.0:
        return 0.0
    return math.copysign(abs(z) ** a, z)


def sgn(z: float) -> float:
    """Sign of ``z`` as a float, with ``sgn(0) = 0``."""
    if z > 0.0:
        return 1.0
    if z < 0.0:
        return -1.0
    return 0.0
