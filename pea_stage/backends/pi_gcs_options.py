"""Options of the ``pi_gcs`` backend (:class:`PiGcsOptions`): how to reach the
controller and drive it, each checked when made (a ParameterError names the field).
The fields declared with :func:`~.field_options.option` are the plant's ``pi_gcs.*``
parameters (unit, description, range written there, once)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from ..core.errors import ParameterError
from .field_options import option

SENSOR_QUERIES = ("TSP?", "POS?")
IO_WAITS = ("select", "spin")
RECOVERY_VOLTAGES = ("safe", "hold")


def _check(name: str, value, allowed: str, ok) -> None:
    try:
        good = ok(value)
    except (TypeError, ValueError):
        good = False
    if not good:
        raise ParameterError(f"pi_gcs.{name}", value, allowed)


def _real(value) -> bool:
    return (not isinstance(value, bool) and isinstance(value, (int, float))
            and math.isfinite(value))


def _integer(value) -> bool:
    return not isinstance(value, bool) and isinstance(value, int)


@dataclass(frozen=True, kw_only=True)
class PiGcsOptions:
    """How to reach the controller and drive it (every field keyword-only).

    host, port: TCP (PI's default port 50000); serial_port (e.g. /dev/ttyUSB0) and
    baudrate select RS-232 instead. axis: the GCS axis for SVO/SVA/POS?; channel: the
    sensor and piezo channel for TSP?, VOL?, VMA?, VMI?. sensor_query: "TSP?" or
    "POS?". timeout_s: per query. safe_voltage_v: what activate, deactivate and
    shutdown apply. stall_timeout_s, stall_reads: a position unchanged for this long
    and this many reads is a stalled sensor (None: not checked, e.g. a noiseless
    simulation). Both are needed: a 16-bit sensor whose noise is below one LSB (the
    emulator's realistic stage: 1 nm RMS, 2.3 nm LSB) repeats a reading with a
    probability up to 0.75, so 100 equal reads happen by chance about once in 3e12.
    max_rate_hz: the loop rate reported in BackendInfo (measure it with
    scripts/bench_gcs.py). recovery_voltage: what on_error leaves on the controller
    after a fault stopped an active loop: "safe" sends the safe voltage as soon as the
    link allows (a jump from wherever the output was); "hold" sends nothing and leaves
    the ramp to the caller (the plant's loop: :meth:`PiGcsBackend.emergency_write`
    while the link is down, then :meth:`PiGcsBackend.activate_from_present` and a
    slew-limited ramp from the voltage VOL? reads). error_check_periods: in an active
    loop, ERR? rides with every N-th position query (in the same write: no round trip
    of its own), so a device error is reported within N periods of a loop that reads
    once a period; voltages are sent without waiting for any reply.
    """

    host: str = option("127.0.0.1", description="controller's TCP host")
    port: int = option(50000, "-", "controller's TCP port", 1, 65535)
    serial_port: str | None = option(None, description="RS-232 device instead of TCP "
                                     "(empty: TCP)", parameter_default="")
    baudrate: int = option(115200, "Bd", "RS-232 baud rate", 300, 4_000_000)
    axis: str = option("1", description="GCS axis for SVO/SVA/POS?")
    channel: int = option(1, "-", "sensor and piezo channel for TSP?/VOL?/VMA?/VMI?", 1, 1000)
    sensor_query: str = option("TSP?", description="position query", choices=SENSOR_QUERIES)
    timeout_s: float = option(0.25, "s", "time-out of every query", 0.0, 60.0, gt=True)
    connect_timeout_s: float = option(1.0, "s", "time-out of a connection attempt", 0.0,
                                      60.0, gt=True)
    reconnect_tries: int = option(4, "-", "reconnection attempts per on_error (the first "
                                  "at once)", 0, 100)
    reconnect_backoff_s: float = option(0.05, "s", "wait before the second attempt, "
                                        "doubling", 0.0, 60.0)
    reconnect_backoff_max_s: float = option(1.0, "s", "longest wait between attempts", 0.0,
                                            600.0)
    safe_voltage_v: float = 0.0
    stall_timeout_s: float | None = option(
        0.05, "s", "a position unchanged this long (and pi_gcs.stall_reads reads) is a "
        "stalled sensor (0: off)", 0.0, 60.0)
    stall_reads: int = option(100, "-", "see pi_gcs.stall_timeout_s", 2, 100_000)
    max_rate_hz: float = option(1000.0, "Hz", "the loop rate the link holds, reported as "
                                "the backend's limit (rate_hz above it is refused)", 0.0,
                                100000.0, gt=True)
    io_wait: str = "select"
    recovery_voltage: str = "safe"
    error_check_periods: int = option(
        1, "periods", "ERR? rides with every N-th position query (in the same write); a "
        "device error is reported within N periods", 1, 10_000)

    def __post_init__(self) -> None:
        _check("host", self.host, "a host name or IP address",
               lambda v: isinstance(v, str) and v.strip() and " " not in v)
        _check("port", self.port, "an integer TCP port in 1..65535",
               lambda v: _integer(v) and 1 <= v <= 65535)
        _check("serial_port", self.serial_port, "null (TCP) or a serial device name",
               lambda v: v is None or (isinstance(v, str) and v.strip()))
        _check("baudrate", self.baudrate, "an integer baud rate in 300..4000000",
               lambda v: _integer(v) and 300 <= v <= 4_000_000)
        _check("axis", self.axis, "a GCS axis identifier such as '1' or 'A' (no spaces)",
               lambda v: isinstance(v, str) and v and not any(c.isspace() for c in v))
        _check("channel", self.channel, "an integer channel >= 1",
               lambda v: _integer(v) and v >= 1)
        _check("sensor_query", self.sensor_query, f"one of {', '.join(SENSOR_QUERIES)}",
               lambda v: v in SENSOR_QUERIES)
        _check("timeout_s", self.timeout_s, "a time-out in (0, 60] s",
               lambda v: _real(v) and 0 < v <= 60)
        _check("connect_timeout_s", self.connect_timeout_s, "a time-out in (0, 60] s",
               lambda v: _real(v) and 0 < v <= 60)
        _check("reconnect_tries", self.reconnect_tries, "an integer number of tries in 0..100",
               lambda v: _integer(v) and 0 <= v <= 100)
        _check("reconnect_backoff_s", self.reconnect_backoff_s, "a delay in 0..60 s",
               lambda v: _real(v) and 0 <= v <= 60)
        _check("reconnect_backoff_max_s", self.reconnect_backoff_max_s,
               f"a delay in reconnect_backoff_s = {self.reconnect_backoff_s}..600 s",
               lambda v: _real(v) and self.reconnect_backoff_s <= v <= 600)
        _check("safe_voltage_v", self.safe_voltage_v, "a finite voltage", _real)
        _check("stall_timeout_s", self.stall_timeout_s, "null (off) or a time in (0, 60] s",
               lambda v: v is None or (_real(v) and 0 < v <= 60))
        _check("stall_reads", self.stall_reads, "an integer number of reads in 2..100000",
               lambda v: _integer(v) and 2 <= v <= 100_000)
        _check("max_rate_hz", self.max_rate_hz, "a rate in (0, 100000] Hz",
               lambda v: _real(v) and 0 < v <= 100_000)
        _check("io_wait", self.io_wait, f"one of {', '.join(IO_WAITS)}",
               lambda v: v in IO_WAITS)
        _check("recovery_voltage", self.recovery_voltage,
               f"one of {', '.join(RECOVERY_VOLTAGES)}", lambda v: v in RECOVERY_VOLTAGES)
        _check("error_check_periods", self.error_check_periods,
               "an integer number of periods in 1..10000",
               lambda v: _integer(v) and 1 <= v <= 10_000)

    @classmethod
    def from_mapping(cls, values: dict) -> "PiGcsOptions":
        """Options from a mapping (e.g. node parameters); an unknown key is an error."""
        known = [f.name for f in fields(cls)]
        for key in values:
            if key not in known:
                raise ParameterError("pi_gcs", key, f"one of {', '.join(known)}")
        return cls(**values)

    def reconnect_delays(self) -> tuple[float, ...]:
        """The wait before each reconnection attempt, s: 0, b, 2b, 4b, ... ≤ max."""
        return tuple(0.0 if i == 0 else min(self.reconnect_backoff_s * 2 ** (i - 1),
                                            self.reconnect_backoff_max_s)
                     for i in range(self.reconnect_tries))

    @property
    def where(self) -> str:
        return (f"serial {self.serial_port} at {self.baudrate} Bd" if self.serial_port
                else f"TCP {self.host}:{self.port}")


__all__ = ["IO_WAITS", "RECOVERY_VOLTAGES", "SENSOR_QUERIES", "PiGcsOptions"]
