#!/usr/bin/env python3
"""Speed benchmark of the ROS loop (prints figures; never a timed test).

1. Bare rclpy round trip between two processes: a publisher/subscriber ping-pong of
   sensor_msgs/JointState (the size of a measured_state / command message) with the
   default single-threaded executor.
2. The lockstep closed loop through plant, controller and trajectory
   (scripts/run_experiment.sh, thesis preset, 10 kHz): samples per wall second,
   i.e. plant → controller → plant round trips per second; and its ratio to 1.
3. Real time at 1 kHz (realtime_1khz preset, 10 s): achieved mean rate and period
   jitter p50 / p99 / max, from the controller's timing summary.

Usage: .venv/bin/python scripts/bench_ros.py [--seconds 5] [--lockstep-duration 2]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _message():
    from sensor_msgs.msg import JointState

    msg = JointState()
    msg.name = ["stage_x"]
    msg.position = [1e-5]
    msg.velocity = [0.0]
    return msg


def _make_executor(kind: str):
    from rclpy.executors import SingleThreadedExecutor
    if kind == "events":
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    return SingleThreadedExecutor()


def echo(kind: str) -> None:
    """Child process: publish on pong every message received on ping."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from sensor_msgs.msg import JointState

    sys.path.insert(0, str(ROOT))
    from pea_stage.nodes.common import SAMPLE_QOS

    rclpy.init()
    node = rclpy.create_node("bench_echo")
    pub = node.create_publisher(JointState, "bench_pong", SAMPLE_QOS)
    node.create_subscription(JointState, "bench_ping", pub.publish, SAMPLE_QOS)
    executor = _make_executor(kind)
    executor.add_node(node)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    try:
        while not stop:
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def bare_round_trip(seconds: float, kind: str) -> float:
    import rclpy
    from sensor_msgs.msg import JointState

    sys.path.insert(0, str(ROOT))
    from pea_stage.nodes.common import SAMPLE_QOS

    child = subprocess.Popen([sys.executable, __file__, "--echo", kind])
    rclpy.init()
    node = rclpy.create_node(f"bench_ping_{kind}")
    pub = node.create_publisher(JointState, "bench_ping", SAMPLE_QOS)
    count = [0]
    msg = _message()

    def on_pong(_):
        count[0] += 1
        pub.publish(msg)

    node.create_subscription(JointState, "bench_pong", on_pong, SAMPLE_QOS)
    executor = _make_executor(kind)
    executor.add_node(node)
    try:
        while pub.get_subscription_count() == 0 or node.count_publishers("bench_pong") == 0:
            executor.spin_once(timeout_sec=0.05)
        time.sleep(0.5)
        pub.publish(msg)
        warm_until = time.monotonic() + 1.0
        while time.monotonic() < warm_until:
            executor.spin_once(timeout_sec=0.1)
        start_count, start = count[0], time.monotonic()
        while time.monotonic() - start < seconds:
            executor.spin_once(timeout_sec=0.1)
        rate = (count[0] - start_count) / (time.monotonic() - start)
    finally:
        child.terminate()
        child.wait(10)
        node.destroy_node()
        rclpy.try_shutdown()
    return rate


def run_experiment(preset: str, out: Path, *params: str) -> dict:
    cmd = [str(ROOT / "scripts" / "run_experiment.sh"), "-p", preset, "-o", str(out), "-t", "300"]
    for p in params:
        cmd += ["-s", p]
    env = dict(os.environ, PYTHON=sys.executable)
    subprocess.run(cmd, cwd=ROOT, env=env, check=True, stdout=subprocess.DEVNULL)
    return json.loads((out / "samples.csv.timing.json").read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--echo", choices=("single", "events"), help=argparse.SUPPRESS)
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--lockstep-duration", type=float, default=2.0,
                        help="simulated seconds of the 10 kHz lockstep step run")
    parser.add_argument("--realtime-duration", type=float, default=10.0)
    args = parser.parse_args()
    if args.echo:
        echo(args.echo)
        return
    os.environ.setdefault("ROS_DOMAIN_ID", str(40 + os.getpid() % 50))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    bare = bare_round_trip(args.seconds, "single")
    print(f"bare rclpy round trip, 2 processes, JointState, default executor: "
          f"{bare:8.0f} round trips/s")
    bare_events = bare_round_trip(args.seconds, "events")
    print(f"bare rclpy round trip, 2 processes, JointState, EventsExecutor:   "
          f"{bare_events:8.0f} round trips/s")
    with tempfile.TemporaryDirectory() as tmp:
        lock = run_experiment("thesis", Path(tmp) / "lockstep",
                              f"trajectory:step.duration:={args.lockstep_duration}")
        loop = lock["achieved_rate_hz"]
        print(f"lockstep closed loop (plant+controller+trajectory, EventsExecutor): "
              f"{loop:8.0f} samples/s = {100 * loop / bare:.1f} % of the default-executor "
              f"bare round trip, {100 * loop / bare_events:.1f} % of the EventsExecutor one "
              f"(target >= 80 %)")
        rt = run_experiment("realtime_1khz", Path(tmp) / "realtime",
                            "trajectory:experiment:=complex",
                            f"trajectory:complex.duration:={args.realtime_duration}")
        error = 100 * (rt["achieved_rate_hz"] / rt["target_rate_hz"] - 1)
        print(f"real time 1 kHz: achieved {rt['achieved_rate_hz']:.2f} Hz ({error:+.3f} %, "
              f"target within 0.5 %), jitter p50 {rt['jitter_p50_us']:.1f} us, "
              f"p99 {rt['jitter_p99_us']:.1f} us, max {rt['jitter_max_us']:.1f} us, "
              f"overruns {rt['overruns']} of {rt['samples']} samples")


if __name__ == "__main__":
    main()
