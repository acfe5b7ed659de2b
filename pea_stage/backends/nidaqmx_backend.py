"""An NI-DAQmx analog chain as a backend (``backend: nidaqmx``).

The chain::

    DAQ AO (ao_channel, u in V) → amplifier input → piezo (amplifier_gain × u)
    capacitive sensor module (0…10 V over the travel) → DAQ AI (ai_channel)
    position = sensor_offset_um + sensor_um_per_v × AI volts

One AO task and one AI task, both hardware-timed single point
(``AcquisitionType.HW_TIMED_SINGLE_POINT``) at ``rate_hz``; the AO task takes the AI
task's sample clock (``/<device>/ai/SampleClock`` unless ``ao_clock_source`` says
otherwise), so one hardware clock paces the loop: ``read()`` waits for the next sample
clock and returns that sample. Late loops reported by the driver — errors −209800
(read not complete before the sample clock), −209801 (write not complete before the
sample clock), −209802 / −209803 (missed sample clocks), or the warnings 209800…209802
— are counted in :attr:`NidaqmxBackend.late` and by code, not raised: a late read is
retried once (it then returns the next sample), a late write is left to the next
period's write. Any other driver error is a :class:`~.errors.BackendFault` with the
driver's code and text.

The backend's ``u`` is the amplifier input voltage, the ``u`` of the stage model
(SPEC section 1). Its limits (:class:`~.base.BackendInfo`) are the AO range
intersected with ``piezo_limits_v / amplifier_gain``; its position range is the AI
range (intersected with ``sensor_output_v`` when given) through the calibration.

**Tested without NI hardware.** No NI-DAQmx device or driver protocol can be emulated
here (the driver talks to the hardware through NI's kernel modules, not over a
documented wire), so the logic is tested through :class:`~.nidaqmx_port.DaqPort`, a
small port interface, with a fake device; :class:`~.nidaqmx_port.NidaqmxPort` is the
real port, a thin wrapper over the ``nidaqmx`` package, and it has not run against NI
hardware. ``nidaqmx`` is optional: without it, or without NI's driver (``nidaqmx`` imports without the driver;
the first ``Task()`` raises ``DaqNotFoundError``), :meth:`NidaqmxBackend.configure`
raises :class:`~.errors.BackendUnavailable` naming what is missing.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, fields
from typing import Callable

from ..core.errors import ParameterError
from .base import BackendInfo, Measurement
from .errors import BackendError, BackendFault, BackendUnavailable
from .nidaqmx_port import DaqDriverMissing, DaqPort, DaqPortError, DeviceInfo, NidaqmxPort

# DAQmx status codes of a late loop in hardware-timed single-point mode (nidaqmx's
# error_codes: READ_NOT_COMPLETE_BEFORE_SAMP_CLK, WRITE_NOT_COMPLETE_BEFORE_SAMP_CLK,
# WAIT_FOR_NEXT_SAMP_CLK_DETECTED_MISSED_SAMP_CLK, ..._3_OR_MORE_SAMP_CLKS); the same
# numbers, positive, are the warnings when the driver is set to report them as such.
LATE_ERRORS = {
    -209800: "read not complete before the sample clock",
    -209801: "write not complete before the sample clock",
    -209802: "missed a sample clock",
    -209803: "missed three or more sample clocks",
}
LATE_WARNINGS = {209800, 209801, 209802}
LATE_CODES = set(LATE_ERRORS) | LATE_WARNINGS
# codes that no reconnection can clear (a configuration error)
NOT_RECOVERABLE = {-200220}  # INVALID_DEVICE_ID
TERMINALS = ("default", "rse", "nrse", "diff", "pseudo_diff")
UNCONFIGURED, INACTIVE, ACTIVE, SHUT_DOWN = "unconfigured", "inactive", "active", "shut down"


# -- options -----------------------------------------------------------------------------
def _number(name: str, value, allowed: str, ok=lambda v: True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value) or not ok(float(value)):
        raise ParameterError(name, value, allowed)
    return float(value)


def _span(name: str, value, unit: str, bound: float) -> tuple[float, float]:
    allowed = f"[low, high] in {unit} with low < high, both within ±{bound:g} {unit}"
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise ParameterError(name, value, allowed)
    low = _number(name, value[0], allowed, lambda v: abs(v) <= bound)
    high = _number(name, value[1], allowed, lambda v: abs(v) <= bound)
    if not low < high:
        raise ParameterError(name, value, allowed)
    return (low, high)


def _channel(name: str, value) -> str:
    allowed = "a physical channel such as 'Dev1/ao0' (device/channel)"
    if not isinstance(value, str) or "/" not in value.strip("/") or value != value.strip():
        raise ParameterError(name, value, allowed)
    return value


@dataclass(frozen=True)
class DaqOptions:
    """Channels, rate and calibration of the analog chain (validated on construction).

    ao_channel, ai_channel: physical channels ('Dev1/ao0', 'Dev1/ai0').
    rate_hz: Hz, the hardware sample clock = the loop rate, in (0, 1e6].
    ao_range_v: V, the AO channel's range (amplifier input), within ±10.5 V.
    ai_range_v: V, the AI channel's range, within ±10.5 V.
    ai_terminal: AI terminal configuration, one of TERMINALS.
    amplifier_gain: V/V, piezo volts per amplifier-input volt, in (0, 1000].
    piezo_limits_v: V at the piezo (e.g. −20…120 V), or None (only the AO range).
    sensor_um_per_v: µm/V, position per sensor-module volt, nonzero, |.| <= 10000.
    sensor_offset_um: µm, the position at 0 V from the sensor, within ±10000 µm.
    sensor_output_v: V, the sensor module's output span (e.g. 0…10 V), or None.
    safe_voltage: V (amplifier input), written on activate, deactivate and shutdown.
    timeout_s: s, per read / write, in [0.001, 10].
    ao_clock_source: terminal of the AO task's sample clock; "" = the AI task's
    ('/<device of ai_channel>/ai/SampleClock').
    """

    ao_channel: str = "Dev1/ao0"
    ai_channel: str = "Dev1/ai0"
    rate_hz: float = 1000.0
    ao_range_v: tuple[float, float] = (-10.0, 10.0)
    ai_range_v: tuple[float, float] = (-10.0, 10.0)
    ai_terminal: str = "default"
    amplifier_gain: float = 10.0
    piezo_limits_v: tuple[float, float] | None = (-20.0, 120.0)
    sensor_um_per_v: float = 10.0
    sensor_offset_um: float = 0.0
    sensor_output_v: tuple[float, float] | None = None
    safe_voltage: float = 0.0
    timeout_s: float = 0.1
    ao_clock_source: str = ""

    def __post_init__(self) -> None:
        def put(name, value):
            object.__setattr__(self, name, value)

        put("ao_channel", _channel("ao_channel", self.ao_channel))
        put("ai_channel", _channel("ai_channel", self.ai_channel))
        put("rate_hz", _number("rate_hz", self.rate_hz, "a finite rate in (0, 1e6] Hz",
                               lambda v: 0 < v <= 1e6))
        put("ao_range_v", _span("ao_range_v", self.ao_range_v, "V", 10.5))
        put("ai_range_v", _span("ai_range_v", self.ai_range_v, "V", 10.5))
        if self.ai_terminal not in TERMINALS:
            raise ParameterError("ai_terminal", self.ai_terminal,
                                 "one of " + ", ".join(TERMINALS))
        put("amplifier_gain", _number("amplifier_gain", self.amplifier_gain,
                                      "a finite gain in (0, 1000] V/V", lambda v: 0 < v <= 1000))
        if self.piezo_limits_v is not None:
            put("piezo_limits_v", _span("piezo_limits_v", self.piezo_limits_v, "V", 10000))
        put("sensor_um_per_v", _number(
            "sensor_um_per_v", self.sensor_um_per_v,
            "a finite, nonzero sensitivity within ±10000 µm/V",
            lambda v: v != 0 and abs(v) <= 10000))
        put("sensor_offset_um", _number("sensor_offset_um", self.sensor_offset_um,
                                        "a finite offset within ±10000 µm",
                                        lambda v: abs(v) <= 10000))
        if self.sensor_output_v is not None:
            put("sensor_output_v", _span("sensor_output_v", self.sensor_output_v, "V", 10.5))
        put("timeout_s", _number("timeout_s", self.timeout_s, "a finite time in [0.001, 10] s",
                                 lambda v: 0.001 <= v <= 10))
        if not isinstance(self.ao_clock_source, str):
            raise ParameterError("ao_clock_source", self.ao_clock_source,
                                 "a terminal name, or '' for the AI sample clock")
        put("safe_voltage", _number("safe_voltage", self.safe_voltage, "a finite voltage (V)"))
        lo, hi = self.u_limits
        if not lo < hi:
            raise ParameterError(
                "piezo_limits_v", self.piezo_limits_v,
                f"a range that overlaps ao_range_v {self.ao_range_v} V once divided by "
                f"amplifier_gain = {self.amplifier_gain:g}")
        if not lo <= self.safe_voltage <= hi:
            raise ParameterError("safe_voltage", self.safe_voltage,
                                 f"within the chain's limits [{lo:g}, {hi:g}] V")
        if self.sensor_output_v is not None:
            a_lo, a_hi = self.ai_range_v
            s_lo, s_hi = self.sensor_output_v
            if not (max(a_lo, s_lo) < min(a_hi, s_hi)):
                raise ParameterError("sensor_output_v", self.sensor_output_v,
                                     f"a span overlapping ai_range_v {self.ai_range_v} V")

    @classmethod
    def from_mapping(cls, options) -> "DaqOptions":
        """From a mapping (YAML / parameters); unknown keys are an error."""
        known = [f.name for f in fields(cls)]
        for key in options:
            if key not in known:
                raise ParameterError(key, options[key], "a known option: " + ", ".join(known))
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in options.items()})

    @property
    def u_limits(self) -> tuple[float, float]:
        """V: the AO range intersected with piezo_limits_v / amplifier_gain."""
        lo, hi = self.ao_range_v
        if self.piezo_limits_v is not None:
            lo = max(lo, self.piezo_limits_v[0] / self.amplifier_gain)
            hi = min(hi, self.piezo_limits_v[1] / self.amplifier_gain)
        return (lo, hi)

    @property
    def sensor_span_v(self) -> tuple[float, float]:
        """V: the AI range intersected with the sensor's output span."""
        lo, hi = self.ai_range_v
        if self.sensor_output_v is not None:
            lo, hi = max(lo, self.sensor_output_v[0]), min(hi, self.sensor_output_v[1])
        return (lo, hi)

    @property
    def position_range_um(self) -> tuple[float, float]:
        a, b = (self.position_um(v) for v in self.sensor_span_v)
        return (min(a, b), max(a, b))

    def position_um(self, volts: float) -> float:
        """µm from a sensor-module voltage."""
        return self.sensor_offset_um + self.sensor_um_per_v * volts

    def sensor_volts(self, position_um: float) -> float:
        """The inverse of :meth:`position_um`."""
        return (position_um - self.sensor_offset_um) / self.sensor_um_per_v

    def piezo_volts(self, u: float) -> float:
        """V at the piezo for an amplifier-input voltage u."""
        return self.amplifier_gain * u

    @property
    def device(self) -> str:
        """The device name of the AI channel ('Dev1' of 'Dev1/ai0')."""
        return self.ai_channel.strip("/").split("/")[0]

    @property
    def clock_source(self) -> str:
        return self.ao_clock_source or f"/{self.device}/ai/SampleClock"


