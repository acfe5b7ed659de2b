"""stage node: the fast loop (:class:`~pea_stage.backends.fastloop.FastLoop`) on a
device, with ROS around it: the simulated stage (``backend: sim``) or the user's
NI-DAQmx chain (``backend: nidaqmx``, :mod:`~pea_stage.backends.fast_devices`).

The loop (read → law → safety → write at rate_hz) runs in one compiled call in its own
thread, without the GIL, paced on absolute CLOCK_MONOTONIC deadlines (sim) or on the
DAQ's sample clock; this node only wires it, as ros2_control's controller manager
hosts hardware and controller in one real-time loop (docs/ros_interface.md). The
loop's thread asks for SCHED_FIFO and locked memory by default (rt.*), and the log
says what was granted or refused.

References: ``reference_source: topic`` (the default) takes ``reference`` chunks
(trajectory_msgs/JointTrajectory, the trajectory node's or any application's) into a
ring the loop reads without a lock (:class:`~pea_stage.backends.reference_stream.
ReferenceStream`: the rules for late, early, dry and abandoned points), and
``experiment_done`` closes a trajectory. Between trajectories the loop holds the last
position under the law. ``reference_source: parameters`` runs the experiment.*
parameters from sample 0. The node runs until SIGINT/SIGTERM or ``~/stop``
(std_srvs/Trigger), each ramping the output to safe_voltage at the slew limit first;
``exit_after_experiment`` ends it after one experiment (scripts, benchmarks, CI).

Publishes, every 10 ms (wall), what the loop recorded since: ``samples``
(std_msgs/Float64MultiArray, reliable): samples_per_message records per message,
every sample exactly once, dim[0] = ("samples", n, n·F), dim[1] = (SAMPLE_FIELDS, F,
F): k, t_s, y_m, x_m, xd_m, u_v, s, lateness_s, latency_s, law_s, fault, xd_dot_m_s,
ref (SI; t_s from the first deadline; x_m the simulated true position, NaN on a DAQ;
ref 0 tracking, 1 holding, 2 dry; pass the learning's pass of the sample from 0, -1
without); ``measured_state`` (sensor_msgs/JointState,
every state_decimation-th sample); ``/diagnostics``; with reference_source
parameters, ``experiment_done`` (std_msgs/Header, latched) after the last sample.

Learning (``learning.file``: a learned file, the ``learn`` tool's): the streamed
trajectories that repeat the file's scan, the raster lines of a scan, learn pass by pass
in the loop (:class:`~pea_stage.backends.streamed_learning.StreamedLearning`: the match,
the arming at a pass boundary, the save); its state, passes and pass RMS error are a
second ``/diagnostics`` status ("…: learning"), and every change of state a log line.
``hysteresis_feedforward`` (a stage file's Bouc–Wen fit) runs its inverse on the law's
output (:func:`~pea_stage.core.kernels.hysteresis.compensate`).

Live parameter changes: the gains of the running law (robust.*, pid_ff.*, irc_pi.*,
sign_smc.*) are validated by building the new law, then applied whole at a sample
boundary (double buffer); everything else is read-only. ``~/estop`` ramps the output
to safe_voltage at the slew limit and keeps it there.
"""

from __future__ import annotations

import array
import math
import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header, MultiArrayDimension
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from ..backends.fast_devices import hysteresis_feedforward, open_device, open_learning
from ..backends.fastloop import (F_FAULT, F_LATE, F_LATENCY, F_LAW, F_REF, F_S, F_T, F_U,
                                 F_X, F_XD, F_XD_DOT, F_Y, FIELDS, REF_DRY, FastLoop)
from ..backends.safety_config import SafetyConfig
from ..backends.reference_stream import ReferenceStream
from ..core.kernels.hysteresis import HysteresisFeedforward
from ..core.errors import ParameterError
from ..core.laws import build_law
from ..core.learning.run import freeze_text
from .common import (DONE_QOS, LATCHED_QOS, ParameterGuard, apply_rt_options, ns_stamp,
                     reliable_qos, rt_request, run_node, stamp_ns)
from .reference_cdr import ChunkCodec, chunk_points
from .rt_options import tight_timer_slack
from .trajectory import build_reference

WALL = Clock(clock_type=ClockType.STEADY_TIME)
PUBLISH_PERIOD_S = 0.01
START_SETTLE_S = 0.5
SAMPLE_FIELDS = ("k", "t_s", "y_m", "x_m", "xd_m", "u_v", "s", "lateness_s", "latency_s",
                 "law_s", "fault", "xd_dot_m_s", "ref", "pass")
