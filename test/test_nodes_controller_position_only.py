"""The controller on a position-only measurement (measured_state with velocity = []).

The test process plays the plant. Real time: a law that needs a measured velocity
(ntsmc) is refused with one error line, the safe voltage on /command and diagnostics
ERROR, without crashing; a refused live change keeps it; switching ``law`` to
robust_ntsmc restores the loop; malformed measurements are still rejected. Lockstep:
robust_ntsmc from its params file closes the loop on the nominal stage from the
position alone, sample for sample equal to the offline simulate_position_feedback.
The controller runs in the root namespace so that the params files load as they are
(their section is ``controller:``); the test process has a ROS domain of its own.
"""

import dataclasses
import math
import time

import pytest
import yaml

from nodes_support import ROOT, Listener, start_node, stop, wait_for_line

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

SAFE = 1.5  # V
STATIC_GAIN = 58.76e6 / 1.076e7  # b0/a0, µm/V: the fake plant of the real-time test
TARGET_UM = 2.0
PARAMS_1KHZ = ROOT / "config" / "controller" / "robust_ntsmc_1khz.yaml"
PARAMS_10KHZ = ROOT / "config" / "controller" / "robust_ntsmc_10khz.yaml"


def _set(listener, name, value):
    """Set a string or double parameter of the controller; its result."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    parameter = Parameter(name=name, value=ParameterValue(
        type=ParameterType.PARAMETER_STRING, string_value=value)
        if isinstance(value, str) else ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE, double_value=value))
    # a value set twice builds the same law: safe to send again
    return listener.call(SetParameters, "/controller/set_parameters",
                         SetParameters.Request(parameters=[parameter])).results[0]


def _measurement_status(diagnostics):
    for array in reversed(diagnostics):
        for status in array.status:
            if status.name == "/controller: measurement":
                return status
    return None


@pytest.fixture()
def realtime_rig(tmp_path):
    """Controller: the 1 kHz robust params file, law ntsmc, real time. Fake plant: a
    static stage y = (b0/a0)·u measured by position alone, published every 5 ms."""
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from pea_stage.nodes.common import LATCHED_QOS, SAMPLE_QOS

    log = tmp_path / "controller.log"
    # a 5 s measurement timeout: the switch to robust_ntsmc below holds the loop while
    # numba loads (0.7 s quiet, longer beside a CPU hog; docs/ros_interface.md), and that
    # must not become the reason the recovery line names
    node = start_node("controller", "--params-file", str(PARAMS_1KHZ), "-p", "law:=ntsmc",
                      "-p", "timing:=realtime", "-p", "safe_output:=fixed",
                      "-p", f"safe_voltage:={SAFE}",
                      "-p", "measurement_timeout_periods:=5000", log=log)
    listener = Listener("fake_position_only_plant")
    commands = listener.collect(JointState, "/command", SAMPLE_QOS)
    diagnostics = listener.collect(DiagnosticArray, "/diagnostics")
    state_pub = listener.node.create_publisher(JointState, "/measured_state", SAMPLE_QOS)
    reference_pub = listener.node.create_publisher(JointTrajectory, "/reference", LATCHED_QOS)
    assert wait_for_line(log, "started", timeout=60), log.read_text()
    mode = {"what": "position_only"}

    def publish_state():
        u = commands[-1].effort[0] if commands else 0.0
        msg = JointState(name=["stage_x"])
        msg.header.stamp = listener.node.get_clock().now().to_msg()
        msg.position, msg.velocity = {
            "position_only": ([STATIC_GAIN * u * 1e-6], []),
            "nan": ([math.nan], []),
            "length": ([STATIC_GAIN * u * 1e-6], [0.0, 0.0]),
        }[mode["what"]]
        state_pub.publish(msg)

    listener.node.create_timer(0.005, publish_state)
    # measurements before the reference: "no reference yet" first, then (within the
    # 1 s log throttle of transient faults) the refusal, which must still be logged
    assert wait_for_line(log, "safe output (1.5 V): no reference yet"), log.read_text()
    reference = JointTrajectory(joint_names=["stage_x"])
    reference.header.stamp = listener.node.get_clock().now().to_msg()
    reference.points = [JointTrajectoryPoint(positions=[TARGET_UM * 1e-6], velocities=[0.0],
                                             accelerations=[0.0])]
    reference_pub.publish(reference)  # hold 2 µm from now on
    yield node, listener, mode, commands, diagnostics, log
    listener.close()
    assert stop(node) == 0, log.read_text()


def test_a_velocity_law_is_refused_on_position_only_and_switching_law_restores_the_loop(
        realtime_rig):
    from diagnostic_msgs.msg import DiagnosticStatus

    node, listener, mode, commands, diagnostics, log = realtime_rig
    refusal = ("law ntsmc needs a measured velocity; measured_state carries position only "
               "(a position-only plant): use law robust_ntsmc, pid_ff, irc_pi or sign_smc")

    def status_is(level, text, timeout=30):
        ok = listener.wait(lambda: (s := _measurement_status(diagnostics)) is not None
                           and s.level == level and text in s.message, timeout)
        assert ok, (level, text, _measurement_status(diagnostics))

    def commands_from_now():
        with listener.lock:
            return len(commands)

    def in_a_row(start, predicate, count=5, timeout=15):
        def run():
            flags = [predicate(c.effort[0]) for c in commands[start:]]
            return any(all(flags[i:i + count]) for i in range(max(0, len(flags) - count + 1)))
        assert listener.wait(run, timeout), [c.effort[0] for c in commands[start:]][-20:]

    # ntsmc on position only: ERROR with the reason, the safe voltage, one error line
    status_is(DiagnosticStatus.ERROR, refusal)
    in_a_row(commands_from_now(), lambda u: u == SAFE)
    assert wait_for_line(log, f"safe output ({SAFE} V): {refusal}"), log.read_text()
    text = log.read_text()
    assert text.count("needs a measured velocity") == 1, text
    assert node.poll() is None

    # a live change that fails validation keeps the last good law (a pid_ff filter
    # cut-off of 1459 Hz is above the 500 Hz Nyquist frequency of the 1 kHz loop; ntsmc
    # does not use it, so setting it first is accepted)
    assert _set(listener, "pid_ff.derivative_cutoff_hz", 1459.0).successful
    result = _set(listener, "law", "pid_ff")
    assert not result.successful and "pid_ff.derivative_cutoff_hz" in result.reason
    start = commands_from_now()
    in_a_row(start, lambda u: u == SAFE)
    assert _measurement_status(diagnostics).level == DiagnosticStatus.ERROR

    # the robust law estimates what it needs: the loop closes on the static stage
    result = _set(listener, "law", "robust_ntsmc")
    assert result.successful, result.reason
    status_is(DiagnosticStatus.OK, "ok")
    start = commands_from_now()
    in_a_row(start, lambda u: math.isfinite(u) and -4.0 <= u <= 20.0
             and abs(STATIC_GAIN * u - TARGET_UM) < 0.02, count=20, timeout=30)
    with listener.lock:
        controlled = [c.effort[0] for c in commands[start:]]
    assert all(math.isfinite(u) and -4.0 <= u <= 20.0 for u in controlled)
    assert "controlling (law ntsmc needs a measured velocity" in log.read_text()

    # malformed measurements are still rejected, then control resumes
    for what, reason in (("nan", "NaN or inf"), ("length", "wrong array length"),
                         ("position_only", "ok")):
        mode["what"] = what
        status_is(DiagnosticStatus.OK if what == "position_only" else DiagnosticStatus.ERROR,
                  reason)
        start = commands_from_now()
        if what == "position_only":
            in_a_row(start, lambda u: abs(STATIC_GAIN * u - TARGET_UM) < 0.02)
        else:
            in_a_row(start, lambda u: u == SAFE)
    assert node.poll() is None


def test_robust_ntsmc_closes_a_lockstep_loop_from_position_alone_as_offline(tmp_path):
    """10 µm step for 0.1 s at 10 kHz on the nominal stage, the plant publishing
    position only: every command equals the offline position-feedback loop's."""
    import numpy as np
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    from builtin_interfaces.msg import Duration

    from pea_stage.core.closed_loop import MeasuredStage, simulate_position_feedback
    from pea_stage.core.model import SimulatedStage, StageModel
    from pea_stage.core.reference import StepReference
    from pea_stage.core.robust_ntsmc import ROBUST_10KHZ, RobustNtsmc
    from pea_stage.nodes.common import LATCHED_QOS, SAMPLE_QOS

    period_ns, samples, start_ns = 100_000, 1000, 1_000_000_000
    reference = StepReference(10.0, duration=samples * 1e-4)
    # the law of the params file the node loads (the tuned design over ROBUST_10KHZ)
    document = yaml.safe_load(PARAMS_10KHZ.read_text())["/**/controller"]["ros__parameters"]
    design = dataclasses.replace(ROBUST_10KHZ, **document["robust"])
    offline = simulate_position_feedback(
        RobustNtsmc(design, StageModel(), period=1e-4, u_min=-4.0, u_max=20.0,
                    slew_rate=1e4),
        reference, MeasuredStage(SimulatedStage(period=1e-4)), period=1e-4)
    assert not offline.diverged

    log = tmp_path / "controller.log"
    node = start_node("controller", "--params-file", str(PARAMS_10KHZ), log=log)
    listener = Listener("fake_lockstep_plant")
    stage = SimulatedStage(period=1e-4)
    got: dict[int, float] = {}
    sent = {"k": 0, "wall": time.monotonic()}
    state_pub = listener.node.create_publisher(JointState, "/measured_state", SAMPLE_QOS)
    reference_pub = listener.node.create_publisher(JointTrajectory, "/reference", LATCHED_QOS)

    def publish_state():
        k = sent["k"]
        msg = JointState(name=["stage_x"], position=[stage.x * 1e-6], velocity=[])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(start_ns + k * period_ns,
                                                                 1_000_000_000)
        sent["wall"] = time.monotonic()
        state_pub.publish(msg)

    def on_command(msg):
        k = (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec - start_ns) \
            // period_ns
        if k != sent["k"] or k in got:
            return
        with listener.lock:
            got[k] = msg.effort[0]
        if k < samples:
            stage.advance(msg.effort[0])
            sent["k"] = k + 1
            publish_state()

    def resend():  # before the controller has matched, or a lost message
        if len(got) <= samples and time.monotonic() - sent["wall"] > 0.5:
            publish_state()

    listener.node.create_subscription(JointState, "/command", on_command, SAMPLE_QOS)
    try:
        assert wait_for_line(log, "started", timeout=60), log.read_text()
        chunk = JointTrajectory(joint_names=["stage_x"])
        chunk.header.stamp.sec = 1
        for k in range(samples + 1):
            point = reference.sample(k * 1e-4)
            chunk.points.append(JointTrajectoryPoint(
                positions=[point.position * 1e-6], velocities=[point.velocity * 1e-6],
                accelerations=[point.acceleration * 1e-6],
                time_from_start=Duration(sec=0, nanosec=k * period_ns)))
        reference_pub.publish(chunk)
        listener.node.create_timer(0.1, resend)
        assert listener.wait(lambda: len(got) == samples + 1, timeout=300), \
            (len(got), log.read_text()[-2000:])
    finally:
        listener.close()
        assert stop(node) == 0, log.read_text()
    u = np.array([got[k] for k in range(samples + 1)])
    assert np.all(np.isfinite(u)) and u.min() >= -4.0 and u.max() <= 20.0
    np.testing.assert_allclose(u, offline.u, rtol=0, atol=1e-9)
    # it tracks: within ±2 % of the step at the end, from the position alone
    assert abs(stage.x - 10.0) < 0.2
    assert "needs a measured velocity" not in log.read_text()
