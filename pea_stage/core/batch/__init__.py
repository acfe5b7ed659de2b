"""Many closed-loop runs at once: N stages and N laws of one kind advanced together.

:func:`simulate_batch` is :func:`~pea_stage.core.closed_loop.simulate_position_feedback`
for N runs (each its own stage preset, model error, noise seed, gains, reference,
limits), vectorised across runs with numpy or compiled by numba (``backend``).
"""

from ..jit import BACKENDS, available_backends
from .baselines import BatchIrc, BatchSign
from .laws import BatchPid, BatchRobust
from .loop import LAW_KINDS, BatchRun, batch_laws, simulate_batch
from .stage import BatchStage

__all__ = ["BACKENDS", "LAW_KINDS", "BatchIrc", "BatchPid", "BatchRobust", "BatchRun",
           "BatchSign", "BatchStage", "available_backends", "batch_laws", "simulate_batch"]
