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
non-finite, implausible (|x| > 1 m) or of the wrong length gives the safe output and a
diagnostics ERROR: safe_output = hold keeps the last command computed from good data
(the stage stays where it was; the law continues when good data returns), safe_output =
fixed sends safe_voltage (the law restarts from the measured state when good data returns).
A position-only measurement (no velocity) is accepted for the laws that estimate the
velocity (robust_ntsmc, pid_ff, irc_pi, sign_smc: they get v = NaN; pid with pid.kd = 0
gets v = 0, which it does not use); for a law that needs a measured velocity it is the
same kind of fault: safe output, one error line naming the law and the fix, and
diagnostics ERROR until ``law`` is changed to one that estimates it.

The two timings are two drivers (:mod:`.controller_drivers`) the node picks at start;
the node itself holds the law, the inputs and the outputs.
"""

from __future__ import annotations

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

from ..core.kernels.safety import limit
from ..core.reference import ReferenceSample
from .common import (DONE_QOS, LATCHED_QOS, SAMPLE_PUBLISHER_QOS, SAMPLE_QOS, JointStateBytes,
                     ParameterGuard, POSITION_LIMIT_M, apply_rt_options, decode_joint_state,
                     rt_request, run_node, settle_sim_time, stamp_ns,
                     to_m, to_um)
from ..core.laws import build_law, elapsed_aware, law_status, needs_velocity, velocity_refusal
from .controller_drivers import driver_for
from .loop_timing import LoopTiming
from .reference_buffer import ReferenceBuffer
from .reference_cdr import ChunkCodec, chunk_points

WALL = Clock(clock_type=ClockType.STEADY_TIME)
OK, ERROR = DiagnosticStatus.OK, DiagnosticStatus.ERROR
LOG_COLUMNS = "stamp_ns,t,x,v,u,xd,xd_dot,s,fault,wall_ns"  # wall_ns: when it was computed


def _bad_measurement(x: float, v: float = 0.0) -> str:
    """Why a measured position (m) and velocity (m/s) are refused."""
    if not (math.isfinite(x) and math.isfinite(v)):
        return "NaN or inf in the measurement"
    return f"implausible position in the measurement ({x:g} m; |x| <= {POSITION_LIMIT_M:g} m)"


class ControllerNode(Node):
    def __init__(self) -> None:
        super().__init__("controller")
        # the law and its settings: set by _configure, at start-up (ParameterGuard) and
        # on every accepted live change
        self.law = None
        self.elapsed_aware = False  # the law's update takes dt (core.laws registry)
        self.u_min = self.u_max = self.safe_voltage = math.nan
        self.hold = False  # safe_output = hold: keep the last good command on a fault
        self.joint = ""
        self._velocity_refusal = ""  # why a position-only measurement is refused, or ""
        self._no_velocity = math.nan  # the v a position-only measurement gives the law
        self._last_good_u: float | None = None
        self.rt_outcomes: list = []  # the rt.* options applied (start_realtime)
        self._guard = ParameterGuard(self, "controller", self._configure)
        c = self._guard.config
        driver_class = driver_for(c["timing"])
        settle_sim_time(self, c["timing"], driver_class.USE_SIM_TIME)
        self.period_ns = int(round(1e9 / c["rate_hz"]))
        self.timeout_ns = c["measurement_timeout_periods"] * self.period_ns
        self.references = ReferenceBuffer()
        self.measurement = None  # (stamp_ns, x µm, v µm/s, fault or "")
        self.fault = "no measurement yet"
        self.controlling = False  # from the first sample computed from good data on
        self.resent_commands = 0  # lockstep: commands sent again for a re-sent measurement
        self._samples: list[tuple] = []
        self._logged = -1  # samples in the log file written last
        self._log_path = c["sample_log"]
        self.timing = LoopTiming(self.period_ns / 1e9, stall_after=self.timeout_ns / 1e9)
        self.command_pub = self.create_publisher(JointState, "command", SAMPLE_PUBLISHER_QOS)
        self.state_pub = self.create_publisher(JointState, "controller_state",
                                               SAMPLE_PUBLISHER_QOS) \
            if c["publish_controller_state"] else None
        # serialized once, updated in place: no message object converted per sample
        self._state_bytes = JointStateBytes(self.state_pub, JointState(
            name=[self.joint], position=[0.0], velocity=[0.0], effort=[0.0])) \
            if self.state_pub is not None else None
        self._command_bytes = JointStateBytes(self.command_pub,
                                              JointState(name=[self.joint], effort=[0.0]))
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.driver = driver_class(self)  # lockstep or real time (a timer at rate_hz)
        self.create_subscription(JointState, "measured_state", self._on_measurement_cdr,
                                 SAMPLE_QOS, raw=True)
        codec = ChunkCodec(self.joint)  # the trajectory's chunks without per-point objects
        self._codec = codec if codec.verified else None
        self.create_subscription(JointTrajectory, "reference", self._on_reference_cdr,
                                 LATCHED_QOS, raw=True)
        self.create_subscription(Header, "experiment_done", self._on_done, DONE_QOS)
        self.create_timer(c["diagnostics_period"], self._publish_diagnostics, clock=WALL)
        self.create_timer(0.1, self._watch_connection, clock=WALL)
        self._connected = False
        published = "command" + (", controller_state" if self.state_pub is not None else "")
        # real time publishes from the first tick on: scripts/run_experiment.sh waits for
        # a recorder to receive these topics before it starts the experiment
        self.get_logger().info(f"loop: {c['timing']} {c['law']} at {c['rate_hz']:g} Hz, "
                               f"publishes {published}")

    @property
    def config(self) -> dict:
        """The node's configuration (the last accepted one)."""
        return self._guard.config

    def start_realtime(self) -> None:
        """run_node's rt hook, in the thread that spins the loop: apply the rt.*
        options asked for; each outcome logged (a refused one as a warning) and shown
        in /diagnostics."""
        self.rt_outcomes = apply_rt_options(self, self._guard.config)

    def _configure(self, c: dict) -> None:
        rt_request(c)  # a malformed rt.* value stops the node (exit 2)
        law = build_law(c)  # raises ParameterError naming the parameter
        self.law, self.u_min, self.u_max = law, c["u_min"], c["u_max"]
        self.elapsed_aware = elapsed_aware(c["law"])
        # position-only measurements: refused for a law that needs the velocity, else
        # v = NaN (the law estimates it) or 0 for pid with kd = 0 (it multiplies 0)
        self._velocity_refusal = velocity_refusal(c["law"]) if needs_velocity(c) else ""
        self._no_velocity = 0.0 if c["law"] == "pid" else math.nan
        self.safe_voltage = c["safe_voltage"]
        self.hold = c["safe_output"] == "hold"
        self._last_good_u = None
        self.joint = c["joint_name"]

    # -- inputs ---------------------------------------------------------------
    def _on_measurement_cdr(self, data: bytes) -> None:
        decoded = decode_joint_state(data)
        if decoded is None:  # not little-endian CDR: rclpy's general path
            msg = deserialize_message(data, JointState)
            self._on_measurement(stamp_ns(msg.header.stamp), msg.position, msg.velocity)
        else:
            self._on_measurement(*decoded[:3])

    def _on_measurement(self, t: int, position, velocity) -> None:
        if len(position) != 1 or len(velocity) > 1:
            self.measurement = (t, 0.0, 0.0, "wrong array length (position "
                                f"{len(position)}, velocity {len(velocity)}; expected 1 "
                                "and 1, or 1 and 0 from a position-only sensor)")
        elif not velocity:  # position only: v = NaN marks it (a measured NaN is refused)
            x = position[0]
            self.measurement = (t, to_um(x), math.nan,
                                "" if abs(x) <= POSITION_LIMIT_M else _bad_measurement(x))
        elif not (abs(position[0]) <= POSITION_LIMIT_M and math.isfinite(velocity[0])):
            self.measurement = (t, 0.0, 0.0, _bad_measurement(position[0], velocity[0]))
        else:
            self.measurement = (t, to_um(position[0]), to_um(velocity[0]), "")
        self.driver.on_input(measurement=True)

    def _on_reference_cdr(self, data: bytes) -> None:
        start, points = chunk_points(data, self._codec)
        add = self.references.add
        for offset, position, velocity, acceleration in points:
            add(start + offset, ReferenceSample(to_um(position), to_um(velocity),
                                                to_um(acceleration)))
        self.driver.on_input()

    def _on_done(self, msg: Header) -> None:
        self.get_logger().info(f"experiment '{msg.frame_id}' done")
        self.driver.on_done()

    # -- the sample (when: the driver) ---------------------------------------------
    def compute(self, t_ns: int, m, reference, fault: str) -> None:
        """Sample ``t_ns``: the law's output from measurement ``m`` and ``reference``,
        or the safe output on ``fault``; published and logged."""
        if not fault and m[2] != m[2] and self._velocity_refusal:  # position only
            fault = self._velocity_refusal
        s = math.nan
        if not fault:
            x, v, u, fault = self._law_output(t_ns, m, reference)
        if fault:
            # (both within [u_min, u_max]: a law's output passed it, safe_voltage is
            # checked against it, and a new configuration forgets the last output)
            u = self._last_good_u if self.hold and self._last_good_u is not None \
                else self.safe_voltage
            x, v = (m[1], m[2]) if m is not None else (math.nan, math.nan)
        else:
            s = self.law.sliding_variable
            self._last_good_u = u
        self._set_fault(fault)
        command = self._command_bytes
        command.set(command.effort_at, u)
        command.publish(t_ns)
        xd = reference.position if reference is not None else math.nan
        xd_dot = reference.velocity if reference is not None else math.nan
        # (volatile: unmatched, DDS would drop it; the count is ~1 µs, a publish ~5-20)
        if self.state_pub is not None and self.state_pub.get_subscription_count():
            state = self._state_bytes
            state.set(state.position_at, to_m(xd))
            state.set(state.velocity_at, to_m(xd_dot))
            state.set(state.effort_at, to_m(s))
            state.publish(t_ns)
        if self._log_path:
            self._samples.append((t_ns, t_ns / 1e9, x, v, u, xd, xd_dot, s, 1 if fault else 0,
                                  time.time_ns()))

    def resend_command(self, t_ns: int) -> None:
        """Lockstep: the plant sent the measurement of sample ``t_ns`` again, which was
        computed already: the same command again (the law is not stepped twice)."""
        self.resent_commands += 1
        self._command_bytes.publish(t_ns)
        self.get_logger().warning(
            f"the plant re-sent its measurement for t = {t_ns / 1e9:.6f} s: the command "
            f"for it sent again ({self.resent_commands} so far; the first was lost or late)",
            throttle_duration_sec=1.0)

    def _law_output(self, t_ns: int, m, reference) -> tuple[float, float, float, str]:
        """(x, v, u, fault): the law's voltage within [u_min, u_max], or a fault when
        the law raises (an overflow on a huge reference) or gives a non-finite value;
        the law then restarts from the next good sample."""
        _, x, v, _ = m
        if v != v:  # position only
            v = self._no_velocity
        if self.fault and (not self.controlling or not self.hold):
            self.law.reset()  # (re)start the law from the measured state
        self.controlling = True
        try:
            u = self.driver.update(self.law, x, v, reference, t_ns)
        except (ArithmeticError, ValueError) as error:
            self.law.reset()
            return x, v, math.nan, f"the law failed: {type(error).__name__}: {error}"
        if u - u != 0.0:  # NaN or inf
            self.law.reset()
            return x, v, u, f"the law's output is not finite ({u})"
        # the range alone (the slew is the plant's safety layer's): every law but ntsmc
        # (SampledNtsmc has no output limits) holds its output within it already
        return x, v, limit(u, u, self.u_min, self.u_max, math.inf)[0], ""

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
        level = self.driver.loop_level(stats)
        loop = DiagnosticStatus(
            level=level, name=f"{name}: loop timing", hardware_id=self.joint,
            message=f"{self._guard.config['timing']} {self._guard.config['law']} "
                    f"at {stats['target_rate_hz']:g} Hz",
            values=[KeyValue(key=k, value=f"{v:.6g}") for k, v in stats.items()]
            + [KeyValue(key=f"rt.{o.option}", value=("applied: " if o.applied else
                                                     "refused: ") + o.detail)
               for o in self.rt_outcomes]
            + [KeyValue(key=f"law.{k}", value=f"{v:.6g}")
               for k, v in law_status(self.law).items()])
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
