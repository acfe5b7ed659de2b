"""plant node: the stage behind a topic interface (simulated backend for now).

Subscribes ``command`` (sensor_msgs/JointState, effort[0] = voltage in V), publishes
``measured_state`` (sensor_msgs/JointState, position m, velocity m/s) and, in
lockstep, ``/clock``. The voltage is clamped to [u_min, u_max] and held (ZOH).

timing = lockstep: the plant owns simulated time. It publishes /clock = t_k and the
state at t_k, and advances exactly one period when the command stamped t_k arrives;
so the clock moves one control period at a time and every sample is computed from
its own measurement. timing = realtime: a wall-clock timer at rate_hz integrates the
elapsed wall time with the latest command and publishes the state stamped now.
"""

from __future__ import annotations

import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from ..core.errors import ParameterError
from ..core.model import StageModel, TrigDisturbance
from .backend import SimulatedBackend
from .common import (SAMPLE_PUBLISHER_QOS, SAMPLE_QOS, ParameterGuard, finite, ns_stamp,
                     run_node, stamp_ns, to_m)

WALL = Clock(clock_type=ClockType.STEADY_TIME)
START_SETTLE_S = 0.5  # wall time between the subscribers showing up and the first sample


class PlantNode(Node):
    def __init__(self) -> None:
        super().__init__("plant")
        self.backend = None
        self._guard = ParameterGuard(self, "plant", self._configure)
        c = self._guard.config
        self.period_ns = int(round(1e9 / c["rate_hz"]))
        self.lockstep = c["timing"] == "lockstep"
        self.joint = c["joint_name"]
        self.state_pub = self.create_publisher(JointState, "measured_state",
                                               SAMPLE_PUBLISHER_QOS)
        self._state_msg = JointState(name=[self.joint])
        self.create_subscription(JointState, "command", self._on_command, SAMPLE_QOS)
        self.u = 0.0
        self.rejected = 0
        self._connected = False
        if self.lockstep:
            self.clock_pub = self.create_publisher(ClockMsg, "/clock", SAMPLE_QOS)
            self.t_ns = int(round(c["clock_start"] * 1e9))
            self._last_progress = time.monotonic()
            self._start_subscribers = c["start_subscribers"]
            self._started = False
            self._gate_since = None
            self.create_timer(min(c["resend_period"], 0.05), self._resend, clock=WALL)
            self._resend()
        else:
            self._last_wall = time.monotonic()
            self.create_timer(1.0 / c["rate_hz"], self._tick, clock=WALL)
        self.create_timer(0.1, self._watch_connection, clock=WALL)

    def _configure(self, c: dict) -> None:
        if not c["u_min"] < c["u_max"]:
            raise ParameterError("u_max", c["u_max"], f"> u_min = {c['u_min']}")
        model = StageModel(c["model.a1"], c["model.a0"], c["model.b0"])
        disturbance = TrigDisturbance(c["disturbance.cos_gain"], c["disturbance.sin_gain"])
        if self.backend is None:  # start-up
            self.backend = SimulatedBackend(
                model, period=1.0 / c["rate_hz"], substeps=c["substeps"],
                disturbance=disturbance, x0=c["initial_position_um"],
                v0=c["initial_velocity_um_s"])
        self.u_min, self.u_max = c["u_min"], c["u_max"]

    # -- commands -------------------------------------------------------------
    def _on_command(self, msg: JointState) -> None:
        if len(msg.effort) != 1 or not finite(msg.effort[0]):
            self.rejected += 1
            self.get_logger().warning("ignoring a malformed command (need one finite effort, V)",
                                      throttle_duration_sec=1.0)
            return
        u = min(max(float(msg.effort[0]), self.u_min), self.u_max)
        if not self.lockstep:
            self.u = u
            self.backend.apply(u)
            return
        if stamp_ns(msg.header.stamp) != self.t_ns:
            return  # a duplicate or stale command: lockstep waits for the one for t_k
        self.u = u
        self.backend.apply(u)
        self.backend.advance(self.backend.period)
        self.t_ns += self.period_ns
        self._last_progress = time.monotonic()
        self._publish_sample()

    # -- lockstep -------------------------------------------------------------
    def _publish_sample(self) -> None:
        # The state first: when the clock reaches the controller and its timer fires,
        # the measurement for that sample is usually there already.
        stamp = ns_stamp(self.t_ns)
        self._publish_state(stamp)
        self.clock_pub.publish(ClockMsg(clock=stamp))

    def _resend(self) -> None:
        if not self._started:  # the first sample waits for its subscribers (e.g. a recorder)
            now = time.monotonic()
            if self.state_pub.get_subscription_count() < self._start_subscribers:
                self._gate_since = None
                return
            if self._gate_since is None:
                self._gate_since = now
            if self._start_subscribers and now - self._gate_since < START_SETTLE_S:
                return  # let the other endpoints of those nodes match too
            self._started = True
            self._last_progress = now
            self._publish_sample()
            return
        if time.monotonic() - self._last_progress >= self._guard.config["resend_period"]:
            self._last_progress = time.monotonic()
            self._publish_sample()

    # -- real time ------------------------------------------------------------
    def _tick(self) -> None:
        now = time.monotonic()
        self.backend.advance(now - self._last_wall)
        self._last_wall = now
        self._publish_state(self.get_clock().now().to_msg())

    def _publish_state(self, stamp) -> None:
        x, v = self.backend.read()
        msg = self._state_msg
        msg.header.stamp = stamp
        msg.position = [to_m(x)]
        msg.velocity = [to_m(v)]
        self.state_pub.publish(msg)

    def _watch_connection(self) -> None:
        connected = self.state_pub.get_subscription_count() > 0 and \
            self.count_publishers(self.resolve_topic_name("command")) > 0
        if connected and not self._connected:
            self.get_logger().info("connected: controller subscribed to measured_state")
        self._connected = connected

    def close(self) -> None:
        x, _ = self.backend.read() if self.backend else (float("nan"), 0.0)
        self.get_logger().info(f"stopping at x = {x:.6g} µm, u = {self.u:.6g} V")


def main(args=None) -> None:
    raise SystemExit(run_node(PlantNode, args))


if __name__ == "__main__":
    main()
