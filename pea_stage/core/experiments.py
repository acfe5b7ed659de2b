"""The two published experiments (SPEC section 3) as plain functions.

Step experiment: each amplitude is a separate run from rest at x = 0, 12 s long.
Complex experiment: xd = 12 sin(πt) + 6 sin(5πt) + sin(9πt) µm from x(0) = 5 µm,
x'(0) = −2 µm/s, 15.5 s long. Evaluation window (the source does not state one):
RMSE and MAE over the whole run, t ∈ [0, 15.5] s; max error after the initial
transient, taken as from the first zero crossing of the error to the end. 15.5 s is
the middle of the 15–16 s span the published figures are consistent with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .gains import NtsmcGains
from .metrics import StepMetrics, TrackingMetrics, step_metrics, tracking_metrics
from .model import StageModel, TrigDisturbance
from .ntsmc import SampledNtsmc
from .reference import StepReference, published_complex
from .simulate import Run, simulate_continuous, simulate_sampled

STEP_DURATION_S = 12.0
COMPLEX_DURATION_S = 15.5
COMPLEX_X0_UM = 5.0
COMPLEX_V0_UM_S = -2.0
CONTINUOUS_STEP_S = 2e-4  # RK4 step of the continuous form; 1e-3 agrees to 1e-4 s


@dataclass(frozen=True)
class LoopSpec:
    """How to close the loop: ``form`` "continuous" (RK4) or "sampled" at ``rate_hz``."""

    form: str = "sampled"
    rate_hz: float = 10_000.0
    substeps: int = 2

    def __post_init__(self) -> None:
        if self.form not in ("continuous", "sampled"):
            raise ValueError(f"form must be 'continuous' or 'sampled', found {self.form!r}")
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"rate_hz must be > 0, found {self.rate_hz}")

    @property
    def label(self) -> str:
        return "continuous" if self.form == "continuous" else f"sampled {self.rate_hz:g} Hz"


def run_loop(
    gains: NtsmcGains,
    reference,
    loop: LoopSpec,
    *,
    model: StageModel = StageModel(),
    disturbance: TrigDisturbance = TrigDisturbance(),
    x0: float = 0.0,
    v0: float = 0.0,
) -> Run:
    if loop.form == "continuous":
        return simulate_continuous(gains, reference, model=model, disturbance=disturbance,
                                   step=CONTINUOUS_STEP_S, x0=x0, v0=v0)
    period = 1.0 / loop.rate_hz
    controller = SampledNtsmc(gains, model, period=period)
    return simulate_sampled(controller, reference, period=period, model=model,
                            disturbance=disturbance, substeps=loop.substeps, x0=x0, v0=v0)


class StepRow(NamedTuple):
    amplitude: float
    metrics: StepMetrics
    final_abs_error: float  # max |e| over the last second of the run, µm


def step_row(gains: NtsmcGains, amplitude: float, loop: LoopSpec, **plant) -> StepRow:
    run = run_loop(gains, StepReference(amplitude, duration=STEP_DURATION_S), loop, **plant)
    metrics = step_metrics(run.t, run.x, initial=0.0, final=amplitude)
    last_second = run.t >= run.t[-1] - 1.0
    return StepRow(amplitude, metrics, float(np.max(np.abs(run.error[last_second]))))


class ComplexResult(NamedTuple):
    whole: TrackingMetrics  # window [0, end]: RMSE and MAE as published
    after_transient: TrackingMetrics  # window [first error zero crossing, end]: max error
    late: TrackingMetrics  # last 5 s: the residual error


def complex_metrics(run: Run) -> ComplexResult:
    error = run.error
    crossings = np.nonzero(np.diff(np.sign(error)) != 0)[0]
    t_transient = float(run.t[crossings[0] + 1]) if crossings.size else float(run.t[0])
    end = float(run.t[-1])
    whole = tracking_metrics(run.t, run.x, run.xd)
    return ComplexResult(
        whole,
        tracking_metrics(run.t, run.x, run.xd, t_start=t_transient,
                         peak_to_peak=whole.peak_to_peak),
        tracking_metrics(run.t, run.x, run.xd, t_start=end - 5.0,
                         peak_to_peak=whole.peak_to_peak),
    )


def complex_run(gains: NtsmcGains, loop: LoopSpec, **plant) -> Run:
    return run_loop(gains, published_complex(COMPLEX_DURATION_S), loop,
                    x0=COMPLEX_X0_UM, v0=COMPLEX_V0_UM_S, **plant)
