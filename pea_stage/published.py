"""The published results of SPEC section 3, shipped with the package."""

from __future__ import annotations

import csv
import json
from importlib import resources
from typing import NamedTuple


class PublishedStep(NamedTuple):
    amplitude: float  # µm
    settling_time: float  # s
    overshoot_pct: float  # % of the step
    rise_time: float  # s


def published_steps() -> dict[float, PublishedStep]:
    """The step table, keyed by amplitude in µm."""
    text = resources.files("pea_stage").joinpath("data/steps.csv").read_text()
    rows = {}
    for row in csv.DictReader(text.splitlines()):
        step = PublishedStep(float(row["step_um"]), float(row["settling_s"]),
                             float(row["overshoot_pct"]), float(row["rise_s"]))
        rows[step.amplitude] = step
    return rows


def published_complex_metrics() -> dict:
    """max_error_um, rmse_um, mae_um (and their % of the 38 µm peak-to-peak)."""
    return json.loads(resources.files("pea_stage").joinpath("data/complex.json").read_text())
