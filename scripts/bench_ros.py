#!/usr/bin/env python3
"""Speed benchmark of the ROS loop (prints figures; never a timed test).

1. Bare rclpy round trip between two processes: a publisher/subscriber ping-pong of
   sensor_msgs/JointState (the size of a measured_state / command message, the QoS of
   the per-sample topics), with the default single-threaded executor and with the
   EventsExecutor the nodes spin.
2. The lockstep closed loop through plant, controller and trajectory
   (scripts/run_experiment.sh, thesis preset, 10 kHz): samples per wall second, i.e.
   plant → controller → plant round trips per second, as a ratio to 1 with the same
   executor (EventsExecutor). The machine may be shared and noisy, so 1 and 2 are
   measured in alternation, ``--rounds`` times, and each round's ratio is of the two
   figures measured one after the other; the median round is the result. Each is
   given as throughput (events per wall second) and per cycle (1 / the median period:
   what one round trip or sample costs when the process was not preempted, which
   the other loads of a shared machine do not move much).
3. Real time at 1 kHz (realtime_1khz preset, 10 s): achieved mean rate and period
   jitter p50 / p99 / max, from the controller's timing summary.

Usage: .venv/bin/python scripts/bench_ros.py [--rounds 5] [--seconds 3] [--lockstep-duration 3]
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


def rates(times_ns: list[int]) -> tuple[float, float]:
    """(mean rate, 1 / median period) of events at ``times_ns``: the first is the
    throughput, the second what one cycle costs when nothing else got the CPU (robust to
    the stalls a shared machine adds)."""
    periods = sorted(b - a for a, b in zip(times_ns, times_ns[1:]))
    mean = (len(times_ns) - 1) / ((times_ns[-1] - times_ns[0]) / 1e9)
    return mean, 1e9 / periods[len(periods) // 2]


def bare_round_trip(seconds: float, kind: str) -> tuple[float, float]:
    import rclpy
    from sensor_msgs.msg import JointState

    sys.path.insert(0, str(ROOT))
    from pea_stage.nodes.common import SAMPLE_QOS

    child = subprocess.Popen([sys.executable, __file__, "--echo", kind])
    rclpy.init()
    node = rclpy.create_node(f"bench_ping_{kind}")
    pub = node.create_publisher(JointState, "bench_ping", SAMPLE_QOS)
    count = [0]
    stamps: list[int] = []
    msg = _message()

    def on_pong(_):
        count[0] += 1
        pub.publish(msg)
        stamps.append(time.monotonic_ns())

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
        stamps.clear()
        start = time.monotonic()
        while time.monotonic() - start < seconds:
            executor.spin_once(timeout_sec=0.1)
        measured = list(stamps)
    finally:
        child.terminate()
        child.wait(10)
        node.destroy_node()
        rclpy.try_shutdown()
    return rates(measured)


def loop_rates(samples_csv: Path, warm_up: float = 1.0) -> tuple[float, float]:
    """(mean, 1 / median period) of the controller's samples (wall time of each), in
    steady state: from ``warm_up`` s after the first sample (the bare round trip, too,
    is measured after a warm-up)."""
    with open(samples_csv) as handle:
        next(handle)
        times = [int(line.rsplit(",", 1)[1]) for line in handle]
    start = times[0] + int(warm_up * 1e9)
    return rates([t for t in times if t >= start])


def run_experiment(preset: str, out: Path, *params: str) -> dict:
    cmd = [str(ROOT / "scripts" / "run_experiment.sh"), "-p", preset, "-o", str(out), "-t", "300"]
    for p in params:
        cmd += ["-s", p]
    env = dict(os.environ, PYTHON=sys.executable, PEA_STAGE_PROGRESS="off")
    subprocess.run(cmd, cwd=ROOT, env=env, check=True, stdout=subprocess.DEVNULL)
    return json.loads((out / "samples.csv.timing.json").read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--echo", choices=("single", "events"), help=argparse.SUPPRESS)
    parser.add_argument("--seconds", type=float, default=3.0,
                        help="wall seconds of each bare round-trip measurement")
    parser.add_argument("--rounds", type=int, default=5,
                        help="alternations of bare round trip and lockstep loop")
    parser.add_argument("--lockstep-duration", type=float, default=3.0,
                        help="simulated seconds of the 10 kHz lockstep step run")
    parser.add_argument("--realtime-duration", type=float, default=10.0)
    args = parser.parse_args()
    if args.echo:
        echo(args.echo)
        return
    os.environ.setdefault("ROS_DOMAIN_ID", str(40 + os.getpid() % 50))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    bare, _ = bare_round_trip(args.seconds, "single")
    print(f"bare rclpy round trip, 2 processes, JointState, default executor: "
          f"{bare:8.0f} round trips/s")
    rounds = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.rounds):
            bare_mean, bare_median = bare_round_trip(args.seconds, "events")
            out = Path(tmp) / f"lockstep{k}"
            run_experiment("thesis", out, f"trajectory:step.duration:={args.lockstep_duration}")
            loop_mean, loop_median = loop_rates(out / "samples.csv")
            rounds.append((loop_mean / bare_mean, loop_median / bare_median, loop_mean,
                           bare_mean, loop_median, bare_median))
            print(f"round {k + 1}: bare round trip (EventsExecutor) {bare_mean:6.0f} /s "
                  f"(1/median {bare_median:6.0f}), lockstep loop {loop_mean:6.0f} samples/s "
                  f"(1/median {loop_median:6.0f}): {100 * loop_mean / bare_mean:5.1f} % "
                  f"({100 * loop_median / bare_median:5.1f} % per cycle)")
        middle = len(rounds) // 2
        ratio, _, loop, bare_events, _, _ = sorted(rounds)[middle]
        _, cycle, _, _, loop_cycle, bare_cycle = sorted(rounds, key=lambda r: r[1])[middle]
        print(f"lockstep closed loop (plant+controller+trajectory, EventsExecutor), median "
              f"of {len(rounds)} rounds: {loop:6.0f} samples/s = {100 * ratio:.1f} % of the "
              f"bare round trip with the same executor measured just before it "
              f"({bare_events:.0f} /s; target >= 85 %, goal 90 %); "
              f"{100 * loop / bare:.1f} % of the default-executor bare round trip")
        print(f"  per cycle (1 / median period, what a sample costs without the stalls of a "
              f"shared machine): loop {loop_cycle:6.0f} /s = {100 * cycle:.1f} % of the bare "
              f"round trip's {bare_cycle:.0f} /s ({1e6 / loop_cycle:.0f} us per sample vs "
              f"{1e6 / bare_cycle:.0f} us per round trip)")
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
