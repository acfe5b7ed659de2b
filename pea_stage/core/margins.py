"""Stability margins of the linearised sampled loop: law × stage (numpy).

The loop, cut at the measurement::

    y ─ C(z) ─ u ─ P(z) ─ y          L(z) = −C(z)·P(z)   (negative feedback)

* **C(z)**, measured position → voltage with the reference held at 0, is identified
  from the law's own step function (``update``), the same code every simulation
  runs, so that no law's transfer function is written twice. Open loop that fails:
  the robust law's controller is unstable on its own (its observer, fed its own u,
  runs away) and integrators ramp u into the limits. So the law closes the loop on
  the nominal linear stage (at rest, 0 V, WARM_UP samples before anything: a law's
  first sample is special), ``IMPULSE_UM`` is added to the measurement once, and
  C(e^{jω}) = U(ω)/Y(ω), the spectra of the decayed records of u and of the y the
  law read (y = impulse + the stage's output, so this is C whatever the plant).
  For a linear law this is exact (pid_ff and irc_pi agree with their state-space
  matrices to 1e-9, tested); for the robust NTSMC (fractional powers, a set-valued
  reaching law) it is the response to a 1 nm impulse, an amplitude-dependent
  linearisation: the record's tail runs at ever smaller errors, where sig^α's gain
  rises. A relay law (``sign_smc``) has none.
* **P(z)**, voltage → measured position: the exact ZOH discretisation of the
  stage's linear part as the stage integrates it (:meth:`RealisticStage.linear_zoh`:
  the true model a0, a1, b0 with the preset's model error, creep, a second mode in
  parallel or in series) times the sensor's delay (whole samples and, for a
  fractional delay, the same Thiran all-pass the stage runs). Hysteresis enters with
  its chord gain (the realistic preset's d makes the chord the nominal gain; the
  incremental gain swings 0.85 … 1.43 of it: compare with the gain margin);
  quantisation, limits, slew and noise are left out (small-signal).
* From L on a dense grid of ω ∈ (0, π] rad/sample (step 2π/GRID, crossings
  interpolated linearly). These loops cross |L| = 1 more than once (integral action
  below the resonance, the resonance's peak): at each gain crossover ω_c the phase
  lag that puts L(ω_c) on −1 is (180° + arg L) mod 360°; ``phase_margin_deg`` is
  the smallest over the crossovers, ``delay_margin_samples`` the smallest lag / ω_c
  (samples, fractional: the extra pure loop delay that brings a closed-loop pole to
  the unit circle), ``crossover_hz`` the crossover that sets it. At the crossings
  of the negative real axis: ``gain_margin_db`` the smallest gain increase to −1
  (|L| < 1 there), ``gain_reduction_margin_db`` the smallest decrease (|L| > 1,
  negative dB: a conditionally stable loop, e.g. a double integrator's phase below
  −180° at low frequency). ``stable``: the linearised closed loop (the law's
  update on the linear stage, an impulse of the same amplitude) decays
  (:func:`loop_decay`); the margins of a loop that is not stable are not margins.
  ``delay_margin_checked``: the same check, with the stage's delay
  max(CHECK_SAMPLES, CHECK_FRACTION × margin) under the delay margin, decays or is
  decaying, and as much over it, neither (false flags a figure the law's
  simulation does not confirm: the robust law is not linear, and a fractional
  delay is a Thiran all-pass, not a pure delay, whose phase drifts above ωT ≈ 0.5;
  see thiran_split).

The margins and P(z) are computed here, not by python-control, on purpose: on the
GRID points the suite uses, ``control.stability_margins`` of the loop as an FRD takes
7·10³-7·10⁴ times as long as :func:`loop_margins` (8-16 s against 0.1-1.4 ms per
loop), and ``control.ss`` evaluated on the unit circle 40-160 times as long as
:func:`plant_response` (1-3 s against 0.01-0.07 s), for one of each per law × stage ×
rate of the benchmark (190 rows); they agree within 2e-5 (the spline against the
linear interpolation between grid points) and 5e-12. ``scripts/bench_margins_libraries.py``
measures both side by side; test_margins checks both against python-control.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import NamedTuple

import numpy as np

from .errors import ParameterError
from .model import StageModel, TrigDisturbance
from .reference import ReferenceSample
from .stage import Drive, RealisticStage, Sensor, StageConfig
from .stage.parts import thiran_split

IMPULSE_UM = 1e-3  # the impulse on the measurement: 1 nm, the realistic sensor's noise RMS
RESPONSE_S = 2.0   # length of the records identified (they must decay)
DECAYED = 1e-6     # peak over the last quarter / the record's peak: decayed
WARM_UP = 16       # samples at rest before the impulse (a law's first sample is special)
DIVERGED_UM = 1e3  # a linearised loop beyond this has diverged
GRID = 1 << 16     # FFT length: the frequency grid's step is 2π / GRID rad/sample
STABLE_S = 1.0     # the linearised closed loop's run for the stability check
CHECK_SAMPLES = 0.15  # the delay margin is checked max(this, CHECK_FRACTION × it)
CHECK_FRACTION = 0.05  #   on both sides of it
STABLE_PERIODS = 30.0  # the check runs at least this many periods of the crossover
DECAYING = 0.9         # last quarter's peak / second quarter's: decaying
NONLINEAR_LAWS = {"sign_smc": "a sign (relay) law: no small-signal linearisation"}


class Margins(NamedTuple):
    """The figures of one loop (None: none, with ``reason``)."""

    gain_margin_db: float | None
    phase_margin_deg: float | None
    delay_margin_samples: float | None
    crossover_hz: float | None
    phase_crossover_hz: float | None
    stable: bool | None
    reason: str | None = None
    gain_reduction_margin_db: float | None = None
    delay_margin_checked: bool | None = None

    def as_dict(self) -> dict:
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in self._asdict().items()}


def unavailable(reason: str) -> Margins:
    return Margins(None, None, None, None, None, None, reason, None, None)


# -- the controller ------------------------------------------------------------------

class Controller(NamedTuple):
    """C(z) as the ratio of the spectra of the law's u and y records (decayed)."""

    u: np.ndarray
    y: np.ndarray

    def response(self, points: int = GRID) -> np.ndarray:
        """C(e^{jω}) on :func:`frequency_grid` (``points``)."""
        return np.fft.rfft(self.u, points)[1:] / np.fft.rfft(self.y, points)[1:]


