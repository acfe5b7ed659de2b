"""An emulated PI digital piezo controller speaking the GCS 2 subset that pipython uses.

The device (:class:`EmulatedController`) has one axis (``"1"``) with one sensor channel
and one piezo channel (``1``), the realistic stage of the core behind it integrated
in real time (whole periods of ``1/rate_hz`` s of the monotonic clock, on every
command and every 10 ms in a thread), a servo switch, voltage soft limits and an error
register. :class:`GcsEmulator` serves it over TCP (one thread per connection; every
connection talks to the same device, which keeps its state across connections), with
fault injection (:class:`Faults`) from Python, from a schedule and at run time from an
optional admin port, and logs every voltage it received.

Wire format (GCS 2): commands are ASCII lines ending in LF; a single control
character (chr(24) stop, chr(5) moving?, chr(7) ready?) is a command by itself;
queries answer ``item=value``; every line of a multi-line reply but the last ends in
" \\n". A command that fails sets the error register and sends nothing; ``ERR?``
returns the register and clears it.

Commands: ``*IDN?``, ``CSV?``, ``ERR?``, ``HLP?``, ``SAI? [ALL]``, ``SVO axis 0|1``,
``SVO?``, ``SVA axis V`` (servo off only, error 79; within VMI..VMA, else error 302 and
the voltage is not applied), ``SVA?``, ``VOL?``, ``TSP?``, ``POS?``, ``VMA?``, ``VMI?``,
``TMN?``, ``TMX?``, ``STP``, ``HLT [axis]``, chr(24) (the three set error 10 and keep
the voltage), chr(5), chr(7). Queries take optional axes (SVO?, SVA?, POS?, TMN?,
TMX?) or channels (VOL?, TSP?, VMA?, VMI?). Units: µm, V, s.

Not a model of any particular PI controller: closed-loop servo (MOV) is not emulated;
with the servo on the voltage holds.
"""

from __future__ import annotations

import csv
import json
import math
import os
import random
import select
import socket
import socketserver
import threading
import time
from dataclasses import asdict, dataclass
from typing import Callable, NamedTuple

from ..core.errors import ParameterError
from ..stages import load_stage

DEFAULT_PORT = 50000
AXIS = "1"
CHANNEL = 1
CATCH_UP_LIMIT_S = 0.25   # a longer stall of the emulator skips time instead of integrating it
TICK_S = 0.01             # the integration thread's period

# GCS 2 error codes the emulator sets (texts: pipython's table, pipython.pidevice.gcserror)
ERR_PARAM_SYNTAX = 1
ERR_UNKNOWN_COMMAND = 2
ERR_STOPPED = 10
ERR_INVALID_AXIS = 15
ERR_ILLEGAL_CHANNEL = 23
ERR_OPEN_LOOP_SERVO_ON = 79
ERR_VOLTAGE_OUT_OF_LIMITS = 302
ERR_COMMAND_TOO_LONG = 304

HELP = (
    ("*IDN?", "get device identification"),
    ("CSV?", "get current syntax version"),
    ("ERR?", "get error number"),
    ("HLP?", "get list of available commands"),
    ("HLT", "[{<AxisID>}] halt motion smoothly"),
    ("POS?", "[{<AxisID>}] get real position"),
    ("SAI?", "[ALL] get list of current axis identifiers"),
    ("STP", "stop all axes"),
    ("SVA", "{<AxisID> <Amplitude>} set open-loop control value"),
    ("SVA?", "[{<AxisID>}] get open-loop control value"),
    ("SVO", "{<AxisID> <ServoState>} set servo mode"),
    ("SVO?", "[{<AxisID>}] get servo mode"),
    ("TMN?", "[{<AxisID>}] get minimum commandable position"),
    ("TMX?", "[{<AxisID>}] get maximum commandable position"),
    ("TSP?", "[{<SensorChannel>}] get sensor position"),
    ("VMA?", "[{<PiezoChannel>}] get voltage high limit"),
    ("VMI?", "[{<PiezoChannel>}] get voltage low limit"),
    ("VOL?", "[{<PiezoChannel>}] get voltage of output channel"),
    ("#5", "request motion status"),
    ("#7", "request controller ready status"),
    ("#24", "stop all axes"),
)


