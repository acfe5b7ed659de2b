"""Learned feedforward for references that repeat: the design of the filters
(:mod:`.design`), the learned file (:mod:`.store`) and the offline runs (:mod:`.run`).
The per-sample memory every loop runs is :mod:`pea_stage.core.kernels.learning`.
"""
