"""An emulated PI digital piezo controller speaking the GCS 2 subset that pipython uses.

:class:`GcsEmulator` serves one :class:`~.gcs_device.EmulatedController` (the device
model) over TCP through :class:`~.gcs_protocol.GcsSession` (the protocol), one thread
per connection; every connection talks to the same device, which keeps its state
across connections. Faults (:class:`~.gcs_faults.Faults`) are injected from Python,
from a schedule and at run time from an optional admin port; every voltage received
is logged.
"""

from __future__ import annotations

import csv
import json
import os
import select
import socket
import socketserver
import threading
from dataclasses import asdict
from typing import Callable

from ..core.errors import ParameterError
from .gcs_device import EmulatedController
from .gcs_faults import Faults, ScheduledFault, parse_fault_assignments
from .gcs_protocol import GcsSession, VoltageRecord

DEFAULT_PORT = 50000
LOOPBACK = "127.0.0.1"    # where the emulator listens unless told otherwise
TICK_S = 0.01             # the integration thread's period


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
        owner._prioritize()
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

    ``bind``: the address to listen on, the GCS and the admin port; loopback only
    (127.0.0.1) unless told otherwise (``host`` is the same argument, by its older
    name). ``port`` 0 picks a free port (:attr:`address` tells which); ``admin_port`` None:
    no admin port, 0: a free one. ``csv_path``: also write every voltage received to
    this CSV file (t_s, axis, voltage_v, accepted). ``schedule``: faults to switch on
    and off at times counted from the first GCS connection. ``serial``: the serial
    number in ``*IDN?``. ``sched_fifo_priority`` (1..99, 0: off): every connection's
    thread and the integration thread run SCHED_FIFO at this priority (Linux; needs CAP_SYS_NICE), so the
    emulator answers like a controller with a processor of its own instead of
    waiting for a busy machine's scheduler; the outcome is in :meth:`status`
    (``sched_fifo``). ``cpu_affinity``: those threads on these CPUs only (empty: any),
    e.g. away from the CPU a real-time client is pinned to. Use as a context manager or call :meth:`start` and
    :meth:`close`; :meth:`open_pty` serves the device on a pseudo-terminal too.
    """

    def __init__(self, stage: str = "realistic", *, bind: str | None = None,
                 host: str | None = None,
                 port: int = DEFAULT_PORT, rate_hz: float = 10_000.0,
                 limits: tuple[float, float] | None = None, servo_on: bool = True,
                 faults: Faults | None = None, schedule: tuple[ScheduledFault, ...] = (),
                 csv_path=None, admin_port: int | None = None, serial: str = "0",
                 substeps: int = 1, log_capacity: int = 2_000_000,
                 sched_fifo_priority: int = 0, cpu_affinity: tuple[int, ...] = ()) -> None:
        from .. import __version__

        self.controller = EmulatedController(stage, rate_hz=rate_hz, substeps=substeps,
                                             limits=limits, servo_on=servo_on)
        self.serial = str(serial)
        self._ptys: list[tuple[int, int]] = []
        if bind is not None and host is not None and bind != host:
            raise ParameterError("bind", bind, f"the same address as host = {host!r}")
        self.bind = bind or host or LOOPBACK
        self.host, self.port, self.admin_port = self.bind, port, admin_port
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
        if isinstance(sched_fifo_priority, bool) or not isinstance(sched_fifo_priority, int) \
                or not 0 <= sched_fifo_priority <= 99:
            raise ParameterError("sched_fifo_priority", sched_fifo_priority,
                                 "an integer priority in 1..99 (0: off)")
        self.sched_fifo_priority = sched_fifo_priority
        self.cpu_affinity = tuple(cpu_affinity)
        self.sched_fifo = "off" if not sched_fifo_priority else "not yet (no connection)"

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

    def _prioritize(self, report: bool = True) -> None:
        """The calling thread (a connection's; the integration's) under SCHED_FIFO, if
        asked for; ``report``: the outcome in :attr:`sched_fifo`."""
        priority, cpus = self.sched_fifo_priority, self.cpu_affinity
        if not priority and not cpus:
            return
        try:
            if cpus:
                os.sched_setaffinity(0, set(cpus))
            if priority:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except (AttributeError, OSError) as error:
            outcome = f"refused: {error}"
        else:
            outcome = (f"applied: priority {priority}" if priority else "off") + \
                (f", CPU {','.join(map(str, cpus))}" if cpus else "")
        if report:
            self.sched_fifo = outcome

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
        # under SCHED_FIFO too when asked: a connection thread that waited for the GIL
        # held by this one, preempted by the machine's load, would answer late
        self._prioritize(report=False)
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
                "analog_control": device.analog_control,
                "command_level": device.command_level, "sched_fifo": self.sched_fifo,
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


__all__ = ["DEFAULT_PORT", "LOOPBACK", "GcsEmulator", "admin_command", "voltage_violations"]
