"""The benchmark suite, the pure part: the case grid, one case, its metrics.

Every law × stage preset × reference × rate runs offline in closed loop
(:func:`~pea_stage.core.closed_loop.simulate_position_feedback`): the controller sees
the stage's measured position only (sensor noise, ADC and delay included); only the
published ``ntsmc``, the reference row, gets the true velocity (state feedback, as
published) and runs on ``nominal`` only. Nothing here reads files or imports rclpy:
the caller (``pea_stage.tools.benchmark``) resolves the stage presets and the law
presets and hands them in.

References (``REFERENCES``; every one from the stage at rest unless said):

* ``complex``: the published signal 12 sin(πt) + 6 sin(5πt) + sin(9πt) µm from
  x(0) = 5 µm, x'(0) = −2 µm/s (the published initial state, as the tuning uses),
  ``Settings.complex_duration_s`` long; errors from ``COMPLEX_WINDOW_S`` = 1 s.
* ``step_<A>um``: a step of A µm at t = 0 from 0 µm, ``Settings.step_duration_s``
  long: settling time (±2 % band, from the step) and overshoot (% of the step); the
  RMSE and max error are the steady state over the second half of the record
  (``STEP_WINDOW_FRACTION``; from 0.5 s of 1 s), in % of A.
* ``sine_<f>hz``: −19 cos(2πft) µm (38 µm p-p, starting at its minimum with zero
  velocity, like the stage); ``triangle_<f>hz``: between −19 and 19 µm, starting at
  −19 µm rising. Both from x(0) = −19 µm, errors from ``PERIODIC_WINDOW_S`` = 0.5 s,
  duration 0.5 s + max(1.5 s, 2 periods).

On a stage that states its closed-loop travel (``travel_um`` of its preset) a reference
that leaves it is moved inside it by the least offset (:func:`within_travel`); the row
says by how much (``reference_offset_um``).

Per case (the keys of a results row, :data:`ROW_KEYS`): ``rmse_pct``, ``max_pct``
(true position x − xd over the evaluation window, % of the reference's p-p),
``settling_s``, ``overshoot_pct`` (steps; None otherwise), ``settled``, the control
effort ``u_rms_v`` and the chattering index (:func:`~pea_stage.core.tuning.
chattering_index`: ``tv_u_per_s``, the total variation of u per second, and
``hf_fraction``, the fraction of the energy of u − mean(u) above 100 Hz), all over the
evaluation window; ``at_limit_pct`` (samples of the window with u at a limit of
the controller), ``u_min_v``/``u_max_v`` (whole run), ``diverged`` and ``stable``.

**Stable** := the run was not stopped (the true position stayed finite and within
max |xd| + 1 p-p + |x0| for tracking, 10 × the step for steps), u stayed finite, and
the max error over the evaluation window is below ``STABLE_MAX_PCT`` = 50 % of the
p-p (the tuning's definition, :data:`~pea_stage.core.tuning.STABLE_MAX_ERROR_PCT`).
A number that cannot be computed (a lost run) is None in the row.
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass, field, replace
from typing import Mapping, NamedTuple

import numpy as np

from ..core.baselines import BASELINE_LAWS, DEFAULT_LIMITS_V, make_baseline
from ..core.batch import simulate_run
from ..core.closed_loop import simulate_position_feedback
from ..core.errors import ParameterError
from ..core.gains import NtsmcGains
from ..core.metrics import step_metrics
from ..core.model import StageModel
from ..core.ntsmc import SampledNtsmc
from ..core.reference import Reference, ShiftedReference, SineSumReference, StepReference, \
    TriangleReference, published_complex
from ..core.robust_ntsmc import RobustDesign, RobustNtsmc, notch_for
from ..core.tuning import CHATTER_CUTOFF_HZ, STABLE_MAX_ERROR_PCT, chattering_index

ROBUST_LAW = "robust_ntsmc"
BASELINES = tuple(BASELINE_LAWS)  # pid_ff, irc_pi, sign_smc
LAWS = (ROBUST_LAW, *BASELINES)
REFERENCE_LAW = "ntsmc"  # the published law, state feedback, nominal stage only
ALL_LAWS = (*LAWS, REFERENCE_LAW)
NOMINAL_STAGE = "nominal"
CORNERS = ("realistic_a0_plus10", "realistic_a0_minus10",
           "realistic_a1_plus10", "realistic_a1_minus10",
           "realistic_b0_plus10", "realistic_b0_minus10",
           "realistic_delay", "realistic_mode2")
# What real loops have beyond the corners (config/stages, each value with its reason):
# fractional loop delay, a second mode in series seen by the sensor, a payload, a
# weaker drive, more noise. Run and reported; the corners' targets do not apply.
REAL_LOOP_STAGES = ("realistic_delay_0p5", "realistic_delay_1p5", "realistic_delay_3",
                    "realistic_mode2_series_1p5k", "realistic_mode2_series",
                    "realistic_mode2_series_2p5k", "realistic_payload", "realistic_drive_gain_minus30",
                    "realistic_noise_4nm")
STAGES = ("nominal", "realistic", *CORNERS, *REAL_LOOP_STAGES)
STEP_AMPLITUDES_UM = (1.0, 10.0, 100.0)
PERIODIC_FREQUENCIES_HZ = (1.0, 10.0, 50.0, 100.0)
REFERENCES = ("complex",
              *(f"step_{a:g}um" for a in STEP_AMPLITUDES_UM),
              *(f"sine_{f:g}hz" for f in PERIODIC_FREQUENCIES_HZ),
              *(f"triangle_{f:g}hz" for f in PERIODIC_FREQUENCIES_HZ))
FAMILIES = ("complex", "step", "sine", "triangle")
RATES_HZ = (10_000.0, 1_000.0)
EXTRA_RATES_HZ = (20_000.0,)
"""Rates only some laws have a params file for (pea_stage.presets.EXTRA_LAW_RATES_HZ:
the robust law at 20 kHz, the E-727's servo rate): accepted by :func:`grid` (a law
without a file there is refused by its preset), not in the default grid. Their law
files' margins are in the report's margins section."""
ACCEPTED_RATES_HZ = (*RATES_HZ, *EXTRA_RATES_HZ)

QUICK_STAGES = ("realistic", "realistic_b0_minus10", "realistic_delay")
QUICK_REFERENCES = ("complex", "step_10um", "triangle_10hz")
QUICK_RATES_HZ = (10_000.0,)

PEAK_TO_PEAK_UM = 38.0  # the complex signal's (12 + 6 + 1 sines) and the periodic ones'
COMPLEX_X0_UM, COMPLEX_V0_UM_S = 5.0, -2.0
COMPLEX_WINDOW_S = 1.0
STEP_WINDOW_FRACTION = 0.5  # steps: the steady state over the second half of the record
PERIODIC_WINDOW_S = 0.5
PERIODIC_MIN_SPAN_S = 1.5
STABLE_MAX_PCT = STABLE_MAX_ERROR_PCT  # 50 % of p-p
TRACKING_DIVERGENCE_PP = 1.0  # a tracking run is lost beyond max|xd| + this × p-p + |x0|
STEP_DIVERGENCE = 10.0  # a step run is lost beyond this × the step
SETTLING_BAND = 0.02
CONTROLLER_LIMITS_V = DEFAULT_LIMITS_V  # (−4, 20) V: the realistic amplifier's
CONTROLLER_SLEW_V_PER_S = 10_000.0  # the realistic drive's slew rate

ROW_KEYS = ("law", "stage", "reference", "family", "rate_hz", "rmse_pct", "max_pct",
            "settling_s", "overshoot_pct", "settled", "tv_u_per_s", "hf_fraction", "u_rms_v",
            "u_min_v", "u_max_v", "at_limit_pct", "stable", "diverged", "window_start_s",
            "duration_s", "peak_to_peak_um", "reference_offset_um", "samples", "seconds")


@dataclass(frozen=True)
class Settings:
    """Durations of the runs (s). ``quick()``: the short version of the suite."""

    complex_duration_s: float = 15.5
    step_duration_s: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.complex_duration_s) and
                self.complex_duration_s > COMPLEX_WINDOW_S + 0.1):
            raise ParameterError("complex_duration_s", self.complex_duration_s,
                                 f"a time > {COMPLEX_WINDOW_S + 0.1:g} s (errors from "
                                 f"{COMPLEX_WINDOW_S:g} s)")
        if not (math.isfinite(self.step_duration_s) and self.step_duration_s >= 0.05):
            raise ParameterError("step_duration_s", self.step_duration_s, "a time >= 0.05 s")

    @classmethod
    def quick(cls) -> "Settings":
        return cls(complex_duration_s=3.0)


@dataclass(frozen=True)
class ReferenceSpec:
    """A reference of the suite: the trajectory, the initial state and how it is scored."""

    name: str
    family: str
    reference: Reference
    duration_s: float
    x0: float = 0.0
    v0: float = 0.0
    window_start_s: float = 0.0
    peak_to_peak_um: float = PEAK_TO_PEAK_UM
    amplitude_um: float | None = None
    frequency_hz: float | None = None
    offset_um: float | None = 0.0  # moved by this into the stage's travel (None: longer
    # than the travel, run as it is; within_travel)

    @property
    def divergence_limit_um(self) -> float:
        if self.family == "step":
            return STEP_DIVERGENCE * abs(self.amplitude_um)
        peak = max(abs(self.reference.sample(0.0).position), 19.0, self.peak_to_peak_um / 2)
        return peak + TRACKING_DIVERGENCE_PP * self.peak_to_peak_um + abs(self.x0)


def within_travel(spec: ReferenceSpec, travel_um: tuple[float, float] | None) -> ReferenceSpec:
    """``spec`` moved by the least offset that keeps its reference (sampled every 0.1 ms)
    and its initial position inside ``travel_um`` (low, high µm; None: ``spec``). A
    reference longer than the travel runs as it is, with ``offset_um`` None."""
    if travel_um is None:
        return spec
    t = np.arange(int(spec.duration_s * 1e4) + 1) * 1e-4
    xd = [spec.reference.sample(tk).position for tk in t]
    low, high = min(*xd, spec.x0), max(*xd, spec.x0)
    if high - low > travel_um[1] - travel_um[0]:
        return replace(spec, offset_um=None)
    offset = max(travel_um[0] - low, 0.0) + min(travel_um[1] - high, 0.0)
    if offset == 0.0:
        return spec
    return replace(spec, reference=ShiftedReference(spec.reference, offset),
                   x0=spec.x0 + offset, offset_um=offset)


_STEP = re.compile(r"^step_(?P<a>[0-9]+(?:\.[0-9]+)?)um$")
_PERIODIC = re.compile(r"^(?P<kind>sine|triangle)_(?P<f>[0-9]+(?:\.[0-9]+)?)hz$")
REFERENCE_FORMS = "complex, step_<A>um (e.g. step_10um), sine_<f>hz or triangle_<f>hz (e.g. sine_10hz)"


def periodic_duration(frequency_hz: float) -> float:
    return PERIODIC_WINDOW_S + max(PERIODIC_MIN_SPAN_S, 2.0 / frequency_hz)


def reference_spec(name: str, settings: Settings = Settings(), *,
                   duration_s: float | None = None) -> ReferenceSpec:
    """The :class:`ReferenceSpec` of a reference name (see the module text);
    ``duration_s`` overrides the settings' duration."""
    if name == "complex":
        duration = settings.complex_duration_s if duration_s is None else duration_s
        return ReferenceSpec(name, "complex", published_complex(duration), duration,
                             COMPLEX_X0_UM, COMPLEX_V0_UM_S, COMPLEX_WINDOW_S, PEAK_TO_PEAK_UM)
    match = _STEP.match(name)
    if match:
        amplitude = float(match["a"])
        if not 0.0 < amplitude <= 100.0:
            raise ParameterError("reference", name, "a step of more than 0 and at most 100 µm")
        duration = settings.step_duration_s if duration_s is None else duration_s
        return ReferenceSpec(name, "step", StepReference(amplitude, duration=duration), duration,
                             window_start_s=STEP_WINDOW_FRACTION * duration,
                             peak_to_peak_um=amplitude,
                             amplitude_um=amplitude)
    match = _PERIODIC.match(name)
    if match:
        frequency = float(match["f"])
        if not 0.0 < frequency <= 500.0:
            raise ParameterError("reference", name, "a frequency of more than 0 and at most 500 Hz")
        duration = periodic_duration(frequency) if duration_s is None else duration_s
        half = PEAK_TO_PEAK_UM / 2.0
        if match["kind"] == "sine":
            reference = SineSumReference((half,), (frequency,), (-0.5 * math.pi,),
                                         duration=duration)
        else:
            reference = TriangleReference(-half, half, frequency, duration=duration)
        return ReferenceSpec(name, match["kind"], reference, duration, x0=-half,
                             window_start_s=PERIODIC_WINDOW_S, peak_to_peak_um=PEAK_TO_PEAK_UM,
                             frequency_hz=frequency)
    raise ParameterError("reference", name, REFERENCE_FORMS)


