"""stage node: the simulated stage and its position-only law in one process, in the
fast loop (:class:`~pea_stage.backends.fastloop.FastLoop`), with ROS around it.

The loop (read → safety → law → write at rate_hz) runs in one compiled call in its
own thread, without the GIL, paced on absolute CLOCK_MONOTONIC deadlines; this
node only wires it: parameters in, records out. It is the in-process counterpart
of the plant + controller pair, as ros2_control's controller manager hosts the
hardware and the controller in one loop (docs/ros_interface.md); the split nodes
stay for lockstep, slow loops and several hosts.

Publishes, every 10 ms (wall), what the loop recorded since:
``samples`` (std_msgs/Float64MultiArray, reliable): samples_per_message records
per message, every sample exactly once, layout dim[0] = ("samples", n, n·F),
dim[1] = (FIELDS, F, F) with the fields k, t_s, y_m, x_m, xd_m, u_v, s, lateness_s,
latency_s, law_s, fault, xd_dot_m_s (SI; t_s from the first deadline; x_m the simulated true
position; s in the law's unit × 1e-6); ``measured_state`` (sensor_msgs/JointState:
position y, effort u; every state_decimation-th sample, for live viewers);
``/diagnostics`` (rate, lateness p50/p99/max, late samples, latency, the law's
execution time, faults); ``experiment_done`` (std_msgs/Header, latched) at the end,
after which the node exits 0.

Live parameter changes: the gains of the running law (robust.*, pid_ff.*, irc_pi.*,
sign_smc.*) are validated by building the new law, then applied whole at a sample
boundary (double buffer); everything else is read-only. ``~/estop``
(std_srvs/Trigger) ramps the output to safe_voltage at the slew limit.
"""

from __future__ import annotations

import array
import math
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header, MultiArrayDimension
from std_srvs.srv import Trigger

from ..backends.fastloop import (F_FAULT, F_LATE, F_LATENCY, F_LAW, F_S, F_T, F_U, F_X,
                                 F_XD, F_XD_DOT, F_Y, FIELDS, FastLoop, SafetyLimits)
from ..core.errors import ParameterError
from ..core.model import StageModel
from ..stages import StageError, load_stage
from .common import (DONE_QOS, ParameterGuard, apply_rt_options, ns_stamp, reliable_qos,
                     rt_request, run_node)
from ..core.laws import build_law
from .rt_options import tight_timer_slack
from .trajectory import build_reference

WALL = Clock(clock_type=ClockType.STEADY_TIME)
PUBLISH_PERIOD_S = 0.01
START_SETTLE_S = 0.5
SAMPLE_FIELDS = ("k", "t_s", "y_m", "x_m", "xd_m", "u_v", "s", "lateness_s", "latency_s",
                 "law_s", "fault", "xd_dot_m_s")
# record columns → SI: µm → m, µs → s
_SI_SCALE = np.ones(len(FIELDS))
_SI_SCALE[[F_Y, F_X, F_XD, F_S, F_XD_DOT]] = 1e-6
_SI_SCALE[[F_LATE, F_LATENCY, F_LAW]] = 1e-6
OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


