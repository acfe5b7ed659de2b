"""trajectory node: publishes an experiment's reference ahead of time, then its end.

``reference`` (trajectory_msgs/JointTrajectory, transient-local): each message covers
chunk_duration; header.stamp is the ROS time of its first point and point i sits at
header.stamp + time_from_start, one point per control sample (sample_rate_hz), with
positions m, velocities m/s, accelerations m/s² (serialized by
:class:`~pea_stage.nodes.reference_cdr.ChunkCodec`: no Python object per point).
Messages are published at least
``preview`` s ahead of the node's clock, so the controller always holds the point of
the sample it computes. ``experiment_done`` (std_msgs/Header, transient-local,
frame_id = experiment name, stamp = the last sample's time) is published once the
clock has passed the last sample.

timing = lockstep: the node's clock is the plant's /clock (use_sim_time is switched on
unless set; set to false explicitly it is refused); timing = realtime: the wall clock.
The experiment's t = 0 is ROS time ``start_time`` (lockstep: equal to the plant's
clock_start). If that instant is already past when the controller connects (real
time), the experiment starts ``start_delay`` s after the connection. In real time
(with ``wait_for_measurement``, the default) the connection also needs the plant: the
node subscribes ``measured_state`` (best effort, depth 1: no flow control on the
plant) until its first message, and the start is ``start_delay`` s after the first
instant both the controller's subscription and a measurement were seen, so a plant
that comes up late does not miss the start of a step; it logs one line while it
waits. Lockstep is unchanged (the plant's /clock paces everything).
"""

from __future__ import annotations

from builtin_interfaces.msg import Duration
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ..core.reference import (SawtoothReference, StepReference, StepSeriesReference,
                              TriangleReference, published_complex, sine)
from ..progress import progress_line
from .common import (DONE_QOS, LATCHED_QOS, ParameterGuard, ns_stamp, run_node,
                     settle_sim_time, to_m)
from .reference_cdr import ChunkCodec

WALL = Clock(clock_type=ClockType.STEADY_TIME)
PROGRESS_PERIOD_S = 2.0  # wall s between two progress lines in the log
# real time: the plant's first measurement is all that is needed (the plant publishes
# reliable; a best-effort reader of depth 1 matches it and never holds it back)
FIRST_MEASUREMENT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                                   reliability=ReliabilityPolicy.BEST_EFFORT)


def seconds(t_ns: int) -> str:
    """ns as exact decimal seconds (a float loses the last digits of a wall-clock time)."""
    return f"{'-' if t_ns < 0 else ''}{abs(t_ns) // 1_000_000_000}.{abs(t_ns) % 1_000_000_000:09d}"


def build_reference(c: dict):
    """The core reference (µm) for ``c['experiment']``."""
    kind = c["experiment"]
    if kind == "step":
        return StepReference(c["step.amplitude_um"], c["step.t_step"], c["step.initial_um"],
                             c["step.duration"])
    if kind == "step_series":
        return StepSeriesReference(tuple(c["step_series.levels_um"]), c["step_series.dwell"])
    if kind == "complex":
        return published_complex(c["complex.duration"])
    if kind == "sine":
        return sine(c["sine.amplitude_um"], c["sine.frequency_hz"], c["sine.offset_um"],
                    c["sine.duration"])
    if kind == "sawtooth":
        return SawtoothReference(c["sawtooth.low_um"], c["sawtooth.high_um"],
                                 c["sawtooth.frequency_hz"], rise=c["sawtooth.rise"],
                                 duration=c["sawtooth.duration"])
    return TriangleReference(c["triangle.low_um"], c["triangle.high_um"],
                             c["triangle.frequency_hz"], c["triangle.duration"])


