"""``pi_gcs``: a PI digital piezo controller (E-709, E-712, E-727, E-754, ...) in
open-loop voltage control over GCS 2, through pipython's own gateway classes.

pipython is optional: it is imported when the backend is configured, and without it
:meth:`PiGcsBackend.configure` raises :class:`~.errors.BackendUnavailable` naming
the package. The connection (:mod:`.pi_gcs_transport`) is pipython's ``PISocket`` (TCP) or
``PISerial`` (RS-232) under ``GCSMessages`` and ``GCSCommands``, PI's documented way
to talk to a controller without its vendor library (``GCSDevice(...).ConnectTCPIP()``
needs it); the options are :class:`~.pi_gcs_options.PiGcsOptions`.

Life cycle (:mod:`.base`):

* ``configure``: connect, ``*IDN?``, the axes (``SAI?``), the voltage soft limits
  ``VMI?``/``VMA?`` and the travel range ``TMN?``/``TMX?``, all reported in the
  :class:`~.base.BackendInfo`; the safe voltage must lie within the limits.
* ``activate``: servo off (``SVO axis 0``, checked with ``SVO?``), then the safe
  voltage by ``SVA``.
* ``read``: the position by ``TSP? channel`` (or ``POS? axis``), one round trip: the
  query, with ``ERR?`` behind it in the same write when an error check is due, and
  its replies read together (:func:`.pi_gcs_transport.exchange`); a reading that has
  not changed for ``stall_timeout_s`` is a stalled sensor (a real capacitive
  sensor's value always moves by a few LSB of noise).
* ``write(u)`` in an active loop: ``SVA axis u`` sent without waiting (pipython's
  ``errcheck`` off: a GCS set command has no reply), so a control period costs one
  round trip, the position query's; a value outside the device's limits, or not
  finite, is refused without sending anything.
* error checks: outside an active loop every command is checked (``ERR?`` in the same
  packet, pipython's ``embederr``). In an active loop ``ERR?`` rides with every
  ``error_check_periods``-th position query (default 1), and a voltage write waits for
  its own ``ERR?`` only in a ramp without reads (two writes since the last query and N
  since the last check). The controller holds an error code until ``ERR?`` reads it,
  so a device error set by any command is raised as a DeviceFault within
  ``error_check_periods`` periods of a loop that reads once a period (docs/hardware.md).
* faults: every query has a time-out (``timeout_s``). A GCS error code > 0 becomes
  a :class:`DeviceFault` with the code and pipython's text for it (pipython's table,
  :func:`gcs_error_text`); the link stays usable (the ``ERR?`` that reported it also
  cleared it), so the caller can still send the safe voltage. A time-out, a lost
  connection or a garbled reply is a :class:`ConnectionFault` (code -7, -1, -1004
  as pipython numbers them): the byte stream may be out of step, so ``read`` and
  ``write`` refuse until :meth:`on_error` has rebuilt the link. A position unchanged
  for ``stall_timeout_s`` and ``stall_reads`` reads is a :class:`SensorStalled`;
  writes still go through.
* ``on_error``: a device error: ``ERR?`` until it answers 0; a stalled sensor: the
  position must change within 2 × ``stall_timeout_s``; a broken link (or an error
  register that does not clear): reconnect, ``reconnect_tries`` attempts, the first
  at once, then after ``reconnect_backoff_s`` doubling up to
  ``reconnect_backoff_max_s`` (:meth:`PiGcsOptions.reconnect_delays`; defaults 0,
  0.05, 0.1, 0.2 s), each checked by ``*IDN?`` against the identity read at
  configure (another controller is refused for good) and by ``ERR?``. If the fault
  stopped an active loop, the safe voltage is sent as soon as the link allows, so
  the last command does not stay applied (``recovery_voltage="safe"``, the default;
  a jump). With ``recovery_voltage="hold"`` (the plant's) nothing is sent and the
  caller ramps: :meth:`PiGcsBackend.emergency_write` (``SVA`` without waiting for a
  reply) while the connection is open, :meth:`PiGcsBackend.activate_from_present`
  (servo off, then ``SVA?``) after a reconnection. True: configured again, call
  ``activate`` to resume. It blocks for at most the sum of the delays plus, per
  attempt, ``connect_timeout_s`` + 3 × ``timeout_s`` (a handshake that times out
  waits for CSV?, *IDN? and *IDN? again): 0.35 + 4 × 1.75 = 7.35 s with the
  defaults in the worst case (an unreachable host); a refused or dropped
  connection fails at once (0.35 s in all).
* ``deactivate``: the safe voltage (raises the link's fault if it cannot send it);
  ``shutdown``: the safe voltage if it is owed and the link works, then close; safe
  in any state, idempotent.

Not thread-safe: one thread (the plant's loop) calls the backend.

Units: µm, V, s.
"""

