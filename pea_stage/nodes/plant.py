"""plant node: the stage behind a topic interface, on a pluggable backend, behind the
safety layer.

Subscribes ``command`` (sensor_msgs/JointState, effort[0] = voltage in V), publishes
``measured_state`` (sensor_msgs/JointState: position m, and velocity m/s when the
backend measures it; a position-only backend publishes an EMPTY velocity list;
effort[0] = the voltage the stage held when it was measured, V: the last value written
to the backend before the read, after the safety layer, so a bag shows what the stage
got: clamps, slew limit, watchdog and fault ramps; lockstep: the measurement of t_k+1
carries the command for t_k as applied), ``/diagnostics`` (``<node>: safety`` and
``<node>: backend``) and, in lockstep, ``/clock``; services ``~/estop`` and
``~/reset`` (std_srvs/Trigger).

Backend (parameter ``backend``): ``sim`` (``stage: nominal | preset | PATH``),
``pi_gcs``, ``nidaqmx`` or any entry point of the group ``pea_stage.backends``
(:mod:`pea_stage.backends.registry`). The backend's life cycle, the safety layer,
fault recovery, the stop ramp and the latency figures are a ROS-free
:class:`~pea_stage.backends.loop.HardwareLoop`; this node wires topics, services,
diagnostics and timers onto it, and applies the real-time options ``rt.*`` in the
thread that spins it (:meth:`PlantNode.start_realtime`, called by ``run_node``). The
loop drives the backend's life cycle: configure (its
:class:`~pea_stage.backends.base.BackendInfo`: the effective voltage limits are the
configured ``u_min``..``u_max`` intersected with the device's), activate, read/write in
the loop, on_error with back-off after a fault, deactivate and shutdown on exit (the
output ramps to ``safe_voltage`` at the slew limit first). Every voltage the backend
gets has passed the :class:`~pea_stage.backends.safety.SafetyLayer` (clamp to the
effective limits, slew limit, command watchdog, e-stop latch, measurement checks).

timing = lockstep (backend sim, or a plugin that says ``simulated = True``): the plant
owns simulated time. It publishes the state stamped t_k and advances exactly one
period when the command stamped t_k arrives, so every sample is computed from its own
measurement; /clock (for the nodes that pace on simulated time: trajectory, replay)
follows every clock_period of simulated time, with every re-send and within 50 ms
wall when the loop pauses. The safety layer runs on simulated time (its watchdog
cannot fire: time only advances with commands). timing = realtime: a wall-clock
timer at rate_hz (at most the backend's max_rate_hz) reads the backend, runs the
safety layer and writes the voltage; a command is written when it arrives. A
simulation integrates the elapsed wall time; the safety layer runs on the loop's own
time, in which a stall of this process counts as STALL_PERIODS periods at most (the
controller is not blamed for the plant's stall). The two timings are two drivers
(:mod:`.plant_drivers`) the node picks at start.
"""

from __future__ import annotations

import math
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from ..backends import registry
from ..backends.base import SimulatedBackend, TrueStateBackend
from ..backends.errors import BackendError, BackendRefused
from ..backends.field_options import parameter_fields
from ..backends.loop import HardwareLoop, LoopConfig
from ..backends.nidaqmx_options import DaqOptions
from ..backends.pi_gcs_options import PiGcsOptions
from ..backends.safety_config import SafetyConfig, State, effective_limits
from ..core.errors import ParameterError
from ..core.model import StageModel, TrigDisturbance
from . import discovery
from .common import (SAMPLE_PUBLISHER_QOS, SAMPLE_QOS, JointStateBytes, ParameterGuard,
                     apply_rt_options, decode_joint_state, finite, rt_request, run_node,
                     settle_sim_time, stamp_ns, to_m)
from .ownership import Ownership, publishers_of
from .plant_drivers import driver_for
from .rt_options import RtOutcome

WALL = Clock(clock_type=ClockType.STEADY_TIME)
CLOSE_RAMP_MAX_S = 1.5  # on exit: the longest ramp to the safe voltage before deactivate()
OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR

OWNERSHIP = "ownership: "  # the start of the e-stop reason while two publishers command
# what main() found and did about DDS discovery before rclpy.init (None: not run by main)
_discovery: discovery.Decision | None = None


