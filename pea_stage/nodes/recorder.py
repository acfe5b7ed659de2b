"""recorder node: records the experiment's topics into a rosbag2 bag (MCAP storage).

Subscribes (raw, no deserialization) to every topic in ``topics``: the package's own
topics with their known types at once, any other topic as soon as a publisher shows
its type. Each message is written with its receive time (wall clock, ns). At start it
stores the package version, the experiment description and, as they become
reachable, the parameters of every node in ``nodes`` (through the standard parameter
services). With ``stop_on_done`` it closes the bag and exits 0 once the
``experiment_done`` signal arrived and the other topics were quiet for ``linger`` s. The bag is flushed
every ``flush_period`` s (0.1 s by default), so a SIGKILL loses about that much of what
was received, and what was still in flight (see :mod:`pea_stage.recording.writer`;
scripts/bench_recorder_kill.py measures it).
"""

from __future__ import annotations

import importlib
import json
import time
from pathlib import Path

from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy

from ..core.errors import ParameterError
from ..recording.errors import BagError
from ..recording.writer import BagWriter
from ..revision import recorded_provenance
from .common import ParameterGuard, reliable_qos, run_node

WALL = Clock(clock_type=ClockType.STEADY_TIME)
KNOWN_TYPES = {
    "measured_state": "sensor_msgs/msg/JointState",
    "command": "sensor_msgs/msg/JointState",
    "controller_state": "sensor_msgs/msg/JointState",
    "reference": "trajectory_msgs/msg/JointTrajectory",
    "experiment_done": "std_msgs/msg/Header",
    "samples": "std_msgs/msg/Float64MultiArray",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/clock": "rosgraph_msgs/msg/Clock",
}
LATCHED = {"reference", "experiment_done"}
PARAMETER_CALL_TIMEOUT_S = 2.0  # wall s: a parameter call unanswered this long is made again


def message_class(msgtype: str):
    package, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def _parameter_value(value) -> object:
    kinds = {
        ParameterType.PARAMETER_BOOL: "bool_value", ParameterType.PARAMETER_INTEGER: "integer_value",
        ParameterType.PARAMETER_DOUBLE: "double_value", ParameterType.PARAMETER_STRING: "string_value",
        ParameterType.PARAMETER_BOOL_ARRAY: "bool_array_value",
        ParameterType.PARAMETER_INTEGER_ARRAY: "integer_array_value",
        ParameterType.PARAMETER_DOUBLE_ARRAY: "double_array_value",
        ParameterType.PARAMETER_STRING_ARRAY: "string_array_value",
    }
    attribute = kinds.get(value.type)
    if attribute is None:
        return None
    result = getattr(value, attribute)
    return list(result) if attribute.endswith("array_value") else result


