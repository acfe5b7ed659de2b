"""Bouc–Wen hysteresis: defined in :mod:`pea_stage.core.kernels.hysteresis` (a kernel of
the stage's compiled step); here under its old name."""

from ..kernels.hysteresis import _bw_evolve, bouc_wen_increment

__all__ = ["bouc_wen_increment"]
