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
:class:`~pea_stage.core.model.SimulatedStage` (same matrices, same arithmetic).

Integration: the linear part (both modes and the creep modes) is exact between
samples: a matrix exponential of the whole linear system per sub-step, with its
input W and the disturbance p held over each of ``substeps`` sub-intervals.
Hysteresis is integrated over the increments of u_a, exactly
(:func:`bouc_wen_increment`), so it does not depend on the step size. Without a
slew limit u_a jumps at the sample instant (zero-order hold) and W is exact; with
one, u_a ramps; each sub-step holds W's mean over the sub-step (h's mean along the
ramp by Simpson's rule) plus the exact response to a zero-mean ramp with the same first
moment, which is exact for a ramp over the whole sub-step.

Bouc–Wen (n = 1), with h in volts: h' = A·d·u' − β|u'|h − γ u'|h|.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, fields, replace
from operator import mul

import numpy as np
from scipy.linalg import expm

from ..errors import ParameterError
from ..model import StageModel, TrigDisturbance, ZohModel
from .hysteresis import bouc_wen_increment
from .parts import Creep, Drive, Hysteresis, ModelError, SecondMode, Sensor, thiran_split

NOISE_BLOCK = 8192  # normal samples drawn at a time (scalar reads in the step path)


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
    (Σ z_i, V), ``plant`` (the true, perturbed model); ``model`` is the nominal
    model the caller passed (what a controller may know).
    """

    def __init__(self, model: StageModel = StageModel(), *, period: float, substeps: int = 2,
                 disturbance: TrigDisturbance = TrigDisturbance(),
                 config: StageConfig = StageConfig(), x0: float = 0.0, v0: float = 0.0) -> None:
        if int(substeps) != substeps or substeps < 1:
            raise ParameterError("substeps", substeps, "an integer >= 1")
        if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
            raise ParameterError("period", period, "a finite number of seconds > 0")
        self.model = model
        self.config = config
        self.plant = config.model_error.apply(model)
        self.period = float(period)
        self.substeps = int(substeps)
        self.disturbance = disturbance
        self._dt = self.period / self.substeps
        self._setup_drive(config.drive, config.hysteresis)
        self._setup_linear(config.creep, config.second_mode)
        self._setup_sensor(config.sensor)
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
        self._x1, self._v1 = float(x0), float(v0)
        self._x2 = self._v2 = 0.0
        self.z = [0.0] * self._n_creep
        self.h = 0.0
        self.u_applied = 0.0
        self._ramp = 0.0
        self._rng = np.random.default_rng(self._seed)
        self._noise: list[float] = []
        self._noise_i = 0
        y = self._sense()
        self._history = deque([y] * (self._delay + 1), maxlen=self._delay + 1)
        self._ap_in = self._ap_out = y  # the all-pass at rest on y
        self._measured = y

    @property
    def x(self) -> float:
        return self._x1 + self._x2

    @property
    def v(self) -> float:
        return self._v1 + self._v2

    @property
    def creep(self) -> float:
        return math.fsum(self.z)

    def true_state(self) -> tuple[float, float]:
        return self.x, self.v

    def measure(self) -> float:
        """The sensor chain's output for the current sample, µm (position only)."""
        return self._measured

    # -- one period ------------------------------------------------------------------
    def _command(self, u: float) -> float:
        """The amplifier's target: the DAC level of ``u``, within the amplifier limits."""
        if self._dac:
            code = math.floor((u - self._dac_lo) / self._dac_lsb + 0.5)
            code = 0 if code < 0 else (self._dac_max_code if code > self._dac_max_code else code)
            u = self._dac_lo + code * self._dac_lsb
        if u < self._amp_lo:
            return self._amp_lo
        if u > self._amp_hi:
            return self._amp_hi
        return u

    def _drive_substep(self, target: float) -> float:
        """Move the amplifier towards ``target`` for one sub-step; returns W's mean over
        it and sets ``_ramp``, the slope of W's ramp part (0 without slew)."""
        ua = self.u_applied
        delta = target - ua
        if delta == 0.0:
            self._ramp = 0.0
            return self._d * ua - self.h if self._hyst is not None else ua
        limit = self._max_move
        if delta > limit:
            ub, frac = ua + limit, 1.0
        elif delta < -limit:
            ub, frac = ua - limit, 1.0
        else:
            ub, frac = target, abs(delta) / limit if limit != math.inf else 0.0
        self.u_applied = ub
        # u ramps for the fraction frac of the sub-step, then holds: its mean, and the
        # slope of the zero-mean ramp with the same first moment, (Δu/dt)·(3f − 2f²)
        mean = ub - 0.5 * frac * (ub - ua)
        shape = frac * (3.0 - 2.0 * frac) / self._dt
        if self._hyst is None:
            self._ramp = (ub - ua) * shape
            return mean
        ha = self.h
        if frac == 0.0:  # no slew: the voltage jumps, h follows it at once
            hb = self.h = bouc_wen_increment(ha, ub - ua, *self._bw)
            self._ramp = 0.0
            return self._d * ub - hb
        half = 0.5 * (ub - ua)
        hm = bouc_wen_increment(ha, half, *self._bw)
        hb = self.h = bouc_wen_increment(hm, half, *self._bw)
        d = self._d
        self._ramp = (d * (ub - ua) - (hb - ha)) * shape
        # h's mean along the ramp by Simpson's rule (h(u) is curved), then the hold
        return d * mean - (frac * (ha + 4.0 * hm + hb) / 6.0 + (1.0 - frac) * hb)

    def advance(self, u: float) -> tuple[float, float]:
        """Hold the command ``u`` (V) for one period; the true (x, v) at its end."""
        target = self._command(u)
        if not self._simple:
            self._advance_linear(target)
        elif self._slew is None:  # zero-order hold: the drive jumps at the sample instant
            w_held = self._drive_substep(target)
            x, v = self._x1, self._v1
            p11, p12, p21, p22, g1, g2 = (self._p11, self._p12, self._p21, self._p22,
                                          self._g1, self._g2)
            disturbance, inv_b0 = self.disturbance, self._inv_b0
            for _ in range(self.substeps):
                w = w_held + disturbance(x, v) * inv_b0
                x, v = p11 * x + p12 * v + g1 * w, p21 * x + p22 * v + g2 * w
            self._x1, self._v1 = x, v
        else:
            x, v = self._x1, self._v1
            disturbance, inv_b0, drive = self.disturbance, self._inv_b0, self._drive_substep
            for _ in range(self.substeps):
                w = drive(target) + disturbance(x, v) * inv_b0
                c = self._ramp
                x, v = (self._p11 * x + self._p12 * v + self._g1 * w + self._r1 * c,
                        self._p21 * x + self._p22 * v + self._g2 * w + self._r2 * c)
            self._x1, self._v1 = x, v
        self._measured = self._next_measurement()
        return self.x, self.v

    def _advance_linear(self, target: float) -> None:
        x1, v1, x2, v2, z = self._x1, self._v1, self._x2, self._v2, self.z
        disturbance, mode2 = self.disturbance, self._mode2
        p11, p12, p21, p22 = self._p11, self._p12, self._p21, self._p22
        gw1, gp1, gw2, gp2, r1, r2 = (self._gw1, self._gp1, self._gw2, self._gp2,
                                      self._r1, self._r2)
        cx, cv, ez, fz, rz = self._cx, self._cv, self._ez, self._fz, self._rz
        slewing = self._slew is not None
        if not slewing:  # zero-order hold: the drive jumps at the sample instant
            w = self._drive_substep(target)
            c = 0.0
        for _ in range(self.substeps):
            if slewing:
                w = self._drive_substep(target)
                c = self._ramp
            p = disturbance(x1 + x2, v1 + v2)
            zx = sum(map(mul, cx, z))
            zv = sum(map(mul, cv, z))
            if mode2:
                zx2 = sum(map(mul, self._dx, z))
                zv2 = sum(map(mul, self._dv, z))
                x2, v2 = (self._q11 * x2 + self._q12 * v2 + self._hw1 * w + zx2 + self._hr1 * c,
                          self._q21 * x2 + self._q22 * v2 + self._hw2 * w + zv2 + self._hr2 * c)
                if self._series:
                    x2, v2 = self._series_terms(x2, v2, x1, v1, p)
            x1, v1 = (p11 * x1 + p12 * v1 + gw1 * w + gp1 * p + zx + r1 * c,
                      p21 * x1 + p22 * v1 + gw2 * w + gp2 * p + zv + r2 * c)
            if slewing:
                z = [e * zi + f * w + g * c for e, zi, f, g in zip(ez, z, fz, rz)]
            else:
                z = [e * zi + f * w for e, zi, f in zip(ez, z, fz)]
        self._x1, self._v1, self._x2, self._v2, self.z = x1, v1, x2, v2, z

    # -- sensor -------------------------------------------------------------------
    def _sense(self) -> float:
        y = self._x1 + self._x2
        if self._sigma:
            i = self._noise_i
            if i >= len(self._noise):
                self._noise = self._rng.standard_normal(NOISE_BLOCK).tolist()
                i = 0
            y += self._sigma * self._noise[i]
            self._noise_i = i + 1
        if self._adc:
            code = math.floor((y - self._adc_lo) / self._adc_lsb + 0.5)
            code = 0 if code < 0 else (self._adc_max_code if code > self._adc_max_code else code)
            y = self._adc_lo + code * self._adc_lsb
        return y

    def _next_measurement(self) -> float:
        y = self._sense()
        if self._delay:
            history = self._history
            history.append(y)
            y = history[0]
        return y if self._eta is None else self._allpass(y)

    def _allpass(self, y: float) -> float:
        """The fractional part of the delay: first-order Thiran all-pass."""
        eta = self._eta
        out = eta * y + self._ap_in - eta * self._ap_out
        self._ap_in, self._ap_out = y, out
        return out

    def _series_terms(self, x2: float, v2: float, x1: float, v1: float, p: float):
        """Mode 2 in series: what mode 1's x1, v1 and p add to it over the sub-step."""
        return (x2 + self._k11 * x1 + self._k12 * v1 + self._hp1 * p,
                v2 + self._k21 * x1 + self._k22 * v1 + self._hp2 * p)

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