class TrajectoryNode(Node):
    def __init__(self) -> None:
        super().__init__("trajectory")
        self._guard = ParameterGuard(self, "trajectory", self._configure)
        c = self._guard.config
        # lockstep: pace the reference on the plant's /clock (use_sim_time on unless set)
        settle_sim_time(self, c["timing"], c["timing"] == "lockstep")
        self.period = 1.0 / c["sample_rate_hz"]
        self.period_ns = int(round(1e9 * self.period))
        self.count = int(round(self.reference.duration / self.period)) + 1  # samples 0..n
        self.chunk = max(1, int(round(c["chunk_duration"] / self.period)))
        self.preview_ns = int(c["preview"] * 1e9)
        self.next_index = 0
        self.start_ns = None
        self.done = False
        self.joint = c["joint_name"]
        codec = ChunkCodec(self.joint)  # chunks as CDR bytes: no message object per point
        self._codec = codec if codec.verified else None
        self.reference_pub = self.create_publisher(JointTrajectory, "reference", LATCHED_QOS)
        self.done_pub = self.create_publisher(Header, "experiment_done", DONE_QOS)
        # real time: the start also waits for the plant's first measurement
        self._measured = False
        self._waiting_logged = False
        self._measurement_sub = None
        if c["timing"] == "realtime" and c["wait_for_measurement"]:
            self._measurement_sub = self.create_subscription(
                JointState, "measured_state", self._on_measurement, FIRST_MEASUREMENT_QOS)
        self.create_timer(0.005, self._tick, clock=WALL)
        self.create_timer(PROGRESS_PERIOD_S, self._report_progress, clock=WALL)

    def _configure(self, c: dict) -> None:
        self.reference = build_reference(c)  # raises ParameterError

    def _on_measurement(self, msg: JointState) -> None:  # noqa: ARG002
        self._measured = True

    def _waiting_for_the_plant(self) -> bool:
        """Real time: True until the plant's first measured_state has arrived (one log
        line says so); then the subscription is dropped."""
        if self._measurement_sub is None:
            return False
        if not self._measured:
            if not self._waiting_logged:
                self._waiting_logged = True
                self.get_logger().info(
                    "controller subscribed; waiting for the plant's measured_state on "
                    f"{self._measurement_sub.topic_name} before the experiment starts")
            return True
        self.destroy_subscription(self._measurement_sub)
        self._measurement_sub = None
        return False

    def _tick(self) -> None:
        now = self.get_clock().now().nanoseconds
        if self.start_ns is None:
            if self.reference_pub.get_subscription_count() == 0:
                return
            if self._waiting_for_the_plant():
                return
            c = self._guard.config
            start = int(round(c["start_time"] * 1e9))
            self.start_ns = start if start >= now else now + int(c["start_delay"] * 1e9)
            self.get_logger().info(
                f"connected: {c['experiment']} of {self.reference.duration:g} s starts at "
                f"t = {seconds(self.start_ns)} s ({self.count} samples)")
        while (self.next_index < self.count and
               self.start_ns + self.next_index * self.period_ns <= now + self.preview_ns):
            self._publish_chunk()
        if self.next_index == 0:
            self._publish_chunk()  # always one chunk ahead, even before the clock runs
        end = self.start_ns + (self.count - 1) * self.period_ns
        if not self.done and now > end:
            self.done = True
            header = Header(stamp=ns_stamp(end), frame_id=self._guard.config["experiment"])
            self.done_pub.publish(header)
            self.get_logger().info(f"experiment done at t = {seconds(end)} s")

    def _report_progress(self) -> None:
        """Log where the experiment is (scripts/run_experiment.sh shows it)."""
        if self.start_ns is None or self.done:
            return
        elapsed_ns = self.get_clock().now().nanoseconds - self.start_ns
        done = min(self.count, max(0, elapsed_ns // self.period_ns + 1))
        end = (self.count - 1) * self.period
        self.get_logger().info(progress_line(
            done, self.count, min(end, max(0.0, elapsed_ns / 1e9)), self.reference.duration))

    def _publish_chunk(self) -> None:
        first = self.next_index
        last = min(first + self.chunk, self.count)
        stamp_ns = self.start_ns + first * self.period_ns
        sample, period = self.reference.sample, self.period
        points = []
        for k in range(first, last):
            ref = sample(k * period)  # the same instants as the offline loop
            points.append(((k - first) * self.period_ns, to_m(ref.position),
                           to_m(ref.velocity), to_m(ref.acceleration)))
        if self._codec is not None:
            self.reference_pub.publish(self._codec.encode(stamp_ns, points))
        else:
            msg = JointTrajectory(joint_names=[self.joint], points=[
                JointTrajectoryPoint(positions=[p], velocities=[v], accelerations=[a],
                                     time_from_start=Duration(sec=o // 1_000_000_000,
                                                              nanosec=o % 1_000_000_000))
                for o, p, v, a in points])
            msg.header.stamp = ns_stamp(stamp_ns)
            self.reference_pub.publish(msg)
        self.next_index = last


def main(args=None) -> None:
    raise SystemExit(run_node(TrajectoryNode, args))


if __name__ == "__main__":
    main()