class VoltageRecord(NamedTuple):
    """One SVA value received: time since the emulator started (s, monotonic), axis,
    value (V), and whether it was applied (False: refused, with the error set)."""

    t: float
    axis: str
    value: float
    accepted: bool


@dataclass
class Faults:
    """Faults to inject; all off by default.

    drop: close every connection now and each new one at once while set.
    delay_ms: every reply is sent this long after its query (in order); the commands
    themselves are executed on arrival, as on a link whose replies are slow (a
    client that times out and sends ``SVA`` without waiting still moves the stage).
    garbage: every reply is replaced by a line of random printable characters.
    error: every ERR? answers this code while set (0: off); see also
    :meth:`GcsEmulator.inject_error` for a one-shot code.
    stall: TSP? and POS? keep returning the value they had when the stall began.
    """

    drop: bool = False
    delay_ms: float = 0.0
    garbage: bool = False
    error: int = 0
    stall: bool = False

    KINDS = ("drop", "delay_ms", "garbage", "error", "stall")

    def __post_init__(self) -> None:
        for name in ("drop", "garbage", "stall"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f"faults.{name}", getattr(self, name), "true or false")
        if isinstance(self.delay_ms, bool) or not isinstance(self.delay_ms, (int, float)) or \
                not (math.isfinite(self.delay_ms) and 0 <= self.delay_ms <= 600_000):
            raise ParameterError("faults.delay_ms", self.delay_ms, "a delay in 0..600000 ms")
        if isinstance(self.error, bool) or not isinstance(self.error, int):
            raise ParameterError("faults.error", self.error, "an integer GCS error code (0: off)")
        self.delay_ms = float(self.delay_ms)

    def active(self) -> dict:
        """The faults that are on, {name: value}."""
        return {k: v for k, v in asdict(self).items() if v}


def _fault_value(kind: str, text: str | None):
    """The value of fault ``kind`` from its text form (None: the 'on' value)."""
    if kind in ("drop", "garbage", "stall"):
        if text is None or text.lower() in ("1", "true", "on", "yes"):
            return True
        if text.lower() in ("0", "false", "off", "no"):
            return False
        raise ParameterError(f"fault {kind}", text, "on/off (1/0, true/false)")
    delay = kind == "delay_ms"
    if text is None:
        raise ParameterError(f"fault {kind}", text,
                             "a value: delay_ms=MS" if delay else "a value: error=CODE")
    try:
        return float(text) if delay else int(text)
    except ValueError:
        raise ParameterError(f"fault {kind}", text,
                             "a number of ms" if delay else "an integer code") from None


def parse_fault_assignments(text: str) -> dict:
    """``"delay_ms=200 garbage"`` → {"delay_ms": 200.0, "garbage": True}; a bare name
    switches a flag on; ``error=0``, ``drop=0`` switch off."""
    out = {}
    for item in text.split():
        kind, _, value = item.partition("=")
        kind = "delay_ms" if kind == "delay" else kind
        if kind not in Faults.KINDS:
            raise ParameterError("fault", kind, f"one of {', '.join(Faults.KINDS)}")
        out[kind] = _fault_value(kind, value if _ else None)
    Faults(**out)  # validates the values
    return out


class ScheduledFault(NamedTuple):
    """Fault ``kind`` set to ``value`` from ``start_s`` for ``duration_s`` (None: for
    good), the times counted from the first GCS connection."""

    kind: str
    value: object
    start_s: float
    duration_s: float | None


def parse_fault_spec(spec: str) -> ScheduledFault:
    """``KIND[=VALUE]@START[+DURATION]``, times in s after the first connection, e.g.
    ``drop@5+1``, ``delay_ms=200@3+2``, ``error=302@4``, ``stall@2+1``."""
    allowed = "KIND[=VALUE]@START_S[+DURATION_S], e.g. drop@5+1 or delay_ms=200@3+2"
    body, at, when = spec.partition("@")
    if not at:
        raise ParameterError("--fault", spec, allowed)
    start_text, plus, duration_text = when.partition("+")
    try:
        start = float(start_text)
        duration = float(duration_text) if plus else None
    except ValueError:
        raise ParameterError("--fault", spec, allowed) from None
    if not (math.isfinite(start) and start >= 0) or \
            (duration is not None and not (math.isfinite(duration) and duration > 0)):
        raise ParameterError("--fault", spec, allowed + " (START >= 0, DURATION > 0)")
    if not body or " " in body:
        raise ParameterError("--fault", spec, allowed)
    ((kind, value),) = parse_fault_assignments(body).items()
    return ScheduledFault(kind, value, start, duration)


