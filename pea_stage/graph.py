"""The ROS graph in one table: each node's published and subscribed topics, its
services and the backends it drives.

Pure data, no rclpy: ``scripts/draw_graph.py`` draws docs/graph.md from it, and
test/test_graph.py checks it against the nodes' own ``create_publisher`` /
``create_subscription`` / ``create_service`` calls (parsed from the sources of
:data:`NODES`' ``sources``), so the table cannot drift from the code. The contract of
each topic (units, QoS, stamps) is in docs/ros_interface.md, *Topics*.
"""

from __future__ import annotations

from typing import NamedTuple


class Endpoint(NamedTuple):
    """A topic or service: its name as the node passes it, its type, and when it exists
    (empty: always)."""

    name: str
    type: str
    when: str = ""


class GraphNode(NamedTuple):
    """One executable's side of the graph."""

    publishes: tuple[Endpoint, ...] = ()
    subscribes: tuple[Endpoint, ...] = ()
    services: tuple[Endpoint, ...] = ()
    sources: tuple[str, ...] = ()  # the modules (pea_stage/nodes/...) that make the calls
    dynamic: str = ""  # topics chosen at run time (not in the tables above), what they are
    follows_clock: str = ""  # /clock through use_sim_time (no create_subscription call)
    backends: tuple[str, ...] = ()  # the `backend` parameter's built-in values
    role: str = ""


JOINT_STATE = "sensor_msgs/msg/JointState"
TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
HEADER = "std_msgs/msg/Header"
SAMPLES = "std_msgs/msg/Float64MultiArray"
DIAGNOSTICS = "diagnostic_msgs/msg/DiagnosticArray"
CLOCK = "rosgraph_msgs/msg/Clock"
TRIGGER = "std_srvs/srv/Trigger"

NODES: dict[str, GraphNode] = {
    "plant": GraphNode(
        publishes=(Endpoint("measured_state", JOINT_STATE),
                   Endpoint("/diagnostics", DIAGNOSTICS),
                   Endpoint("/clock", CLOCK, "timing: lockstep")),
        subscribes=(Endpoint("command", JOINT_STATE),),
        services=(Endpoint("~/estop", TRIGGER), Endpoint("~/reset", TRIGGER)),
        sources=("plant.py", "plant_drivers.py"),
        backends=("sim", "pi_gcs", "nidaqmx"),
        role="the stage behind the safety layer (split loop)"),
    "controller": GraphNode(
        publishes=(Endpoint("command", JOINT_STATE),
                   Endpoint("controller_state", JOINT_STATE, "publish_controller_state"),
                   Endpoint("/diagnostics", DIAGNOSTICS)),
        subscribes=(Endpoint("measured_state", JOINT_STATE),
                    Endpoint("reference", TRAJECTORY),
                    Endpoint("experiment_done", HEADER)),
        sources=("controller.py", "controller_drivers.py"),
        role="the law at rate_hz (split loop)"),
    "trajectory": GraphNode(
        publishes=(Endpoint("reference", TRAJECTORY),
                   Endpoint("experiment_done", HEADER)),
        subscribes=(Endpoint("measured_state", JOINT_STATE,
                             "timing: realtime, wait_for_measurement"),),
        sources=("trajectory.py",),
        follows_clock="timing: lockstep",
        role="the experiment's reference"),
    "stage": GraphNode(
        publishes=(Endpoint("samples", SAMPLES),
                   Endpoint("measured_state", JOINT_STATE),
                   Endpoint("experiment_done", HEADER, "reference_source: parameters"),
                   Endpoint("/diagnostics", DIAGNOSTICS)),
        subscribes=(Endpoint("reference", TRAJECTORY, "reference_source: topic"),
                    Endpoint("experiment_done", HEADER, "reference_source: topic")),
        services=(Endpoint("~/estop", TRIGGER), Endpoint("~/stop", TRIGGER)),
        sources=("stage.py",),
        backends=("sim", "nidaqmx"),
        role="the fast loop: stage, safety and law in one compiled call"),
    "recorder": GraphNode(
        sources=("recorder.py",),
        dynamic="subscribes to its `topics` parameter (default: measured_state, command, "
                "controller_state, reference, experiment_done, /diagnostics)",
        role="rosbag2 bag, MCAP storage"),
    "replay": GraphNode(
        publishes=(Endpoint("/clock", CLOCK, "publish_clock"),),
        sources=("replay.py",),
        dynamic="publishes the topics of a bag (its `topics` parameter, remaps)",
        follows_clock="timing: clock",
        role="a bag's topics with their timing"),
    "live": GraphNode(
        subscribes=(Endpoint("samples", SAMPLES),
                    Endpoint("/diagnostics", DIAGNOSTICS),
                    Endpoint("measured_state", JOINT_STATE),
                    Endpoint("controller_state", JOINT_STATE)),
        sources=("live.py",),
        role="a Foxglove WebSocket server"),
}
"""Executable name -> its side of the graph."""

RECORDED_BY_DEFAULT = ("measured_state", "command", "controller_state", "reference",
                       "experiment_done", "/diagnostics")
"""The recorder's default ``topics`` (pea_stage.params, RECORDER; checked by the test)."""

WAYS_TO_RUN: dict[str, tuple[str, ...]] = {
    "lockstep (simulated time)": ("plant", "controller", "trajectory"),
    "real time, split": ("plant", "controller", "trajectory"),
    "fast loop": ("stage", "trajectory"),
}
"""The three ways to run the loop and the nodes each needs (recorder, replay and live
join any of them)."""


def topics() -> dict[str, str]:
    """Every topic of the table -> its type."""
    found = {}
    for node in NODES.values():
        for endpoint in node.publishes + node.subscribes:
            found.setdefault(endpoint.name, endpoint.type)
    return found


__all__ = ["Endpoint", "GraphNode", "NODES", "RECORDED_BY_DEFAULT", "WAYS_TO_RUN", "topics"]
