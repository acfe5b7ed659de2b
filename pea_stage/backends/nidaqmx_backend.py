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
from typing import Callable

from ..core.errors import ParameterError
from .base import BackendInfo, Measurement
from .errors import BackendError, BackendFault, BackendUnavailable
from .nidaqmx_options import DaqOptions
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
UNCONFIGURED, INACTIVE, ACTIVE, SHUT_DOWN = "unconfigured", "inactive", "active", "shut down"


# -- options -----------------------------------------------------------------------------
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
