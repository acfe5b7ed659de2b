"""Lockstep: a lost command does not stall the loop. The plant re-sends a state that
got no command within its resend_period; the controller, which has computed that
sample already, answers with the same command again (the law is not stepped twice),
and a reference arriving meanwhile sends nothing. The test plays the plant: it
publishes measured_state and the reference to a real controller node and counts the
commands. (Beside a CPU hog, a command published before the plant's subscription had
matched it was lost in a CI run: the step never got past its first sample.)"""

from __future__ import annotations

import time

import pytest

from nodes_support import Listener, start_node, stop, wait_for_line
from pea_stage.nodes.common import LATCHED_QOS, SAMPLE_PUBLISHER_QOS, ns_stamp, stamp_ns

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

T0_NS = 1_000_000_000  # the default clock_start
PERIOD_NS = 100_000    # the controller's default 10 kHz


def test_a_re_sent_state_gets_the_same_command_again_and_the_loop_goes_on(tmp_path):
    from builtin_interfaces.msg import Duration
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    log = tmp_path / "controller.log"
    plant = Listener("plant_stand_in")
    commands = plant.collect(JointState, "/command", SAMPLE_PUBLISHER_QOS)
    state_pub = plant.node.create_publisher(JointState, "/measured_state",
                                            SAMPLE_PUBLISHER_QOS)
    reference_pub = plant.node.create_publisher(JointTrajectory, "/reference", LATCHED_QOS)

    def reference_chunk(first: int, count: int):
        chunk = JointTrajectory(joint_names=["stage_x"], points=[
            JointTrajectoryPoint(positions=[2e-6], velocities=[0.0], accelerations=[0.0],
                                 time_from_start=Duration(nanosec=k * PERIOD_NS))
            for k in range(count)])
        chunk.header.stamp = ns_stamp(T0_NS + first * PERIOD_NS)
        return chunk

    def send_state(t_ns: int, x_m: float = 0.0) -> None:
        msg = JointState(name=["stage_x"], position=[x_m], velocity=[0.0], effort=[0.0])
        msg.header.stamp = ns_stamp(t_ns)
        state_pub.publish(msg)

    def stamps():  # (also inside plant.wait, which holds the lock: a copy, unlocked)
        return [stamp_ns(c.header.stamp) for c in list(commands)]

    node = start_node("controller", log=log)
    try:
        assert wait_for_line(log, "started", 60), log.read_text()
        reference_pub.publish(reference_chunk(0, 10))
        assert plant.wait(lambda: state_pub.get_subscription_count() > 0
                          and len(commands) == 0, 30)
        # the first state, sent until its command comes (what the plant does at start)
        deadline = time.monotonic() + 30
        while not commands and time.monotonic() < deadline:
            send_state(T0_NS)
            plant.wait(lambda: bool(commands), 0.5)
        assert stamps() and set(stamps()) == {T0_NS}, stamps()
        with plant.lock:
            first_u = commands[0].effort[0]
        time.sleep(0.3)  # any answer to a second first state is in
        sent = len(stamps())

        send_state(T0_NS)  # the plant re-sends t_0: its command was lost
        assert plant.wait(lambda: len(commands) > sent, 20), stamps()
        with plant.lock:
            again = commands[sent]
        assert stamp_ns(again.header.stamp) == T0_NS and again.effort[0] == first_u

        sent = len(stamps())
        reference_pub.publish(reference_chunk(10, 10))  # a reference alone: no command
        time.sleep(0.5)
        assert len(stamps()) == sent, stamps()

        send_state(T0_NS + PERIOD_NS, 1e-7)  # the next sample is computed as before
        assert plant.wait(lambda: stamps()[-1:] == [T0_NS + PERIOD_NS], 20), stamps()
        text = log.read_text()
        assert "the plant re-sent its measurement for t = 1.000000 s" in text, text
        assert "safe output" not in text, text
    finally:
        plant.close()
        assert stop(node) == 0, log.read_text()