class Case(NamedTuple):
    """One case of the grid."""

    law: str
    stage: str
    reference: str
    rate_hz: float


def grid(laws=ALL_LAWS, stages=STAGES, references=REFERENCES, rates=RATES_HZ) -> list[Case]:
    """Every law × stage × reference × rate, in that nesting order under the rate;
    the published ``ntsmc`` only on ``nominal``. Raises ParameterError if a name is
    unknown or the filters leave no case."""
    for law in laws:
        if law not in ALL_LAWS:
            raise ParameterError("law", law, f"one of {', '.join(ALL_LAWS)}")
    for rate in rates:
        if float(rate) not in ACCEPTED_RATES_HZ:
            raise ParameterError("rate_hz", rate,
                                 f"one of {', '.join(f'{r:g}' for r in ACCEPTED_RATES_HZ)}")
    for name in references:
        reference_spec(name)  # raises for a name of no known form
    cases = [Case(law, stage, reference, float(rate))
             for rate in rates for law in laws for stage in stages for reference in references
             if law != REFERENCE_LAW or stage == NOMINAL_STAGE]
    if not cases:
        raise ParameterError("filters", dict(laws=list(laws), stages=list(stages)),
                             f"at least one case (the published {REFERENCE_LAW} runs on "
                             f"{NOMINAL_STAGE} only)")
    return cases