class StageNode(Node):
    def __init__(self) -> None:
        super().__init__("stage")
        self.loop: FastLoop | None = None
        self._law = None
        self._change_from: int | None = None  # the sample count when gains were changed
        self._guard = ParameterGuard(self, "stage", self._configure)
        c = self._guard.config
        try:
            config = load_stage(c["stage"])
        except StageError as error:
            raise ParameterError("stage", c["stage"], f"a stage preset or YAML ({error})")
        period = 1.0 / c["rate_hz"]
        reference = build_reference(c)
        slew = c["slew_rate"] if c["slew_rate"] > 0.0 else math.inf
        self.loop = FastLoop(
            self._law, config.build(StageModel(), period=period), reference,
            limits=SafetyLimits(c["u_min"], c["u_max"], slew, c["safe_voltage"],
                                c["late_threshold_us"]),
            x0=c["initial_position_um"], v0=c["initial_velocity_um_s"], spin_us=c["spin_us"])
        self._rt = rt_request(c)  # applied in the loop's thread
        self.rt_outcomes: list = []
        self.joint = c["joint_name"]
        self.experiment = c["experiment"]
        self._per_message = c["samples_per_message"]
        self._decimation = c["state_decimation"]
        self._pending = np.empty((0, len(FIELDS)))
        self._window: list[np.ndarray] = []
        self._published = 0
        self._started = False
        self._epoch_ns = 0
        self._gate_since = None
        self.finished = False
        self.samples_pub = self.create_publisher(Float64MultiArray, "samples", reliable_qos(1000))
        self.state_pub = self.create_publisher(JointState, "measured_state", reliable_qos(100))
        self.done_pub = self.create_publisher(Header, "experiment_done", DONE_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_service(Trigger, "~/estop", self._on_estop)
        self._state_msg = JointState(name=[self.joint], position=[0.0], effort=[0.0])
        self._samples_msg = Float64MultiArray()
        self.create_timer(PUBLISH_PERIOD_S, self._tick, clock=WALL)
        self.create_timer(c["diagnostics_period"], self._publish_diagnostics, clock=WALL)
        self.get_logger().info(
            f"loop: fast {c['law']} at {c['rate_hz']:g} Hz on stage {c['stage']}, "
            f"{c['experiment']} of {reference.duration:g} s ({self.loop.count} samples), "
            "publishes samples")

    # -- configuration ----------------------------------------------------------
    def _configure(self, c: dict) -> None:
        law = build_law(c)  # raises ParameterError naming the parameter
        if self.loop is not None:
            self._change_from = self.loop.written  # whole, at the next sample boundary
            self.loop.set_law(law)
        self._law = law

    def _on_estop(self, request, response):  # noqa: ARG002
        self.loop.estop()
        response.success, response.message = True, "ramping to the safe voltage"
        self.get_logger().warning("e-stop: ramping to the safe voltage")
        return response

    # -- the loop's thread ------------------------------------------------------
    def _thread_setup(self) -> None:
        tight_timer_slack()
        self.rt_outcomes = apply_rt_options(self, self._guard.config)

    def _start_when_subscribed(self) -> bool:
        wanted = self._guard.config["start_subscribers"]
        if self.samples_pub.get_subscription_count() < wanted:
            self._gate_since = None
            return False
        now = WALL.now().nanoseconds * 1e-9
        if self._gate_since is None:
            self._gate_since = now
        if wanted and now - self._gate_since < START_SETTLE_S:
            return False
        self.loop.start(self._thread_setup)
        self._started = True
        self._epoch_ns = time.time_ns() - time.monotonic_ns()  # CLOCK_MONOTONIC → ROS time
        self.get_logger().info(f"connected: {self.experiment} started")
        return True

    # -- records out ----------------------------------------------------------
    def _tick(self) -> None:
        if not self._started and not self._start_when_subscribed():
            return
        if self._change_from is not None and self.loop.applied_at >= self._change_from:
            self.get_logger().info(f"gains changed: in effect from sample {self.loop.applied_at}")
            self._change_from = None
        done = self.loop.done
        records = self.loop.drain()
        if records.size:
            self._window.append(records)
            self._publish_states(records)
            self._pending = np.concatenate([self._pending, records]) \
                if self._pending.size else records
        n = self._per_message
        while self._pending.shape[0] >= n or (done and self._pending.shape[0]):
            self._publish_samples(self._pending[:n])
            self._pending = self._pending[n:]
        if done and not self.finished:
            self._finish()

    def _publish_samples(self, records: np.ndarray) -> None:
        msg = self._samples_msg
        rows, columns = records.shape
        msg.layout.dim = [MultiArrayDimension(label="samples", size=rows, stride=rows * columns),
                          MultiArrayDimension(label=",".join(SAMPLE_FIELDS), size=columns,
                                              stride=columns)]
        msg.data = array.array("d", (records * _SI_SCALE).ravel().tobytes())
        self.samples_pub.publish(msg)
        self._published += rows

    def _publish_states(self, records: np.ndarray) -> None:
        chosen = records[records[:, 0] % self._decimation == 0]
        msg, start = self._state_msg, self.loop.t0_ns + self._epoch_ns
        for row in chosen:
            msg.header.stamp = ns_stamp(start + int(round(row[F_T] * 1e9)))
            msg.position[0] = row[F_Y] * 1e-6
            msg.effort[0] = row[F_U]
            self.state_pub.publish(msg)

    def _finish(self) -> None:
        self.finished = True
        if self.loop.error is not None:
            self.get_logger().error(f"the fast loop failed: {self.loop.error!r}")
        end = self.loop.t0_ns + self._epoch_ns + int(round((self.loop.count - 1) * self.loop.period * 1e9))
        self.done_pub.publish(Header(stamp=ns_stamp(end), frame_id=self.experiment))
        self._publish_diagnostics()
        self.get_logger().info(
            f"experiment '{self.experiment}' done: {self._published} samples published, "
            f"{self.loop.late_samples} late, {self.loop.lost} lost")

    def _publish_diagnostics(self) -> None:
        window = np.concatenate(self._window) if self._window else None
        self._window = []
        name = self.get_fully_qualified_name()
        values = {"samples_total": float(self.loop.written),
                  "late_samples_total": float(self.loop.late_samples),
                  "lost_total": float(self.loop.lost),
                  "target_rate_hz": float(self.loop.rate_hz),
                  **{f"law.{k}": v for k, v in self.loop.law_status.items()}}
        level, message = OK, f"fast loop {self._guard.config['law']} at {self.loop.rate_hz:g} Hz"
        if window is not None and window.shape[0] > 1:
            woke = window[:, F_T] + window[:, F_LATE] * 1e-6
            span = woke[-1] - woke[0]
            if span > 0:
                values["achieved_rate_hz"] = (window.shape[0] - 1) / span
            for key, column in (("lateness_us", F_LATE), ("latency_us", F_LATENCY),
                                ("law_us", F_LAW)):
                p50, p99 = np.percentile(window[:, column], [50, 99])
                values |= {f"{key}_p50": p50, f"{key}_p99": p99,
                           f"{key}_max": float(window[:, column].max())}
            faults = window[:, F_FAULT]
            if np.any(faults):
                level, message = ERROR, f"safe voltage: fault {int(faults.max())} " \
                    "(1 e-stop, 2 reference missing, 3 non-finite law output)"
        status = DiagnosticStatus(
            level=level, name=f"{name}: fast loop", message=message, hardware_id=self.joint,
            values=[KeyValue(key=k, value=f"{v:.6g}") for k, v in values.items()]
            + [KeyValue(key=f"rt.{o.option}", value=("applied: " if o.applied else
                                                     "refused: ") + o.detail)
               for o in self.rt_outcomes])
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(array)

    def close(self) -> None:
        if self.loop is not None:
            self.loop.stop()
            self.loop.join(timeout=2.0)


def main(args=None) -> None:
    raise SystemExit(run_node(StageNode, args))


if __name__ == "__main__":
    main()
