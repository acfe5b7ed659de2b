"""The shape every compiled law shares: a parameter column and a state column of one run,
stacked side by side into tables for many runs.

One run's parameters are a flat array: the law's parameter rows (its module's FIELDS,
then any extra rows it documents), then its observer zero-padded to 4 states: φ (4 × 4),
Γ (4), L (4) — OBSERVER_WORDS, zeros for a law without one. Its state is a flat array:
the law's state rows (STATE_ROWS), the observer's estimate z (4), the count of samples
since reset. :func:`columns` views them as the tables the kernels take (rows × runs, here
one run); :func:`stack` builds the tables of N runs for the batch loop.

A later multi-axis stage keeps this shape: one column per axis of a decoupled law (N runs
× axes columns), or a coupled law's rows for all its axes in one column.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from ..errors import ParameterError
from ..jit import kernel

OBSERVER_WORDS = 24  # φ 16, Γ 4, L 4
Z_WORDS = 4


def parameter_size(p_rows: int) -> int:
    return p_rows + OBSERVER_WORDS


def state_size(s_rows: int) -> int:
    return s_rows + Z_WORDS + 1


def parameter_column(fields: Sequence[str], values: Mapping[str, float], *, extra=(),
                     observer=None) -> np.ndarray:
    """One run's flat parameters: ``values`` in the order of ``fields`` (every field
    given, no other), the ``extra`` rows after them, then ``observer``'s φ, Γ, L (an
    :class:`~pea_stage.core.estimators.ExtendedStateObserver`; None: zeros)."""
    missing = [name for name in fields if name not in values]
    unknown = sorted(set(values) - set(fields))
    if missing or unknown:
        raise ParameterError("kernel parameters", sorted(values),
                             f"exactly the fields {list(fields)} (missing {missing}, "
                             f"unknown {unknown})")
    extra = np.asarray(extra, dtype=float).ravel()
    p_rows = len(fields) + extra.size
    out = np.zeros(parameter_size(p_rows))
    out[:len(fields)] = [float(values[name]) for name in fields]
    out[len(fields):p_rows] = extra
    if observer is not None:
        phi, gamma, gain = _observer(out, p_rows)
        order = observer.order
        phi[:order, :order, 0] = observer.phi
        gamma[:order, 0] = observer.gamma
        gain[:order, 0] = observer.gain
    return out


@kernel
def _observer(parameters, p_rows):
    phi = parameters[p_rows:p_rows + 16].reshape(4, 4, 1)
    gamma = parameters[p_rows + 16:p_rows + 20].reshape(4, 1)
    gain = parameters[p_rows + 20:p_rows + 24].reshape(4, 1)
    return phi, gamma, gain


@kernel
def columns(parameters, state, p_rows, s_rows):
    """Views of one run's flat arrays as the kernels' tables: (P, φ, Γ, L, S, z)."""
    phi, gamma, gain = _observer(parameters, p_rows)
    return (parameters[:p_rows].reshape(p_rows, 1), phi, gamma, gain,
            state[:s_rows].reshape(s_rows, 1), state[s_rows:s_rows + Z_WORDS].reshape(Z_WORDS, 1))


def stack(parameter_columns: Sequence[np.ndarray], p_rows: int):
    """The tables of N runs from their flat parameters: (P (p_rows, N), φ (4, 4, N),
    Γ (4, N), L (4, N)), each C-contiguous."""
    flat = np.array(parameter_columns, dtype=float)  # (N, size)
    if flat.ndim != 2 or flat.shape[1] != parameter_size(p_rows):
        raise ParameterError("parameter columns", flat.shape,
                             f"N columns of {parameter_size(p_rows)} words")
    n = flat.shape[0]
    P = np.ascontiguousarray(flat[:, :p_rows].T)
    phi = np.ascontiguousarray(flat[:, p_rows:p_rows + 16].reshape(n, 4, 4).transpose(1, 2, 0))
    gamma = np.ascontiguousarray(flat[:, p_rows + 16:p_rows + 20].T)
    gain = np.ascontiguousarray(flat[:, p_rows + 20:p_rows + 24].T)
    return P, phi, gamma, gain


__all__ = ["OBSERVER_WORDS", "Z_WORDS", "columns", "parameter_column", "parameter_size",
           "stack", "state_size"]