# -- the laws ---------------------------------------------------------------------

class LawSpec(NamedTuple):
    """A law at a rate: its name, its gains (a plain mapping: RobustDesign fields for
    robust_ntsmc, the baseline's gain names, NtsmcGains fields for ntsmc) and where
    they came from (a preset file or a built-in preset)."""

    law: str
    rate_hz: float
    gains: Mapping
    source: str


class TrueVelocity:
    """A 'differentiator' that hands the law the stage's true velocity: the state
    feedback of the published law (nominal stage only)."""

    def __init__(self, stage) -> None:
        self.stage = stage

    def reset(self) -> None:
        pass

    def update(self, y: float):
        return (y, self.stage.v)


def build_law(spec: LawSpec, model: StageModel = StageModel()):
    """(controller, state_feedback) for ``spec``; the controllers are configured with
    the realistic drive's limits (CONTROLLER_LIMITS_V, CONTROLLER_SLEW_V_PER_S)."""
    period = 1.0 / spec.rate_hz
    low, high = CONTROLLER_LIMITS_V
    gains = dict(spec.gains)
    if spec.law == ROBUST_LAW:
        names = set(RobustDesign.__dataclass_fields__)
        unknown = sorted(set(gains) - names)
        if unknown:
            raise ParameterError(f"{spec.source}: gains.{unknown[0]}", gains[unknown[0]],
                                 f"a field of RobustDesign ({', '.join(sorted(names))})")
        return RobustNtsmc(RobustDesign(**gains), model, period=period, u_min=low, u_max=high,
                           slew_rate=CONTROLLER_SLEW_V_PER_S), False
    if spec.law in BASELINE_LAWS:
        return make_baseline(spec.law, gains, period=period, model=model, u_min=low,
                             u_max=high, slew_rate=CONTROLLER_SLEW_V_PER_S), False
    if spec.law == REFERENCE_LAW:
        return SampledNtsmc(NtsmcGains.from_mapping(gains), model, period=period), True
    raise ParameterError("law", spec.law, f"one of {', '.join(ALL_LAWS)}")


