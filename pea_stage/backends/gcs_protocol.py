"""The GCS 2 subset that pipython uses, as the emulator speaks it: one connection's
command interpreter (:class:`GcsSession`) over an :class:`~.gcs_device.EmulatedController`.

Wire format (GCS 2): commands are ASCII lines ending in LF; a single control
character (chr(24) stop, chr(5) moving?, chr(7) ready?) is a command by itself;
queries answer ``item=value``; every line of a multi-line reply but the last ends in
" \\n". A command that fails sets the error register and sends nothing; ``ERR?``
returns the register and clears it.

Commands: ``*IDN?``, ``CSV?``, ``ERR?``, ``HLP?``, ``SAI? [ALL]``, ``SVO axis 0|1``,
``SVO?``, ``SVA axis V`` (servo off only, error 79; within VMI..VMA, else error 302 and
the voltage is not applied), ``SVA?``, ``VOL?``, ``TSP?``, ``POS?``, ``VMA?``, ``VMI?``,
``TMN?``, ``TMX?``, ``STP``, ``HLT [axis]``, chr(24) (the three set error 10 and keep
the voltage), chr(5), chr(7); parameters: ``CCL level [password]``, ``CCL?``, ``SPA
{item param value}``, ``SPA? [{item param}]`` (volatile), ``SEP? [{item param}]``
(non-volatile), ``HPA?`` (their help, which pipython reads to convert the values);
replies ``item param=value``, the parameter in hexadecimal as ``0x06000500``. Queries take optional axes (SVO?, SVA?, POS?, TMN?,
TMX?) or channels (VOL?, TSP?, VMA?, VMI?). Units: µm, V, s.
"""

from __future__ import annotations

import math
import random
import threading
import time
from typing import TYPE_CHECKING, Callable, NamedTuple

from .gcs_device import (ANALOG_CONTROL_SOURCE, AXIS, CHANNEL, ERR_COMMAND_TOO_LONG,
                         ERR_ILLEGAL_CHANNEL, ERR_INVALID_AXIS, ERR_PARAM_SYNTAX,
                         ERR_UNKNOWN_COMMAND, ERR_UNKNOWN_PARAMETER, EmulatedController,
                         GcsCommandError)

if TYPE_CHECKING:
    from .gcs_faults import Faults

