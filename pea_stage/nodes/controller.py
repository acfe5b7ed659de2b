"""controller node: runs the chosen control law at rate_hz.

Subscribes ``measured_state`` (sensor_msgs/JointState, m, m/s; the velocity may be
an empty list: a position-only sensor), ``reference``
(trajectory_msgs/JointTrajectory, points ahead of time) and ``experiment_done``
(std_msgs/Header); publishes ``command`` (sensor_msgs/JointState, effort[0] = V,
stamped with the sample time) and ``/diagnostics``.

timing = lockstep: no timer and no ROS clock: the measurement's stamp t_k is the
sample time, and the sample is computed as soon as the measurement stamped t_k and
the reference point for t_k are both there (whichever arrives last triggers it), so
the loop is exactly the offline ``simulate_sampled`` loop and costs one plant ↔
controller round trip per sample. timing = realtime: the timer is on the wall clock and each
tick uses the latest measurement (zero-order hold) and the reference interpolated at
now. A measurement that is missing (realtime: older than measurement_timeout_periods),
non-finite or of the wrong length gives the safe output and a diagnostics ERROR:
safe_output = hold keeps the last command computed from good data (the stage stays
where it was; the law continues when good data returns), safe_output = fixed sends
safe_voltage (the law restarts from the measured state when good data returns).
A position-only measurement (no velocity) is accepted for the laws that estimate the
velocity (robust_ntsmc, pid_ff, irc_pi, sign_smc: they get v = NaN; pid with pid.kd = 0
gets v = 0, which it does not use); for a law that needs a measured velocity it is the
same kind of fault: safe output, one error line naming the law and the fix, and
diagnostics ERROR until ``law`` is changed to one that estimates it.
"""

from __future__ import annotations

import inspect
import json
import math
import os
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory

from ..core.reference import ReferenceSample
from .common import (DONE_QOS, LATCHED_QOS, SAMPLE_PUBLISHER_QOS, SAMPLE_QOS, ParameterGuard,
                     apply_rt_options, finite, rt_request, run_node, settle_sim_time, stamp_ns,
                     to_m, to_um)
from ..core.laws import build_law, needs_velocity, velocity_refusal
from .loop_timing import LoopTiming
from .reference_buffer import ReferenceBuffer
from .reference_cdr import ChunkCodec

WALL = Clock(clock_type=ClockType.STEADY_TIME)
OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
LOG_COLUMNS = "stamp_ns,t,x,v,u,xd,xd_dot,s,fault,wall_ns"  # wall_ns: when it was computed