def closed_loop_records(law, stage, injected: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(y, u): the law on ``stage`` from rest, reference 0, ``injected`` (µm) added to
    the measurement sample by sample (NaN from a divergence on)."""
    stage.reset(0.0, 0.0)
    law.reset()
    rest = ReferenceSample(0.0, 0.0, 0.0)
    out = np.full((2, injected.size), np.nan)
    for k, extra in enumerate(injected.tolist()):
        y = stage.measure() + extra
        u = law.update(y, math.nan, rest)
        out[:, k] = y, u
        if not (math.isfinite(u) and abs(y) < DIVERGED_UM):
            break
        stage.advance(u)
    return out[0], out[1]


def _impulse(samples: int, amplitude: float) -> np.ndarray:
    injected = np.zeros(WARM_UP + samples)
    injected[WARM_UP] = amplitude
    return injected


def identify_controller(law, model: StageModel = StageModel(), *, period: float,
                        amplitude: float = IMPULSE_UM,
                        duration_s: float = RESPONSE_S) -> Controller:
    """C(z) of ``law`` (see the module text). Raises ParameterError if the loop on the
    nominal linear stage does not decay within ``duration_s``. A law that predicts
    across a known loop delay (``design.delay_samples``) closes it on the nominal stage
    with that sensor delay: the one it is designed for (C = U/Y whatever the plant)."""
    samples = int(round(duration_s / period))
    if samples > GRID:
        raise ParameterError("duration_s", duration_s, f"at most {GRID} samples")
    design = getattr(law, "design", None)
    known = float(getattr(design, "delay_samples", 0.0) or 0.0)
    known = int(known) if known.is_integer() else known
    nominal = linear_stage(StageConfig(sensor=Sensor(delay_samples=known)), model, period)
    y, u = (r[WARM_UP:] for r in closed_loop_records(law, nominal, _impulse(samples, amplitude)))
    for name, record in (("y", y), ("u", u)):
        peak = np.max(np.abs(record)) if np.all(np.isfinite(record)) else math.nan
        if not (peak > 0.0 and np.max(np.abs(record[-(samples // 4):])) <= DECAYED * peak):
            raise ParameterError("law", type(law).__name__,
                                 f"a loop on the nominal linear stage whose {name} decays "
                                 f"within {duration_s:g} s (found none)")
    return Controller(u, y)


# -- the plant ------------------------------------------------------------------------

def linear_stage(config: StageConfig, model: StageModel, period: float) -> RealisticStage:
    """The stage's linear part (module text): no hysteresis, quantisation, limits,
    slew, noise or disturbance; one sub-step per period (ZOH is exact)."""
    linear = config.with_parts(hysteresis=None, drive=Drive(),
                               sensor=Sensor(delay_samples=config.sensor.delay_samples))
    return RealisticStage.from_config(linear, model, period=period, substeps=1,
                                      disturbance=TrigDisturbance(0.0, 0.0))


def delay_response(delay: float, omega: np.ndarray) -> np.ndarray:
    """The sensor's delay (whole samples, then the Thiran all-pass) at ω rad/sample."""
    whole, eta = thiran_split(delay)
    zi = np.exp(-1j * np.asarray(omega, dtype=float))
    out = zi ** whole
    return out if eta is None else out * (eta + zi) / (1.0 + eta * zi)


def plant_response(config: StageConfig, model: StageModel, period: float,
                   omega: np.ndarray) -> np.ndarray:
    """P(e^{jω}): the linear stage's ZOH transfer function times the sensor delay."""
    stage = linear_stage(config, model, period)
    phi, gamma = stage.linear_zoh()
    out = np.zeros(phi.shape[0])
    out[0] = 1.0
    if config.second_mode is not None:
        out[2] = 1.0  # x = x1 + x2
    values, vectors = np.linalg.eig(phi)
    residues = (out @ vectors) * np.linalg.solve(vectors, gamma)
    z = np.exp(1j * np.asarray(omega, dtype=float))
    p = (residues[None, :] / (z[:, None] - values[None, :])).sum(axis=1)
    return p * delay_response(config.sensor.delay_samples, omega)


# -- the margins ------------------------------------------------------------------------

def _crossings(values: np.ndarray) -> np.ndarray:
    """Indices i where values[i] and values[i + 1] have opposite signs (or i hits 0)."""
    return np.nonzero((values[:-1] > 0.0) != (values[1:] > 0.0))[0]


def _at(i: int, f: np.ndarray, target: float, *arrays):
    """Linear interpolation of ``arrays`` where f crosses ``target`` between i, i + 1."""
    a, b = f[i], f[i + 1]
    w = 0.0 if b == a else (target - a) / (b - a)
    return [x[i] + w * (x[i + 1] - x[i]) for x in arrays]


def loop_margins(loop: np.ndarray, omega: np.ndarray, period: float) -> Margins:
    """Margins of L(e^{jω}) on the grid ``omega`` (rad/sample, increasing, in (0, π]);
    see the module text. ``stable`` is left None."""
    magnitude = np.log(np.abs(loop))
    pm, dm, crossover = math.inf, math.inf, None
    for i in _crossings(magnitude):
        w, l_c = _at(i, magnitude, 0.0, omega, loop)
        lag = math.degrees(np.angle(-l_c)) % 360.0  # the lag that puts L(ω_c) on −1
        pm = min(pm, lag)
        if math.radians(lag) / w < dm:
            dm, crossover = math.radians(lag) / w, w
    gm, low, phase_crossover = math.inf, -math.inf, None
    negative = loop.real < 0.0
    for i in _crossings(loop.imag):
        if not (negative[i] and negative[i + 1]):
            continue
        w, m = _at(i, loop.imag, 0.0, omega, np.abs(loop))
        db = -20.0 * math.log10(m)
        if db > 0.0 and db < gm:
            gm, phase_crossover = db, w
        elif db < 0.0:
            low = max(low, db)
    hz = 1.0 / (2.0 * math.pi * period)
    finite = lambda v: v if math.isfinite(v) else None  # noqa: E731
    return Margins(finite(gm), finite(pm), finite(dm),
                   None if crossover is None else crossover * hz,
                   None if phase_crossover is None else phase_crossover * hz, None,
                   None if math.isfinite(pm) else "no gain crossover (|L| never 1)",
                   finite(low))


def loop_decay(law, config: StageConfig, model: StageModel, period: float, *,
               amplitude: float = IMPULSE_UM, duration_s: float = STABLE_S) -> tuple[bool, bool]:
    """The law on the linear stage, an impulse of ``amplitude`` on the measurement:
    (decayed: the last tenth's peak under a tenth of the record's; decaying: the last
    quarter's peak under DECAYING × the second quarter's, the envelope of a slow
    oscillation near the stability limit falls). A divergence is neither."""
    samples = max(400, int(round(duration_s / period)))
    y, _ = closed_loop_records(law, linear_stage(config, model, period),
                               _impulse(samples, amplitude))
    y = np.abs(y[WARM_UP:])
    if not np.all(np.isfinite(y)):
        return False, False
    quarter, peak = samples // 4, np.max(y)
    decayed = np.max(y[-(samples // 10):]) < 0.1 * peak
    decaying = np.max(y[-quarter:]) < DECAYING * min(np.max(y[quarter:2 * quarter]), 0.5 * peak)
    return bool(decayed), bool(decaying)


def linear_loop_stable(law, config: StageConfig, model: StageModel, period: float, *,
                       amplitude: float = IMPULSE_UM, duration_s: float = STABLE_S) -> bool:
    """Whether the law on the linear stage decays (:func:`loop_decay`'s ``decayed``)."""
    return loop_decay(law, config, model, period, amplitude=amplitude,
                      duration_s=duration_s)[0]


def frequency_grid(points: int = GRID) -> np.ndarray:
    """ω = 2πk/points rad/sample, k = 1 … points/2."""
    return 2.0 * math.pi * np.arange(1, points // 2 + 1) / points


def margins(law, config: StageConfig, model: StageModel = StageModel(), *, period: float,
            name: str | None = None, controller: Controller | None = None) -> Margins:
    """The margins of ``law`` (its registry ``name`` decides a nonlinear law) on the
    stage ``config`` whose nominal model is ``model``; ``controller``: C(z) already
    identified (it depends on the law only)."""
    if name in NONLINEAR_LAWS:
        return unavailable(NONLINEAR_LAWS[name])
    if controller is None:
        try:
            controller = identify_controller(law, model, period=period)
        except ParameterError as error:
            return unavailable(f"no linearisation: {error}")
    omega = frequency_grid()
    loop = -controller.response(GRID) * plant_response(config, model, period, omega)
    found = loop_margins(loop, omega, period)
    # long enough for the slowest crossover's oscillation to show its envelope
    slowest = STABLE_PERIODS / found.crossover_hz if found.crossover_hz else 0.0
    duration = max(STABLE_S, slowest)
    found = found._replace(stable=linear_loop_stable(law, config, model, period,
                                                     duration_s=duration))
    margin = found.delay_margin_samples
    if not found.stable or margin is None:
        return found
    step = max(CHECK_SAMPLES, CHECK_FRACTION * margin)
    if margin + step > 100:
        return found
    inside = margin < step or any(loop_decay(law, with_delay(config, margin - step), model,
                                             period, duration_s=duration))
    outside = not any(loop_decay(law, with_delay(config, margin + step), model, period,
                                 duration_s=duration))
    return found._replace(delay_margin_checked=bool(inside and outside))


def with_delay(config: StageConfig, extra_samples: float) -> StageConfig:
    """``config`` with ``extra_samples`` more sensor delay (fractional allowed)."""
    sensor = config.sensor
    return config.with_parts(sensor=replace(sensor,
                                            delay_samples=sensor.delay_samples + extra_samples))


__all__ = ["Controller", "IMPULSE_UM", "Margins", "NONLINEAR_LAWS", "closed_loop_records",
           "delay_response", "frequency_grid", "identify_controller", "linear_loop_stable",
           "linear_stage", "loop_decay", "loop_margins", "margins", "plant_response",
           "unavailable", "with_delay"]
