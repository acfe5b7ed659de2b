"""The link of the ``pi_gcs`` backend: pipython's gateways (``PISocket`` over TCP,
``PISerial`` over RS-232) under ``GCSMessages`` and ``GCSCommands``, every failure of
a query mapped to a :class:`~.errors.BackendFault`.

pipython's classes are handed in (:func:`import_pipython` loads them; the backend
keeps them once loaded), so this module imports without pipython.

Waiting for a reply: pipython's gateways poll a non-blocking port in a tight loop,
which takes a whole core while it waits. ``io_wait="select"`` (the default) waits in
``select()`` instead (pipython's code path throughout, only the gateway's ``read``
overridden), and reports a connection closed by the controller at once instead of
at the time-out; ``io_wait="spin"`` keeps pipython's own loop. The gateway
subclasses also add a connect time-out, a ``flush`` that ends on a closed
connection (pipython's loops for ever there) and keep out of pipython's class-wide
connection-callback list (a GCSCommands whose handshake failed would stay in it and
break every later connection in the process).
"""

from __future__ import annotations

import select
import socket
import time
from dataclasses import dataclass

from .errors import BackendFault, BackendUnavailable
from .pi_gcs_options import PiGcsOptions

PIPYTHON_HINT = ("the pi_gcs backend needs PI's pipython package (pipython==2.11.0.6 on "
                 "Python 3.11; pyserial too for RS-232): pip install 'pipython==2.11.0.6'")


class ConnectionFault(BackendFault):
    """The link failed: lost connection, time-out, garbled reply; a reconnect may help."""


class DeviceFault(BackendFault):
    """The controller reported a GCS error code (``code``, with pipython's text)."""


def import_pipython() -> tuple:
    """pipython's (GCSCommands, GCSError, GCSMessages, PIGateway, PISocket, codepage);
    BackendUnavailable without it."""
    try:
        from pipython.pidevice.gcscommands import GCSCommands
        from pipython.pidevice.gcserror import GCSError
        from pipython.pidevice.gcsmessages import GCSMessages
        from pipython.pidevice.interfaces.pigateway import PI_CONTROLLER_CODEPAGE, PIGateway
        from pipython.pidevice.interfaces.pisocket import PISocket
    except ImportError as error:
        raise BackendUnavailable(f"{PIPYTHON_HINT} (import failed: {error})") from None
    return (GCSCommands, GCSError, GCSMessages, PIGateway, PISocket, PI_CONTROLLER_CODEPAGE)


def getdict_oneitem():
    """pipython's parser of an ``item=value`` reply (its qTSP and qPOS use it)."""
    from pipython.pidevice.common.gcscommands_helpers import getdict_oneitem
    return getdict_oneitem


def error_text(GCSError, code: int) -> str:
    """pipython's text for a GCS error code (its own table), 'unknown error' for a code
    it does not know."""
    text = GCSError.translate_error(int(code))  # "<text> <code>", or "<code>" if unknown
    suffix = f" {int(code)}"
    return text[: -len(suffix)] if text.endswith(suffix) else "unknown error"


# -- gateways ------------------------------------------------------------------------
class _NoCallbacks:
    """Keeps a gateway out of pipython's class-wide list of connection callbacks.

    pipython calls all of them when any gateway connects: a GCSCommands whose
    handshake failed stays in it and then breaks every later connection. This backend
    makes a new GCSCommands per connection and needs none of them."""

    @classmethod
    def register_connection_status_changed_callback(cls, callback):
        pass

    @classmethod
    def call_connection_status_changed_callback(cls, gateway):
        pass


