#!/usr/bin/env python3
"""Benchmark of recording and offline metrics. Prints figures; asserts nothing.

  1. metrics on a 60 s, 10 kHz bag (600 k samples on measured_state, command and
     controller_state: 1.8 M messages), written synthetically with the package's
     writer from an offline simulation: wall time of `metrics` (open + decode +
     metrics), with the time to merely read the file's bytes as the baseline, without
     and with its progress display.
  2. --ros: the recorder's sustained rate without drops, with a bare rclpy
     publisher -> subscriber rate measured in the same run (needs rclpy).
Target: metrics on that bag in <= 5 s; no drops at the lockstep closed-loop rate.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from pea_stage.recording.writer import TYPESTORE, BagWriter

JointState = TYPESTORE.types["sensor_msgs/msg/JointState"]
Header = TYPESTORE.types["std_msgs/msg/Header"]
Time = TYPESTORE.types["builtin_interfaces/msg/Time"]


def write_bag(path: Path, seconds: float = 60.0, rate_hz: float = 10_000.0) -> int:
    from pea_stage.core.gains import THESIS
    from pea_stage.core.ntsmc import SampledNtsmc
    from pea_stage.core.reference import sine
    from pea_stage.core.simulate import simulate_sampled

    period = 1.0 / rate_hz
    run = simulate_sampled(SampledNtsmc(THESIS, period=period), sine(10.0, 1.0, duration=seconds),
                           period=period)
    serialize = TYPESTORE.serialize_cdr
    empty = np.array([], float)
    with BagWriter(path) as writer:
        topics = [writer.add_connection(f"/{n}", "sensor_msgs/msg/JointState")
                  for n in ("measured_state", "command", "controller_state")]
        for k in range(run.t.size):
            t = 1_000_000_000 + k * int(period * 1e9)
            header = Header(stamp=Time(sec=t // 10**9, nanosec=t % 10**9), frame_id="")
            messages = (
                JointState(header=header, name=["stage_x"], position=np.array([run.x[k] * 1e-6]),
                           velocity=np.array([run.v[k] * 1e-6]), effort=empty),
                JointState(header=header, name=["stage_x"], position=empty, velocity=empty,
                           effort=np.array([run.u[k]])),
                JointState(header=header, name=["stage_x"], position=np.array([run.xd[k] * 1e-6]),
                           velocity=np.array([run.xd_dot[k] * 1e-6]),
                           effort=np.array([run.s[k] * 1e-6])),
            )
            for topic, message in zip(topics, messages):
                writer.write(topic, t, serialize(message, "sensor_msgs/msg/JointState"))
        return writer.message_count


def bench_metrics() -> None:
    with tempfile.TemporaryDirectory() as directory:
        bag = Path(directory) / "bag60s"
        start = time.perf_counter()
        count = write_bag(bag)
        written = time.perf_counter() - start
        size = sum(p.stat().st_size for p in bag.iterdir())
        start = time.perf_counter()
        for p in bag.iterdir():
            p.read_bytes()
        baseline = time.perf_counter() - start
        walls = {}
        for progress in ("off", "lines"):  # without, then with the progress display
            start = time.perf_counter()
            completed = subprocess.run(
                [sys.executable, "-m", "pea_stage.tools.metrics", str(bag), "--format", "json"],
                capture_output=True, text=True, env=dict(os.environ, PEA_STAGE_PROGRESS=progress))
            walls[progress] = time.perf_counter() - start
            if completed.returncode != 0:
                print(completed.stderr)
                return
        print(f"metrics on a 60 s 10 kHz bag ({count} messages, {size / 1e6:.1f} MB, written in "
              f"{written:.1f} s): {walls['off']:.2f} s wall including interpreter start "
              f"(target <= 5 s); reading the bytes alone {baseline * 1e3:.0f} ms; with the "
              f"progress display (lines) {walls['lines']:.2f} s")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ros", action="store_true", help="also benchmark the recorder")
    arguments = parser.parse_args()
    bench_metrics()
    if arguments.ros:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from bench_recorder import bench_recorder  # noqa: E402 - needs rclpy

        bench_recorder()