# -- the metrics ------------------------------------------------------------------

def _number(value) -> float | None:
    """A finite float, or None (JSON has no NaN or infinity)."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def case_metrics(t, x, xd, u, spec: ReferenceSpec, *, period: float, diverged: bool = False,
                 u_limits=CONTROLLER_LIMITS_V) -> dict:
    """The figures of one run (see the module text) from its true position ``x``, the
    reference ``xd`` and the control ``u`` sampled at ``t`` (arrays of one length)."""
    t, x, xd, u = (np.asarray(a, dtype=float) for a in (t, x, xd, u))
    if not (t.ndim == 1 and t.shape == x.shape == xd.shape == u.shape):
        raise ParameterError("x, xd, u", (t.shape, x.shape, xd.shape, u.shape),
                             "1-D arrays of the shape of t")
    window = t >= spec.window_start_s - 1e-12
    if np.count_nonzero(window) < 3:
        raise ParameterError("window_start_s", spec.window_start_s,
                             f"a time leaving at least 3 samples of the run (it ends at {t[-1]} s)")
    out = dict(rmse_pct=None, max_pct=None, settling_s=None, overshoot_pct=None, settled=None,
               tv_u_per_s=None, hf_fraction=None, u_rms_v=None, u_min_v=None, u_max_v=None,
               at_limit_pct=None, diverged=bool(diverged), stable=False)
    finite = bool(np.all(np.isfinite(x)) and np.all(np.isfinite(u)))
    if diverged or not finite:
        out["diverged"] = True
        return out
    error = (x - xd)[window]
    uw = u[window]
    out["rmse_pct"] = 100.0 * float(np.sqrt(np.mean(error**2))) / spec.peak_to_peak_um
    out["max_pct"] = 100.0 * float(np.max(np.abs(error))) / spec.peak_to_peak_um
    chatter = chattering_index(uw, period)
    out["tv_u_per_s"] = _number(chatter.tv_per_s)
    out["hf_fraction"] = _number(chatter.hf_fraction)
    out["u_rms_v"] = float(np.sqrt(np.mean(uw**2)))
    out["u_min_v"], out["u_max_v"] = float(np.min(u)), float(np.max(u))
    if u_limits is not None:
        at = np.zeros(uw.shape, dtype=bool)
        for limit in u_limits:
            at |= np.abs(uw - limit) <= 1e-9 * max(1.0, abs(limit))
        out["at_limit_pct"] = 100.0 * float(np.mean(at))
    if spec.family == "step":
        metrics = step_metrics(t, x, initial=0.0, final=spec.amplitude_um, band=SETTLING_BAND)
        out["settled"] = bool(math.isfinite(metrics.settling_time))
        out["settling_s"] = _number(metrics.settling_time)
        out["overshoot_pct"] = float(metrics.overshoot_pct)
    out["stable"] = bool(out["max_pct"] < STABLE_MAX_PCT)
    return out


@dataclass
class CaseResult:
    """A row (a dict of :data:`ROW_KEYS`) and, if asked for, the run's arrays."""

    row: dict
    trace: dict | None = field(default=None)


