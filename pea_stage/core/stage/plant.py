"""A realistic piezo stage: the nominal model plus parts that switch on one by one.

Signal path of one control period (command ``u`` in V, positions in µm)::

    u ─ DAC (bits, range) ─ amplifier (limits, slew) ─ u_a
    u_a ─ Bouc–Wen hysteresis ─ W = d·u_a − h            (V, rate-independent)
    W ─ creep (first-order modes z_i) ─ W + Σ z_i
    mode 1:  x1'' + a1 x1' + a0 x1 = (1 − r)·b0·(W + Σ z_i) + p(x, x')
    mode 2:  x2'' + 2ζ2ω2 x2' + ω2² x2 = r·(b0/a0)·ω2²·(W + Σ z_i)     (optional)
    x = x1 + x2 ─ sensor (noise, ADC bits/range, delay) ─ measurement

With ``second_mode.topology: series`` mode 2 is in series with mode 1 instead, between
it and the sensor (r = 0): x'' + 2ζ2ω2 x' + ω2² x = ω2² x1, integrated as the
deviation x2 = x − x1 (so x = x1 + x2 still), which mode 1 drives through x1, x1'
and the disturbance p. A fractional sensor delay ends in a first-order Thiran
all-pass (:func:`~pea_stage.core.stage.parts.thiran_split`).

a0, a1, b0 are the caller's nominal model scaled by the hidden ``ModelError``
factors. Every part is optional; with all of them off the stage is
:class:`~pea_stage.core.model.SimulatedStage` (same matrices; SimulatedStage computes
Γ·(W + p/b0) where the stage computes Γ·W + (Γ/b0)·p: a rounding apart per step).

This module is the stage's physics: it computes the coefficients (the DAC, amplifier,
Bouc–Wen and sensor constants, the exact ZOH matrices of the linear part). The state
equations that use them are written once, as the compiled step of
:mod:`pea_stage.core.kernels.stage` that the batch loop and the fast loop run too;
:class:`RealisticStage` holds one run of its tables (compiled at its first
:meth:`~RealisticStage.advance`, or plain Python without numba).

Integration: the linear part (both modes and the creep modes) is exact between
samples: a matrix exponential of the whole linear system per sub-step, with its
input W and the disturbance p held over each of ``substeps`` sub-intervals.
Hysteresis is integrated over the increments of u_a, exactly
(:func:`~pea_stage.core.kernels.hysteresis.bouc_wen_increment`), so it does not depend on the step size. Without a
slew limit u_a jumps at the sample instant (zero-order hold) and W is exact; with
one, u_a ramps; each sub-step holds W's mean over the sub-step (h's mean along the
ramp by Simpson's rule) plus the exact response to a zero-mean ramp with the same first
moment, which is exact for a ramp over the whole sub-step.

Bouc–Wen (n = 1), with h in volts: h' = A·d·u' − β|u'|h − γ u'|h|.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np
from scipy.linalg import expm

from ..errors import ParameterError
from ..kernels.stage import H, MEASURED, UA, V1, V2, X1, X2, StageTables, advance_one
from ..model import StageModel, TrigDisturbance, ZohModel
from .parts import Creep, Drive, Hysteresis, ModelError, SecondMode, Sensor, thiran_split

NOISE_BLOCK = 8192  # normal samples drawn at a time (a list read one by one per period)


@dataclass(frozen=True)
class StageConfig:
    """Which parts are on (None = off) and their parameters."""

    hysteresis: Hysteresis | None = None
    creep: Creep | None = None
    second_mode: SecondMode | None = None
    sensor: Sensor = field(default_factory=Sensor)
    drive: Drive = field(default_factory=Drive)
    model_error: ModelError = field(default_factory=ModelError)
    travel_um: tuple[float, float] | None = None
    """The closed-loop travel (low, high µm) the stage's data sheet states, or None. It is
    not simulated: a benchmark places its references inside it."""

    PARTS = ("hysteresis", "creep", "second_mode", "sensor", "drive", "model_error")

    def __post_init__(self) -> None:
        travel = self.travel_um
        if travel is None:
            return
        if not (isinstance(travel, tuple) and len(travel) == 2
                and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                        and math.isfinite(v) for v in travel) and travel[0] < travel[1]):
            raise ParameterError("travel_um", travel, "[low, high] µm, finite, low < high")

    def with_parts(self, **parts) -> "StageConfig":
        return replace(self, **parts)

    def build(self, model: StageModel = StageModel(), *, period: float, substeps: int = 2,
              disturbance=None, x0: float = 0.0, v0: float = 0.0) -> "RealisticStage":
        """A :class:`RealisticStage` with these parts (see :meth:`RealisticStage.from_config`)."""
        return RealisticStage.from_config(self, model, period=period, substeps=substeps,
                                          disturbance=disturbance, x0=x0, v0=v0)

    def to_dict(self) -> dict:
        out: dict = {}
        for name in self.PARTS:
            part = getattr(self, name)
            out[name] = None if part is None else {f.name: getattr(part, f.name)
                                                   for f in fields(part)}
        return out


class RealisticStage:
    """The stage of :class:`StageConfig`, advanced one control period at a time.

    Same interface as :class:`~pea_stage.core.model.SimulatedStage`:
    ``reset(x0, v0)``, ``advance(u)`` → true (x, v) after one period, attributes
    ``x``, ``v`` (true state, µm, µm/s), ``period``, ``substeps``. In addition:
    ``measure()`` → the sensor chain's output (µm) for the current sample, and for
    analysis ``h`` (V), ``u_applied`` (the amplifier's output, V), ``creep``
    (Σ z_i, V), ``z`` (the z_i), ``plant`` (the true, perturbed model); ``model`` is the
    nominal model the caller passed (what a controller may know). The state lives in a
    one-run :class:`~pea_stage.core.kernels.stage.StageTables`; ``disturbance`` is a
    :class:`~pea_stage.core.model.TrigDisturbance` (the compiled step evaluates it from its
    gains) fixed at construction.
    """

    def __init__(self, model: StageModel = StageModel(), *, period: float, substeps: int = 2,
                 disturbance: TrigDisturbance = TrigDisturbance(),
                 config: StageConfig = StageConfig(), x0: float = 0.0, v0: float = 0.0) -> None:
        if int(substeps) != substeps or substeps < 1:
            raise ParameterError("substeps", substeps, "an integer >= 1")
        if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
            raise ParameterError("period", period, "a finite number of seconds > 0")
        if type(disturbance) is not TrigDisturbance:
            raise ParameterError("disturbance", type(disturbance).__name__,
                                 "a TrigDisturbance (the stage's compiled step evaluates "
                                 "p = cos_gain·cos x + sin_gain·sin x')")
        self.model = model
        self.config = config
        self.plant = config.model_error.apply(model)
        self.period = float(period)
        self.substeps = int(substeps)
        self._disturbance = disturbance
        self._dt = self.period / self.substeps
        self._setup_drive(config.drive, config.hysteresis)
        self._setup_linear(config.creep, config.second_mode)
        self._setup_sensor(config.sensor)
        self._tables = StageTables([self])  # this stage's column of the compiled step
        self.reset(x0, v0)

    @classmethod
    def from_config(cls, config: StageConfig, model: StageModel = StageModel(), *,
                    period: float, substeps: int = 2, disturbance: TrigDisturbance | None = None,
                    x0: float = 0.0, v0: float = 0.0) -> "RealisticStage":
        """The stage of ``config``; ``disturbance`` None: the published p(x, x') (as
        SimulatedStage)."""
        return cls(model, period=period, substeps=substeps,
                   disturbance=TrigDisturbance() if disturbance is None else disturbance,
                   config=config, x0=x0, v0=v0)

    # -- set-up ------------------------------------------------------------------
    def _setup_drive(self, drive: Drive, hysteresis: Hysteresis | None) -> None:
        self._dac = drive.dac_bits is not None
        self._dac_lo = drive.dac_range_v[0]
        self._dac_lsb = drive.dac_lsb_v or 1.0
        self._dac_max_code = (2**drive.dac_bits - 1) if self._dac else 0
        limits = drive.amplifier_limits_v
        self._amp_lo, self._amp_hi = limits if limits is not None else (-math.inf, math.inf)
        self._slew = drive.slew_rate_v_per_s
        self._max_move = self._slew * self._dt if self._slew is not None else math.inf
        self._hyst = hysteresis
        if hysteresis is not None:
            self._bw = (hysteresis.A, hysteresis.beta, hysteresis.gamma, hysteresis.d)
            self._d = hysteresis.d

    def _setup_linear(self, creep: Creep | None, second: SecondMode | None) -> None:
        """Exact discretisation over one sub-step of the linear part.

        Inputs held over a sub-step: the drive W and the disturbance p; while the
        amplifier slews, also the slope q of W's zero-mean ramp part,
        W(τ) = W_mean + q·(τ − dt/2) (the ``_r*`` columns).
        """
        plant, dt = self.plant, self._dt
        taus = creep.time_constants if creep is not None else ()
        weights = creep.weights if creep is not None else ()
        n = len(taus)
        series = second is not None and second.topology == "series"
        r = second.gain_fraction if second is not None and not series else 0.0
        m = 4 if second is not None else 2
        iw, ip, iq = m + n, m + n + 1, m + n + 2  # the held inputs W, p and W's slope
        a = np.zeros((m + n + 3, m + n + 3))
        a[0, 1] = 1.0
        a[1, 0], a[1, 1] = -plant.a0, -plant.a1
        a[1, iw] = (1.0 - r) * plant.b0
        a[1, ip] = 1.0
        a[iw, iq] = 1.0
        if second is not None:
            w2 = 2.0 * math.pi * second.frequency_hz
            gain2 = r * plant.static_gain * w2 * w2
            a[2, 3] = 1.0
            a[3, 2], a[3, 3] = -w2 * w2, -2.0 * second.damping * w2
            a[3, iw] = gain2
        for i, (tau, weight) in enumerate(zip(taus, weights)):
            j = m + i
            a[j, j] = -1.0 / tau
            a[j, iw] = weight / tau
            a[1, j] = (1.0 - r) * plant.b0
            if second is not None:
                a[3, j] = gain2
        if series:
            _series_rows(a, second)
        e = expm(a * dt)
        self._linear_zoh = (e[:m + n, :m + n], e[:m + n, iw])
        rows = e[:m + n].tolist()
        # response to a unit-slope ramp centred on the sub-step: ∫ e^{A(dt−τ)} B (τ − dt/2) dτ
        ramp = [row[iq] - 0.5 * dt * row[iw] for row in rows]
        self._r1, self._r2 = ramp[0], ramp[1]
        self._n_creep = n
        self._mode2 = second is not None
        self._simple = creep is None and second is None
        if self._simple:  # exactly SimulatedStage's discretisation
            zoh = ZohModel.of(plant, dt)
            (self._p11, self._p12), (self._p21, self._p22) = zoh.phi.tolist()
            self._g1, self._g2 = zoh.gamma.tolist()
            self._inv_b0 = 1.0 / plant.b0
            return
        (self._p11, self._p12), (self._p21, self._p22) = (rows[0][0:2], rows[1][0:2])
        self._gw1, self._gp1 = rows[0][iw], rows[0][ip]
        self._gw2, self._gp2 = rows[1][iw], rows[1][ip]
        self._cx = rows[0][m:m + n]
        self._cv = rows[1][m:m + n]
        if second is not None:
            (self._q11, self._q12), (self._q21, self._q22) = (rows[2][2:4], rows[3][2:4])
            self._hw1, self._hw2 = rows[2][iw], rows[3][iw]
            self._hr1, self._hr2 = ramp[2], ramp[3]
            self._dx = rows[2][m:m + n]
            self._dv = rows[3][m:m + n]
            # mode 1 into mode 2 (x1, v1 and p; zero in parallel)
            (self._k11, self._k12), (self._k21, self._k22) = (rows[2][0:2], rows[3][0:2])
            self._hp1, self._hp2 = rows[2][ip], rows[3][ip]
        self._series = series
        self._ez = [rows[m + i][m + i] for i in range(n)]
        self._fz = [rows[m + i][iw] for i in range(n)]
        self._rz = ramp[m:m + n]

    def _setup_sensor(self, sensor: Sensor) -> None:
        self._sigma = sensor.noise_rms_nm * 1e-3  # µm
        self._adc = sensor.adc_bits is not None
        self._adc_lo = sensor.range_um[0]
        self._adc_lsb = sensor.lsb_um or 1.0
        self._adc_max_code = (2**sensor.adc_bits - 1) if self._adc else 0
        self._delay, self._eta = thiran_split(sensor.delay_samples)
        self._seed = sensor.seed

    # -- state ---------------------------------------------------------------------
    def reset(self, x0: float = 0.0, v0: float = 0.0) -> None:
        """State (x0, v0) with 0 V applied: h, creep and the second mode at zero, the
        sensor's noise sequence restarted from its seed, its delay line filled."""
        tables = self._tables
        tables.reset(float(x0), float(v0))
        self._state = tables.state
        self._args = tables.kernel_args()
        self._rng = tables.rngs[0]  # the stream after the first sample's draw
        self._noise: list[float] = []
        self._noise_i = 0

    @property
    def x(self) -> float:
        return float(self._state[X1, 0] + self._state[X2, 0])

    @property
    def v(self) -> float:
        return float(self._state[V1, 0] + self._state[V2, 0])

    @property
    def h(self) -> float:
        """The Bouc–Wen state (V; 0 without hysteresis)."""
        return float(self._state[H, 0])

    @property
    def u_applied(self) -> float:
        """The amplifier's output (V)."""
        return float(self._state[UA, 0])

    @property
    def z(self) -> list[float]:
        """The creep modes' states (V), one per time constant."""
        return self._tables.z[:, 0].tolist()

    @property
    def creep(self) -> float:
        return math.fsum(self.z)

    @property
    def disturbance(self) -> TrigDisturbance:
        """p(x, x′), fixed at construction (its gains are in the kernel's tables)."""
        return self._disturbance

    def true_state(self) -> tuple[float, float]:
        return self.x, self.v

    def measure(self) -> float:
        """The sensor chain's output for the current sample, µm (position only)."""
        return float(self._state[MEASURED, 0])

    def prepare(self) -> None:
        """Compile the compiled step (or load it from numba's cache) now, not at the first
        advance: a real-time loop's first period is not late by it (0.3 s from the cache,
        seconds cold). On scratch copies: the stage's state is not touched."""
        substeps, dt, *tables = self._args
        advance_one(0.0, 0.0, substeps, dt, *(np.array(t, copy=True) for t in tables))

    # -- one period ------------------------------------------------------------------
    def advance(self, u: float) -> tuple[float, float]:
        """Hold the command ``u`` (V) for one period; the true (x, v) at its end."""
        noise = 0.0
        if self._sigma:  # the stream in blocks (the same draws as one at a time)
            i = self._noise_i
            if i >= len(self._noise):
                self._noise = self._rng.standard_normal(NOISE_BLOCK).tolist()
                i = 0
            noise = self._noise[i]
            self._noise_i = i + 1
        return advance_one(float(u), noise, *self._args)

    def kernel_coefficients(self) -> dict:
        """This stage's coefficients for the compiled step (:mod:`pea_stage.core.kernels.
        stage`, :func:`~pea_stage.core.kernels.stage.run_coefficients` says the keys);
        the constructor's, so it holds for any state."""
        if self._simple:  # the ZOH form: g·(W + p/b0)
            gw1, gw2 = self._g1, self._g2
            gp1, gp2 = self._g1 * self._inv_b0, self._g2 * self._inv_b0
            modes, mode2 = [], None
        else:
            gw1, gw2, gp1, gp2 = self._gw1, self._gw2, self._gp1, self._gp2
            zeros = [0.0] * self._n_creep
            modes = list(zip(self._cx, self._cv, self._dx if self._mode2 else zeros,
                             self._dv if self._mode2 else zeros, self._ez, self._fz, self._rz))
            mode2 = (self._q11, self._q12, self._q21, self._q22, self._hw1, self._hw2,
                     self._hr1, self._hr2) if self._mode2 else None
        series = (self._k11, self._k12, self._k21, self._k22, self._hp1, self._hp2) \
            if not self._simple and self._mode2 and self._series else (0.0,) * 6
        return dict(p11=self._p11, p12=self._p12, p21=self._p21, p22=self._p22, gw1=gw1,
                    gw2=gw2, gp1=gp1, gp2=gp2, r1=self._r1, r2=self._r2, modes=modes,
                    mode2=mode2, dac=self._dac, dac_lo=self._dac_lo, dac_lsb=self._dac_lsb,
                    dac_max=float(self._dac_max_code), amp_lo=self._amp_lo,
                    amp_hi=self._amp_hi, max_move=self._max_move,
                    hyst=self._bw if self._hyst is not None else None, sigma=self._sigma,
                    adc=self._adc, adc_lo=self._adc_lo, adc_lsb=self._adc_lsb,
                    adc_max=float(self._adc_max_code), delay=self._delay, seed=self._seed,
                    substeps=self.substeps, period=self.period, series=series, eta=self._eta,
                    cos_gain=self.disturbance.cos_gain, sin_gain=self.disturbance.sin_gain)

    def linear_zoh(self) -> tuple[np.ndarray, np.ndarray]:
        """(Φ, Γ) of the linear part over one sub-step, input the drive W held: the
        states x1, v1, [x2, v2 with a second mode], creep modes; x = x1 (+ x2)."""
        return self._linear_zoh


def _series_rows(a: np.ndarray, second: SecondMode) -> None:
    """Rows 2, 3 of the continuous system for mode 2 in series (x2 = x − x1):
    x2'' = −ω2² x2 − 2ζ2ω2 (v1 + v2) − x1'', x1'' being row 1."""
    w2 = 2.0 * math.pi * second.frequency_hz
    a[2, :] = 0.0
    a[2, 3] = 1.0
    a[3, :] = -a[1, :]
    a[3, 1] -= 2.0 * second.damping * w2
    a[3, 2] = -w2 * w2
    a[3, 3] = -2.0 * second.damping * w2
