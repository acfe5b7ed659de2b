"""A realistic stage: the nominal model plus hysteresis, creep, a second mode, sensor
and drive chains and hidden model error, each switched on by its own part.

:class:`RealisticStage` drops in where :class:`~pea_stage.core.model.SimulatedStage`
is used (``reset``, ``advance``, ``x``, ``v``) and adds ``measure()``, the sensor
chain's position output. With every part off it equals ``SimulatedStage`` within a
rounding. Its state equations are the compiled step of :mod:`pea_stage.core.kernels.stage`.
"""

from ..kernels.hysteresis import bouc_wen_increment
from .parts import Creep, Drive, Hysteresis, ModelError, SecondMode, Sensor
from .plant import RealisticStage, StageConfig

__all__ = [
    "Creep",
    "Drive",
    "Hysteresis",
    "ModelError",
    "RealisticStage",
    "SecondMode",
    "Sensor",
    "StageConfig",
    "bouc_wen_increment",
]
