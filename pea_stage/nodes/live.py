"""live node: the running stage in Foxglove, through foxglove-sdk's WebSocket server.

    live [--host 127.0.0.1] [--port 8765] [--node /stage] [--decimation N] [--ros-args ...]

Subscribes the fast loop's ``samples`` (reliable, deep: every sample reaches the
decimation), or the lockstep graph's ``measured_state`` and ``controller_state``
(paired by stamp), and ``/diagnostics``, reads the stage node's parameters through its
parameter services, and serves them on ws://HOST:PORT (docs/ros_interface.md, *Live
view*: the channels; docs/foxglove/pea_stage_layout.json: a layout). It binds to
127.0.0.1 unless --host says otherwise; --port 0 takes a free port (the log line
``serving on ws://…`` names it). Without foxglove-sdk it exits 2 naming the extra
to install (``pip install .[live]``). Ctrl-C or SIGTERM stop it (exit 0).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.node import Node
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ..live.lockstep import LockstepPairer
from ..live.server import (DEFAULT_HOST, DEFAULT_PORT, SAMPLE_COLUMNS, LiveServer,
                           MissingFoxglove, require_foxglove)
from .common import reliable_qos, run_node
from .recorder import _parameter_value

PARAMETER_REFRESH_S = 2.0  # wall s between two reads of the stage's parameters
PARAMETER_CALL_TIMEOUT_S = 2.0  # an unanswered read is made again after this long


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def diagnostics_dict(msg: DiagnosticArray) -> dict:
    """A DiagnosticArray as the live /diagnostics mirror carries it."""
    return {"header": {"stamp": {"sec": msg.header.stamp.sec, "nsec": msg.header.stamp.nanosec},
                       "frame_id": msg.header.frame_id},
            "status": [{"level": int.from_bytes(s.level, "little") if isinstance(s.level, bytes)
                        else int(s.level), "name": s.name, "message": s.message,
                        "hardware_id": s.hardware_id,
                        "values": [{"key": kv.key, "value": kv.value} for kv in s.values]}
                       for s in msg.status]}


def sample_columns(msg: Float64MultiArray) -> dict[str, np.ndarray] | None:
    """Field → column of one samples message (None: a layout without our fields)."""
    dims = msg.layout.dim
    if len(dims) != 2 or dims[0].size * dims[1].size != len(msg.data):
        return None
    fields = dims[1].label.split(",")
    if not set(SAMPLE_COLUMNS) <= set(fields):
        return None
    data = np.asarray(msg.data, dtype=float).reshape(dims[0].size, dims[1].size)
    return {name: data[:, fields.index(name)] for name in SAMPLE_COLUMNS}


class LiveNode(Node):
    def __init__(self, options: argparse.Namespace) -> None:
        super().__init__("live")
        self.server = LiveServer(host=options.host, port=options.port,
                                 decimation=options.decimation, joint=options.joint)
        self.target = options.node
        self._lister = self.create_client(ListParameters, f"{self.target}/list_parameters")
        self._getter = self.create_client(GetParameters, f"{self.target}/get_parameters")
        self._call = None  # (stage, future, names, since)
        self._next_read = 0.0
        self.create_subscription(Float64MultiArray, "samples", self._on_samples,
                                 reliable_qos(1000))
        self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics,
                                 reliable_qos(10))
        # the lockstep graph: measured_state and controller_state, paired by stamp
        self._pairer = LockstepPairer()
        # (deep: a lockstep loop does not wait for this node, 10 kHz for 1 s may queue)
        self.create_subscription(JointState, "measured_state", self._on_state,
                                 reliable_qos(10_000))
        self.create_subscription(JointState, "controller_state", self._on_law,
                                 reliable_qos(10_000))
        self.create_timer(0.02, self._flush_lockstep)
        self.create_timer(0.2, self._read_parameters)
        self.get_logger().info(f"serving on {self.server.url()} (foxglove-sdk; the stage "
                               f"{self.target}'s samples, /diagnostics, parameters)")

    def _on_samples(self, msg: Float64MultiArray) -> None:
        columns = sample_columns(msg)
        if columns is None:
            self.get_logger().warning("a samples message without the fast loop's fields: "
                                      "ignored", throttle_duration_sec=5.0)
            return
        self.server.publish_samples(columns)

    def _on_state(self, msg: JointState) -> None:
        if len(msg.position) == 1:
            self._pairer.state(_ns(msg.header.stamp), msg.position[0],
                               msg.effort[0] if len(msg.effort) else float("nan"))

    def _on_law(self, msg: JointState) -> None:
        if len(msg.position) == 1 and len(msg.velocity) == 1 and len(msg.effort) == 1:
            self._pairer.law(_ns(msg.header.stamp), msg.position[0], msg.velocity[0],
                             msg.effort[0])

    def _flush_lockstep(self) -> None:
        if not self.server.decimation and self._pairer.pending < 2:
            return  # the first batch sets the decimation from the samples' period
        columns = self._pairer.drain()
        if columns is not None:
            self.server.publish_samples(columns, epoch_ns=self._pairer.first_ns)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        self.server.publish_diagnostics(diagnostics_dict(msg), ns=_ns(msg.header.stamp) or None)

    def _read_parameters(self) -> None:
        """List, then get, the target's parameters every PARAMETER_REFRESH_S."""
        now = time.monotonic()
        if self._call is not None:
            stage, future, names, since = self._call
            if not future.done():
                if now - since > PARAMETER_CALL_TIMEOUT_S:
                    (self._lister if stage == "list" else self._getter).remove_pending_request(
                        future)
                    self._call = None
                return
            self._call = None
            if stage == "list":
                names = list(future.result().result.names)
                self._call = ("get", self._getter.call_async(GetParameters.Request(names=names)),
                              names, now)
                return
            values = {n: _parameter_value(v) for n, v in zip(names, future.result().values)}
            self.server.set_parameters(self.target, values)
            self._next_read = now + PARAMETER_REFRESH_S
            return
        if now >= self._next_read and self._lister.service_is_ready() \
                and self._getter.service_is_ready():
            self._call = ("list", self._lister.call_async(ListParameters.Request()), None, now)

    def close(self) -> None:
        self.get_logger().info(
            f"stopping: {self.server.published} live samples sent; lockstep: "
            f"{self._pairer.paired} samples paired, {self._pairer.unpaired} messages unpaired")
        self.server.close()


def parse_options(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="live", description=__doc__.split("\n\n")[0])
    parser.add_argument("--host", default=DEFAULT_HOST,
                        help="address to bind (default 127.0.0.1: this machine only)")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT, help="0: a free port")
    parser.add_argument("--node", default="/stage", help="the node whose parameters to show")
    parser.add_argument("--joint", default="stage_x", help="joint name of the mirrors")
    parser.add_argument("--decimation", type=int, default=0,
                        help="keep every N-th sample (0: the loop's rate / 1 kHz)")
    options = parser.parse_args(argv)
    if options.decimation < 0 or not 0 <= options.port <= 65535:
        parser.error("--decimation must be >= 0 and --port in 0..65535")
    return options


def main(args=None) -> None:
    argv = sys.argv if args is None else args
    options = parse_options(remove_ros_args(argv)[1:])
    try:
        require_foxglove()
    except MissingFoxglove as error:
        print(f"live: {error}", file=sys.stderr)
        raise SystemExit(2)
    raise SystemExit(run_node(lambda: LiveNode(options), argv))


if __name__ == "__main__":
    main()
