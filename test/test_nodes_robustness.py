"""Malformed and missing measurements: safe output, diagnostics ERROR, then recovery.

The test process plays the plant: it publishes measured_state (and one reference
message) to a real-time controller and watches its commands and /diagnostics.
"""

import math
import time

import pytest

from nodes_support import Listener, start_node, stop, wait_for_line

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
        msg.position = {"good": [1e-6], "nan": [math.nan], "length": [1e-6, 2e-6]}[what]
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
    settle("silent", DiagnosticStatus.ERROR, "missing for more than 5 periods", safe=True)
    settle("good", DiagnosticStatus.OK, "ok", safe=False)
    text = log.read_text()
    assert "safe output" in text and "controlling" in text
    # the warnings are throttled: far fewer than the ~100 bad samples per phase
    assert text.count("safe output") <= 6