class _WaitingSocket(_NoCallbacks):
    """Mixed into pipython's PISocket (:func:`socket_class`): a connect time-out and,
    for io_wait="select", a read that waits in select() and reports a closed
    connection at once. ``_gcs_error`` and ``_codepage`` are pipython's."""

    _gcs_error: type = Exception
    _codepage: str = "cp1252"

    def __init__(self, host, port, *, connect_timeout: float, wait: bool) -> None:
        self._connect_timeout = connect_timeout
        self._wait = wait
        self._slice = 0.01
        super().__init__(host=host, port=port, autoconnect=False)
        self.ConnectTCPIP(host, port)

    def settimeout(self, value):
        super().settimeout(value)
        self._slice = min(0.01, max(1e-4, value / 1000.0 / 10.0))

    def ConnectTCPIP(self, ipaddress, ipport=50000):  # pipython's name
        self._host, self._port = ipaddress, ipport
        self._socket = socket.create_connection((ipaddress, ipport),
                                                timeout=self._connect_timeout)
        self._socket.setblocking(False)
        self._socket.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._connected = True
        try:
            self.flush()
        except self._gcs_error:
            self.close()
            raise
        self.call_connection_status_changed_callback(self)

    def _lost(self, error: OSError | None):
        self._connected = False
        return self._gcs_error(-1, "connection closed by the controller" if error is None
                               else f"connection lost: {error}")

    def flush(self):
        # pipython's flush loops for ever on a connection the peer has closed
        while True:
            try:
                received = self._socket.recv(2048)
            except BlockingIOError:
                return
            except OSError as error:
                raise self._lost(error) from None
            if not received:
                raise self._lost(None)

    def read(self):
        if not self._wait:
            return super().read()
        ready, _, _ = select.select([self._socket], [], [], self._slice)
        if not ready:
            return ""
        try:
            received = self._socket.recv(2048)
        except BlockingIOError:
            return ""
        except OSError as error:
            raise self._lost(error) from None
        if not received:
            raise self._lost(None)
        return received.decode(encoding=self._codepage, errors="ignore")

    def close(self):
        self._connected = False
        if self._socket is not None:
            try:
                self._socket.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            self._socket.close()


_SOCKETS: dict = {}


def socket_class(PISocket, GCSError, codepage: str) -> type:
    """pipython's PISocket with :class:`_WaitingSocket` mixed in (one class per
    PISocket)."""
    if PISocket not in _SOCKETS:
        _SOCKETS[PISocket] = type("WaitingSocket", (_WaitingSocket, PISocket),
                                  {"_gcs_error": GCSError, "_codepage": codepage})
    return _SOCKETS[PISocket]


def serial_gateway(options: PiGcsOptions, codepage: str):
    """pipython's PISerial on ``options.serial_port``; for io_wait="select" its read
    waits for the first byte (up to the port's time-out, the query time-out) instead
    of polling."""
    try:
        from pipython.pidevice.interfaces.piserial import PISerial
    except ImportError as error:
        raise BackendUnavailable(f"RS-232 needs pyserial with pipython: {PIPYTHON_HINT} "
                                 f"(import failed: {error})") from None

    class WaitingSerial(_NoCallbacks, PISerial):
        def read(self):
            if options.io_wait != "select":
                return super().read()
            first = self._ser.read(1)
            if not first:
                return ""
            return (first + self._ser.read_all()).decode(encoding=codepage, errors="ignore")

    return WaitingSerial(port=options.serial_port, baudrate=options.baudrate)


# -- the link ------------------------------------------------------------------------
@dataclass
class Link:
    """One connection: the gateway, pipython's messages and commands on it, and the
    controller's ``*IDN?`` answer."""

    gateway: object
    messages: object
    commands: object = None
    idn: str = ""

    def close(self) -> None:
        try:
            self.gateway.close()
        except Exception:  # noqa: BLE001 - closing a broken link must not raise
            pass


def call(what: str, function, args: tuple, *, GCSError, where: str):
    """``function(*args)`` through pipython, every failure raised as a BackendFault:
    a GCS error code > 0 as DeviceFault (the link stays usable), anything else
    (time-out, lost connection, garbled reply) as ConnectionFault (the byte stream
    may be out of step)."""
    try:
        return function(*args)
    except GCSError as error:
        code = error.val if isinstance(error.val, int) else None
        if code is not None and code > 0:
            raise DeviceFault(f"pi_gcs: {what}: controller error {code}: "
                              f"{error_text(GCSError, code)}", code=code) from None
        fault = ConnectionFault(f"pi_gcs: {what}: {error.msg} ({where})", code=code)
    except OSError as error:
        fault = ConnectionFault(f"pi_gcs: {what}: connection lost: {error} ({where})",
                                code=-1)
    except (ValueError, TypeError, IndexError, AttributeError) as error:
        fault = ConnectionFault(f"pi_gcs: {what}: unexpected reply: "
                                f"{type(error).__name__}: {error} ({where})", code=-1004)
    raise fault


