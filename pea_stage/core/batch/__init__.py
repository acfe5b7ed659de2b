"""Many closed-loop runs at once: N stages and N laws of one kind advanced together.

:func:`simulate_batch` is :func:`~pea_stage.core.closed_loop.simulate_position_feedback`
for N runs (each its own stage preset, model error, noise seed, gains, reference,
limits), compiled by numba around the kernels of :mod:`pea_stage.core.kernels`.
"""

from ..kernels.stage import StageTables
from ..kernels.step import LawTables
from .loop import BACKENDS, LAW_KINDS, BatchRun, available_backends, simulate_batch, simulate_run

__all__ = ["BACKENDS", "LAW_KINDS", "BatchRun", "LawTables", "StageTables",
           "available_backends", "simulate_batch", "simulate_run"]