from __future__ import annotations

import math
import time
from dataclasses import fields

from . import pi_gcs_transport as transport
from .base import BackendInfo, Measurement
from .errors import BackendError, BackendFault, BackendUnavailable
from .pi_gcs_analog import AnalogControl, set_analog_control
from .pi_gcs_options import PiGcsOptions
from .pi_gcs_stall import SensorStalled, StallWatch
from .pi_gcs_transport import ConnectionFault, DeviceFault, Link


_PIPYTHON: tuple | None = None   # pipython's classes, once loaded


def _import_pipython() -> tuple:
    """pipython's classes (:func:`.pi_gcs_transport.import_pipython`), loaded once;
    BackendUnavailable without it."""
    global _PIPYTHON
    if _PIPYTHON is None:
        _PIPYTHON = transport.import_pipython()
    return _PIPYTHON


def gcs_error_text(code: int) -> str:
    """pipython's text for a GCS error code (its own table), e.g. 302 → 'Voltage out of
    limits'; 'unknown error' for a code it does not know."""
    return transport.error_text(_import_pipython()[1], code)


class PiGcsBackend:
    """The ``pi_gcs`` backend (see the module's text). Not thread-safe: one thread
    calls it (the plant's loop)."""

    name = "pi_gcs"

    def __init__(self, options: PiGcsOptions | None = None, **overrides) -> None:
        """``PiGcsBackend(PiGcsOptions(...))`` or ``PiGcsBackend(host=..., port=...)``
        (the keyword form is what the backend registry calls); an unknown or invalid
        option is a ParameterError naming it."""
        base = {} if options is None else {f.name: getattr(options, f.name)
                                          for f in fields(options)}
        if options is None or overrides:
            options = PiGcsOptions.from_mapping({**base, **overrides})
        self.options = options
        self.info: BackendInfo | None = None
        self.active = False
        self.identity = ""           # the controller's *IDN? answer, read at configure
        self.reconnects = 0
        self.last_voltage: float | None = None   # the last voltage sent (SVA)
        self._link: Link | None = None
        self._broken: ConnectionFault | None = None   # set: the link must be rebuilt
        self._stall = StallWatch(options.stall_timeout_s, options.stall_reads,
                                 options.sensor_query)
        self._safe_pending = False   # a fault stopped an active loop: safe voltage owed
        self._closed = False
        self._reads_unchecked = 0   # position queries since the last ERR? (active loop)
        self._writes_unchecked = 0  # voltages sent since the last ERR? (active loop)
        self._writes_since_read = 0  # voltages sent since the last position query
        self.error_checks = 0       # ERR? sent with a position query or a voltage
        self.emergency_voltage: float | None = None  # the last emergency_write (unconfirmed)
        self.output_voltage: float | None = None     # VOL? at the last activate_from_present

    # -- life cycle ----------------------------------------------------------------
    def configure(self) -> BackendInfo:
        if self._closed:
            raise BackendError("pi_gcs: shut down; make a new backend")
        o = self.options
        self._disconnect()
        self._broken, self.active = None, False
        try:
            link = self._link = self._connect()
            self.identity = link.idn
            axes = self._call("SAI?", link.commands.qSAI)
            if o.axis not in axes:
                raise BackendUnavailable(f"pi_gcs: axis {o.axis!r} not on the controller: "
                                         f"expected one of {axes} ({self.identity})")
            u_min = float(self._call("VMI?", link.commands.qVMI, o.channel)[o.channel])
            u_max = float(self._call("VMA?", link.commands.qVMA, o.channel)[o.channel])
            p_min = float(self._call("TMN?", link.commands.qTMN, o.axis)[o.axis])
            p_max = float(self._call("TMX?", link.commands.qTMX, o.axis)[o.axis])
        except BackendFault as fault:
            reason = self._why_no_reply(fault)
            self._disconnect()
            raise BackendUnavailable(f"pi_gcs: cannot configure the controller at "
                                     f"{o.where}: {reason or fault}") from None
        except BackendUnavailable:
            self._disconnect()
            raise
        if not (math.isfinite(u_min) and math.isfinite(u_max) and u_min < u_max):
            self._disconnect()
            raise BackendUnavailable(f"pi_gcs: the controller's voltage limits VMI? = "
                                     f"{u_min}, VMA? = {u_max}: expected VMI < VMA, finite")
        if not u_min <= o.safe_voltage_v <= u_max:
            self._disconnect()
            raise BackendUnavailable(
                f"pi_gcs: safe_voltage_v = {o.safe_voltage_v} V is outside the controller's "
                f"limits [{u_min}, {u_max}] V (VMI?/VMA? channel {o.channel})")
        self.info = BackendInfo(
            name=self.name, u_min=u_min, u_max=u_max, position_min=p_min,
            position_max=p_max, max_rate_hz=o.max_rate_hz, measures_velocity=False,
            description=f"{self.identity} on {o.where}, axis {o.axis}, channel "
                        f"{o.channel}, position by {o.sensor_query}")
        return self.info

    def _servo_off(self):
        """Servo off on the axis (open-loop voltage control), checked; the link."""
        link = self._ready(configured=True)
        o = self.options
        self._call(f"SVO {o.axis} 0", link.commands.SVO, o.axis, False)
        if self._call("SVO?", link.commands.qSVO, o.axis)[o.axis]:
            raise DeviceFault(f"pi_gcs: servo still on after SVO {o.axis} 0 "
                              f"({self.identity})", recoverable=False)
        return link

    def activate(self) -> None:
        self._servo_off()
        self._send_voltage(self.options.safe_voltage_v)
        self._safe_pending = False
        self._stall.reset()
        self.active = True

    def activate_from_present(self) -> float:
        """Like :meth:`activate`, but without sending any voltage: servo off, then the
        voltage the controller holds (``SVA? axis``, its open-loop value; ``VOL?``, the
        output, kept in :attr:`output_voltage`), returned, V. The caller ramps from
        there (the plant's loop, at its slew limit)."""
        link = self._servo_off()
        o = self.options
        # SVA? (the open-loop value the controller was last given), not VOL? (the
        # amplifier's output, which lags and is quantized): a ramp from SVA? continues
        # the command sequence without a step; VOL? is logged beside it
        try:
            present = float(self._call(f"SVA? {o.axis}", link.commands.qSVA,
                                       o.axis)[o.axis])
            output = float(self._call(f"VOL? {o.channel}", link.commands.qVOL,
                                      o.channel)[o.channel])
        except (KeyError, TypeError, ValueError):
            raise self._broke(ConnectionFault(
                "pi_gcs: SVA?/VOL? answered no voltage")) from None
        if not math.isfinite(present):
            raise self._broke(ConnectionFault(
                f"pi_gcs: SVA? {o.axis} answered {present!r}: expected a finite voltage"))
        self.output_voltage = output
        self._safe_pending = False
        self._stall.reset()
        self.last_voltage = present
        self.active = True
        return present

    def set_analog_control(self, channel: int) -> AnalogControl:
        """The axis's control source set to the controller's analog input ``channel``
        (0: none, back to SVA), servo off, read back (:mod:`.pi_gcs_analog`); a
        refusal is a DeviceFault with the controller's code. Not during a loop."""
        link = self._ready(configured=True)
        if self.active:
            raise BackendError("pi_gcs: set_analog_control during an active loop")
        return self._call(f"analog control input {channel} on axis {self.options.axis}",
                          set_analog_control, link.commands, self.options.axis, channel)

    def emergency_write(self, u: float) -> bool:
        """After a fault: ``SVA axis u`` sent without waiting for any reply (no ERR?),
        while the connection is still open, so a safe-voltage ramp reaches the
        controller even when its replies are late or garbled or it reports an error
        code. False (nothing sent) when the connection is gone, or ``u`` is not finite
        or outside the controller's limits. The byte stream may be out of step
        afterwards: on_error rebuilds the link as usual."""
        link, info = self._link, self.info
        if self._closed or link is None or info is None:
            return False
        if isinstance(u, bool) or not isinstance(u, (int, float)) or not math.isfinite(u) \
                or not info.u_min <= u <= info.u_max:
            return False
        if not getattr(link.gateway, "connected", True):
            return False
        try:
            link.gateway.send(f"SVA {self.options.axis} {float(u):.12g}\n")
        except Exception:  # noqa: BLE001 - a broken link: nothing was sent
            return False
        self.emergency_voltage = float(u)
        return True

    def read(self) -> Measurement:
        link = self._ready()
        o = self.options
        check = not self.active or self._reads_unchecked + 1 >= o.error_check_periods
        self._writes_since_read = 0
        item = o.channel if o.sensor_query == "TSP?" else o.axis
        try:
            value = self._call(o.sensor_query, self._query_position, link, item, check)
        except KeyError:
            raise self._broke(ConnectionFault(
                f"pi_gcs: {o.sensor_query} answered no value for {item}")) from None
        stamp = time.monotonic()
        if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                not math.isfinite(value):
            raise self._broke(ConnectionFault(
                f"pi_gcs: {o.sensor_query} answered {value!r}: expected a finite position"))
        position = float(value)
        self._stall.check(position, stamp)
        return Measurement(position, math.nan, stamp)

    def _position(self) -> float:
        return self.read().position

    def _query_position(self, link: Link, item, check: bool):
        """The position query (and ERR? if ``check``) in one write, the replies read
        together; a GCSError for an error code > 0 (the position is then discarded)."""
        o = self.options
        GCSError = _import_pipython()[1]
        text = link.commands.getcmdstr(o.sensor_query, item)
        replies = transport.exchange(link, text + "\nERR?" if check else text,
                                     2 if check else 1, GCSError)
        if check:
            self._checked()
            code = transport.error_code(replies[1], GCSError)
            if code:
                raise GCSError(code)
        else:
            self._reads_unchecked += 1
        return transport.getdict_oneitem()(replies[0], item, valueconv=(float,),
                                  itemconv=int if o.sensor_query == "TSP?" else None)[item]

    def _checked(self) -> None:
        self._reads_unchecked = self._writes_unchecked = 0
        self.error_checks += 1

    def write(self, u: float) -> None:
        self._ready(configured=True)
        if not self.active:
            raise BackendError("pi_gcs: write before activate (or after deactivate)")
        info = self.info
        if isinstance(u, bool) or not isinstance(u, (int, float)) or not math.isfinite(u):
            raise BackendFault(f"pi_gcs: refused u = {u!r}: expected a finite voltage; "
                               "nothing sent")
        if not info.u_min <= u <= info.u_max:
            raise BackendFault(f"pi_gcs: refused u = {u} V: outside the controller's limits "
                               f"[{info.u_min}, {info.u_max}] V; nothing sent")
        # unchecked, the next position query's ERR? covers it; checked in a ramp without
        # position queries (see the module's text)
        check = self._writes_since_read >= 2 and \
            self._writes_unchecked >= self.options.error_check_periods
        self._writes_since_read += 1
        self._send_voltage(float(u), check=check)

    def advance(self, dt: float) -> None:
        """Hardware runs by itself: nothing to do."""

    def deactivate(self) -> None:
        """The safe voltage, then no more writes; raises the link's fault if it is broken
        (the safe voltage could not be sent)."""
        owed = self.active or self._safe_pending
        self.active = False
        if owed:
            self._safe_pending = True
            self._send_voltage(self.options.safe_voltage_v)  # raises if the link is broken
            self._safe_pending = False

    def on_error(self, error: Exception) -> bool:
        """Recover from ``error`` (see the module's text); True: configured again (call
        activate to resume). If the backend was active, the safe voltage is applied as
        soon as the link allows. Blocks for at most the reconnection schedule."""
        if self._closed or self.info is None:
            return False
        if self.active:  # the loop stopped: the safe voltage as soon as the link allows
            self._safe_pending, self.active = True, False
        fault = self._broken or error
        if isinstance(fault, BackendFault) and not fault.recoverable:
            return False
        if self._broken is None and self._link is not None:
            if isinstance(fault, SensorStalled):
                moved = self._stall.moves(self._position)
                if self._broken is None:
                    settled = self._settle()
                    if not moved:
                        return False   # the link is fine, the sensor still stuck
                    if settled:
                        return True
            elif self._clear_device_errors() and self._settle():
                return True
        # the link is broken (or the error register does not clear): reconnect
        cause = self._broken or fault
        for delay in self.options.reconnect_delays():
            if delay:
                time.sleep(delay)
            self._disconnect()
            try:
                link = self._connect()
            except BackendFault as failure:
                cause = failure
                continue
            if link.idn != self.identity:
                self._disconnect(link)
                self._broken = ConnectionFault(
                    f"pi_gcs: reconnected to a different controller: {link.idn!r}, "
                    f"expected {self.identity!r}", recoverable=False)
                return False
            self._link, self._broken = link, None
            self.reconnects += 1
            if not (self._clear_device_errors() and self._settle()):
                cause = self._broken or cause
                continue
            if isinstance(fault, SensorStalled) and not self._stall.moves(self._position):
                if self._broken is None:
                    return False
                continue
            return True
        if self._broken is None:
            self._broken = cause if isinstance(cause, ConnectionFault) else ConnectionFault(
                f"pi_gcs: could not recover from: {cause}", code=getattr(cause, "code", None))
        return False

    def _why_no_reply(self, fault: BackendFault) -> str | None:
        """A GCS controller does not answer a query it refuses: after a time-out, ERR?
        tells why (e.g. 23, no such channel). None if it does not."""
        if fault.code != -7 or self._link is None:
            return None
        link, self._broken = self._link, None
        try:
            code = self._call("ERR?", link.commands.qERR)
        except BackendFault:
            return None
        return f"{fault}; then ERR? = {code}: {gcs_error_text(code)}" if code else None

    def _settle(self) -> bool:
        """After a fault in an active loop: the safe voltage (the loop has stopped, the
        last command must not stay applied). False if it could not be sent."""
        if not self._safe_pending:
            return True
        if self.options.recovery_voltage == "hold":  # the caller ramps (VOL? first)
            self._safe_pending = False
            return True
        try:
            self._send_voltage(self.options.safe_voltage_v)
        except BackendFault:
            return False
        self._safe_pending = False
        return True

    def shutdown(self) -> None:
        if self._closed:
            return
        try:
            if (self.active or self._safe_pending) and self._broken is None \
                    and self._link is not None:
                try:
                    self._send_voltage(self.options.safe_voltage_v)
                except BackendError:
                    pass
        finally:
            self.active = False
            self._closed = True
            self._disconnect()

    # -- internals -----------------------------------------------------------------
    def _connect(self) -> Link:
        """A new connection, identified by *IDN?; ConnectionFault if it fails."""
        return transport.connect(self.options, _import_pipython())

    def _disconnect(self, link: Link | None = None) -> None:
        link = self._link if link is None else link
        if link is None:
            return
        if link is self._link:
            self._link = None
        link.close()

    def _ready(self, configured: bool = False) -> Link:
        if self._closed:
            raise BackendError("pi_gcs: shut down")
        if self._broken is not None:
            raise self._broken
        if self._link is None or (configured and self.info is None):
            raise BackendError("pi_gcs: not configured (call configure first)")
        return self._link

    def _broke(self, fault: ConnectionFault) -> ConnectionFault:
        """The link is out of step: read and write refuse until on_error rebuilds it."""
        self._broken = fault
        return fault

    def _call(self, what: str, function, *args):
        """``function(*args)`` through pipython (:func:`.pi_gcs_transport.call`): a
        DeviceFault leaves the link usable; a ConnectionFault breaks it (read and write
        refuse until on_error rebuilds it)."""
        try:
            return transport.call(what, function, args, GCSError=_import_pipython()[1],
                                  where=self.options.where)
        except ConnectionFault as fault:
            self._broke(fault)
            raise

    def _send_voltage(self, u: float, *, check: bool = True) -> None:
        """``SVA axis u``; ``check``: with ERR? in the same packet, waiting for its
        reply (pipython's embederr), else sent without waiting (errcheck off)."""
        link = self._ready()
        axis = self.options.axis
        messages = link.messages
        messages.errcheck = check
        try:
            self._call(f"SVA {axis} {u:.12g}", link.commands.SVA, axis, u)
        finally:
            messages.errcheck = True
        if check:
            self._checked()
        else:
            self._writes_unchecked += 1
        self.last_voltage = u

    def _clear_device_errors(self) -> bool:
        """ERR? until it answers 0 (at most 3 times): True when the register is clear."""
        link = self._link
        for _ in range(3):
            try:
                if self._call("ERR?", link.commands.qERR) == 0:
                    return True
            except BackendFault:
                return False
        return False


def create(**parameters) -> PiGcsBackend:
    """The backend from keyword parameters (for a plugin entry point)."""
    return PiGcsBackend(PiGcsOptions.from_mapping(parameters))


__all__ = ["ConnectionFault", "DeviceFault", "PiGcsBackend", "PiGcsOptions", "SensorStalled",
           "create", "gcs_error_text"]