# -- the device ------------------------------------------------------------------------
class GcsCommandError(Exception):
    """A command failed: the GCS error code to set (no reply is sent)."""

    def __init__(self, code: int) -> None:
        super().__init__(code)
        self.code = code


class EmulatedController:
    """The emulated device: one axis over a stage preset integrated in real time.

    ``substeps``: the stage's disturbance sub-steps per period (1: the cheapest, about
    7 µs per period for ``realistic``, so 10 kHz takes under a tenth of a core);
    ``limits`` (V): the voltage soft limits VMI?/VMA? (default: the preset's amplifier
    limits, else its DAC range); ``servo_on``: the servo state at power-up (closed
    loop is not emulated: with the servo on the voltage holds); ``clock``: monotonic s.
    """

    def __init__(self, stage: str = "realistic", *, rate_hz: float = 10_000.0,
                 substeps: int = 1, limits: tuple[float, float] | None = None,
                 servo_on: bool = True, clock: Callable[[], float] = time.monotonic) -> None:
        if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float)) or \
                not (math.isfinite(rate_hz) and 100 <= rate_hz <= 100_000):
            raise ParameterError("rate_hz", rate_hz, "a rate in 100..100000 Hz")
        config = load_stage(stage)
        self.stage_name = str(stage)
        self.rate_hz = float(rate_hz)
        self.period = 1.0 / self.rate_hz
        self._stage = config.build(period=self.period, substeps=substeps)
        drive = config.drive
        default = drive.amplifier_limits_v if drive.amplifier_limits_v else drive.dac_range_v
        try:
            low, high = (float(v) for v in (default if limits is None else limits))
            good = math.isfinite(low) and math.isfinite(high) and low < high
        except (TypeError, ValueError):
            good = False
        if not good:
            raise ParameterError("limits", limits, "(low, high) volts with low < high, finite")
        self.vmin, self.vmax = low, high
        self.travel = tuple(float(v) for v in config.sensor.range_um)
        self.servo = bool(servo_on)
        self.u_command = 0.0          # the last SVA value applied (V)
        self.error = 0                # the error register
        self.stalled_value: float | None = None
        self.stops: list[tuple[float, str]] = []   # (t, command) of STP / HLT / chr(24)
        self.skipped_s = 0.0          # time skipped because the emulator fell behind
        self.lock = threading.RLock()
        self._clock = clock
        self.t0 = clock()
        self._steps = 0

    # real time
    def start_clock(self) -> None:
        """Count time (and integrate the stage) from now on."""
        with self.lock:
            self.t0 = self._clock()
            self._steps = 0

    def now(self) -> float:
        """Seconds since the emulator started."""
        return self._clock() - self.t0

    def sync(self) -> None:
        """Advance the stage by the whole periods elapsed since the last call."""
        with self.lock:
            target = int(self.now() * self.rate_hz)
            n = target - self._steps
            limit = int(CATCH_UP_LIMIT_S * self.rate_hz)
            if n > limit:
                self.skipped_s += (n - limit) * self.period
                n = limit
            advance, u = self._stage.advance, self.u_command
            for _ in range(n):
                advance(u)
            self._steps = target

    @property
    def position(self) -> float:
        """The sensor's output now (µm), or the frozen value of a stalled sensor."""
        with self.lock:
            self.sync()
            return self.stalled_value if self.stalled_value is not None else self._stage.measure()

    @property
    def true_position(self) -> float:
        with self.lock:
            self.sync()
            return self._stage.x

    @property
    def voltage(self) -> float:
        """The amplifier's output now (V): VOL?."""
        with self.lock:
            self.sync()
            return self._stage.u_applied

    def set_stall(self, on: bool) -> None:
        with self.lock:
            if on and self.stalled_value is None:
                self.sync()
                self.stalled_value = self._stage.measure()
            elif not on:
                self.stalled_value = None

    # commands
    def set_voltage(self, axis: str, value: float) -> None:
        with self.lock:
            self.sync()
            if self.servo:
                raise GcsCommandError(ERR_OPEN_LOOP_SERVO_ON)
            if not self.vmin <= value <= self.vmax:
                raise GcsCommandError(ERR_VOLTAGE_OUT_OF_LIMITS)
            self.u_command = value   # held from the next period on

    def stop(self, command: str) -> None:
        with self.lock:
            self.sync()
            self.stops.append((self.now(), command))
            self.error = ERR_STOPPED

    def take_error(self) -> int:
        with self.lock:
            code, self.error = self.error, 0
            return code