def exchange(link: Link, text: str, replies: int, GCSError) -> list[str]:
    """``text`` (commands separated by LF) sent in one write, then its ``replies``
    replies read, in order: one round trip for several queries.

    pipython's GCSMessages reads one reply per write (its read ends at the first line
    that ends a reply, and refuses a second one in the same chunk), so this reads from
    pipython's gateway itself, with the same rules: a reply ends at an LF not preceded
    by a space, and the time-out (GCSMessages.timeout) restarts with every chunk
    received. GCSError -7 on a time-out, -1004 if more arrives than was asked for (the
    byte stream is out of step)."""
    gateway, timeout_s = link.gateway, link.messages.timeout / 1000.0
    gateway.send(text if text.endswith("\n") else text + "\n")
    buffer, out = "", []
    deadline = time.monotonic() + timeout_s
    while len(out) < replies:
        received = gateway.read()
        if not received:
            if time.monotonic() > deadline:
                raise GCSError(-7, f"@ exchange {text.strip()!r}")
            continue
        deadline = time.monotonic() + timeout_s
        buffer += received
        end = _reply_end(buffer)
        while end >= 0:
            out.append(buffer[: end + 1])
            buffer = buffer[end + 1:]
            end = _reply_end(buffer)
    if buffer or len(out) > replies:
        raise GCSError(-1004, f"@ exchange {text.strip()!r}: more than {replies} "
                              f"replies: {''.join(out[replies:]) + buffer!r}")
    return out


def _reply_end(buffer: str) -> int:
    """Where the first whole GCS reply in ``buffer`` ends (its LF), -1 if none: an LF
    not preceded by a space (every line of a multi-line reply but the last ends ' LF')."""
    end = buffer.find("\n")
    while end > 0 and buffer[end - 1] == " ":
        end = buffer.find("\n", end + 1)
    return end


def error_code(reply: str, GCSError) -> int:
    """The code in an ``ERR?`` reply; GCSError -1004 if it is not an integer."""
    try:
        return int(reply)
    except ValueError:
        raise GCSError(-1004, f"invalid answer on ERR?: {reply!r}") from None


def connect(options: PiGcsOptions, pipython: tuple) -> Link:
    """A new connection, identified by *IDN?; ConnectionFault if it fails."""
    GCSCommands, GCSError, GCSMessages, _, PISocket, codepage = pipython
    o = options
    try:
        if o.serial_port:
            gateway = serial_gateway(o, codepage)
        else:
            Socket = socket_class(PISocket, GCSError, codepage)
            gateway = Socket(o.host, o.port, connect_timeout=o.connect_timeout_s,
                             wait=o.io_wait == "select")
    except BackendUnavailable:
        raise
    except Exception as error:  # refused, unreachable, no such serial device, ...
        raise ConnectionFault(f"pi_gcs: cannot connect to {o.where}: {error}") from None
    messages = GCSMessages(gateway)
    messages.timeout = max(1, int(round(o.timeout_s * 1000)))
    link = Link(gateway, messages)
    try:
        # GCSCommands asks CSV? (GCS 2 or GCS 3.0) when it is made; its connection
        # callback is not registered (see _NoCallbacks)
        commands = GCSCommands(messages)
        link.commands = commands
        messages.embederr = True   # a command and its ERR? in one packet
        link.idn = str(call("*IDN?", commands.qIDN, (), GCSError=GCSError,
                            where=o.where)).strip()
    except BackendFault:
        link.close()
        raise
    except Exception as error:  # noqa: BLE001 - any failure of the handshake
        link.close()
        raise ConnectionFault(f"pi_gcs: handshake with {o.where} failed: "
                              f"{type(error).__name__}: {error}") from None
    return link


__all__ = ["PIPYTHON_HINT", "ConnectionFault", "DeviceFault", "Link", "call", "connect",
           "error_code", "error_text", "exchange", "import_pipython", "serial_gateway",
           "socket_class"]
