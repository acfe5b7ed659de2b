#!/usr/bin/env python3
"""Recorder throughput without drops vs a bare rclpy subscriber, in one run.

A publisher in this process sends sensor_msgs/JointState (a measured_state message)
on `measured_state` at paced rates for 3 s each; in another process either a bare
rclpy subscriber (raw, counts only) or the package's recorder (raw, writes the bag)
receives them (the bare one spins rclpy's default executor, the recorder the
EventsExecutor the package's nodes use), both with the recorder's QoS (reliable, keep last 10000). For each
rate it prints sent vs received; the sustained rate is the highest with none lost.
Prints figures only. Usage: scripts/bench_recorder.py (needs rclpy; run from the repo).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RATES = (2_000, 5_000, 10_000, 20_000, 40_000)
SECONDS = 3.0
BARE = """
import sys, rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, HistoryPolicy, ReliabilityPolicy
from sensor_msgs.msg import JointState
rclpy.init()
node = rclpy.create_node("bare_subscriber")
count = [0]
def on_message(raw):
    count[0] += 1
qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000, reliability=ReliabilityPolicy.RELIABLE)
node.create_subscription(JointState, "measured_state", on_message, qos, raw=True)
try:
    rclpy.spin(node)  # the default executor; SIGTERM ends it
except (KeyboardInterrupt, ExternalShutdownException):
    pass
finally:
    print(count[0], flush=True)
"""


def _publish(node, publisher, rate: float, seconds: float) -> int:
    from sensor_msgs.msg import JointState

    message = JointState(name=["stage_x"], position=[1e-6], velocity=[0.0])
    period = 1.0 / rate
    count = int(rate * seconds)
    start = time.perf_counter()
    for k in range(count):
        while time.perf_counter() < start + k * period:
            pass
        message.header.stamp.nanosec = k % 1_000_000_000
        try:
            publisher.publish(message)
        except Exception:  # noqa: BLE001 - reliable history full: the reader fell behind
            return -count, time.perf_counter() - start  # an overrun
    return count, time.perf_counter() - start


def _wait_matched(publisher, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while publisher.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)


def _run(kind: str, rate: float, env: dict, directory: Path) -> tuple[int, int]:
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    bag = directory / f"bag_{rate}"
    if kind == "bare":
        process = subprocess.Popen([sys.executable, "-c", BARE], env=env, stdout=subprocess.PIPE,
                                   stderr=subprocess.DEVNULL, text=True)
    else:
        process = subprocess.Popen(
            [sys.executable, "-m", "pea_stage.nodes.recorder", "--ros-args", "-p", f"output:={bag}",
             "-p", "topics:=[measured_state]", "-p", "nodes:=[]", "-p", "stop_on_done:=false"],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT)
    node = rclpy.create_node("bench_publisher")
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                     reliability=ReliabilityPolicy.RELIABLE)
    publisher = node.create_publisher(JointState, "measured_state", qos)
    try:
        _wait_matched(publisher)
        sent, elapsed = _publish(node, publisher, rate, SECONDS)
        time.sleep(2.0)  # let the subscriber drain its queue
    finally:
        process.send_signal(signal.SIGTERM)
        output, _ = process.communicate(timeout=20)
        node.destroy_node()
    if kind == "bare":
        received = int(output.split()[-1])
    else:
        from pea_stage.recording.reader import open_bag

        received = open_bag(bag).message_count("/measured_state")
    return sent, received, elapsed


def bench_recorder() -> None:
    import rclpy

    env = dict(os.environ, ROS_DOMAIN_ID=str(10 + os.getpid() % 90),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    os.environ.update(ROS_DOMAIN_ID=env["ROS_DOMAIN_ID"],
                      ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    rclpy.init()
    sustained = {}
    try:
        with tempfile.TemporaryDirectory() as directory:
            for kind in ("bare", "recorder"):
                sustained[kind] = 0
                for rate in RATES:
                    sent, received, elapsed = _run(kind, rate, env, Path(directory))
                    if sent < 0:
                        print(f"{kind:8s} at {rate:6d} msg/s: the publisher's reliable history "
                              f"filled up (the reader fell behind); received {received}")
                        break
                    print(f"{kind:8s} at {rate:6d} msg/s: sent {sent} in {elapsed:.2f} s "
                          f"({sent / elapsed:.0f} msg/s), received {received}, "
                          f"lost {sent - received}")
                    if received == sent:
                        sustained[kind] = max(sustained[kind], round(sent / elapsed))
    finally:
        rclpy.shutdown()
    ratio = sustained["recorder"] / sustained["bare"] if sustained["bare"] else float("nan")
    print(f"sustained without drops: bare rclpy subscriber {sustained['bare']} msg/s, "
          f"recorder {sustained['recorder']} msg/s (ratio {ratio:.2f}); rates tried {RATES}")


if __name__ == "__main__":
    bench_recorder()
