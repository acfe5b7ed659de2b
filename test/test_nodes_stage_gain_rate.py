"""The stage node takes at most one gain change per MIN_GAIN_CHANGE_S: each rebuilds the
law in the executor's thread (15-20 ms), so a flood of valid changes (the fault
campaign's 1000 sets a second) stalled its publishing for 30 s, lost records from the
loop's ring and made every reference chunk late. A change within that time is refused
with the reason and leaves the running gains; one after it is taken. The node is built
in this process (backend sim; its loop is not started: the executor is never spun)."""

from __future__ import annotations

import time

import rclpy
from rclpy.parameter import Parameter

from pea_stage.nodes import stage


def test_a_second_gain_change_within_the_minimum_interval_is_refused_with_a_reason():
    rclpy.init(args=["--ros-args", "-p", "rt.sched_fifo_priority:=0",
                     "-p", "rt.lock_memory:=false"])
    node = None
    try:
        node = stage.StageNode()
        name = "robust.control_bandwidth_hz"

        def set_to(value):
            return node._guard._on_set([Parameter(name, value=value)])

        assert set_to(300.0).successful
        refused = set_to(310.0)  # at once: within MIN_GAIN_CHANGE_S
        assert not refused.successful
        assert name in refused.reason and "at most one gain change" in refused.reason
        assert node._guard.config[name] == 300.0
        time.sleep(stage.MIN_GAIN_CHANGE_S + 0.02)
        assert set_to(305.0).successful
        assert node._guard.config[name] == 305.0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.shutdown()