# -- the protocol ----------------------------------------------------------------------
def _format(value) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return format(value, ".10g")
    return str(value)


def _lines(lines: list[str]) -> str:
    """A GCS reply: every line but the last ends in ' \\n'."""
    return " \n".join(lines) + "\n"


class GcsSession:
    """One connection's command interpreter: bytes in, replies out through ``send``.

    ``on_voltage(record)`` is called for every SVA value received; ``faults`` and
    ``take_injected_error`` are the server's (see :class:`GcsEmulator`).
    """

    IDN = "pea_stage,GCS2 emulator,{serial},{version}"

    def __init__(self, controller: EmulatedController, send: Callable[[bytes], None], *,
                 faults: Callable[[], Faults], on_voltage: Callable[[VoltageRecord], None],
                 take_injected_error: Callable[[], int | None], version: str,
                 serial: str = "0", sleep: Callable[[float], object] = time.sleep,
                 rng: random.Random | None = None) -> None:
        self.device = controller
        self._send = send
        self._faults = faults
        self._on_voltage = on_voltage
        self._take_injected = take_injected_error
        self._idn = self.IDN.format(serial=serial, version=version)
        self._sleep = sleep
        self._buffer = ""
        self._rng = rng or random.Random(0)
        self.commands = 0
        self._outbox: list[tuple[float, bytes]] = []  # delayed replies, in order
        self._outbox_ready = threading.Condition()
        self._courier: threading.Thread | None = None
        device = controller
        self._axis_queries = {
            "SVO?": lambda: device.servo,
            "SVA?": lambda: device.u_command,
            "POS?": lambda: device.position,
            "TMN?": lambda: device.travel[0],
            "TMX?": lambda: device.travel[1],
        }
        self._channel_queries = {
            "VOL?": lambda: device.voltage,
            "TSP?": lambda: device.position,
            "VMA?": lambda: device.vmax,
            "VMI?": lambda: device.vmin,
        }

    def feed(self, data: bytes) -> None:
        """Interpret every complete command in ``data`` (plus what was buffered)."""
        self._buffer += data.decode("cp1252", errors="replace")
        while self._buffer:
            first = self._buffer[0]
            if first not in "\n\r" and ord(first) < 32:  # a control character: a command
                self._buffer = self._buffer[1:]
                self._run(first)
                continue
            line, newline, rest = self._buffer.partition("\n")
            if not newline:
                if len(self._buffer) > 65536:  # no LF in 64 KiB: drop it
                    self._buffer = ""
                    with self.device.lock:
                        self.device.error = ERR_COMMAND_TOO_LONG
                return
            self._buffer = rest
            line = line.strip()
            if line:
                self._run(line)

    def _run(self, line: str) -> None:
        self.commands += 1
        try:
            reply = self._execute(line)
        except GcsCommandError as error:
            with self.device.lock:
                self.device.error = error.code
            return
        if reply is not None:
            self._reply(reply)

    def _reply(self, text: str) -> None:
        faults = self._faults()
        if faults.garbage:
            rng = self._rng
            size = max(4, len(text) - 1)
            # "~" first: never a number nor an item a client asked for
            text = "~" + "".join(rng.choice("#$%&*+-/<>?@^_~xyzQW0123456789.=")
                                 for _ in range(size - 1)) + "\n"
        data = text.encode("cp1252", errors="replace")
        with self._outbox_ready:
            if not faults.delay_ms and not self._outbox:
                self._send(data)
                return
            # late: the courier thread sends it when due (after those queued before it)
            self._outbox.append((time.monotonic() + faults.delay_ms / 1000.0, data))
            self._outbox_ready.notify()
            if self._courier is None:
                self._courier = threading.Thread(target=self._deliver, daemon=True,
                                                 name="gcs_emulator.delayed_replies")
                self._courier.start()

    def _deliver(self) -> None:
        """The courier: every delayed reply at its time, in order; ends with the link."""
        while True:
            with self._outbox_ready:
                while not self._outbox:
                    if not self._outbox_ready.wait(5.0):
                        self._courier = None
                        return
                due, data = self._outbox[0]
            wait = due - time.monotonic()
            if wait > 0 and self._sleep(wait):  # the sleep returns True: the server stops
                return
            with self._outbox_ready:
                self._outbox.pop(0)
                try:
                    self._send(data)
                except OSError:  # the client went away: drop what is left
                    self._outbox.clear()
                    self._courier = None
                    return

    # the commands
    def _execute(self, line: str) -> str | None:
        device = self.device
        if len(line) == 1 and ord(line) < 32:
            code = ord(line)
            if code == 24:
                device.stop("#24")
                return None
            if code == 5:
                return "0\n"
            if code == 7:
                return chr(177) + "\n"
            raise GcsCommandError(ERR_UNKNOWN_COMMAND)
        words = line.split()
        name, args = words[0].upper(), words[1:]
        if name == "ERR?":
            injected = self._take_injected()
            code = device.take_error()
            if injected is not None:
                return f"{injected}\n"
            sticky = self._faults().error
            return f"{sticky if sticky else code}\n"
        if name == "*IDN?":
            return self._idn + "\n"
        if name == "CSV?":
            return "2.0\n"
        if name == "HLP?":
            body = [f"{cmd} {text}" for cmd, text in HELP]
            return _lines(["The following commands are available:", *body, "end of help"])
        if name == "SAI?":
            if args and [a.upper() for a in args] != ["ALL"]:
                raise GcsCommandError(ERR_PARAM_SYNTAX)
            return f"{AXIS}\n"
        if name in ("SVO", "SVA"):
            if not args or len(args) % 2:
                raise GcsCommandError(ERR_PARAM_SYNTAX)
            pairs = list(zip(args[::2], args[1::2]))
            for axis, _ in pairs:
                if axis != AXIS:
                    raise GcsCommandError(ERR_INVALID_AXIS)
            for axis, text in pairs:
                if name == "SVO":
                    if text not in ("0", "1"):
                        raise GcsCommandError(ERR_PARAM_SYNTAX)
                    with device.lock:
                        device.sync()
                        device.servo = text == "1"
                else:
                    self._voltage(axis, text)
            return None
        if name == "STP":
            if args:
                raise GcsCommandError(ERR_PARAM_SYNTAX)
            device.stop("STP")
            return None
        if name == "HLT":
            if any(a != AXIS for a in args):
                raise GcsCommandError(ERR_INVALID_AXIS)
            device.stop("HLT")
            return None
        axis_queries, channel_queries = self._axis_queries, self._channel_queries
        if name in axis_queries:
            if any(a != AXIS for a in args):
                raise GcsCommandError(ERR_INVALID_AXIS)
            value = axis_queries[name]()
            return _lines([f"{AXIS}={_format(value)}" for _ in (args or [AXIS])])
        if name in channel_queries:
            for arg in args:
                try:
                    ok = int(arg) == CHANNEL
                except ValueError:
                    ok = False
                if not ok:
                    raise GcsCommandError(ERR_ILLEGAL_CHANNEL)
            value = channel_queries[name]()
            return _lines([f"{CHANNEL}={_format(value)}" for _ in (args or [CHANNEL])])
        raise GcsCommandError(ERR_UNKNOWN_COMMAND)

    def _voltage(self, axis: str, text: str) -> None:
        device = self.device
        try:
            value = float(text)
        except ValueError:
            raise GcsCommandError(ERR_PARAM_SYNTAX) from None
        accepted = False
        try:
            if not math.isfinite(value):
                raise GcsCommandError(ERR_PARAM_SYNTAX)
            device.set_voltage(axis, value)
            accepted = True
        finally:
            self._on_voltage(VoltageRecord(device.now(), axis, value, accepted))