HELP = (
    ("*IDN?", "get device identification"),
    ("CCL", "<Level> [<PSWD>] set command level"),
    ("CCL?", "get command level"),
    ("CSV?", "get current syntax version"),
    ("ERR?", "get error number"),
    ("HLP?", "get list of available commands"),
    ("HLT", "[{<AxisID>}] halt motion smoothly"),
    ("HPA?", "get list of available parameters"),
    ("POS?", "[{<AxisID>}] get real position"),
    ("SAI?", "[ALL] get list of current axis identifiers"),
    ("SEP?", "[{<ItemID> <PamID>}] get non-volatile memory parameters"),
    ("SPA", "{<ItemID> <PamID> <PamValue>} set volatile memory parameters"),
    ("SPA?", "[{<ItemID> <PamID>}] get volatile memory parameters"),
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


# HPA?: <PamID>=<CmdLevel>TAB<MaxItem>TAB<DataType>TAB<FunctionGroup>TAB<Description>
PARAMETER_HELP = {ANALOG_CONTROL_SOURCE: "1\t1\tINT\tAnalog\tADC Channel for Target"}


class VoltageRecord(NamedTuple):
    """One SVA value received: time since the emulator started (s, monotonic), axis,
    value (V), and whether it was applied (False: refused, with the error set)."""

    t: float
    axis: str
    value: float
    accepted: bool



def _format(value) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return format(value, ".10g")
    return str(value)


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise GcsCommandError(ERR_PARAM_SYNTAX) from None


def _parameter_id(text: str) -> int:
    """A parameter ID, hexadecimal (0x...) or decimal (as pipython sends it)."""
    try:
        return int(text, 16) if text.lower().startswith("0x") else int(text)
    except ValueError:
        raise GcsCommandError(ERR_PARAM_SYNTAX) from None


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
        self._pending: list[bytes] | None = None   # replies of the arrival being read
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
        """Interpret every complete command in ``data`` (plus what was buffered); the
        replies to the commands of one arrival leave together, in one send, as a
        controller's network stack would coalesce them."""
        self._buffer += data.decode("cp1252", errors="replace")
        self._pending = []
        try:
            self._interpret()
        finally:
            pending, self._pending = self._pending, None
            if pending:
                self._send(b"".join(pending))

    def _interpret(self) -> None:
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
                if self._pending is not None:
                    self._pending.append(data)
                else:
                    self._send(data)
                return
            if self._pending:  # those before it go first
                self._send(b"".join(self._pending))
                self._pending.clear()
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
        if len(line) == 1 and ord(line) < 32:
            return self._control(ord(line))
        words = line.split()
        name, args = words[0].upper(), words[1:]
        if name == "ERR?":
            injected = self._take_injected()
            code = self.device.take_error()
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
            self._set(name, args)
            return None
        if name == "CCL":
            if len(args) not in (1, 2):
                raise GcsCommandError(ERR_PARAM_SYNTAX)
            self.device.set_command_level(_integer(args[0]), args[1] if len(args) > 1 else "")
            return None
        if name == "CCL?":
            return f"{self.device.command_level}\n"
        if name == "HPA?":
            body = [f"0x{p:08X}=\t{text}" for p, text in PARAMETER_HELP.items()]
            return _lines(["The following parameters are valid:", *body, "end of help"])
        if name == "SPA":
            if not args or len(args) % 3:
                raise GcsCommandError(ERR_PARAM_SYNTAX)
            triples = [(a, _parameter_id(p), _integer(v))
                       for a, p, v in zip(args[::3], args[1::3], args[2::3])]
            for item, parameter, value in triples:
                self.device.set_parameter(item, parameter, value)
            return None
        if name in ("SPA?", "SEP?"):
            return self._parameters(name, args)
        if name in ("STP", "HLT"):
            if name == "STP" and args:
                raise GcsCommandError(ERR_PARAM_SYNTAX)
            if any(a != AXIS for a in args):
                raise GcsCommandError(ERR_INVALID_AXIS)
            self.device.stop(name)
            return None
        return self._query(name, args)

    def _control(self, code: int) -> str | None:
        """A control character: chr(24) stop, chr(5) moving?, chr(7) ready?."""
        if code == 24:
            self.device.stop("#24")
            return None
        if code == 5:
            return "0\n"
        if code == 7:
            return chr(177) + "\n"
        raise GcsCommandError(ERR_UNKNOWN_COMMAND)

    def _set(self, name: str, args: list[str]) -> None:
        """SVO or SVA: axis-value pairs, every axis checked before any is set."""
        if not args or len(args) % 2:
            raise GcsCommandError(ERR_PARAM_SYNTAX)
        pairs = list(zip(args[::2], args[1::2]))
        for axis, _ in pairs:
            if axis != AXIS:
                raise GcsCommandError(ERR_INVALID_AXIS)
        device = self.device
        for axis, text in pairs:
            if name == "SVO":
                if text not in ("0", "1"):
                    raise GcsCommandError(ERR_PARAM_SYNTAX)
                with device.lock:
                    device.sync()
                    device.servo = text == "1"
            else:
                self._voltage(axis, text)

    def _query(self, name: str, args: list[str]) -> str:
        """A query of axes (SVO?, SVA?, POS?, TMN?, TMX?) or channels (VOL?, TSP?,
        VMA?, VMI?): one line per item asked (none: the one axis or channel)."""
        if name in self._axis_queries:
            if any(a != AXIS for a in args):
                raise GcsCommandError(ERR_INVALID_AXIS)
            value = self._axis_queries[name]()
            return _lines([f"{AXIS}={_format(value)}" for _ in (args or [AXIS])])
        if name in self._channel_queries:
            for arg in args:
                try:
                    ok = int(arg) == CHANNEL
                except ValueError:
                    ok = False
                if not ok:
                    raise GcsCommandError(ERR_ILLEGAL_CHANNEL)
            value = self._channel_queries[name]()
            return _lines([f"{CHANNEL}={_format(value)}" for _ in (args or [CHANNEL])])
        raise GcsCommandError(ERR_UNKNOWN_COMMAND)

    def _parameters(self, name: str, args: list[str]) -> str:
        """SPA? (volatile) or SEP? (non-volatile): ``item param=value`` per pair asked
        (none: every parameter)."""
        device = self.device
        if len(args) % 2:
            raise GcsCommandError(ERR_PARAM_SYNTAX)
        with device.lock:
            memory = device.parameters if name == "SPA?" else device.saved_parameters
            keys = [(a, _parameter_id(p)) for a, p in zip(args[::2], args[1::2])] or \
                list(memory)
            if any(item != AXIS for item, _ in keys):
                raise GcsCommandError(ERR_INVALID_AXIS)
            if any(key not in memory for key in keys):
                raise GcsCommandError(ERR_UNKNOWN_PARAMETER)
            return _lines([f"{item} 0x{p:08X}={memory[(item, p)]}" for item, p in keys])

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


__all__ = ["GcsSession", "VoltageRecord"]
