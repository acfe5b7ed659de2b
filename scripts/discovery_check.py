#!/usr/bin/env python3
"""Can a fresh participant see the lockstep graph while it runs? (issue 34, point 1)

Starts the bare ``plant``, ``controller`` and ``trajectory`` nodes (lockstep, the
defaults; the step made long enough to outlast the tries) from the source tree, waits
until the loop runs, then ``--tries`` times starts a fresh process that creates an
rclpy node (a new DDS participant, as ``ros2 node list --no-daemon`` does) and polls
``get_node_names_and_namespaces()`` until plant, controller and trajectory are all
seen, or ``--give-up`` s pass. Prints one line per try (the times from rclpy.init:
its node created, all three seen) and a summary; exits 0 if every try saw all three
within ``--within`` s of its node's creation (the creation itself is the probe's CPU
on a loaded machine; the summary gives both counts).

  --paused        the loop never starts (the plant holds its first sample for 9
                  subscribers): the same nodes, idle
  --env K=V       for the three nodes only (e.g. PEA_STAGE_PROMPT_ANNOUNCEMENTS=1,
                  PEA_STAGE_EXECUTOR=single, FASTDDS_BUILTIN_TRANSPORTS=UDPv4);
                  repeatable. The probes always run on Fast DDS' defaults
  --domain N      ROS_DOMAIN_ID for all (default: one from the pid, 100..199)

The discovery range is the environment's (unset: ROS' default); a test sets LOCALHOST.

Usage: .venv/bin/python scripts/discovery_check.py [--tries 20] [--within 2] [--paused]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NODES = ("plant", "controller", "trajectory")
PROGRESS = re.compile(r"progress: (\d+)/")


def probe(give_up: float, names=NODES, *, own_context: bool = False) -> dict:
    """A new participant (in a fresh process, or ``own_context``: a new rclpy Context
    of this one, shut down at the end); seconds from ``rclpy.init`` until every one of
    ``names`` is in its graph (None: not within ``give_up``), and when its node was
    created (the participant is created with the first node)."""
    import rclpy
    from rclpy.context import Context

    context = Context() if own_context else None
    start, cpu = time.monotonic(), time.process_time()
    rclpy.init(context=context)
    initialised = time.monotonic() - start
    node = rclpy.create_node(f"discovery_probe_{os.getpid()}", context=context)
    created = time.monotonic() - start
    wanted, first, seen = set(names), None, set()
    try:
        while True:
            elapsed = time.monotonic() - start
            seen = {name for name, _ in node.get_node_names_and_namespaces()} & wanted
            if seen and first is None:
                first = elapsed
            if seen == wanted or elapsed > give_up:
                break
            time.sleep(0.01)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return {"all_s": elapsed if seen == wanted else None, "first_s": first,
            "init_s": initialised, "node_s": created,
            "cpu_s": time.process_time() - cpu, "seen": sorted(seen)}


PROFILE_VARS = ("FASTDDS_DEFAULT_PROFILES_FILE", "FASTRTPS_DEFAULT_PROFILES_FILE")


def foreign_env(env: dict) -> dict:
    """``env`` without a Fast DDS profile: a participant on Fast DDS' defaults, as
    ``ros2 node list --no-daemon`` or ``ros2 bag record`` started by a user has."""
    return {k: v for k, v in env.items() if k not in PROFILE_VARS}


def probe_process(env: dict, give_up: float, count: int = 1) -> list[dict]:
    """``count`` :func:`probe` s one after the other, each a new Context, in one new
    process on Fast DDS' defaults (its start-up not counted)."""
    done = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--probe",
                           str(give_up), "--tries", str(count)], env=foreign_env(env),
                          cwd=ROOT, capture_output=True, text=True,
                          timeout=count * (give_up + 30) + 120)
    lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    if done.returncode != 0 or len(lines) != count:
        raise RuntimeError(f"probe failed ({done.returncode}, {len(lines)} of {count} "
                           f"results): {done.stderr[-2000:]}")
    return [json.loads(line) for line in lines]


def base_env(domain: int) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1",
               RCUTILS_COLORIZED_OUTPUT="0", RCUTILS_LOGGING_BUFFERED_STREAM="0")
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