def backend_options(c: dict) -> dict:
    """The keyword options of backend ``c["backend"]`` from the node's parameters."""
    name = c["backend"]
    if name == "sim":
        return dict(stage=c["stage"], rate_hz=c["rate_hz"], substeps=c["substeps"],
                    model=StageModel(c["model.a1"], c["model.a0"], c["model.b0"]),
                    disturbance=TrigDisturbance(c["disturbance.cos_gain"],
                                                c["disturbance.sin_gain"]),
                    x0=c["initial_position_um"], v0=c["initial_velocity_um_s"],
                    safe_voltage=c["safe_voltage"], start_time=c["clock_start"])
    if name == "pi_gcs":
        options = {key: c[f"pi_gcs.{key}"] for key in parameter_fields(PiGcsOptions)}
        options["serial_port"] = options["serial_port"] or None
        options["stall_timeout_s"] = options["stall_timeout_s"] or None
        options["safe_voltage_v"] = c["safe_voltage"]
        options["recovery_voltage"] = "hold"  # the loop ramps from VOL? after a fault
        return options
    if name == "nidaqmx":
        options = {key: c[f"nidaqmx.{key}"] for key in parameter_fields(DaqOptions)}
        return {**options, "rate_hz": c["rate_hz"], "safe_voltage": c["safe_voltage"]}
    # a plugin: the loop rate and the safe voltage (its own settings are its business)
    return {"rate_hz": c["rate_hz"], "safe_voltage": c["safe_voltage"]}


def safety_config(c: dict) -> SafetyConfig:
    """The safety layer's configuration from the node's parameters (``safety.*``: the
    parameter fields of SafetyConfig)."""
    options = {key: c[f"safety.{name}"] for key, name in parameter_fields(SafetyConfig).items()}
    options["max_speed"] = options["max_speed"] or None  # 0: no check
    if c["timing"] != "realtime":
        options["measurement_timeout_periods"] = 0
    return SafetyConfig(period=1.0 / c["rate_hz"], u_min=c["u_min"], u_max=c["u_max"],
                        safe_voltage=c["safe_voltage"], **options)