# record columns → SI: µm → m, µs → s
_SI_SCALE = np.ones(len(FIELDS))
_SI_SCALE[[F_Y, F_X, F_XD, F_S, F_XD_DOT]] = 1e-6
_SI_SCALE[[F_LATE, F_LATENCY, F_LAW]] = 1e-6
OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
FAULTS = "1 e-stop, 2 reference missing, 3 non-finite law output, 4 DAQ error"
# a gain change rebuilds the law in the executor's thread (15-20 ms, more on a loaded
# machine): a flood of them (1000 sets/s) stalled the node's publishing for 30 s, its
# records overran the loop's ring (lost) and every reference chunk came late
MIN_GAIN_CHANGE_S = 0.1


class StageNode(Node):
    def __init__(self) -> None:
        super().__init__("stage")
        self.loop: FastLoop | None = None
        self.device = None
        self._law = None
        self._change_from: int | None = None  # the sample count when gains were changed
        self._changed_at = -math.inf  # monotonic time of the last gain change taken
        self._guard = ParameterGuard(self, "stage", self._configure)
        c = self._guard.config
        rt_request(c)  # a malformed rt.* value stops the node (exit 2)
        self.streamed = c["reference_source"] == "topic"
        self.exit_after = c["exit_after_experiment"]
        period = 1.0 / c["rate_hz"]
        reference = None if self.streamed else build_reference(c)
        self.device = open_device(c, period)  # ParameterError / BackendRefused: exit 2
        hysteresis = hysteresis_feedforward(c)  # ParameterError: exit 2
        self.learning = open_learning(c, hysteresis)  # LearnedFileRefused: exit 2
        u_min, u_max = self.device.u_limits
        # slew_rate 0: no slew limit, as the largest finite rate (no step reaches it)
        slew = c["slew_rate"] if c["slew_rate"] > 0.0 else sys.float_info.max
        self.loop = FastLoop(
            self._law, self.device.stage, reference,
            limits=SafetyConfig(period, u_min, u_max, c["safe_voltage"], slew),
            late_threshold_us=c["late_threshold_us"],
            x0=c["initial_position_um"], v0=c["initial_velocity_um_s"],
            spin_us=None if c["spin_us"] < 0 else c["spin_us"], daq=self.device.chain,
            continuous=not (self.exit_after and not self.streamed),
            grace_s=c["reference_grace_s"],
            learning=self.learning.tables if self.learning else None,
            hysteresis=HysteresisFeedforward([hysteresis]))
        self.stream = ReferenceStream(self.loop, timeout_s=c["reference_timeout_s"]) \
            if self.streamed else None
        if self.learning is not None:
            self.loop.stop_learning()  # until a trajectory's first pass matches the file's
            self.learning.attach(self.loop)
            if self.stream is not None:
                self.stream.watch = self.learning
            else:  # the experiment, from sample 0
                self.learning.started(0)
                self.learning.points(0, self.loop.ref[:, :self.learning.n].T)
        self._learning_said = ("", "", 0)
        if self.learning is not None and c["law"] == "robust_ntsmc" and \
                c["robust.gain_adaptation_s"] > 0:
            self.get_logger().warning(
                "learning with the robust law's input-gain adaptation on "
                f"(robust.gain_adaptation_s {c['robust.gain_adaptation_s']:g} s): once it "
                "runs (after a hold) it moves the loop the learning was designed on, and "
                "the scan learns slowly or not at all; robust.gain_adaptation_s:=0.0 turns "
                "it off (docs/learning.md, 'In the stage node')")
        self.rt_outcomes: list = []
        self.joint = c["joint_name"]
        self.experiment = c["experiment"] if not self.streamed else "reference"
        self._per_message = c["samples_per_message"]
        self._decimation = c["state_decimation"]
        self._pending = np.empty((0, len(FIELDS)))
        self._window: list[np.ndarray] = []
        self._published = 0
        self._started = False
        self._epoch_ns = 0
        self._gate_since = None
        self._stop_requested = False
        self._dry_seen = 0
        self._dry_logged = False
        self.publish_failures = 0
        self._failure_logged = -math.inf
        self.finished = False
        self.samples_pub = self.create_publisher(Float64MultiArray, "samples", reliable_qos(1000))
        self.state_pub = self.create_publisher(JointState, "measured_state", reliable_qos(100))
        self.done_pub = self.create_publisher(Header, "experiment_done", DONE_QOS) \
            if not self.streamed else None
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        if self.streamed:
            codec = ChunkCodec(self.joint)
            self._codec = codec if codec.verified else None
            self.create_subscription(JointTrajectory, "reference", self._on_reference,
                                     LATCHED_QOS, raw=True)
            self.create_subscription(Header, "experiment_done", self._on_done, DONE_QOS)
        self.create_service(Trigger, "~/estop", self._on_estop)
        self.create_service(Trigger, "~/stop", self._on_stop)
        self._state_msg = JointState(name=[self.joint], position=[0.0], effort=[0.0])
        self._samples_msg = Float64MultiArray()
        self.create_timer(PUBLISH_PERIOD_S, self._tick, clock=WALL)
        self.create_timer(c["diagnostics_period"], self._publish_diagnostics, clock=WALL)
        what = "references from the topic reference" if self.streamed else \
            f"{c['experiment']} of {reference.duration:g} s"
        self.get_logger().info(
            f"loop: fast {c['law']} at {c['rate_hz']:g} Hz on {self.device.description}, "
            f"{what}, " + ("one experiment, then exit" if self.exit_after
                           else "until SIGINT/SIGTERM or ~/stop"))

    # -- configuration ----------------------------------------------------------
    def _configure(self, c: dict) -> None:
        if self.loop is not None and time.monotonic() - self._changed_at < MIN_GAIN_CHANGE_S:
            name = next((k for k, v in c.items() if v != self._guard.config[k]), "law")
            raise ParameterError(name, c.get(name), f"at most one gain change per "
                                 f"{MIN_GAIN_CHANGE_S:g} s (each rebuilds the law): "
                                 "retry later")
        law = build_law(c)  # raises ParameterError naming the parameter
        if self.loop is not None:
            self._change_from = self.loop.written  # whole, at the next sample boundary
            self.loop.set_law(law)
            self._changed_at = time.monotonic()
        self._law = law

    def _on_estop(self, request, response):  # noqa: ARG002
        self.loop.estop()
        response.success, response.message = True, "ramping to the safe voltage"
        self.get_logger().warning("e-stop: ramping to the safe voltage")
        return response

    def _on_stop(self, request, response):  # noqa: ARG002
        self._stop_requested = True
        response.success, response.message = True, "stopping: the output ramps to the " \
            "safe voltage, then the node exits"
        self.get_logger().info("~/stop: ramping to the safe voltage, then exiting")
        return response

    # -- references in ------------------------------------------------------------
    def _on_reference(self, data: bytes) -> None:
        stamp, points = chunk_points(data, self._codec)
        um = [(offset, p * 1e6, v * 1e6, a * 1e6) for offset, p, v, a in points]
        if self.stream.add(stamp, um) == "new" and self._started:
            start = self.stream.started_at
            self.get_logger().info(
                f"trajectory {self.stream.counts.trajectories} starts at sample {start} "
                f"({len(um)} points in its first chunk)" if start is not None else
                f"trajectory {self.stream.counts.trajectories}: its first chunk came late "
                "(every point past); it starts with the first point still ahead")

    def _on_done(self, msg: Header) -> None:
        if self.stream.epoch_ns is None:
            return
        self.stream.end(stamp_ns(msg.stamp))
        self.get_logger().info(f"experiment '{msg.frame_id}' done: the trajectory ends at "
                               f"sample {self.stream.ended_at_k}; holding")

    # -- the loop's thread ------------------------------------------------------
    def _thread_setup(self) -> None:
        tight_timer_slack()
        self.rt_outcomes = apply_rt_options(self, self._guard.config)
        refused = [o.option for o in self.rt_outcomes if not o.applied]
        if refused:
            self.get_logger().warning(
                f"real time refused ({', '.join(refused)}): the loop runs, with more "
                "lateness; grant it (CAP_SYS_NICE / CAP_IPC_LOCK, or `ulimit -r 99 -l "
                "unlimited`, or rtprio and memlock in /etc/security/limits.conf) or ask "
                "for less (rt.sched_fifo_priority:=0, rt.lock_memory:=false)")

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
        while not self.loop.t0_ns and not self.loop.done:
            time.sleep(1e-4)
        self._epoch_ns = time.time_ns() - time.monotonic_ns()  # CLOCK_MONOTONIC → ROS time
        if self.stream is not None:
            self.stream.bind(self.loop.t0_ns + self._epoch_ns)
        self.get_logger().info(f"connected: {self.experiment} started")
        return True

    # -- records out ----------------------------------------------------------
    def _tick(self) -> None:
        if not self._started and not self._start_when_subscribed():
            return
        if self._change_from is not None and self.loop.applied_at >= self._change_from:
            self.get_logger().info(f"gains changed: in effect from sample {self.loop.applied_at}")
            self._change_from = None
        if self.stream is not None:
            self._watch_stream()
        if self.learning is not None:
            self._watch_learning()
        if self._stop_requested or self._experiment_over():
            self._stop_requested = False
            self.loop.shutdown()
        done = self.loop.done
        self._publish_records(done)
        if done and not self.finished:
            self._finish()

    def _publish_records(self, done: bool) -> None:
        """What the loop recorded since the last call, on samples and measured_state
        (``done``: the last partial message too)."""
        records = self.loop.drain()
        if records.size:
            self._window.append(records)
            self._publish_states(records)
            self._pending = np.concatenate([self._pending, records]) \
                if self._pending.size else records
        n = self._per_message
        while self._pending.shape[0] >= n or (done and self._pending.shape[0]):
            if not self._publish_samples(self._pending[:n]):
                break  # kept for the next tick: no record is dropped
            self._pending = self._pending[n:]

    def _watch_stream(self) -> None:
        if self.stream.service() == "abandoned":
            self.get_logger().error(
                f"reference: no point for {self._guard.config['reference_timeout_s']:g} s: "
                "the trajectory is abandoned, the position held; its remaining points "
                "will be ignored")
        dry = self.loop.dry_samples
        if dry > self._dry_seen and not self._dry_logged:
            self.get_logger().error(f"reference dry at sample ≈ {self.loop.written}: "
                                    "holding the last point (a reference fault)")
        self._dry_logged = dry > self._dry_seen
        self._dry_seen = dry

    def _watch_learning(self) -> None:
        """Each change of the learning's state in the log (armed, differs, frozen, done
        and saved) and on /diagnostics at once."""
        learning = self.learning
        tables = learning.tables.status()
        said = (learning.state, learning.detail + (" frozen" if learning.frozen else ""),
                tables["resumed"])
        if said == self._learning_said:
            return
        resumed = said[2] > self._learning_said[2]
        self._learning_said = said
        self._publish_diagnostics()  # every change of state, not only each period
        status = learning.status()
        freezes = freeze_text(tables) if learning.state in ("learning", "done") else ""
        if learning.state == "done":
            self.get_logger().info(
                f"learning: {learning.detail}, last pass {status['last_rmse_pct']:.4f} % "
                f"p-p (first {status['first_rmse_um']:.4f} µm, last "
                f"{status['last_rmse_um']:.4f} µm)" + (f", {freezes}" if freezes else "") + (
                    f", kept in {learning.path}" if learning.kept else
                    f", NOT kept: {learning.save_error}" if learning.save_error else ""))
        elif learning.frozen:
            self.get_logger().warning(f"learning {freezes}")
        elif resumed:
            self.get_logger().warning(
                f"learning resumed (resume {said[2]}): the best pass's values gave "
                f"{status['last_rmse_pct']:.4f} % p-p, no longer its error")
        elif learning.state in ("differs", "too short"):
            self.get_logger().warning(f"learning: {learning.detail}")
        elif learning.state != "waiting":
            self.get_logger().info(f"learning: {learning.detail}")

    def _experiment_over(self) -> bool:
        """exit_after_experiment with streamed references: the first trajectory closed
        by experiment_done and the loop past its end."""
        return (self.exit_after and self.stream is not None and not self.loop.done
                and self.stream.ended_at_k is not None
                and self.loop.written > self.stream.ended_at_k)

    def _published_ok(self, publisher, msg) -> bool:
        """``publisher.publish(msg)``; a failure of the middleware (rmw: "cannot publish
        data", seen on a machine at 6× its cores) is counted and logged at most every 5 s,
        never raised: the loop and the node go on."""
        try:
            publisher.publish(msg)
            return True
        except Exception as error:  # noqa: BLE001 - rclpy's RCLError has no public name
            self.publish_failures += 1
            now = time.monotonic()
            if now - self._failure_logged > 5.0:
                self._failure_logged = now
                self.get_logger().error(f"publishing on {publisher.topic_name} failed "
                                        f"({self.publish_failures} so far): {error}")
            return False

    def _publish_samples(self, records: np.ndarray) -> bool:
        msg = self._samples_msg
        rows, columns = records.shape
        msg.layout.dim = [MultiArrayDimension(label="samples", size=rows, stride=rows * columns),
                          MultiArrayDimension(label=",".join(SAMPLE_FIELDS), size=columns,
                                              stride=columns)]
        msg.data = array.array("d", (records * _SI_SCALE).ravel().tobytes())
        if not self._published_ok(self.samples_pub, msg):
            return False
        self._published += rows
        return True

    def _publish_states(self, records: np.ndarray) -> None:
        chosen = records[records[:, 0] % self._decimation == 0]
        msg, start = self._state_msg, self.loop.t0_ns + self._epoch_ns
        for row in chosen:
            msg.header.stamp = ns_stamp(start + int(round(row[F_T] * 1e9)))
            msg.position[0] = row[F_Y] * 1e-6
            msg.effort[0] = row[F_U]
            if not self._published_ok(self.state_pub, msg):
                return  # a live view's sample: dropped, counted

    def _finish(self) -> None:
        self.finished = True
        if self.loop.error is not None:
            self.get_logger().error(f"the fast loop failed: {self.loop.error!r}")
        if self.done_pub is not None:
            end = self.loop.t0_ns + self._epoch_ns + \
                int(round((self.loop.written - 1) * self.loop.period * 1e9))
            self._published_ok(self.done_pub, Header(stamp=ns_stamp(end), frame_id=self.experiment))
        self._publish_diagnostics()
        self.get_logger().info(
            f"experiment '{self.experiment}' done: {self._published} samples published, "
            f"{self.loop.late_samples} late, {self.loop.lost} lost, "
            f"{self.loop.dry_samples} without a reference (dry)")

    def _publish_diagnostics(self) -> None:
        window = np.concatenate(self._window) if self._window else None
        self._window = []
        loop = self.loop
        values = {"samples_total": float(loop.written),
                  "late_samples_total": float(loop.late_samples),
                  "lost_total": float(loop.lost),
                  "target_rate_hz": float(loop.rate_hz),
                  "publish_failures_total": float(self.publish_failures),
                  **{f"law.{k}": v for k, v in loop.law_status.items()}}
        if self.stream is not None:
            counts = self.stream.counts
            values |= {"reference.trajectories_total": float(counts.trajectories),
                       "reference.dry_samples_total": float(loop.dry_samples),
                       "reference.late_samples_total": float(counts.late_samples),
                       "reference.ignored_points_total": float(counts.ignored_points),
                       "reference.abandoned_total": float(counts.abandoned),
                       "reference.pending_samples": float(self.stream.pending)}
        level, message = OK, f"fast loop {self._guard.config['law']} at {loop.rate_hz:g} Hz"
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
            if np.any(window[:, F_REF] == REF_DRY):
                level, message = WARN, "reference dry: the last point held"
            faults = window[:, F_FAULT]
            if np.any(faults):
                level, message = ERROR, f"safe voltage: fault {int(faults.max())} ({FAULTS})"
        status = DiagnosticStatus(
            level=level, name=f"{self.get_fully_qualified_name()}: fast loop",
            message=message, hardware_id=self.joint,
            values=[KeyValue(key=k, value=f"{v:.6g}") for k, v in values.items()]
            + [KeyValue(key=f"rt.{o.option}", value=("applied: " if o.applied else
                                                     "refused: ") + o.detail)
               for o in self.rt_outcomes])
        statuses = [status]
        if self.learning is not None:
            statuses.append(self._learning_diagnostics())
        diagnostics = DiagnosticArray(status=statuses)
        diagnostics.header.stamp = self.get_clock().now().to_msg()
        self._published_ok(self.diag_pub, diagnostics)

    def _learning_diagnostics(self) -> DiagnosticStatus:
        level, message, pairs = self.learning.diagnostics()
        return DiagnosticStatus(level=WARN if level == "warn" else OK,
                                name=f"{self.get_fully_qualified_name()}: learning",
                                message=message, hardware_id=self.joint,
                                values=[KeyValue(key=k, value=v) for k, v in pairs])

    @property
    def exit_code(self) -> int:
        """1 when the loop failed (a DAQ error ended it at the safe voltage), so that a
        supervisor can tell; else 0."""
        return 1 if self.loop is not None and self.loop.error is not None else 0

    def close(self) -> None:
        """The output ramped to the safe voltage (a running loop), the loop stopped, the
        device closed (a DAQ: its safe voltage written, its tasks cleared)."""
        if self.learning is not None and self.loop is not None:
            self.learning.close()  # the open trajectory's learning ends, kept
            if self._started:
                self._watch_learning()
        if self.loop is not None:
            if not self.loop.shutdown():
                self.get_logger().warning("the ramp to the safe voltage did not finish in "
                                          "time; the loop was stopped")
            if self._started:
                self._publish_records(True)  # the ramp's samples too
                if not self.finished:
                    self._finish()
        if self.device is not None:
            for error in self.device.close():
                self.get_logger().error(f"closing the device: {error}")


def main(args=None) -> None:
    raise SystemExit(run_node(StageNode, args))


if __name__ == "__main__":
    main()