class ControllerNode(Node):
    def __init__(self) -> None:
        super().__init__("controller")
        self.law = None
        self._guard = ParameterGuard(self, "controller", self._configure)
        c = self._guard.config
        self.lockstep = c["timing"] == "lockstep"
        # lockstep needs no ROS clock (the measurement's stamp is the sample time);
        # real time runs on the wall clock
        settle_sim_time(self, c["timing"], None if self.lockstep else False)
        self.period_ns = int(round(1e9 / c["rate_hz"]))
        self.timeout_ns = c["measurement_timeout_periods"] * self.period_ns
        self.references = ReferenceBuffer()
        self.measurement = None  # (stamp_ns, x µm, v µm/s, fault or "")
        self.fault = "no measurement yet"
        self._last_computed_ns = -1
        self._samples: list[tuple] = []
        self._logged = -1  # samples in the log file written last
        self._log_path = c["sample_log"]
        self.timing = LoopTiming(self.period_ns / 1e9, stall_after=self.timeout_ns / 1e9)
        self.command_pub = self.create_publisher(JointState, "command", SAMPLE_PUBLISHER_QOS)
        self.state_pub = self.create_publisher(JointState, "controller_state",
                                               SAMPLE_PUBLISHER_QOS) \
            if c["publish_controller_state"] else None
        # reused messages, updated in place (no per-sample setter checks)
        self._state_msg = JointState(name=[self.joint], position=[0.0], velocity=[0.0],
                                     effort=[0.0])
        self._command_msg = JointState(name=[self.joint], effort=[0.0])
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(JointState, "measured_state", self._on_measurement, SAMPLE_QOS)
        codec = ChunkCodec(self.joint)  # the trajectory's chunks without per-point objects
        self._codec = codec if codec.verified else None
        self.create_subscription(JointTrajectory, "reference", self._on_reference_cdr,
                                 LATCHED_QOS, raw=True)
        self.create_subscription(Header, "experiment_done", self._on_done, DONE_QOS)
        if not self.lockstep:
            timer = self.create_timer(self.period_ns / 1e9, self._on_timer)
            timer.timer_period_ns = self.period_ns  # exactly the period, no rounding
        self.create_timer(c["diagnostics_period"], self._publish_diagnostics, clock=WALL)
        self.create_timer(0.1, self._watch_connection, clock=WALL)
        self._connected = False
        self._controlling = False
        self._wall_start = time.monotonic()
        published = "command" + (", controller_state" if self.state_pub is not None else "")
        # real time publishes from the first tick on: scripts/run_experiment.sh waits for
        # a recorder to receive these topics before it starts the experiment
        self.get_logger().info(f"loop: {c['timing']} {c['law']} at {c['rate_hz']:g} Hz, "
                               f"publishes {published}")

    def start_realtime(self) -> None:
        """run_node's rt hook, in the thread that spins the loop: apply the rt.*
        options asked for; each outcome logged (a refused one as a warning) and shown
        in /diagnostics."""
        self.rt_outcomes = apply_rt_options(self, self._guard.config)

    def _configure(self, c: dict) -> None:
        rt_request(c)  # a malformed rt.* value stops the node (exit 2)
        law = build_law(c)  # raises ParameterError naming the parameter
        self._elapsed_aware = "dt" in inspect.signature(law.update).parameters
        self._last_update_ns = None
        self.law, self.u_min, self.u_max = law, c["u_min"], c["u_max"]
        # position-only measurements: refused for a law that needs the velocity, else
        # v = NaN (the law estimates it) or 0 for pid with kd = 0 (it multiplies 0)
        self._velocity_refusal = velocity_refusal(c["law"]) if needs_velocity(c) else ""
        self._no_velocity = 0.0 if c["law"] == "pid" else math.nan
        self.safe_voltage = c["safe_voltage"]
        self.hold = c["safe_output"] == "hold"
        self._last_good_u = None
        self.joint = c["joint_name"]

    # -- inputs ---------------------------------------------------------------
    def _on_measurement(self, msg: JointState) -> None:
        t = stamp_ns(msg.header.stamp)
        position, velocity = msg.position, msg.velocity
        if len(position) != 1 or len(velocity) > 1:
            self.measurement = (t, 0.0, 0.0, "wrong array length (position "
                                f"{len(position)}, velocity {len(velocity)}; expected 1 "
                                "and 1, or 1 and 0 from a position-only sensor)")
        elif not velocity:  # position only: v = NaN marks it (a measured NaN is refused)
            self.measurement = (t, to_um(position[0]), math.nan,
                                "" if math.isfinite(position[0]) else
                                "NaN or inf in the measurement")
        elif not finite(position[0], velocity[0]):
            self.measurement = (t, 0.0, 0.0, "NaN or inf in the measurement")
        else:
            self.measurement = (t, to_um(position[0]), to_um(velocity[0]), "")
        if self.lockstep:
            self._try_lockstep()

    def _on_reference_cdr(self, data: bytes) -> None:
        chunk = self._codec.decode(data) if self._codec is not None else None
        if chunk is None:  # another shape of JointTrajectory: rclpy's general path
            self._on_reference(deserialize_message(data, JointTrajectory))
            return
        start, points = chunk
        add = self.references.add
        for offset, position, velocity, acceleration in points:
            if math.isfinite(position):
                add(start + offset, ReferenceSample(to_um(position), to_um(velocity),
                                                    to_um(acceleration)))
        if self.lockstep:
            self._try_lockstep()

    def _on_reference(self, msg: JointTrajectory) -> None:
        start = stamp_ns(msg.header.stamp)
        for point in msg.points:
            if len(point.positions) < 1 or not finite(point.positions[0]):
                continue
            velocity = point.velocities[0] if point.velocities else 0.0
            acceleration = point.accelerations[0] if point.accelerations else 0.0
            offset = point.time_from_start.sec * 1_000_000_000 + point.time_from_start.nanosec
            self.references.add(start + offset, ReferenceSample(
                to_um(point.positions[0]), to_um(velocity), to_um(acceleration)))
        if self.lockstep:
            self._try_lockstep()

    def _on_done(self, msg: Header) -> None:
        self.get_logger().info(f"experiment '{msg.frame_id}' done")
        if self.lockstep:  # nothing else to do; in real time writing would stall the loop
            self.write_log()

    # -- the sample -----------------------------------------------------------
    def _on_timer(self) -> None:
        now = self.get_clock().now().nanoseconds
        start = time.monotonic()
        m = self.measurement
        if m is None:
            fault = "no measurement yet"
        else:
            age = now - m[0]
            if self._controlling:  # measurement gaps from the first controlled sample on
                self.timing.record_measurement_age(age / 1e9)
            fault = m[3] if age <= self.timeout_ns else \
                f"measurement missing for more than {self.timeout_ns // self.period_ns} periods"
        reference = self.references.at(now)
        if reference is None and not fault:
            fault = "no reference yet"
        self._compute(now, m, reference, fault)
        if self._controlling:  # loop timing from the first controlled sample on
            self.timing.record(start, time.monotonic() - start)
        self.references.prune(now)

    def _try_lockstep(self) -> None:
        """Compute sample t_k = the measurement's stamp once its reference point is there.

        The plant sends t_{k+1} only after the command for t_k, so the newest
        measurement is the pending sample; a re-sent one (same stamp) is not computed
        twice."""
        m = self.measurement
        if m is None or m[0] <= self._last_computed_ns:
            return
        due, last = m[0], self._last_computed_ns
        if last < 0 and not self._subscribers_ready():
            return  # the first sample waits for its recorder (the plant re-sends it)
        reference = self.references.exact(due)
        if reference is None:
            return  # the trajectory's point for this sample has not arrived yet: wait
        fault = m[3]
        if last >= 0 and due - last != self.period_ns and not fault:
            fault = (f"samples {(due - last) / 1e9:g} s apart, the control period is "
                     f"{self.period_ns / 1e9:g} s (the plant's rate_hz must equal the "
                     "controller's)")
        start = time.monotonic()
        self._compute(due, m, reference, fault)
        self.timing.record(start, time.monotonic() - start)
        if due % (1000 * self.period_ns) == 0:
            self.references.prune(due)

    def _subscribers_ready(self) -> bool:
        """start_subscribers matched on command (and, less the plant, controller_state)."""
        wanted = self._guard.config["start_subscribers"]
        if self.command_pub.get_subscription_count() < wanted:
            return False
        return self.state_pub is None or self.state_pub.get_subscription_count() >= wanted - 1

    def _compute(self, t_ns: int, m, reference, fault: str) -> None:
        self._last_computed_ns = t_ns
        if not fault and m[2] != m[2] and self._velocity_refusal:  # position only
            fault = self._velocity_refusal
        if fault:
            u = self._last_good_u if self.hold and self._last_good_u is not None \
                else self.safe_voltage
            u = min(max(u, self.u_min), self.u_max)
            s = math.nan
            x, v = (m[1], m[2]) if m is not None else (math.nan, math.nan)
        else:
            _, x, v, _ = m
            if v != v:  # position only
                v = self._no_velocity
            if self.fault and (not self._controlling or not self.hold):
                self.law.reset()  # (re)start the law from the measured state
            self._controlling = True
            if self.lockstep or not self._elapsed_aware or self._last_update_ns is None:
                u = self.law.update(x, v, reference)
            else:  # real time: the law gets the actual elapsed time, uncapped; what a
                # gap means is the law's business (ntsmc_1khz re-synchronises its command
                # with the reference, pid integrates at most 2 periods)
                dt = max(t_ns - self._last_update_ns, 0) / 1e9
                u = self.law.update(x, v, reference, dt=dt)
            self._last_update_ns = t_ns
            u = min(max(u, self.u_min), self.u_max)
            s = self.law.sliding_variable
            self._last_good_u = u
        self._set_fault(fault)
        msg = self._command_msg
        sec, nanosec = divmod(t_ns, 1_000_000_000)
        stamp = msg.header.stamp
        stamp.sec, stamp.nanosec = sec, nanosec
        msg.effort[0] = u
        self.command_pub.publish(msg)
        xd = reference.position if reference is not None else math.nan
        xd_dot = reference.velocity if reference is not None else math.nan
        # (volatile: unmatched, DDS would drop it; the count is ~1 µs, a publish ~5-20)
        if self.state_pub is not None and self.state_pub.get_subscription_count():
            state = self._state_msg
            stamp = state.header.stamp
            stamp.sec, stamp.nanosec = sec, nanosec
            state.position[0] = to_m(xd)
            state.velocity[0] = to_m(xd_dot)
            state.effort[0] = to_m(s)
            self.state_pub.publish(state)
        if self._log_path:
            self._samples.append((t_ns, t_ns / 1e9, x, v, u, xd, xd_dot, s, 1 if fault else 0,
                                  time.time_ns()))

    def _set_fault(self, fault: str) -> None:
        if fault and fault != self.fault:
            what = "holding the last command" if self.hold else f"{self.safe_voltage} V"
            if fault == self._velocity_refusal:  # a configuration error: always said
                # (its own call site: the throttle below is per call site and would
                # swallow it right after a transient fault such as "no reference yet")
                self.get_logger().error(f"safe output ({what}): {fault}")
            else:
                self.get_logger().error(f"safe output ({what}): {fault}",
                                        throttle_duration_sec=1.0)
        elif not fault and self.fault:
            self.get_logger().info(f"controlling ({self.fault} before)")
        changed = bool(fault) != bool(self.fault)
        self.fault = fault
        if changed:
            self._publish_diagnostics(window=False)

    # -- diagnostics, connection, log -----------------------------------------
    def _publish_diagnostics(self, window: bool = True) -> None:
        name = self.get_fully_qualified_name()
        measurement = DiagnosticStatus(
            level=ERROR if self.fault else OK, name=f"{name}: measurement",
            message=self.fault or "ok", hardware_id=self.joint)
        stats = self.timing.report(reset=window)
        if self.lockstep:
            elapsed = time.monotonic() - self._wall_start
            stats["lockstep_samples_per_wall_s"] = self.timing.total_samples / max(elapsed, 1e-9)
        level = WARN if (not self.lockstep and stats["overruns_total"] > 0) else OK
        loop = DiagnosticStatus(
            level=level, name=f"{name}: loop timing", hardware_id=self.joint,
            message=f"{self._guard.config['timing']} {self._guard.config['law']} "
                    f"at {stats['target_rate_hz']:g} Hz",
            values=[KeyValue(key=k, value=f"{v:.6g}") for k, v in stats.items()]
            + [KeyValue(key=f"rt.{o.option}", value=("applied: " if o.applied else
                                                     "refused: ") + o.detail)
               for o in getattr(self, "rt_outcomes", ())])
        array = DiagnosticArray(status=[measurement, loop])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(array)

    def _watch_connection(self) -> None:
        connected = (self.command_pub.get_subscription_count() > 0
                     and self.count_publishers(self.resolve_topic_name("measured_state")) > 0
                     and self.count_publishers(self.resolve_topic_name("reference")) > 0)
        if connected and not self._connected:
            self.get_logger().info("connected: plant and trajectory found")
        self._connected = connected

    def write_log(self) -> None:
        if not self._log_path or len(self._samples) == self._logged:
            return  # (lockstep: written at the end of the experiment, nothing new at exit)
        directory = os.path.dirname(self._log_path)
        if directory:
            os.makedirs(directory, exist_ok=True)
        with open(self._log_path, "w", encoding="utf-8") as handle:
            handle.write(LOG_COLUMNS + "\n")
            handle.writelines(",".join(map(repr, row)) + "\n" for row in self._samples)
        with open(self._log_path + ".timing.json", "w", encoding="utf-8") as handle:
            json.dump(self.timing.summary() | {"timing": self._guard.config["timing"]},
                      handle, indent=1)
        self._logged = len(self._samples)

    def close(self) -> None:
        self.write_log()


def main(args=None) -> None:
    raise SystemExit(run_node(ControllerNode, args))


if __name__ == "__main__":
    main()