# -- the backend ---------------------------------------------------------------------------
class NidaqmxBackend:
    """One AO and one AI channel of an NI-DAQmx device, hardware-timed single point.

    ``NidaqmxBackend(**options)`` (the keys of :class:`DaqOptions`), or
    ``NidaqmxBackend(options=DaqOptions(...), port=..., clock=...)``: ``port`` is the
    :class:`DaqPort` (default the real :class:`NidaqmxPort`), ``clock`` the time
    source of the measurements' stamps (default ``time.monotonic``).
    """

    name = "nidaqmx"

    def __init__(self, *, options: DaqOptions | None = None, port: DaqPort | None = None,
                 clock: Callable[[], float] = time.monotonic, **values) -> None:
        if options is not None and values:
            raise ParameterError("options", sorted(values),
                                 "either options=DaqOptions(...) or its keys, not both")
        self.options = options if options is not None else DaqOptions.from_mapping(values)
        self._port = port if port is not None else NidaqmxPort()
        self._clock = clock
        self.state = UNCONFIGURED
        self.info: BackendInfo | None = None
        self.device: DeviceInfo | None = None
        self.late = 0                      # late loops reported by the driver
        self.late_by_code: Counter[int] = Counter()
        self.warnings: Counter[int] = Counter()  # other DAQmx warnings, by code
        self.samples = 0                   # reads returned
        self.last_u: float | None = None   # the last voltage written (V)

    # -- life cycle --------------------------------------------------------------------
    def configure(self) -> BackendInfo:
        """Create the tasks, check the device's ranges and rate; BackendUnavailable if
        the driver or the device cannot do what the options ask."""
        if self.state == SHUT_DOWN:
            raise BackendError("nidaqmx: configure() after shutdown(): make a new backend")
        if self.state == ACTIVE:
            raise BackendError("nidaqmx: configure() while active: deactivate first")
        o = self.options
        try:
            device = self._port.open(o)
        except DaqDriverMissing as error:
            raise BackendUnavailable(f"nidaqmx: {error}") from None
        except DaqPortError as error:
            raise BackendUnavailable(f"nidaqmx: cannot set up {o.ao_channel} / {o.ai_channel} "
                                     f"at {o.rate_hz:g} Hz: {error} (code {error.code})") from None
        try:
            self._check_device(device)
        except BackendUnavailable:
            self._port.close()
            raise
        lo, hi = o.u_limits
        p_lo, p_hi = o.position_range_um
        piezo = (f", piezo {o.piezo_volts(lo):g}…{o.piezo_volts(hi):g} V"
                 if o.piezo_limits_v is not None else "")
        description = (f"{device.description}: {o.ao_channel} → amplifier (gain "
                       f"{o.amplifier_gain:g} V/V{piezo}), sensor → {o.ai_channel} "
                       f"({o.sensor_um_per_v:g} µm/V, offset {o.sensor_offset_um:g} µm), "
                       f"{o.rate_hz:g} Hz hardware-timed single point")
        self.device = device
        self.info = BackendInfo(self.name, lo, hi, p_lo, p_hi, o.rate_hz, False, description)
        self.state = INACTIVE
        return self.info

    def _check_device(self, device: DeviceInfo) -> None:
        o = self.options

        def covered(span, ranges):
            return not ranges or any(a <= span[0] and span[1] <= b for a, b in ranges)

        for label, span, ranges in (("ao_range_v", o.ao_range_v, device.ao_ranges),
                                    ("ai_range_v", o.ai_range_v, device.ai_ranges)):
            if not covered(span, ranges):
                listed = ", ".join(f"[{a:g}, {b:g}]" for a, b in ranges)
                raise BackendUnavailable(
                    f"nidaqmx: {label} = [{span[0]:g}, {span[1]:g}] V is not within a range "
                    f"{device.description} supports: expected one of {listed} V")
        if o.rate_hz > device.max_rate_hz:
            raise BackendUnavailable(
                f"nidaqmx: rate_hz = {o.rate_hz:g} Hz is above {device.description}'s "
                f"highest sample clock for these tasks, {device.max_rate_hz:g} Hz")

    def activate(self) -> None:
        """Start the hardware clock with the safe voltage on the AO."""
        self._need(INACTIVE, "activate")
        try:
            self._port.start(self.options.safe_voltage)
        except DaqPortError as error:
            raise self._fault("start", error) from None
        self.last_u = self.options.safe_voltage
        self._collect_warnings()
        self.state = ACTIVE

    def read(self) -> Measurement:
        """The next sample's position (µm), stamped when it was read (the clock)."""
        self._need(ACTIVE, "read")
        timeout = self.options.timeout_s
        try:
            volts = self._port.read(timeout)
        except DaqPortError as error:
            if error.code not in LATE_CODES:
                raise self._fault("read", error) from None
            self._count_late(error.code)
            try:  # late: the driver has the next sample on the next clock
                volts = self._port.read(timeout)
            except DaqPortError as again:
                if again.code not in LATE_CODES:
                    raise self._fault("read", again) from None
                self._count_late(again.code)
                raise BackendFault(f"nidaqmx: read late twice in a row "
                                   f"({LATE_ERRORS.get(again.code, again.code)})",
                                   code=again.code, recoverable=True) from None
        stamp = self._clock()
        self._collect_warnings()
        self.samples += 1
        if isinstance(volts, bool) or not isinstance(volts, (int, float)) or \
                not math.isfinite(volts):
            raise BackendFault(f"nidaqmx: the AI returned {volts!r}, not a finite voltage")
        return Measurement(self.options.position_um(volts), math.nan, stamp)

    def write(self, u: float) -> None:
        """Write ``u`` V to the AO (the amplifier input); refuses a non-finite value or
        one outside the chain's limits (the safety layer should never send one)."""
        self._need(ACTIVE, "write")
        lo, hi = self.info.u_min, self.info.u_max
        if isinstance(u, bool) or not isinstance(u, (int, float)) or not math.isfinite(u) \
                or not lo <= u <= hi:
            raise BackendFault(f"nidaqmx: refused u = {u!r} V: expected a finite voltage "
                               f"within [{lo:g}, {hi:g}] V", recoverable=True)
        try:
            self._port.write(float(u), self.options.timeout_s)
        except DaqPortError as error:
            if error.code not in LATE_CODES:
                raise self._fault("write", error) from None
            self._count_late(error.code)  # the next period's write supersedes it
        self.last_u = float(u)
        self._collect_warnings()

    def advance(self, dt: float) -> None:
        """Hardware: time passes by itself (the sample clock paces read())."""

    def deactivate(self) -> None:
        """Write the safe voltage, then stop the clock (the AO holds its last value)."""
        if self.state != ACTIVE:
            return
        problem = None
        try:
            self._port.write(self.options.safe_voltage, self.options.timeout_s)
            self.last_u = self.options.safe_voltage
        except DaqPortError as error:
            if error.code not in LATE_CODES:
                problem = self._fault("deactivate (safe voltage)", error)
        try:
            self._port.stop()
        except DaqPortError as error:
            problem = problem or self._fault("deactivate (stop)", error)
        self.state = INACTIVE
        if problem is not None:
            raise problem

    def on_error(self, error: Exception) -> bool:
        """Release and re-create the tasks; True if configured again (inactive)."""
        if self.state in (UNCONFIGURED, SHUT_DOWN):
            return False
        if isinstance(error, BackendFault) and not error.recoverable:
            return False
        self._release()
        self.state = UNCONFIGURED
        try:
            self.configure()
        except BackendError:
            return False
        return True

    def shutdown(self) -> None:
        """Safe voltage (if running), stop, release; safe in any state, idempotent."""
        if self.state == ACTIVE:
            try:
                self._port.write(self.options.safe_voltage, self.options.timeout_s)
                self.last_u = self.options.safe_voltage
            except DaqPortError:
                pass
        self._release()
        self.state = SHUT_DOWN

    def status(self) -> dict:
        """Counters for /diagnostics."""
        return {"state": self.state, "samples": self.samples, "late": self.late,
                "late_by_code": dict(self.late_by_code), "warnings": dict(self.warnings),
                "last_u_V": self.last_u}

    # -- helpers -----------------------------------------------------------------------
    def _release(self) -> None:
        try:
            self._port.stop()
        except DaqPortError:
            pass
        self._port.close()

    def _count_late(self, code: int) -> None:
        self.late += 1
        self.late_by_code[code] += 1

    def _collect_warnings(self) -> None:
        for code in self._port.take_warnings():
            if code in LATE_CODES:
                self._count_late(code)
            else:
                self.warnings[code] += 1

    def _fault(self, action: str, error: DaqPortError) -> BackendFault:
        return BackendFault(f"nidaqmx: {action} failed: {error} (DAQmx code {error.code})",
                            code=error.code, recoverable=error.code not in NOT_RECOVERABLE)

    def _need(self, state: str, call: str) -> None:
        if self.state != state:
            raise BackendError(f"nidaqmx: {call}() needs the {state} state, found {self.state}")
