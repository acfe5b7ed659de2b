"""The simulated stage as a backend like the others (``backend: sim``).

``stage: nominal`` is the published model of SPEC section 1,
:class:`~pea_stage.core.model.SimulatedStage` (exact ZOH, the numbers the
reproduction tests check); any other name or YAML path is a stage preset of
config/stages/ (:func:`pea_stage.stages.load_stage`) run as
:class:`~pea_stage.core.stage.RealisticStage` (hysteresis, creep, sensor and drive
chains, ...). Time is simulated: ``advance(dt)`` integrates whole periods of
``1 / rate_hz`` (a fraction is carried to the next call) under the held voltage, and
each :class:`~.base.Measurement` is stamped with the simulated time.

Reported limits (:class:`~.base.BackendInfo`): the drive chain's (amplifier limits,
the DAC's range) and the sensor's ADC range where the preset has them, ±inf where the
stage has none (nominal: the safety layer's configured limits apply alone); the rate
is ``rate_hz`` (the integration period: a simulation has no rate limit of its own).
The nominal stage measures velocity (the exact state); a preset stage reports only
the sensor chain's position (velocity NaN), as real hardware would.
Units: µm, µm/s, V, s. Pure Python (no rclpy).
"""

from __future__ import annotations

import math
from pathlib import Path

from ..core.errors import ParameterError
from ..core.model import SimulatedStage, StageModel, TrigDisturbance
from .base import BackendInfo, Measurement
from .errors import BackendError, BackendFault, BackendUnavailable

NOMINAL = "nominal"
UNCONFIGURED, INACTIVE, ACTIVE, SHUT_DOWN = "unconfigured", "inactive", "active", "shut down"


def _number(name: str, value, allowed: str, ok=lambda v: True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value) or not ok(float(value)):
        raise ParameterError(name, value, allowed)
    return float(value)