class Graph:
    """The three bare nodes in lockstep, logs in ``log_dir``."""

    def __init__(self, env: dict, log_dir: Path, *, paused: bool = False,
                 duration_s: float = 600.0) -> None:
        self.log_dir = log_dir
        extra = {"plant": ["-p", "start_subscribers:=9"] if paused else [],
                 "controller": [],
                 "trajectory": ["-p", f"step.duration:={duration_s:g}"]}
        self.processes = {}
        for name in NODES:
            log = open(log_dir / f"{name}.log", "w")  # noqa: SIM115
            self.processes[name] = subprocess.Popen(
                [sys.executable, "-m", f"pea_stage.nodes.{name}", "--ros-args", *extra[name]],
                cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)

    def log(self, name: str) -> str:
        path = self.log_dir / f"{name}.log"
        return path.read_text(errors="replace") if path.exists() else ""

    def samples(self) -> int:
        """The trajectory's last progress count (0 before the first line)."""
        counts = PROGRESS.findall(self.log("trajectory"))
        return int(counts[-1]) if counts else 0

    def wait_connected(self, timeout: float = 120.0, running: bool = True) -> None:
        """Until all three logged "connected:" and (``running``) the loop has moved."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for name, process in self.processes.items():
                if process.poll() is not None:
                    raise RuntimeError(f"{name} exited {process.returncode}: "
                                       f"{self.log(name)[-2000:]}")
            if all("connected:" in self.log(n) for n in NODES) and \
                    (not running or self.samples() > 0):
                return
            time.sleep(0.1)
        raise RuntimeError("the graph did not connect: " +
                           " | ".join(self.log(n)[-500:] for n in NODES))

    def stop(self) -> None:
        for process in self.processes.values():
            if process.poll() is None:
                process.send_signal(signal.SIGTERM)
        for process in self.processes.values():
            try:
                process.wait(30)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def _s(seconds) -> str:
    return "—" if seconds is None else f"{seconds:.3f} s"


def check(tries: int = 20, within: float = 2.0, give_up: float = 5.0, *,
          paused: bool = False, node_env: dict | None = None, domain: int | None = None,
          env: dict | None = None, report=print) -> dict:
    """Start the graph, run ``tries`` probes, stop; the results."""
    domain = 100 + os.getpid() % 100 if domain is None else domain
    env = base_env(domain) if env is None else env
    graph_env = dict(env, **(node_env or {}))
    with tempfile.TemporaryDirectory(prefix="discovery_check_") as tmp:
        graph = Graph(graph_env, Path(tmp), paused=paused)
        try:
            graph.wait_connected(running=not paused)
            before = graph.samples()
            results = []
            for k in range(tries):
                result = probe_process(env, give_up)[0]
                results.append(result)
                report(f"try {k + 1:2d}: all three after {_s(result['all_s'])} (init "
                       f"{result['init_s']:.3f} s, node created {result['node_s']:.3f} s, "
                       f"cpu {result['cpu_s']:.3f} s, first seen after "
                       f"{_s(result['first_s'])}); seen {result['seen']}")
            after = graph.samples()
            if not paused and after <= before:
                raise RuntimeError(f"the loop did not run during the tries "
                                   f"({before} → {after} samples)")
        finally:
            graph.stop()
    times = [r["all_s"] for r in results]
    gaps = [None if r["all_s"] is None else r["all_s"] - r["node_s"] for r in results]
    ok = [t for t in times if t is not None and t <= within]
    summary = {"tries": tries, "within_s": within, "seen_within": len(ok),
               "seen_within_of_node": sum(g is not None and g <= within for g in gaps),
               "max_after_node_s": max((g for g in gaps if g is not None), default=None),
               "max_node_s": max(r["node_s"] for r in results),
               "never_all": sum(t is None for t in times),
               "max_s": max((t for t in times if t is not None), default=None),
               "median_s": sorted(t if t is not None else float("inf") for t in times)[tries // 2],
               "samples_during": None if paused else after - before,
               "load": os.getloadavg(), "results": results}
    return summary


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--probe", type=float, help=argparse.SUPPRESS)
    parser.add_argument("--tries", type=int, default=20)
    parser.add_argument("--within", type=float, default=2.0)
    parser.add_argument("--give-up", type=float, default=5.0)
    parser.add_argument("--paused", action="store_true")
    parser.add_argument("--env", action="append", default=[], metavar="K=V")
    parser.add_argument("--domain", type=int)
    parser.add_argument("--json", type=Path, help="write the summary here")
    args = parser.parse_args()
    if args.probe is not None:
        for _ in range(args.tries):
            print(json.dumps(probe(args.probe, own_context=True)), flush=True)
        return 0
    node_env = dict(item.split("=", 1) for item in args.env)
    summary = check(args.tries, args.within, args.give_up, paused=args.paused,
                    node_env=node_env, domain=args.domain)
    if args.json:
        args.json.write_text(json.dumps(summary, indent=1))
    load = ", ".join(f"{x:.2f}" for x in summary["load"])
    within, tries = summary["within_s"], summary["tries"]
    print(f"{summary['seen_within']}/{tries} saw all three within {within:g} s of "
          f"rclpy.init (median {summary['median_s']:.3f} s, max {_s(summary['max_s'])}), "
          f"{summary['seen_within_of_node']}/{tries} within {within:g} s of their node's "
          f"creation (at most {_s(summary['max_after_node_s'])} after it; the creation "
          f"itself took up to {summary['max_node_s']:.3f} s); {summary['never_all']} not "
          f"within {args.give_up:g} s; loop samples during the tries: "
          f"{summary['samples_during']}; load average {load}")
    return 0 if summary["seen_within_of_node"] == tries else 1


if __name__ == "__main__":
    raise SystemExit(main())
