#!/usr/bin/env python3
"""The recorder killed with SIGKILL: how much of a 2 kHz stream the bag loses, whether
the bag still opens, and what the flush period costs.

A publisher process sends sensor_msgs/JointState on ``measured_state`` at ``--rate``
(2 kHz), each stamped with its wall-clock publication time. For each of ``--kills``
trials the recorder (``python -m pea_stage.nodes.recorder``, its default
``flush_period`` unless ``--flush-period``) starts on a new bag, receives the stream
for a random 0.3–1.5 s, and is killed with SIGKILL. Per kill it prints the newest
kept message's lag before the kill, by its receive time (the bag's log time, the
recorder's wall clock) and by its publication stamp (also counting what was still
in flight), its lag behind the newest message published by the kill (the stream
lost: the same unless the publisher itself stalled just before the kill, which it
reports), and whether the bag opens with the package's reader
(:func:`pea_stage.recording.reader.open_bag`) and with ``rosbags``
(``rosbags.rosbag2.Reader``, ``rosbags.highlevel.AnyReader``), as it is and once
rewritten closed from what the package's reader recovered.

Then the cost of the flush, each period measured in the same run, alternating:
the package's writer (``BagWriter``) writing JointState messages as fast as it can
for ``--write-seconds`` (messages per CPU second, and the CPU time of a flush), and
the recorder's CPU time while it receives the stream for ``--cpu-seconds`` (% of one
core, from /proc).

Prints figures only. Usage: scripts/bench_recorder_kill.py [--kills 20] [--seed 1]
(needs rclpy; run from the repo). ROS_DOMAIN_ID: the environment's, else 10 + pid % 90.
"""

from __future__ import annotations

import argparse
import mmap
import os
import random
import signal
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from pea_stage.recording.errors import BagError  # noqa: E402
from pea_stage.recording.reader import open_bag  # noqa: E402
from pea_stage.recording.writer import TYPESTORE, BagWriter  # noqa: E402

TOPIC = "/measured_state"
MSGTYPE = "sensor_msgs/msg/JointState"
START_TIMEOUT_S = 60.0  # recorder start-up and DDS discovery on a loaded machine
PUBLISHER = """
import mmap, struct, sys, time, rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, HistoryPolicy, ReliabilityPolicy
from sensor_msgs.msg import JointState
rate = float(sys.argv[1])
with open(sys.argv[2], "r+b") as handle:  # the newest published stamp, for the bench
    newest = mmap.mmap(handle.fileno(), 8)
rclpy.init()
node = rclpy.create_node("kill_bench_publisher")
qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                 reliability=ReliabilityPolicy.RELIABLE)
publisher = node.create_publisher(JointState, "measured_state", qos)
message = JointState(name=["stage_x"], position=[1e-6], velocity=[0.0], effort=[0.0])
period = 1.0 / rate
next_at = time.monotonic()
try:
    while True:
        now = time.monotonic()
        while next_at <= now:  # every message due (catch up after a stall)
            stamp = time.time_ns()
            message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            # the stamp first: a message the recorder may have is never newer than it
            struct.pack_into("<q", newest, 0, stamp)
            publisher.publish(message)
            next_at += period
        time.sleep(max(0.0, next_at - time.monotonic()))
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""


def ros_env() -> dict:
    """The environment for the node processes: this domain, localhost discovery, the
    source tree on the path."""
    env = dict(os.environ, PYTHONUNBUFFERED="1", RCUTILS_COLORIZED_OUTPUT="0",
               RCUTILS_LOGGING_BUFFERED_STREAM="0")
    env.setdefault("ROS_DOMAIN_ID", str(10 + os.getpid() % 90))
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


class Publisher:
    """The publisher process and the stamp (ns) of the newest message it published or is
    publishing (written before the publish call, so the recorder never has a newer one)."""

    def __init__(self, rate: float, env: dict, directory: Path) -> None:
        path = directory / "newest_published"
        path.write_bytes(bytes(8))
        with open(path, "r+b") as handle:
            self._newest = mmap.mmap(handle.fileno(), 8)
        self.process = subprocess.Popen([sys.executable, "-c", PUBLISHER, str(rate), str(path)],
                                        env=env, cwd=ROOT, stdout=subprocess.DEVNULL,
                                        stderr=subprocess.DEVNULL)

    def newest_ns(self) -> int:
        while True:  # a read torn by a concurrent write differs from the next one
            first = struct.unpack_from("<q", self._newest, 0)[0]
            if struct.unpack_from("<q", self._newest, 0)[0] == first:
                return first

    def end(self) -> None:
        end(self.process)
        self._newest.close()


def _niced(increment: int):
    """A preexec_fn that changes the child's nice value (refused: left as it is)."""
    def change():
        if increment:
            try:
                os.nice(increment)
            except OSError:
                pass
    return change