def known_parts(spec: LawSpec, stage_config) -> LawSpec:
    """The robust law as ``identify`` configures it for the stage: its observer predicts
    across the stage's sensor delay and a notch sits on its second mode (below
    NOTCH_NYQUIST_FRACTION × the rate, dynamic discretisation); a field the spec
    already sets is kept. Any other law, or a stage with neither part: ``spec``."""
    if spec.law != ROBUST_LAW:
        return spec
    gains = dict(spec.gains)
    changes = {}
    delay = float(stage_config.sensor.delay_samples)
    if delay and not gains.get("delay_samples"):
        changes["delay_samples"] = delay
    mode = stage_config.second_mode
    notch = notch_for(None if mode is None else mode.frequency_hz, float(spec.rate_hz),
                      gains.get("discretisation", "dynamic"))
    if notch and not gains.get("notch_hz"):
        changes["notch_hz"] = notch
    return robust_variant(spec, **changes) if changes else spec


def run_reference(law_spec: LawSpec, stage_config, spec: ReferenceSpec, *, stage: str = "",
                  seed: int | None = None, keep_trace: bool = False,
                  model: StageModel = StageModel()) -> CaseResult:
    """Run ``law_spec`` on a fresh stage built from ``stage_config`` (a StageConfig;
    its sensor noise seed replaced by ``seed`` if given; the published p(x, x') is
    part of the stage, as in the published model) on ``spec``."""
    rate = float(law_spec.rate_hz)
    period = 1.0 / rate
    spec = within_travel(spec, stage_config.travel_um)
    if seed is not None:
        stage_config = stage_config.with_parts(sensor=replace(stage_config.sensor, seed=int(seed)))
    plant = stage_config.build(model, period=period)
    controller, state_feedback = build_law(known_parts(law_spec, stage_config), model)
    start = time.perf_counter()
    if state_feedback:  # the published law: the Python loop, with the true velocity
        run = simulate_position_feedback(controller, spec.reference, plant, period=period,
                                         duration=spec.duration_s, x0=spec.x0, v0=spec.v0,
                                         differentiator=TrueVelocity(plant),
                                         limit_um=spec.divergence_limit_um)
    else:  # a compiled law: the compiled loop (the same samples)
        run = simulate_run(controller, spec.reference, plant, period=period,
                           duration=spec.duration_s, x0=spec.x0, v0=spec.v0,
                           limit_um=spec.divergence_limit_um)
    seconds = time.perf_counter() - start
    metrics = case_metrics(run.t, run.x, run.xd, run.u, spec, period=period,
                           diverged=run.diverged)
    row = dict(law=law_spec.law, stage=stage, reference=spec.name, family=spec.family,
               rate_hz=rate, **metrics, window_start_s=spec.window_start_s,
               duration_s=spec.duration_s, peak_to_peak_um=spec.peak_to_peak_um,
               reference_offset_um=spec.offset_um, samples=int(run.t.size), seconds=seconds)
    row = {key: row[key] for key in ROW_KEYS}
    trace = None
    if keep_trace:
        trace = dict(t=run.t, x=run.x, y=run.y, u=run.u, xd=run.xd, s=run.s)
    return CaseResult(row, trace)