class PlantNode(Node):
    def __init__(self) -> None:
        super().__init__("plant")
        self.loop: HardwareLoop | None = None  # made by _configure at start-up
        self.driver = None  # lockstep or real time: made once the loop is there
        self.diag_pub = None
        self.ownership = Ownership(self.resolve_topic_name("command"))
        self.rt_outcomes: list[RtOutcome] = []
        self._guard = ParameterGuard(self, "plant", self._configure)
        c = self._guard.config
        driver_class = driver_for(c["timing"])
        self.period_ns = int(round(1e9 / c["rate_hz"]))
        self.period = 1.0 / c["rate_hz"]
        settle_sim_time(self, c["timing"], driver_class.USE_SIM_TIME)
        self.joint = c["joint_name"]
        self.state_pub = self.create_publisher(JointState, "measured_state",
                                               SAMPLE_PUBLISHER_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        # reused, updated in place (no per-sample setter checks); position only: an
        # empty velocity list (the contract of docs/ros_interface.md)
        self._velocity = bool(self.loop.info.measures_velocity)
        # serialized once, updated in place: no message object converted per sample
        self._state_bytes = JointStateBytes(self.state_pub, JointState(
            name=[self.joint], position=[0.0], velocity=[0.0] if self._velocity else [],
            effort=[0.0]))
        self.create_subscription(JointState, "command", self._on_command_cdr, SAMPLE_QOS,
                                 raw=True)
        self.create_service(Trigger, "~/estop", self._on_estop)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.rejected = 0
        self._connected = False
        self.driver = driver_class(self, c)
        self.driver.start()  # activates the loop, starts the driver's timer
        self.create_timer(0.1, self._watch_connection, clock=WALL)
        self.create_timer(c["diagnostics_period"], self._publish_diagnostics, clock=WALL)

    @property
    def config(self) -> dict:
        """The node's configuration (the last accepted one)."""
        return self._guard.config

    # -- configuration ----------------------------------------------------------
    def _configure(self, c: dict) -> None:
        if not c["u_min"] < c["u_max"]:
            raise ParameterError("u_max", c["u_max"], f"> u_min = {c['u_min']}")
        config = safety_config(c)  # raises ParameterError naming the value
        if self.loop is None:  # start-up
            rt_request(c)  # a malformed rt.* value stops the node (exit 2)
            self._start_backend(c, config)
            return
        # a live change (u_min, u_max): validate against the device, then apply
        safety = self.loop.safety
        limits = effective_limits(config, self.loop.info)
        safety.config, safety.limits = config, limits
        self.get_logger().info(f"voltage limits now [{limits.u_min:g}, {limits.u_max:g}] V")

    def _start_backend(self, c: dict, config: SafetyConfig) -> None:
        name = c["backend"]
        unlimited = discovery.unlimited_hardware(name)
        if unlimited:
            raise BackendRefused(name, f"a hardware backend needs {unlimited}")
        if name != "sim" and c["stage"] != "nominal":
            raise ParameterError("stage", c["stage"],
                                 f"'nominal' with backend {name!r} (stage is for backend sim)")
        try:
            registry.load(name)
        except registry.UnknownBackend:
            raise ParameterError("backend", name, "one of " + ", ".join(registry.names())
                                 + " (built in, or entry points of the group "
                                 f"{registry.GROUP!r})") from None
        except BackendError as error:
            raise BackendRefused(name, str(error)) from None
        try:
            backend = registry.create(name, backend_options(c))
        except ParameterError:
            raise
        except BackendError as error:
            raise BackendRefused(name, str(error)) from None
        simulated = name == "sim" or (isinstance(backend, SimulatedBackend)
                                      and backend.simulated is True)
        if c["timing"] == "lockstep" and not simulated:
            backend.shutdown()
            raise ParameterError("timing", "lockstep", f"realtime with backend {name!r} "
                                 "(hardware runs on the wall clock; lockstep needs a "
                                 "simulated backend)")
        loop = HardwareLoop(
            backend, config,
            LoopConfig(rate_hz=c["rate_hz"], realtime=driver_for(c["timing"]).REALTIME,
                       recovery_backoff_s=c["recovery_backoff_s"],
                       recovery_backoff_max_s=max(c["recovery_backoff_max_s"],
                                                  c["recovery_backoff_s"]),
                       close_ramp_max_s=CLOSE_RAMP_MAX_S),
            name=name, log=self._log, on_transition=self._on_transition)
        try:
            info = loop.configure()  # shuts the backend down if it raises
        except BackendError as error:
            raise BackendRefused(name, str(error)) from None
        self.loop = loop
        limits = loop.safety.limits
        self.get_logger().info(
            f"backend {name}: {info.description}; voltage limits [{limits.u_min:g}, "
            f"{limits.u_max:g}] V = configured [{c['u_min']:g}, {c['u_max']:g}] V ∩ device "
            f"[{info.u_min:g}, {info.u_max:g}] V; sensor range [{limits.position_min:g}, "
            f"{limits.position_max:g}] µm; safe voltage {limits.safe_voltage:g} V, slew "
            f"{config.slew_rate:g} V/s, watchdog {config.watchdog_periods} periods; "
            + ("position and velocity" if info.measures_velocity else
               "position only (measured_state velocity empty)"))
        decision = _discovery or discovery.current(self.get_fully_qualified_name(), name)
        if decision.hardware or name not in discovery.SIMULATED:
            self._log(*decision.line())

    def activate(self, now: float) -> None:
        """The loop activated at ``now`` (the driver's start); BackendRefused if the
        backend cannot."""
        try:
            self.loop.activate(now)
        except BackendError as error:
            self.loop.backend.shutdown()
            raise BackendRefused(self._guard.config["backend"], str(error)) from None

    def start_realtime(self) -> None:
        """run_node's rt hook, in the thread that spins the loop: apply the rt.*
        options asked for; each outcome logged (a refused one as a warning) and shown
        in /diagnostics."""
        self.rt_outcomes = apply_rt_options(self, self._guard.config)

    # -- safety ---------------------------------------------------------------------
    def _log(self, level: str, text: str) -> None:
        logger = self.get_logger()
        if level == "error":
            logger.error(text)
        elif level == "warning":
            logger.warning(text, throttle_duration_sec=1.0) \
                if text.startswith("backend still failing") else logger.warning(text)
        else:
            logger.info(text)

    def _on_transition(self, transition) -> None:  # noqa: ARG002 (logged by the loop)
        if self.diag_pub is not None:
            self._publish_diagnostics()

    def _now(self) -> float:
        """The safety layer's time now (the driver's; 0 before there is one)."""
        return self.driver.now() if self.driver is not None else 0.0

    def _on_estop(self, request, response):  # noqa: ARG002
        ok, message = self.loop.estop(self._now(), "e-stop requested (~/estop)")
        response.success, response.message = ok, message
        self.get_logger().error(f"~/estop: {message}")
        return response

    def _on_reset(self, request, response):  # noqa: ARG002
        self._check_ownership()  # the graph now, not as of the last poll
        own = self.ownership
        if own.contested:
            ok, message = False, (f"refused: {own.text()}; the stage cannot tell their "
                                  "commands apart: stop all but one, then ~/reset")
        else:
            ok, message = self.loop.reset(self._now())
            if ok:
                own.latched = False
        response.success, response.message = ok, message
        self.get_logger().info(f"~/reset: {message}")
        return response

    # -- commands -------------------------------------------------------------
    def _on_command_cdr(self, data: bytes) -> None:
        decoded = decode_joint_state(data)
        if decoded is None:  # not little-endian CDR: rclpy's general path
            msg = deserialize_message(data, JointState)
            self._on_command(stamp_ns(msg.header.stamp), msg.effort)
        else:
            self._on_command(decoded[0], decoded[3])

    def _on_command(self, stamp: int, effort) -> None:
        if len(effort) != 1 or not finite(effort[0]):
            self.rejected += 1
            if len(effort) == 1:  # counted (rejected) by the safety layer too
                self.loop.safety.command(float(effort[0]), self._now())
            self.get_logger().warning("ignoring a malformed command (need one finite effort, V)",
                                      throttle_duration_sec=1.0)
            return
        self.driver.on_command(float(effort[0]), stamp)

    def publish_state(self, t_ns: int, m, u: float) -> None:
        """measured_state: measurement ``m`` stamped ``t_ns``, the voltage ``u`` the
        stage held when it was read (V, as written to the backend)."""
        state = self._state_bytes
        state.set(state.position_at, to_m(m.position))
        state.set(state.velocity_at, to_m(m.velocity))  # (none: a position-only backend)
        state.set(state.effort_at, u)  # V, as written to the backend
        state.publish(t_ns)

    def _watch_connection(self) -> None:
        publishers = self._check_ownership()
        connected = self.state_pub.get_subscription_count() > 0 and len(publishers) > 0
        if connected and not self._connected:
            self.get_logger().info("connected: controller subscribed to measured_state")
        self._connected = connected

    def _check_ownership(self) -> tuple[str, ...]:
        """One owner per stage: with two publishers on ``command`` latch the e-stop
        (commands refused from all, the output ramps to the safe voltage) until one is
        left and ~/reset is called. Returns the publishers."""
        own = self.ownership
        event = own.update(publishers_of(self, own.topic))
        if event == "contested":
            self.loop.estop(self._now(), f"{OWNERSHIP}{own.reason}: commands refused from "
                            "all until one is left and ~/reset")
            self.get_logger().error(
                f"{OWNERSHIP}{own.reason}: refusing commands from all of them, ramping to "
                f"the safe voltage {self.loop.safety.limits.safe_voltage:g} V; ~/reset once "
                "one is left")
            self._publish_diagnostics()
        elif event == "changed":
            self.get_logger().error(f"{OWNERSHIP}now {own.reason}: commands still refused")
        elif event == "resolved":
            self.get_logger().info(f"{OWNERSHIP}{own.text()}: ~/reset to resume")
        if own.latched and own.safe_after_s is None and self.loop.safety.at_safe:
            own.reached_safe()
            self.get_logger().info(f"{OWNERSHIP}safe voltage reached within "
                                   f"{own.safe_after_s:.3f} s of the detection")
        return own.publishers

    # -- diagnostics ----------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        loop = self.loop
        if loop is None or loop.safety is None or self.diag_pub is None:
            return
        name = self.get_fully_qualified_name()
        status = loop.safety.status()
        config = loop.safety.config
        broken = loop.broken is not None
        own = self.ownership
        message = f"{status.state}: {status.reason}"
        if own.contested:  # the names as known now (the e-stop's reason has the first)
            also = "" if status.reason.startswith(OWNERSHIP) else f"; {status.reason}"
            message = f"{status.state}: {OWNERSHIP}{own.reason}: commands refused{also}"
        elif own.latched and not own.contested and status.state is State.ESTOP:
            message += f" (now {own.text()}: ~/reset to resume)"
        safety = DiagnosticStatus(
            level=bytes([status.level]) if not (broken or own.contested) else ERROR,
            name=f"{name}: safety",
            hardware_id=self.joint, message=message,
            values=[KeyValue(key=k, value=v) for k, v in status.key_values()] + [
                KeyValue(key="watchdog_periods", value=str(config.watchdog_periods)),
                KeyValue(key="watchdog_s", value=f"{config.watchdog_periods * self.period:.6g}"),
                KeyValue(key="rejected_malformed", value=str(self.rejected))] + [
                KeyValue(key=k, value=v) for k, v in own.key_values()])
        info = loop.info
        if broken:
            message = f"fault: {loop.last_fault}" + ("; on_error running" if loop.recovering
                                                     else "")
        elif loop.ramping_in:
            message = f"{info.name}: ramping from the device's voltage to the safe voltage"
        else:
            message = f"{info.name}: {info.description}"
        latency = [KeyValue(key=k, value=(str(v) if k == "latency_samples" else f"{v:.6g}"))
                   for k, v in (self.driver.latency() if self.driver else {}).items()]
        rt = [KeyValue(key=f"rt.{o.option}", value=("applied: " if o.applied else "REFUSED: ")
                       + f"{o.requested} ({o.detail})") for o in self.rt_outcomes]
        safe_after = loop.safe_after_periods
        backend = DiagnosticStatus(
            level=ERROR if broken else OK, name=f"{name}: backend",
            hardware_id=self.joint, message=message,
            values=[KeyValue(key=k, value=v) for k, v in (
                ("backend", info.name), ("description", info.description),
                ("device_u_min_V", f"{info.u_min:.6g}"), ("device_u_max_V", f"{info.u_max:.6g}"),
                ("position_min_um", f"{info.position_min:.6g}"),
                ("position_max_um", f"{info.position_max:.6g}"),
                ("max_rate_hz", f"{info.max_rate_hz:.6g}"),
                ("measures_velocity", str(bool(info.measures_velocity)).lower()),
                ("fault", loop.last_fault if broken else ""),
                ("last_fault", loop.last_fault), ("recoveries", str(loop.recoveries)),
                ("safe_after_periods", "" if safe_after is None else str(safe_after)),
                ("safe_after_ms", "" if loop.safe_after_s is None
                 else f"{1e3 * loop.safe_after_s:.4g}"),
                ("u_written_V", f"{loop.u:.6g}"))] + latency + rt)
        array = DiagnosticArray(status=[safety, backend])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(array)

    # -- exit -----------------------------------------------------------------
    def close(self) -> None:
        """Ramp to the safe voltage at the slew limit (at most CLOSE_RAMP_MAX_S), then
        deactivate and shut the backend down: the stage holds the safe voltage before
        the process ends (SIGINT, SIGTERM, an exception)."""
        loop = self.loop
        if loop is None:
            return
        ramp = loop.stop(self._now())
        backend, held, x = loop.backend, loop.u, math.nan
        if isinstance(backend, TrueStateBackend):  # a simulation: what the stage holds
            try:
                held, x = backend.u, backend.true_state()[0]
            except Exception:  # noqa: BLE001
                pass
        self.get_logger().info(f"stopping at x = {x:.6g} µm, u = {held:.6g} V (safe "
                               f"voltage applied after a ramp of {ramp} period(s))")


def main(args=None) -> None:
    # DDS discovery is fixed in rclpy.init: on a hardware backend, limit it first
    global _discovery
    _discovery = discovery.limit_for_hardware(sys.argv if args is None else args, "plant")
    raise SystemExit(run_node(PlantNode, args))


if __name__ == "__main__":
    main()