class SimBackend:
    """A simulated stage behind the backend life cycle.

    Keyword options (all validated on construction; nothing is built before
    :meth:`configure`): ``stage`` (``"nominal"``, a preset name or a YAML path),
    ``rate_hz`` (integration rate, Hz), ``substeps`` (disturbance sub-steps per
    period), ``model`` (:class:`StageModel`, the nominal coefficients the preset's
    model error scales), ``disturbance`` (:class:`TrigDisturbance`), ``x0`` / ``v0``
    (initial state, µm, µm/s), ``safe_voltage`` (V, applied on activate and
    deactivate), ``start_time`` (s, simulated time of the first sample).
    """

    name = "sim"

    def __init__(self, *, stage: str | Path = NOMINAL, rate_hz: float = 10000.0,
                 substeps: int = 2, model: StageModel | None = None,
                 disturbance: TrigDisturbance | None = None, x0: float = 0.0,
                 v0: float = 0.0, safe_voltage: float = 0.0, start_time: float = 0.0) -> None:
        if not isinstance(stage, (str, Path)) or not str(stage):
            raise ParameterError("stage", stage, "'nominal', a stage preset name or a YAML path")
        self.stage_name = str(stage)
        self.rate_hz = _number("rate_hz", rate_hz, "a finite rate > 0 Hz", lambda v: v > 0)
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ParameterError("substeps", substeps, "an integer >= 1")
        self.substeps = substeps
        self.model = StageModel() if model is None else model
        self.disturbance = TrigDisturbance() if disturbance is None else disturbance
        if not isinstance(self.model, StageModel):
            raise ParameterError("model", model, "a StageModel")
        if not isinstance(self.disturbance, TrigDisturbance):
            raise ParameterError("disturbance", disturbance, "a TrigDisturbance")
        self.x0 = _number("x0", x0, "a finite position (µm)")
        self.v0 = _number("v0", v0, "a finite velocity (µm/s)")
        self.safe_voltage = _number("safe_voltage", safe_voltage, "a finite voltage (V)")
        self.start_time = _number("start_time", start_time, "a finite time (s)")
        self.period = 1.0 / self.rate_hz
        self.state = UNCONFIGURED
        self.info: BackendInfo | None = None
        self._stage = None
        self._nominal = self.stage_name == NOMINAL
        self._u = self.safe_voltage
        self._steps = 0
        self._remainder = 0.0

    # -- life cycle ------------------------------------------------------------------
    def configure(self) -> BackendInfo:
        if self.state == SHUT_DOWN:
            raise BackendError("sim: configure() after shutdown(): make a new backend")
        if self._nominal:
            self._stage = SimulatedStage(self.model, period=self.period, substeps=self.substeps,
                                         disturbance=self.disturbance, x0=self.x0, v0=self.v0)
            u_lo, u_hi, p_lo, p_hi = -math.inf, math.inf, -math.inf, math.inf
            description = (f"nominal stage (SPEC section 1, SimulatedStage) at "
                           f"{self.rate_hz:g} Hz")
        else:
            from ..stages import StageError, load_stage, stage_description
            try:
                config = load_stage(self.stage_name)
                text = stage_description(self.stage_name)
            except StageError as error:
                raise BackendUnavailable(f"sim: {error}") from None
            self._stage = config.build(self.model, period=self.period, substeps=self.substeps,
                                       disturbance=self.disturbance, x0=self.x0, v0=self.v0)
            self._stage.prepare()  # its compiled step loaded now, not in the first period
            drive, sensor = config.drive, config.sensor
            u_lo, u_hi = drive.amplifier_limits_v or (-math.inf, math.inf)
            if drive.dac_bits is not None:
                u_lo, u_hi = max(u_lo, drive.dac_range_v[0]), min(u_hi, drive.dac_range_v[1])
            p_lo, p_hi = sensor.range_um if sensor.adc_bits is not None else (-math.inf,
                                                                               math.inf)
            description = f"stage preset {self.stage_name!r} at {self.rate_hz:g} Hz: {text}"
        if not u_lo <= self.safe_voltage <= u_hi:
            raise ParameterError("safe_voltage", self.safe_voltage,
                                 f"within the stage's drive limits [{u_lo:g}, {u_hi:g}] V")
        self._u = self.safe_voltage
        self._steps = 0
        self._remainder = 0.0
        self.info = BackendInfo(self.name, u_lo, u_hi, p_lo, p_hi, self.rate_hz,
                                self._nominal, description)
        self.state = INACTIVE
        return self.info

    def activate(self) -> None:
        self._need(INACTIVE, "activate")
        self._u = self.safe_voltage
        self.state = ACTIVE

    def deactivate(self) -> None:
        if self.state == ACTIVE:
            self._u = self.safe_voltage
            self.state = INACTIVE

    def on_error(self, error: Exception) -> bool:
        """A simulation does not fail by itself: back to inactive (safe voltage), ready."""
        if self.state in (UNCONFIGURED, SHUT_DOWN):
            return False
        self._u = self.safe_voltage
        self.state = INACTIVE
        return True

    def shutdown(self) -> None:
        self._u = self.safe_voltage
        self.state = SHUT_DOWN

    # -- the loop --------------------------------------------------------------------
    def read(self) -> Measurement:
        if self.state not in (INACTIVE, ACTIVE):
            raise BackendError(f"sim: read() needs a configured backend, state is {self.state}")
        stage = self._stage
        t = self.time
        if self._nominal:
            return Measurement(stage.x, stage.v, t)
        return Measurement(stage.measure(), math.nan, t)

    def write(self, u: float) -> None:
        self._need(ACTIVE, "write")
        if isinstance(u, bool) or not isinstance(u, (int, float)) or not math.isfinite(u):
            raise BackendFault(f"sim: refused u = {u!r}: not a finite voltage")
        info = self.info
        if not info.u_min <= u <= info.u_max:
            raise BackendFault(f"sim: refused u = {u:g} V outside the stage's limits "
                               f"[{info.u_min:g}, {info.u_max:g}] V")
        self._u = float(u)

    def advance(self, dt: float) -> None:
        """Integrate whole periods of ``dt`` under the held voltage (a fraction of a
        period is carried to the next call)."""
        if self.state not in (INACTIVE, ACTIVE):
            raise BackendError(f"sim: advance() needs a configured backend, state is "
                               f"{self.state}")
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or \
                not math.isfinite(dt) or dt < 0:
            raise ParameterError("dt", dt, "a finite time >= 0 s")
        total = self._remainder + dt
        steps = int(math.floor(total / self.period + 1e-9))
        self._remainder = max(0.0, total - steps * self.period)
        advance, u = self._stage.advance, self._u
        for _ in range(steps):
            advance(u)
        self._steps += steps

    # -- extras for the plant and for analysis -----------------------------------------
    @property
    def time(self) -> float:
        """The simulated time of the present sample (s)."""
        return self.start_time + self._steps * self.period

    @property
    def u(self) -> float:
        """The voltage held now (V)."""
        return self._u

    def true_state(self) -> tuple[float, float]:
        """The true (x µm, v µm/s), whatever the sensor reports."""
        if self._stage is None:
            raise BackendError("sim: true_state() needs a configured backend")
        return self._stage.x, self._stage.v

    def reset(self, x0: float | None = None, v0: float | None = None) -> None:
        """Back to (x0, v0) (default: the configured ones) with the safe voltage held;
        simulated time goes on."""
        if self._stage is None:
            raise BackendError("sim: reset() needs a configured backend")
        self._stage.reset(self.x0 if x0 is None else x0, self.v0 if v0 is None else v0)
        self._u = self.safe_voltage
        self._remainder = 0.0

    def _need(self, state: str, call: str) -> None:
        if self.state != state:
            raise BackendError(f"sim: {call}() needs the {state} state, found {self.state}")
