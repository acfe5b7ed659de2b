"""Malformed and missing measurements: safe output, diagnostics ERROR, then recovery.

The test process plays the plant: it publishes measured_state (and one reference
message) to a real-time controller and watches its commands and /diagnostics.
"""

import math

import pytest

from nodes_support import Listener, start_node, stop, wait_for_line

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

NS = "/robust_stage"
SAFE = 1.5  # V


@pytest.fixture()
def rig(tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from pea_stage.nodes.common import LATCHED_QOS, SAMPLE_QOS

    log = tmp_path / "controller.log"
    node = start_node("controller", "-r", f"__ns:={NS}", "-p", "timing:=realtime",
                      "-p", "rate_hz:=100.0", "-p", "law:=pid", "-p", "safe_output:=fixed",
                      "-p", f"safe_voltage:={SAFE}", "-p", "measurement_timeout_periods:=5",
                      log=log)
    listener = Listener("fake_plant")
    commands = listener.collect(JointState, f"{NS}/command", SAMPLE_QOS)
    diagnostics = listener.collect(DiagnosticArray, "/diagnostics")
    state_pub = listener.node.create_publisher(JointState, f"{NS}/measured_state", SAMPLE_QOS)
    reference_pub = listener.node.create_publisher(JointTrajectory, f"{NS}/reference",
                                                   LATCHED_QOS)
    assert wait_for_line(log, "started"), log.read_text()
    reference = JointTrajectory(joint_names=["stage_x"])
    reference.header.stamp = listener.node.get_clock().now().to_msg()
    reference.points = [JointTrajectoryPoint(positions=[2e-6], velocities=[0.0],
                                             accelerations=[0.0])]
    reference_pub.publish(reference)  # hold 2 µm from now on

    mode = {"what": "good"}

    def publish_state():
        msg = JointState(name=["stage_x"])
        msg.header.stamp = listener.node.get_clock().now().to_msg()
        what = mode["what"]
        if what == "silent":
            return
        msg.position = {"good": [1e-6], "nan": [math.nan], "length": [1e-6, 2e-6],
                        "huge": [1e300]}[what]
        msg.velocity = [0.0] * len(msg.position)
        state_pub.publish(msg)

    listener.node.create_timer(0.005, publish_state)
    yield listener, mode, commands, diagnostics, log
    listener.close()
    assert stop(node) == 0


def latest_measurement_status(diagnostics):
    for array in reversed(diagnostics):
        for status in array.status:
            if status.name == f"{NS}/controller: measurement":
                return status
    return None


def test_bad_or_missing_measurements_give_the_safe_output_and_recover(rig):
    from diagnostic_msgs.msg import DiagnosticStatus

    listener, mode, commands, diagnostics, log = rig

    def settle(what, level, text, safe):
        mode["what"] = what
        status_ok = listener.wait(lambda: (s := latest_measurement_status(diagnostics))
                                  is not None and s.level == level and text in s.message, 15)
        assert status_ok, (what, latest_measurement_status(diagnostics))
        with listener.lock:
            start = len(commands)

        def five_in_a_row():  # tolerant of a late message or a stall of the test itself
            values = [c.effort[0] for c in commands[start:]]
            flags = [(u == SAFE) if safe else (u != SAFE and math.isfinite(u)) for u in values]
            return any(all(flags[i:i + 5]) for i in range(max(0, len(flags) - 4)))
        assert listener.wait(five_in_a_row, 10), (what, [c.effort[0] for c in commands[start:]])

    settle("good", DiagnosticStatus.OK, "ok", safe=False)
    settle("nan", DiagnosticStatus.ERROR, "NaN", safe=True)
    settle("good", DiagnosticStatus.OK, "ok", safe=False)
    settle("length", DiagnosticStatus.ERROR, "wrong array length", safe=True)
    settle("good", DiagnosticStatus.OK, "ok", safe=False)
    settle("huge", DiagnosticStatus.ERROR, "implausible position", safe=True)
    settle("good", DiagnosticStatus.OK, "ok", safe=False)
    settle("silent", DiagnosticStatus.ERROR, "missing for more than 5 periods", safe=True)
    settle("good", DiagnosticStatus.OK, "ok", safe=False)
    text = log.read_text()
    assert "safe output" in text and "controlling" in text
    # the warnings are throttled: far fewer than the ~100 bad samples per phase
    assert text.count("safe output") <= 6


def test_an_implausible_reference_is_dropped_and_the_controller_goes_on(rig):
    """One reference message: two points the controller must drop (|x| = 1e300 m, and an
    infinite velocity) and, after them, a plausible one at 4 µm. The controller's
    reference (controller_state) reaching 4 µm shows the message arrived; its never
    leaving [2, 4] µm, and a finite velocity, that the two were dropped."""
    from builtin_interfaces.msg import Duration
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from pea_stage.nodes.common import LATCHED_QOS, SAMPLE_QOS

    listener, mode, commands, diagnostics, log = rig
    states = listener.collect(JointState, f"{NS}/controller_state", SAMPLE_QOS)
    # holding the first reference (2 µm), the controller's state says so
    assert listener.wait(lambda: len(commands) > 20 and any(
        abs(s.position[0] - 2e-6) < 1e-12 for s in states[-5:]), 15), \
        ([c.effort[0] for c in commands[-5:]], [s.position[0] for s in states[-5:]])
    with listener.lock:
        first = len(states)
    mixed = JointTrajectory(joint_names=["stage_x"])
    mixed.header.stamp = listener.node.get_clock().now().to_msg()
    mixed.points = [JointTrajectoryPoint(positions=[1e300], velocities=[0.0],
                                         accelerations=[0.0]),
                    JointTrajectoryPoint(positions=[3e-6], velocities=[math.inf],
                                         accelerations=[0.0],
                                         time_from_start=Duration(nanosec=20_000_000)),
                    JointTrajectoryPoint(positions=[4e-6], velocities=[0.0],
                                         accelerations=[0.0],
                                         time_from_start=Duration(nanosec=40_000_000))]
    pub = listener.node.create_publisher(JointTrajectory, f"{NS}/reference", LATCHED_QOS)
    pub.publish(mixed)
    arrived = listener.wait(lambda: any(abs(s.position[0] - 4e-6) < 1e-12
                                        for s in states[first:]), 15)
    assert arrived, ("the reference message did not reach the controller",
                     [s.position[0] for s in states[-5:]])
    with listener.lock:
        start = len(commands)
    assert listener.wait(lambda: len(commands) > start + 20, 10)  # still controlling
    values = [c.effort[0] for c in commands[start:]]
    assert all(math.isfinite(u) and u != SAFE for u in values), values[:10]
    with listener.lock:
        seen = [(s.position[0], s.velocity[0]) for s in states[first:]]
    assert all(2e-6 - 1e-12 <= x <= 4e-6 + 1e-12 and math.isfinite(v) for x, v in seen), \
        [p for p in seen if not (2e-6 - 1e-12 <= p[0] <= 4e-6 + 1e-12 and math.isfinite(p[1]))][:5]


def test_a_law_that_raises_or_gives_nan_is_a_fault_and_restarts():
    from types import SimpleNamespace

    from pea_stage.nodes.controller import ControllerNode

    class Law:
        def __init__(self, result):
            self.result, self.resets = result, 0

        def update(self, x, v, reference):
            if isinstance(self.result, Exception):
                raise self.result
            return self.result

        def reset(self):
            self.resets += 1

    for result, text in ((OverflowError(34, "Numerical result out of range"),
                          "the law failed: OverflowError"),
                         (math.nan, "not finite"), (99.0, "")):
        law = Law(result)
        node = SimpleNamespace(law=law, fault="", controlling=True, hold=False,
                               u_min=-5.0, u_max=20.0, _no_velocity=0.0,
                               driver=SimpleNamespace(
                                   update=lambda lw, x, v, r, t: lw.update(x, v, r)))
        x, v, u, fault = ControllerNode._law_output(node, 0, (0, 1.0, 0.0, ""), None)
        assert text in fault if text else fault == ""
        assert law.resets == (1 if text else 0)
        assert u == 20.0 if not text else (u != u)