def start_recorder(bag: Path, log: Path, env: dict, flush_period: float | None = None,
                   nice: int = 0) -> subprocess.Popen:
    params = ["-p", f"output:={bag}", "-p", "topics:=[measured_state]", "-p", "nodes:=[]",
              "-p", "stop_on_done:=false"]
    if flush_period is not None:
        params += ["-p", f"flush_period:={flush_period}"]
    with open(log, "w") as out:
        return subprocess.Popen(
            [sys.executable, "-m", "pea_stage.nodes.recorder", "--ros-args", *params],
            cwd=ROOT, env=env, stdout=out, stderr=subprocess.STDOUT, preexec_fn=_niced(nice))


def wait_receiving(process: subprocess.Popen, log: Path, timeout: float = START_TIMEOUT_S) -> None:
    """Until the recorder logs its first message of the stream."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if f"receiving {TOPIC}" in log.read_text(errors="replace"):
            return
        if process.poll() is not None:
            raise RuntimeError(f"the recorder exited ({process.returncode}):\n{log.read_text()}")
        time.sleep(0.02)
    raise RuntimeError(f"the recorder received nothing in {timeout:g} s:\n{log.read_text()}")


def end(process: subprocess.Popen) -> None:
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(5)


def rewrite_closed(source: Path, target: Path) -> int:
    """A closed copy of bag ``source`` (what the package's reader recovers of it) at
    ``target``, written by the package's writer; returns its message count."""
    bag = open_bag(source)
    with BagWriter(target) as writer:
        for topic, msgtype in bag.topics.items():
            connection = writer.add_connection(topic, msgtype)
            for log_ns, cdr in zip(bag.log_times(topic).tolist(), bag.raw(topic)):
                writer.write(connection, int(log_ns), bytes(cdr))
        return writer.message_count


def rosbags_reads(path: Path) -> dict[str, str]:
    """What rosbags makes of bag ``path``: 'N messages' per reader, or its error."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import Reader

    found = {}
    for name, make in (("Reader", lambda: Reader(path)), ("AnyReader", lambda: AnyReader([path]))):
        try:
            with make() as reader:
                found[name] = f"{sum(1 for _ in reader.messages())} messages"
        except Exception as error:  # noqa: BLE001 - what it raises is what is reported
            found[name] = f"{type(error).__name__}: {error}"
    return found


def kill_once(directory: Path, index: int, env: dict, rng: random.Random, publisher: Publisher,
              *, flush_period: float | None = None, rosbags: bool = True, nice: int = 0) -> dict:
    """Start the recorder on a new bag, SIGKILL it at a random instant, and read the bag."""
    bag, log = directory / f"bag_{index}", directory / f"recorder_{index}.log"
    recorder = start_recorder(bag, log, env, flush_period, nice)
    try:
        wait_receiving(recorder, log)
        time.sleep(rng.uniform(0.3, 1.5))
        killed_ns = time.time_ns()
        os.kill(recorder.pid, signal.SIGKILL)
        published_ns = publisher.newest_ns()
        recorder.wait(10)
    finally:
        end(recorder)
    result: dict = {"bag": bag, "killed_ns": killed_ns,
                    "publisher_idle_s": (killed_ns - published_ns) / 1e9}
    try:
        recovered = open_bag(bag)
        columns = recovered.columns(TOPIC)
        stamps = columns["header.stamp.sec"].astype("int64") * 1_000_000_000 + \
            columns["header.stamp.nanosec"].astype("int64")
        result.update(
            package_reader="opens", complete=recovered.complete,
            messages=recovered.message_count(TOPIC),
            receive_lag_s=(killed_ns - int(recovered.log_times(TOPIC).max())) / 1e9,
            stamp_lag_s=(killed_ns - int(stamps.max())) / 1e9,
            lost_s=(published_ns - int(stamps.max())) / 1e9)
    except (BagError, KeyError, ValueError) as error:
        result.update(package_reader=f"fails: {error}", messages=0)
    if rosbags:
        result["rosbags"] = rosbags_reads(bag)
        if result["package_reader"] == "opens":
            closed = directory / f"closed_{index}"
            result["rewritten_messages"] = rewrite_closed(bag, closed)
            result["rosbags_rewritten"] = rosbags_reads(closed)
    return result


def kill_trials(kills: int, directory: Path, *, rate: float = 2000.0, seed: int = 1,
                flush_period: float | None = None, rosbags: bool = True, report=None,
                nice: int = 0) -> list[dict]:
    """``kills`` recorder kills beside one publisher of the stream; one dict per kill.
    ``nice``: the recorder's nice increment (e.g. −10: ahead of other load)."""
    env = ros_env()
    rng = random.Random(seed)
    publisher = Publisher(rate, env, directory)
    results = []
    try:
        for index in range(kills):
            result = kill_once(directory, index, env, rng, publisher, flush_period=flush_period,
                               rosbags=rosbags, nice=nice)
            results.append(result)
            if report is not None:
                report(index, result)
    finally:
        publisher.end()
    return results


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime


def recorder_cpu(directory: Path, flush_periods: tuple[float, ...], *, rate: float = 2000.0,
                 seconds: float = 5.0, rounds: int = 3) -> dict[float, list[float]]:
    """The recorder's CPU (% of one core) while it records the stream, per flush period
    (the periods alternate, ``rounds`` times each)."""
    env = ros_env()
    publisher = Publisher(rate, env, directory)
    found: dict[float, list[float]] = {p: [] for p in flush_periods}
    try:
        for k in range(rounds):
            for period in flush_periods:
                name = f"cpu_{k}_{period:g}"
                recorder = start_recorder(directory / name, directory / f"{name}.log", env, period)
                try:
                    wait_receiving(recorder, directory / f"{name}.log")
                    time.sleep(1.0)  # past the start-up
                    cpu0, wall0 = _cpu_seconds(recorder.pid), time.monotonic()
                    time.sleep(seconds)
                    cpu1, wall1 = _cpu_seconds(recorder.pid), time.monotonic()
                finally:
                    end(recorder)
                found[period].append(100.0 * (cpu1 - cpu0) / (wall1 - wall0))
    finally:
        publisher.end()
    return found


def writer_rate(directory: Path, flush_periods: tuple[float, ...], *, seconds: float = 3.0,
                rounds: int = 3) -> tuple[dict[float, list[float]], dict[float, list[float]]]:
    """Messages per CPU second of this process that the package's writer sustains
    writing JointState messages back to back for ``seconds`` of wall time, and the CPU
    time of its flushes (ms each), per flush period (alternating, ``rounds`` times
    each). CPU time, not wall time: other load on the machine leaves it alone."""
    import numpy as np

    JointState = TYPESTORE.types[MSGTYPE]
    Header = TYPESTORE.types["std_msgs/msg/Header"]
    Time = TYPESTORE.types["builtin_interfaces/msg/Time"]
    message = JointState(header=Header(stamp=Time(sec=1, nanosec=0), frame_id=""),
                         name=["stage_x"], position=np.array([1e-6]), velocity=np.array([0.0]),
                         effort=np.array([0.0]))
    cdr = bytes(TYPESTORE.serialize_cdr(message, MSGTYPE))
    found: dict[float, list[float]] = {p: [] for p in flush_periods}
    flushes: dict[float, list[float]] = {p: [] for p in flush_periods}
    for k in range(rounds):
        for period in flush_periods:
            with BagWriter(directory / f"write_{k}_{period:g}", flush_period=period) as writer:
                flush = writer.flush

                def timed_flush(flush=flush, times=flushes[period]) -> None:
                    begin = time.process_time()
                    flush()
                    times.append(1e3 * (time.process_time() - begin))

                writer.flush = timed_flush
                connection = writer.add_connection(TOPIC, MSGTYPE)
                write, count = writer.write, 0
                start, stop = time.process_time(), time.perf_counter() + seconds
                while True:
                    for _ in range(1000):
                        write(connection, time.time_ns(), cdr)
                    count += 1000
                    if time.perf_counter() >= stop:
                        break
                elapsed = time.process_time() - start
                writer.flush = flush
            found[period].append(count / elapsed)
    return found, flushes


def spread(values: list[float]) -> str:
    return (f"min {min(values):.3f} / median {statistics.median(values):.3f} / "
            f"max {max(values):.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--kills", type=int, default=20)
    parser.add_argument("--recorder-nice", type=int, default=0,
                        help="the recorder's nice increment (-10: ahead of other load; root)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--rate", type=float, default=2000.0, help="messages/s (2000)")
    parser.add_argument("--flush-period", type=float, default=None,
                        help="the recorder's flush_period (default: its own default)")
    parser.add_argument("--compare", type=float, nargs="+", default=[0.5, 0.1],
                        help="flush periods whose cost is measured (0.5 0.1)")
    parser.add_argument("--write-seconds", type=float, default=3.0)
    parser.add_argument("--cpu-seconds", type=float, default=5.0)
    parser.add_argument("--no-cost", action="store_true", help="only the kills")
    args = parser.parse_args()

    def report(index: int, r: dict) -> None:
        line = f"kill {index + 1:2d}: "
        if r["package_reader"] == "opens":
            line += (f"{r['messages']} messages kept, newest received {r['receive_lag_s']:.3f} s "
                     f"and published {r['stamp_lag_s']:.3f} s before the kill, "
                     f"{r['lost_s']:.3f} s before the newest published one (publisher idle "
                     f"{r['publisher_idle_s']:.3f} s at the kill); package reader opens it "
                     f"(complete: {r['complete']})")
        else:
            line += f"package reader {r['package_reader']}"
        print(line, flush=True)
        if index == 0 or any(not v.endswith(" messages") for v in r.get("rosbags_rewritten", {}).values()):
            print(f"         rosbags on the killed bag: {r['rosbags']}", flush=True)
            if "rosbags_rewritten" in r:
                print(f"         rosbags on its closed rewrite ({r['rewritten_messages']} messages): "
                      f"{r['rosbags_rewritten']}", flush=True)

    with tempfile.TemporaryDirectory() as name:
        directory = Path(name)
        results = kill_trials(args.kills, directory, rate=args.rate, seed=args.seed,
                              flush_period=args.flush_period, report=report,
                              nice=args.recorder_nice)
        opened = [r for r in results if r["package_reader"] == "opens"]
        print(f"{len(opened)}/{len(results)} killed bags open with the package's reader; "
              f"{sum(1 for r in opened if not r['complete'])} of them incomplete (no footer)")
        if opened:
            print(f"newest kept message before the kill, receive time (s): "
                  f"{spread([r['receive_lag_s'] for r in opened])}")
            print(f"newest kept message before the kill, publication stamp (s): "
                  f"{spread([r['stamp_lag_s'] for r in opened])}")
            print(f"newest kept message before the newest published at the kill (s): "
                  f"{spread([r['lost_s'] for r in opened])}")
        direct = sorted({v for r in results for v in r.get("rosbags", {}).values()})
        rewritten = [r for r in results if "rosbags_rewritten" in r]
        same = sum(1 for r in rewritten if all(
            v == f"{r['rewritten_messages']} messages" for v in r["rosbags_rewritten"].values()))
        print(f"rosbags on the killed bags: {direct}")
        print(f"rosbags on their closed rewrites: {same}/{len(rewritten)} read every message")
        if args.no_cost:
            return
        periods = tuple(args.compare)
        rates, flushes = writer_rate(directory, periods, seconds=args.write_seconds)
        for period in periods:
            print(f"writer, flush_period {period:g} s: "
                  f"{statistics.median(rates[period]):.0f} messages per CPU s "
                  f"(median of {', '.join(f'{v:.0f}' for v in rates[period])}); "
                  f"{len(flushes[period])} flushes of median "
                  f"{statistics.median(flushes[period]):.2f} ms CPU")
        cpu = recorder_cpu(directory, periods, rate=args.rate, seconds=args.cpu_seconds)
        for period in periods:
            print(f"recorder at {args.rate:g} msg/s, flush_period {period:g} s: "
                  f"{statistics.median(cpu[period]):.1f} % of a core "
                  f"(median of {', '.join(f'{v:.1f}' for v in cpu[period])})")


if __name__ == "__main__":
    main()