class RecorderNode(Node):
    def __init__(self) -> None:
        super().__init__("recorder")
        self._guard = ParameterGuard(self, "recorder", lambda c: None)
        c = self._guard.config
        output = c["output"] or time.strftime("runs/bag_%Y%m%d_%H%M%S")
        try:
            self.writer = BagWriter(output, flush_period=c["flush_period"], custom_data=recorded_provenance(
                c["description"])).open()
        except BagError as error:
            raise ParameterError("output", output, f"a path where a new bag can be made ({error})")
        self.get_logger().info(f"recording to {Path(output).resolve()}")
        self.finished = False
        self.exit_code = 0
        self.failure: str | None = None  # why recording stopped (a write failed)
        self._done_at = None
        self._last_message_at = 0.0
        self._linger = c["linger"]
        self._stop_on_done = c["stop_on_done"]
        self._pending = {self._resolve(t): t for t in c["topics"]}
        self._connections = {}
        self._recording_subscriptions = []
        self._counts: dict[str, int] = {}
        self._parameter_nodes = {self._resolve(n): n for n in c["nodes"]}
        self._parameter_calls = {}
        self._parameter_clients = {}
        self._parameter_names: dict[str, list[str]] = {}
        self._subscribe_known()
        self.create_timer(0.2, self._discover, clock=WALL)
        self.create_timer(0.2, self._snapshot_parameters, clock=WALL)
        self.create_timer(0.1, self._check_done, clock=WALL)
        # flush also when no message arrives (the writer flushes on write otherwise)
        self.create_timer(c["flush_period"], self._flush, clock=WALL)

    def _resolve(self, name: str) -> str:
        return self.resolve_topic_name(name)

    # -- subscriptions --------------------------------------------------------
    def _subscribe_known(self) -> None:
        for resolved, given in list(self._pending.items()):
            msgtype = KNOWN_TYPES.get(given) or KNOWN_TYPES.get(resolved)
            if msgtype is not None:
                self._subscribe(resolved, msgtype, latched=given in LATCHED)

    def _discover(self) -> None:
        if not self._pending:
            return
        for name, types in self.get_topic_names_and_types():
            if name in self._pending and types:
                durable = any(info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                              for info in self.get_publishers_info_by_topic(name))
                self._subscribe(name, types[0], latched=durable)

    def _subscribe(self, topic: str, msgtype: str, *, latched: bool) -> None:
        try:
            cls = message_class(msgtype)
            connection = self.writer.add_connection(topic, msgtype)
        except (ImportError, AttributeError, ValueError, BagError) as error:
            self.get_logger().error(f"cannot record {topic} ({msgtype}): {error}")
            self._pending.pop(topic, None)
            return
        qos = reliable_qos(100 if latched else 10000, latched=latched)
        write = self.writer.write
        counts = self._counts
        counts[topic] = 0

        def on_message(cdr: bytes, connection=connection, topic=topic) -> None:
            if self.failure is not None:
                return
            try:
                write(connection, time.time_ns(), cdr)
            except OSError as error:
                self._stop_recording(error)
                return
            counts[topic] += 1
            if counts[topic] == 1:  # scripts/run_experiment.sh waits for these lines
                self.get_logger().info(f"receiving {topic}")
            if topic.endswith("/experiment_done"):
                self._done_at = self._done_at or time.monotonic()
            else:
                self._last_message_at = time.monotonic()

        self._recording_subscriptions.append(self.create_subscription(cls, topic, on_message, qos, raw=True))
        self._pending.pop(topic, None)
        self.get_logger().info(f"recording {topic} [{msgtype}]")

    def _flush(self) -> None:
        if self.failure is None:
            try:
                self.writer.flush()
            except OSError as error:
                self._stop_recording(error)

    def _stop_recording(self, error: OSError) -> None:
        """A write failed (a full disk, a lost file system): stop, keep the bag as it
        is on disk, exit 1 saying what was kept."""
        self.failure = f"{error.strerror or error} (errno {error.errno})"
        self.writer.abandon()
        self.get_logger().error(
            f"recording stopped: writing {self.writer.path} failed: {self.failure}; the "
            f"bag keeps what was flushed before (flush_period), read it with metrics or "
            f"rosbags; exiting 1")
        self.exit_code = 1
        self.finished = True

    # -- what ran -------------------------------------------------------------
    def _snapshot_parameters(self) -> None:
        """Read each node's parameters once its services are up (clients made once).

        A call unanswered after PARAMETER_CALL_TIMEOUT_S is made again: a service's
        response can be lost when the call goes out before the server has matched the
        client's response reader (the server logs "failed to send response"), and
        then its future never completes (seen on a loaded machine)."""
        now = time.monotonic()
        for node_name in list(self._parameter_nodes):
            call = self._parameter_calls.get(node_name)
            if call is not None and not call[1].done() and \
                    now - call[2] > PARAMETER_CALL_TIMEOUT_S:
                stage, future, _ = self._parameter_calls.pop(node_name)
                lister, getter = self._parameter_clients[node_name]
                (lister if stage == "list" else getter).remove_pending_request(future)
                call = None
            if call is None:
                lister, getter = self._parameter_clients.setdefault(node_name, (
                    self.create_client(ListParameters, f"{node_name}/list_parameters"),
                    self.create_client(GetParameters, f"{node_name}/get_parameters")))
                if lister.service_is_ready() and getter.service_is_ready():
                    self._parameter_calls[node_name] = ("list", lister.call_async(
                        ListParameters.Request()), now)
                continue
            stage, future, _ = call
            if not future.done():
                continue
            if stage == "list":
                names = list(future.result().result.names)
                self._parameter_names[node_name] = names
                getter = self._parameter_clients[node_name][1]
                self._parameter_calls[node_name] = ("get", getter.call_async(
                    GetParameters.Request(names=names)), now)
                continue
            names = self._parameter_names[node_name]
            values = {n: json.dumps(_parameter_value(v))
                      for n, v in zip(names, future.result().values)}
            if self.failure is None:
                try:
                    self.writer.add_metadata(f"parameters:{node_name}", values,
                                             custom_key=f"parameters:{node_name}")
                except OSError as error:
                    self._stop_recording(error)
            del self._parameter_nodes[node_name]
            self.get_logger().info(f"stored the parameters of {node_name}")

    def _check_done(self) -> None:
        """Finish after experiment_done once the other topics were quiet for linger s
        (a recorder that lags gets the end of the run before closing)."""
        if self._stop_on_done and self._done_at is not None:
            now = time.monotonic()
            quiet_since = max(self._done_at, self._last_message_at)
            self.finished = now - quiet_since >= self._linger

    def close(self) -> None:
        if self._parameter_nodes:
            self.get_logger().warning(
                f"no parameters stored for {sorted(self._parameter_nodes)} (not reachable)")
        if self.failure is not None:
            return  # said by _stop_recording; the bag stays as it is on disk
        try:
            self.writer.close()
        except OSError as error:
            self._stop_recording(error)
            return
        summary = ", ".join(f"{t}: {n}" for t, n in sorted(self._counts.items()))
        self.get_logger().info(f"bag closed: {self.writer.path} ({summary})")


def main(args=None) -> None:
    raise SystemExit(run_node(RecorderNode, args))


if __name__ == "__main__":
    main()