# -- the server ------------------------------------------------------------------------
class _Server(socketserver.ThreadingTCPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, address, handler, owner: "GcsEmulator") -> None:
        self.owner = owner
        super().__init__(address, handler)


class _GcsHandler(socketserver.BaseRequestHandler):
    def handle(self) -> None:
        owner: GcsEmulator = self.server.owner
        sock: socket.socket = self.request
        if not owner._register(sock):
            return
        try:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            session = owner.session(sock.sendall)
            while not owner.closed:
                try:
                    data = sock.recv(4096)
                except OSError:
                    return
                if not data:
                    return
                try:
                    session.feed(data)
                except OSError:  # the peer went away while we replied
                    return
        finally:
            owner._unregister(sock)


class _AdminHandler(socketserver.StreamRequestHandler):
    def handle(self) -> None:
        owner: GcsEmulator = self.server.owner
        for raw in self.rfile:
            line = raw.decode("utf-8", errors="replace").strip()
            if not line:
                continue
            try:
                reply = owner.admin(line)
            except (ParameterError, ValueError) as error:
                reply = f"error {error}"
            self.wfile.write((reply + "\n").encode())
            self.wfile.flush()


class GcsEmulator:
    """The TCP server of an :class:`EmulatedController` (see the module's text).

    ``port`` 0 picks a free port (:attr:`address` tells which); ``admin_port`` None:
    no admin port, 0: a free one. ``csv_path``: also write every voltage received to
    this CSV file (t_s, axis, voltage_v, accepted). ``schedule``: faults to switch on
    and off at times counted from the first GCS connection. ``serial``: the serial
    number in ``*IDN?``. Use as a context manager or call :meth:`start` and
    :meth:`close`; :meth:`open_pty` serves the device on a pseudo-terminal too.
    """

    def __init__(self, stage: str = "realistic", *, host: str = "127.0.0.1",
                 port: int = DEFAULT_PORT, rate_hz: float = 10_000.0,
                 limits: tuple[float, float] | None = None, servo_on: bool = True,
                 faults: Faults | None = None, schedule: tuple[ScheduledFault, ...] = (),
                 csv_path=None, admin_port: int | None = None, serial: str = "0",
                 substeps: int = 1, log_capacity: int = 2_000_000) -> None:
        from .. import __version__

        self.controller = EmulatedController(stage, rate_hz=rate_hz, substeps=substeps,
                                             limits=limits, servo_on=servo_on)
        self.serial = str(serial)
        self._ptys: list[tuple[int, int]] = []
        self.host, self.port, self.admin_port = host, port, admin_port
        self.faults = faults or Faults()
        self.schedule = tuple(schedule)
        self.voltages: list[VoltageRecord] = []
        self.voltage_count = 0        # every SVA value received, applied or refused
        self.voltages_refused = 0
        self._log_capacity = int(log_capacity)
        self._csv_path = csv_path
        self._csv_file = None
        self._csv = None
        self._injected: list[int] = []
        self._lock = threading.Lock()
        self._connections: set[socket.socket] = set()
        self.connections_total = 0
        self.first_connection_t: float | None = None
        self._version = __version__
        self._server: _Server | None = None
        self._admin: _Server | None = None
        self._threads: list[threading.Thread] = []
        self._stop = threading.Event()
        self.closed = False

    # life cycle
    def start(self) -> "GcsEmulator":
        """Listen (and open the CSV file); OSError if a port or the file cannot be had."""
        try:
            self._server = _Server((self.host, self.port), _GcsHandler, self)
            if self.admin_port is not None:
                self._admin = _Server((self.host, self.admin_port), _AdminHandler, self)
            if self._csv_path is not None:
                self._csv_file = open(self._csv_path, "w", newline="")
                self._csv = csv.writer(self._csv_file)
                self._csv.writerow(["t_s", "axis", "voltage_v", "accepted"])
        except OSError:
            for server in (self._server, self._admin):
                if server is not None:
                    server.server_close()
            raise
        self.controller.start_clock()
        self.controller.set_stall(self.faults.stall)
        for name, target in [("gcs", self._server.serve_forever), ("tick", self._tick)] + \
                ([("admin", self._admin.serve_forever)] if self._admin else []) + \
                ([("schedule", self._run_schedule)] if self.schedule else []):
            kwargs = {"poll_interval": 0.05} if name in ("gcs", "admin") else {}
            thread = threading.Thread(target=target, kwargs=kwargs, daemon=True,
                                      name=f"gcs_emulator.{name}")
            thread.start()
            self._threads.append(thread)
        return self

    @property
    def address(self) -> tuple[str, int]:
        """(host, port) the GCS server listens on."""
        return self._server.server_address[:2]

    @property
    def admin_address(self) -> tuple[str, int] | None:
        return self._admin.server_address[:2] if self._admin else None

    def close(self) -> None:
        """Stop serving, close every connection and the CSV file; idempotent."""
        if self.closed:
            return
        self.closed = True
        self._stop.set()
        for server in (self._server, self._admin):
            if server is not None:
                server.shutdown()
                server.server_close()
        self._drop_all()
        for thread in self._threads:
            thread.join(timeout=2.0)
        for fds in self._ptys:
            for fd in fds:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._ptys.clear()
        with self._lock:
            if self._csv_file is not None:
                self._csv_file.close()
                self._csv_file = None

    def __enter__(self) -> "GcsEmulator":
        return self.start() if self._server is None else self

    def __exit__(self, *exc) -> None:
        self.close()

    # faults
    def set_faults(self, **changes) -> Faults:
        """Change the named faults (see :class:`Faults`); the others stay as they are."""
        unknown = sorted(set(changes) - set(Faults.KINDS))
        if unknown:
            raise ParameterError("fault", unknown[0], f"one of {', '.join(Faults.KINDS)}")
        with self._lock:
            self.faults = Faults(**{**asdict(self.faults), **changes})
        self.controller.set_stall(self.faults.stall)
        if self.faults.drop:
            self._drop_all()
        return self.faults

    def clear_faults(self) -> Faults:
        with self._lock:
            self._injected.clear()
        return self.set_faults(**asdict(Faults()))

    def inject_error(self, code: int) -> None:
        """The next ERR? (on any connection) answers ``code``, once."""
        if isinstance(code, bool) or not isinstance(code, int):
            raise ParameterError("code", code, "an integer GCS error code")
        with self._lock:
            self._injected.append(code)

    def _take_injected(self) -> int | None:
        with self._lock:
            return self._injected.pop(0) if self._injected else None

    # connections
    def session(self, send: Callable[[bytes], None]) -> GcsSession:
        """A command interpreter bound to this emulator's device, faults and log."""
        return GcsSession(self.controller, send, faults=lambda: self.faults,
                          on_voltage=self._log_voltage, take_injected_error=self._take_injected,
                          version=self._version, serial=self.serial, sleep=self._stop.wait)

    def open_pty(self) -> str:
        """Also serve the device on a pseudo-terminal, as on RS-232; returns the path to
        open (e.g. with the backend's ``serial_port``). Every fault but ``drop`` applies."""
        import pty  # POSIX only
        import tty

        master, slave = pty.openpty()
        tty.setraw(slave)
        self._ptys.append((master, slave))
        session = self.session(lambda data: os.write(master, data))

        def serve() -> None:
            while not self._stop.is_set():
                ready, _, _ = select.select([master], [], [], 0.05)
                if not ready:
                    continue
                try:
                    data = os.read(master, 4096)
                except OSError:
                    return
                if data:
                    session.feed(data)

        thread = threading.Thread(target=serve, daemon=True, name="gcs_emulator.pty")
        thread.start()
        self._threads.append(thread)
        return os.ttyname(slave)

    def _register(self, sock: socket.socket) -> bool:
        with self._lock:
            if self.faults.drop or self.closed:
                refuse = True
            else:
                refuse = False
                self._connections.add(sock)
                self.connections_total += 1
                if self.first_connection_t is None:
                    self.first_connection_t = self.controller.now()
        if refuse:
            _shutdown(sock)
        return not refuse

    def _unregister(self, sock: socket.socket) -> None:
        with self._lock:
            self._connections.discard(sock)

    def _drop_all(self) -> None:
        with self._lock:
            connections = list(self._connections)
        for sock in connections:
            _shutdown(sock)

    @property
    def connection_count(self) -> int:
        with self._lock:
            return len(self._connections)

    # voltage log
    def _log_voltage(self, record: VoltageRecord) -> None:
        with self._lock:
            self.voltage_count += 1
            self.voltages_refused += not record.accepted
            self.voltages.append(record)
            if len(self.voltages) > self._log_capacity:
                del self.voltages[: len(self.voltages) - self._log_capacity]
            if self._csv is not None:
                self._csv.writerow([f"{record.t:.6f}", record.axis, repr(record.value),
                                    int(record.accepted)])

    def voltage_log(self) -> list[VoltageRecord]:
        with self._lock:
            return list(self.voltages)

    # threads
    def _tick(self) -> None:
        while not self._stop.wait(TICK_S):
            self.controller.sync()
            with self._lock:
                if self._csv_file is not None:
                    self._csv_file.flush()

    def _run_schedule(self) -> None:
        events = []
        for item in self.schedule:
            events.append((item.start_s, item.kind, item.value))
            if item.duration_s is not None:
                events.append((item.start_s + item.duration_s, item.kind,
                               getattr(Faults(), item.kind)))
        events.sort(key=lambda e: e[0])
        while self.first_connection_t is None:
            if self._stop.wait(0.01):
                return
        for when, kind, value in events:
            delay = self.first_connection_t + when - self.controller.now()
            if delay > 0 and self._stop.wait(delay):
                return
            self.set_faults(**{kind: value})

    # admin
    def status(self) -> dict:
        device = self.controller
        with device.lock:
            return {
                "t_s": device.now(), "stage": device.stage_name, "rate_hz": device.rate_hz,
                "servo": device.servo, "u_command_v": device.u_command,
                "voltage_v": device.voltage, "position_um": device.position,
                "limits_v": [device.vmin, device.vmax], "error": device.error,
                "skipped_s": device.skipped_s, "stops": len(device.stops),
                "faults": self.faults.active(), "connections": self.connection_count,
                "connections_total": self.connections_total, "voltages": self.voltage_count,
                "voltages_refused": self.voltages_refused,
            }

    def admin(self, line: str) -> str:
        """One admin command: ``status``, ``fault KIND[=VALUE] ...``, ``clear``,
        ``error_once CODE``, ``voltages [START [COUNT]]`` (JSON [t, axis, value,
        accepted] rows by index in the in-memory log); the reply is one line."""
        words = line.split()
        name, args = words[0].lower(), words[1:]
        if name == "status":
            return "ok " + json.dumps(self.status())
        if name == "fault":
            faults = self.set_faults(**parse_fault_assignments(" ".join(args)))
            return "ok " + json.dumps(faults.active())
        if name == "clear":
            self.clear_faults()
            return "ok {}"
        if name == "error_once":
            if len(args) != 1:
                raise ParameterError("error_once", " ".join(args), "one integer code")
            self.inject_error(int(args[0]))
            return "ok"
        if name == "voltages":
            start = int(args[0]) if args else 0
            count = int(args[1]) if len(args) > 1 else None
            rows = self.voltage_log()[start:None if count is None else start + count]
            return "ok " + json.dumps([list(r) for r in rows])
        raise ParameterError("admin command", name,
                             "status, fault, clear, error_once or voltages")


