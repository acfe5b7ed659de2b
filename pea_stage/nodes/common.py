"""What the three nodes share: parameters from the table, QoS, conversions, main().

* :class:`ParameterGuard` declares a node's parameters from :mod:`pea_stage.params`,
  reads and checks them at start-up (a bad or unknown value raises
  :class:`ParameterError` naming it) and validates every live change: a refused
  change returns a reason and leaves the last good configuration in place.
* :func:`settle_sim_time` gives ``use_sim_time`` the value a node's timing mode
  needs unless the user set it, and refuses an explicit value that contradicts it.
* :func:`decode_joint_state` and :class:`JointStateBytes` read and write the
  per-sample sensor_msgs/JointState as CDR bytes (raw subscriptions, raw publishes):
  no message objects per sample.
* :func:`run_node` owns init / spin / shutdown: SIGINT and SIGTERM both end the
  spin loop and the process exits 0 (2 when the configuration is refused at start).
"""

from __future__ import annotations

import faulthandler
import math
import os
import signal
import struct
import sys
from typing import Callable

import rclpy
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rclpy.signals import SignalHandlerOptions

from ..core.errors import ParameterError
from ..params import DOUBLE_ARRAY, STRING_ARRAY, check, specs

UM_PER_M = 1e6

def reliable_qos(depth: int, *, latched: bool = False) -> QoSProfile:
    """Reliable, keep-last ``depth``; ``latched``: transient local (late joiners get it)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)


# Per-sample topics: reliable (lockstep must not lose a sample), a few deep.
SAMPLE_QOS = reliable_qos(10)
# Publishers of per-sample topics keep more: a reliable writer drops, for a reader
# that lags (a recorder a few ms behind, or stopped for a while), what falls out of its
# history; 10,000 samples is 1 s at 10 kHz, 10 s at 1 kHz (a 2 s SIGSTOP of the
# recorder lost 1 s at depth 1000; the depth costs nothing until a reader lags).
SAMPLE_PUBLISHER_QOS = reliable_qos(10_000)
# Reference chunks and the end-of-experiment signal: late joiners get them.
LATCHED_QOS = reliable_qos(20, latched=True)
DONE_QOS = reliable_qos(1, latched=True)

# Parameters every rclpy node declares itself.
BUILTIN_PARAMETERS = {"use_sim_time", "start_type_description_service"}


def settle_sim_time(node, timing: str, wanted: bool | None) -> bool:
    """Make the node's ``use_sim_time`` what ``timing`` needs and return it.

    ``wanted``: True (the node follows the plant's /clock), False (the wall clock) or
    None (either works). A value the user did not set is switched to ``wanted``; a
    value set explicitly (command line or parameter file) that contradicts it raises
    :class:`ParameterError` naming ``use_sim_time``.
    """
    value = node.get_parameter("use_sim_time").value
    if wanted is None or value == wanted:
        return value
    if "use_sim_time" in getattr(node, "_parameter_overrides", {}):
        raise ParameterError("use_sim_time", value,
                             f"{str(wanted).lower()} when timing = {timing}")
    node.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, wanted)])
    return wanted


def to_m(value_um: float) -> float:
    return value_um / UM_PER_M


def to_um(value_m: float) -> float:
    return value_m * UM_PER_M


def stamp_ns(stamp: Time) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def ns_stamp(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


POSITION_LIMIT_M = 1.0  # |position| of a plausible reference or measurement (a stage
# moves µm to mm; the safety layer's default position range, ±1e6 µm, is the same)


def plausible_reference(position: float, velocity: float, acceleration: float) -> bool:
    """A reference point a law can take: finite, |position| <= 1 m, and velocity and
    acceleration finite (m, m/s, m/s²); anything else is dropped like a NaN."""
    return abs(position) <= POSITION_LIMIT_M and math.isfinite(velocity) \
        and math.isfinite(acceleration)


_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")  # builtin_interfaces/Time, right after the CDR header
_DOUBLE = struct.Struct("<d")
_DOUBLES = [struct.Struct(f"<{n}d") for n in range(4)]
_CDR_LE = b"\x00\x01"  # the encapsulation header of little-endian CDR


def _joint_state_layout(data: bytes) -> tuple[int, ...]:
    """(offset, count) of position, velocity and effort in a serialized JointState
    (little-endian CDR: alignment counts from the end of the 4-byte header)."""
    if data[:2] != _CDR_LE:
        raise ValueError("not little-endian CDR")
    o = 12
    o += 4 + _U32.unpack_from(data, o)[0]  # header.frame_id
    o += -o & 3
    names = _U32.unpack_from(data, o)[0]
    o += 4
    for _ in range(names):
        o += 4 + _U32.unpack_from(data, o)[0]
        o += -o & 3
    layout = []
    for _ in range(3):  # position, velocity, effort
        o += -o & 3
        count = _U32.unpack_from(data, o)[0]
        o += 4
        if count:
            o += -(o - 4) & 7
        layout += (o, count)
        o += 8 * count
    if o > len(data):
        raise ValueError("truncated")
    return tuple(layout)


def decode_joint_state(data: bytes):
    """(stamp ns, position, velocity, effort) of a serialized sensor_msgs/JointState,
    the arrays as tuples; None if ``data`` is not one (a caller then deserializes)."""
    try:
        op, np_, ov, nv, oe, ne = _joint_state_layout(data)
        sec, nanosec = _STAMP.unpack_from(data, 4)
        if max(np_, nv, ne) < len(_DOUBLES):
            return (sec * 1_000_000_000 + nanosec, _DOUBLES[np_].unpack_from(data, op),
                    _DOUBLES[nv].unpack_from(data, ov), _DOUBLES[ne].unpack_from(data, oe))
        return (sec * 1_000_000_000 + nanosec, struct.unpack_from(f"<{np_}d", data, op),
                struct.unpack_from(f"<{nv}d", data, ov), struct.unpack_from(f"<{ne}d", data, oe))
    except (ValueError, struct.error):
        return None


class JointStateBytes:
    """A JointState of fixed shape serialized once (``template``); per sample the
    stamp and the first element of position, velocity and effort are written into
    the bytes in place, and :meth:`publish` sends them: what publishing the message
    with those values sends, without converting a message object."""

    def __init__(self, publisher, template) -> None:
        self._publisher = publisher
        data = serialize_message(template)  # (may end in unused bytes of its buffer)
        op, np_, ov, nv, oe, ne = _joint_state_layout(data)
        self._buf = bytearray(data[:oe + 8 * ne])  # the message's own size, as published
        self.position_at = op if np_ else None
        self.velocity_at = ov if nv else None
        self.effort_at = oe if ne else None

    def set(self, at: int | None, value: float) -> None:
        """One double at offset ``at`` (``position_at`` ...; None: no such element)."""
        if at is not None:
            _DOUBLE.pack_into(self._buf, at, value)

    def publish(self, t_ns: int) -> None:
        """Stamped ``t_ns``, published."""
        _STAMP.pack_into(self._buf, 4, *divmod(t_ns, 1_000_000_000))
        self._publisher.publish(bytes(self._buf))


class ParameterGuard:
    """Declares ``node_kind``'s parameters on ``node`` and guards changes.

    ``apply(config)`` receives the complete candidate configuration (a dict of
    checked values); it must raise :class:`ParameterError` if the combination is
    invalid and must not change the node until it has validated everything.
    """

    def __init__(self, node, node_kind: str, apply: Callable[[dict], None]) -> None:
        self._node = node
        self._specs = specs(node_kind)
        self._apply = apply
        for spec in self._specs.values():
            default = list(spec.default) if spec.type in (DOUBLE_ARRAY, STRING_ARRAY) else spec.default
            node.declare_parameter(spec.name, default, ParameterDescriptor(
                description=f"{spec.description} [{spec.unit}]",
                additional_constraints=spec.allowed(),
                read_only=spec.read_only,
                dynamic_typing=True,  # so that a YAML 1 for a double is accepted
            ))
        unknown = sorted(name for name in getattr(node, "_parameter_overrides", {})
                         if name not in self._specs and name not in BUILTIN_PARAMETERS)
        if unknown:
            raise ParameterError(unknown[0], node._parameter_overrides[unknown[0]].value,
                                 f"a parameter of {node_kind}: {sorted(self._specs)}")
        self.config = {name: check(spec, node.get_parameter(name).value)
                       for name, spec in self._specs.items()}
        apply(dict(self.config))
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, parameters) -> SetParametersResult:
        candidate = dict(self.config)
        try:
            for parameter in parameters:
                if parameter.name in BUILTIN_PARAMETERS:
                    continue
                spec = self._specs.get(parameter.name)
                if spec is None:
                    raise ParameterError(parameter.name, parameter.value, "a declared parameter")
                candidate[parameter.name] = check(spec, parameter.value)
            self._apply(dict(candidate))
        except ParameterError as error:
            self._node.get_logger().warning(f"parameter change refused: {error}")
            return SetParametersResult(successful=False, reason=str(error))
        self.config = candidate
        return SetParametersResult(successful=True)


def parse_cpu_list(text: str) -> list[int]:
    """CPU numbers from ``rt.cpu_affinity`` text: "" → [], "1" → [1], "0,2-3" → [0, 2, 3]."""
    cpus: list[int] = []
    for part in (p.strip() for p in str(text).split(",")):
        if not part:
            continue
        low, dash, high = part.partition("-")
        try:
            first, last = int(low), int(high) if dash else int(low)
        except ValueError:
            raise ParameterError("rt.cpu_affinity", text, "CPU numbers such as '1' or "
                                 "'0,2-3' (empty: off)") from None
        if first < 0 or last < first:
            raise ParameterError("rt.cpu_affinity", text, "CPU numbers >= 0, ranges low-high")
        cpus.extend(range(first, last + 1))
    return sorted(set(cpus))


def rt_request(c: dict) -> dict:
    """The keyword arguments of rt_options.apply_options from a node's rt.* parameters
    (params.RT_OPTIONS), checked (ParameterError: expected vs found)."""
    from .rt_options import check_options
    request = dict(sched_fifo_priority=c["rt.sched_fifo_priority"],
                   cpu_affinity=parse_cpu_list(c["rt.cpu_affinity"]),
                   lock_memory=c["rt.lock_memory"], gc_mode=c["rt.gc"])
    check_options(**request)
    return request


def apply_rt_options(node, c: dict) -> list:
    """Apply the rt.* options asked for to the calling thread (the one that spins the
    node's loop) and log each outcome, a refused one as a warning (never fatal)."""
    from .rt_options import apply_options
    outcomes = apply_options(**rt_request(c))
    for outcome in outcomes:
        if outcome.applied:
            node.get_logger().info(outcome.line())
        else:
            node.get_logger().warning(outcome.line())
    return outcomes


def _executor(default: str = "events"):
    """rclpy's EventsExecutor (≈ 2× the loop rate of the default one, measured here) or
    the SingleThreadedExecutor (``default="single"``, or PEA_STAGE_EXECUTOR=single for
    every node). Either way the spin loop returns every 10 ms, so the signal handlers
    run and the node exits cleanly."""
    if os.environ.get("PEA_STAGE_EXECUTOR", default) == "single":
        return SingleThreadedExecutor()
    from rclpy.experimental import EventsExecutor
    return EventsExecutor()


EXIT_BOUND_S = 20.0  # s from the node's close() to the end of the process (run_experiment.sh waits 30)


def run_node(factory: Callable[[], object], args=None, *, executor: str = "events",
             exit_bound_s: float | None = EXIT_BOUND_S) -> int:
    """Create the node, spin until SIGINT/SIGTERM, shutdown or ``node.finished``, clean
    up; return the code.

    Both signals get explicit handlers: a node started with ``&`` from a non-interactive
    script inherits an ignored SIGINT, and rclpy's own SIGTERM handling exits non-zero.
    Once the node is closed, both signals are ignored: a node that finished by itself
    (a replay at the end of its bag, a recorder after experiment_done) may still be
    exiting, slowly on a loaded machine, when a script's SIGTERM arrives, and must not
    die of it with 143 (seen in fresh-clone runs). SIG_IGN, not a Python handler,
    because the interpreter resets Python handlers to the default action when it
    finalizes, which is where the exit spends its time (DDS teardown).

    Teardown runs in a fixed order: the executor lets go of the node's timers and
    subscriptions (``shutdown``), the node closes its own work (``close``: a recorder's
    bag, a plant's safe voltage), then the node and the context are destroyed. Left to
    the garbage collector, the executor (which the node references back) was destroyed
    during the interpreter's finalization, after the entities it still held. From the
    end of ``close`` on, a watchdog that needs no Python (``faulthandler``) bounds the
    rest of the exit to ``exit_bound_s``: a teardown that hangs prints every thread's
    stack to stderr (the node's log) and exits 1, before a script's SIGKILL would
    leave nothing to read. It stays armed when this returns, for the interpreter's
    finalization: call it as ``raise SystemExit(run_node(...))`` (``None``: no bound).
    """
    stopping = []

    def request_stop(signum, frame):  # noqa: ARG001
        stopping.append(signum)

    from .discovery import prompt_announcements
    prompt_announcements()  # before init; opt-in (discovery.OPT_IN_VAR): Fast DDS deadlock
    rclpy.init(args=sys.argv if args is None else args,
               signal_handler_options=SignalHandlerOptions.NO)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, request_stop)
    node = spinner = None
    code = 0
    try:
        node = factory()
        start_realtime = getattr(node, "start_realtime", None)
        if callable(start_realtime):  # the rt hook: options applied in the spinning thread
            start_realtime()
        node.get_logger().info("started")
        spinner = _executor(executor)
        spinner.add_node(node)
        while not stopping and rclpy.ok() and not getattr(node, "finished", False):
            spinner.spin_once(timeout_sec=0.01)
    except ParameterError as error:
        print(f"[pea_stage] refusing to start: parameter {error}", file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if spinner is not None:
            spinner.shutdown()
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            code = code or getattr(node, "exit_code", 0)  # e.g. a recorder whose disk filled
        if exit_bound_s is not None:
            sys.stdout.flush()
            faulthandler.dump_traceback_later(exit_bound_s, exit=True, file=sys.__stderr__)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for sig in (signal.SIGINT, signal.SIGTERM):  # stopping already: see above
            signal.signal(sig, signal.SIG_IGN)
    return code