def run_case(case: Case, stage_config, law_spec: LawSpec, settings: Settings = Settings(), *,
             seed: int | None = None, keep_trace: bool = False) -> CaseResult:
    """One case of the grid (``law_spec`` must be ``case.law`` at ``case.rate_hz``)."""
    if (law_spec.law, float(law_spec.rate_hz)) != (case.law, float(case.rate_hz)):
        raise ParameterError("law_spec", (law_spec.law, law_spec.rate_hz),
                             f"the case's law and rate ({case.law}, {case.rate_hz:g} Hz)")
    return run_reference(law_spec, stage_config, reference_spec(case.reference, settings),
                         stage=case.stage, seed=seed, keep_trace=keep_trace)


def case_samples(case: Case, settings: Settings = Settings()) -> int:
    """The number of samples of a case (its cost, for the progress display)."""
    return int(round(reference_spec(case.reference, settings).duration_s * case.rate_hz)) + 1


# -- the published claims -----------------------------------------------------------

DECAY_LEVELS = (1e-1, 1e-2, 1e-3, 1e-4, 1e-5)


def decay_times(t, error, amplitude: float, levels=DECAY_LEVELS) -> list[float | None]:
    """For each level, the first instant after which |error| stays at or below
    level × |amplitude| to the end of the record (None if it never does)."""
    t = np.asarray(t, dtype=float)
    error = np.abs(np.asarray(error, dtype=float)) / abs(amplitude)
    out = []
    for level in levels:
        above = np.nonzero(~(error <= level))[0]  # NaN counts as above
        if above.size == 0:
            out.append(float(t[0]))
        elif above[-1] == t.size - 1:
            out.append(None)
        else:
            out.append(float(t[above[-1] + 1]))
    return out


def zero_crossings(values) -> int:
    """How many times a finite sequence changes sign (zeros skipped)."""
    values = np.asarray(values, dtype=float)
    signs = np.sign(values[np.isfinite(values) & (values != 0.0)])
    return int(np.count_nonzero(signs[1:] != signs[:-1]))


def robust_variant(spec: LawSpec, **changes) -> LawSpec:
    """The robust law with some RobustDesign fields changed (e.g. exponent_n=1.0)."""
    gains = {**RobustDesign().as_dict(), **dict(spec.gains), **changes}
    label = ", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}"
                      for k, v in changes.items())
    return LawSpec(spec.law, spec.rate_hz, gains, f"{spec.source} with {label}")


__all__ = [
    "ACCEPTED_RATES_HZ", "ALL_LAWS", "BASELINES", "CORNERS", "Case", "CaseResult",
    "EXTRA_RATES_HZ", "FAMILIES", "LAWS", "LawSpec", "REAL_LOOP_STAGES", "QUICK_REFERENCES",
    "QUICK_RATES_HZ", "QUICK_STAGES", "RATES_HZ", "REFERENCES",
    "REFERENCE_LAW", "ROBUST_LAW", "ROW_KEYS", "ReferenceSpec", "STAGES", "Settings",
    "TrueVelocity", "build_law", "case_metrics", "case_samples", "decay_times",
    "grid", "known_parts", "reference_spec", "robust_variant", "run_case", "run_reference",
    "within_travel", "zero_crossings", "CHATTER_CUTOFF_HZ",
]