def voltage_violations(records, *, low: float, high: float,
                       max_step: float | None = None) -> list[str]:
    """What a safe client never does, one line per record: a voltage refused by the
    device, outside [low, high], or more than ``max_step`` V from the previous one
    received (a slew limit per command). Empty: every voltage was safe."""
    problems = []
    previous = None
    for i, record in enumerate(records):
        if not record.accepted:
            problems.append(f"#{i} at {record.t:.6f} s: {record.value} V refused by the device")
        if not low <= record.value <= high:
            problems.append(f"#{i} at {record.t:.6f} s: {record.value} V outside "
                            f"[{low}, {high}] V")
        if max_step is not None and previous is not None and \
                abs(record.value - previous) > max_step:
            problems.append(f"#{i} at {record.t:.6f} s: {previous} -> {record.value} V, a step "
                            f"of {abs(record.value - previous):.6g} V > {max_step} V")
        previous = record.value
    return problems


def _shutdown(sock: socket.socket) -> None:
    try:
        sock.shutdown(socket.SHUT_RDWR)
    except OSError:
        pass


def admin_command(address: tuple[str, int], line: str, timeout: float = 5.0) -> str:
    """Send one admin command to a running emulator's admin port; its reply line
    (``ok ...`` or ``error ...``)."""
    with socket.create_connection(address, timeout=timeout) as sock:
        sock.sendall((line.strip() + "\n").encode())
        data = b""
        while not data.endswith(b"\n"):
            chunk = sock.recv(65536)
            if not chunk:
                break
            data += chunk
    return data.decode().strip()


__all__ = [
    "DEFAULT_PORT", "EmulatedController", "Faults", "GcsEmulator", "GcsSession",
    "ScheduledFault", "VoltageRecord", "admin_command", "parse_fault_assignments",
    "parse_fault_spec", "voltage_violations",
]
