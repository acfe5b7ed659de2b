"""A long run of the stage node: the simulated stage at 10 kHz, references streamed by
the trajectory node (the published complex signal, one trajectory after another with
a pause between), for ``--minutes`` (default 30). A benchmark, not a test.

    python scripts/soak_stage.py [--minutes 30] [--rate 10000] [--out runs/soak.json]

Measured: the stage node's resident memory (VmRSS, every 5 s) and its growth after
the first minute; every record on ``samples`` counted by a subscriber in this process
(a gap in k is a lost sample); the node's own counts (late, lost, dry) from its last
/diagnostics; trajectories run. Checks: RSS growth after the first minute < 2 MB, no
sample lost (subscriber and node), the node exits 0 on SIGTERM. Exit 1 if a check
fails.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT))

from bench_fastloop import stage_parameters  # noqa: E402

RSS_PERIOD_S = 1.0
TRAJECTORY_S = 16.0  # the published complex signal
PAUSE_S = 1.0


def done_in(log: Path) -> bool:
    """The trajectory node's experiment is over (its experiment_done published)."""
    return log.exists() and "experiment done at" in log.read_text()


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError(f"no VmRSS for {pid}")


class SampleCounter:
    """Counts the records on ``samples`` and the gaps in their k."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.serialization import deserialize_message
        from std_msgs.msg import Float64MultiArray

        from pea_stage.nodes.common import reliable_qos

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("soak_counter", context=self.context)
        self.records = self.gaps = self.lost = 0
        self.next_k = 0
        self.gap_events: list[tuple[float, int, int]] = []  # (s, expected k, received k)
        self.started = time.monotonic()
        self.diagnostics: dict[str, str] = {}

        def on_samples(data: bytes) -> None:
            msg = deserialize_message(data, Float64MultiArray)
            rows, columns = msg.layout.dim[0].size, msg.layout.dim[1].size
            first, last = msg.data[0], msg.data[(rows - 1) * columns]
            if first != self.next_k:
                self.gaps += 1
                self.lost += int(first - self.next_k)
                self.gap_events.append((round(time.monotonic() - self.started, 3),
                                        self.next_k, int(first)))
            self.next_k = int(last) + 1
            self.records += rows

        from diagnostic_msgs.msg import DiagnosticArray

        def on_diagnostics(msg) -> None:
            for status in msg.status:
                if status.name.endswith(": fast loop"):
                    self.diagnostics = {v.key: v.value for v in status.values}

        self.node.create_subscription(Float64MultiArray, "/samples", on_samples,
                                      reliable_qos(1000), raw=True)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 10)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._running = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self._running:
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self._running = False
        self._thread.join(2.0)
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def node(name: str, *args: str, log: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", f"pea_stage.nodes.{name}", "--ros-args",
                             *args], cwd=ROOT, stdout=open(log, "w"),  # noqa: SIM115
                            stderr=subprocess.STDOUT, start_new_session=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=30.0)
    p.add_argument("--rate", type=float, default=10_000.0)
    p.add_argument("--out", type=Path, default=ROOT / "runs" / "soak.json")
    args = p.parse_args(argv)
    out = args.out.parent
    out.mkdir(parents=True, exist_ok=True)
    params = stage_parameters(1.0, args.rate, 50) | {
        "reference_source": "topic", "exit_after_experiment": False, "start_subscribers": 1}
    params.pop("spin_us")
    (out / "soak_stage.yaml").write_text(yaml.safe_dump({"stage": {"ros__parameters": params}}))
    counter = SampleCounter()
    stage = node("stage", "--params-file", str(out / "soak_stage.yaml"),
                 log=out / "soak_stage.log")
    rss: list[tuple[float, float]] = []
    trajectories = 0
    start = time.monotonic()
    end = start + 60.0 * args.minutes
    next_rss = start
    trajectory = None
    log = out / "soak_trajectory_0.log"
    trajectory_deadline = math.inf
    next_trajectory = start + 3.0
    try:
        while time.monotonic() < end:
            now = time.monotonic()
            if stage.poll() is not None:
                raise RuntimeError(f"the stage node exited with {stage.returncode}: "
                                   f"{out / 'soak_stage.log'}")
            if now >= next_rss:
                rss.append((now - start, rss_mb(stage.pid)))
                next_rss += RSS_PERIOD_S
            if trajectory is not None and (done_in(log) or now > trajectory_deadline):
                trajectory.send_signal(signal.SIGTERM)  # its experiment_done is out
                trajectory.wait(30)
                trajectory = None
                next_trajectory = now + PAUSE_S
            if trajectory is None and now >= next_trajectory and now + TRAJECTORY_S + 5 < end:
                trajectories += 1
                log = out / f"soak_trajectory_{trajectories % 2}.log"
                trajectory = node("trajectory", "-p", "timing:=realtime", "-p",
                                  "experiment:=complex", "-p", f"sample_rate_hz:={args.rate}",
                                  "-p", f"complex.duration:={TRAJECTORY_S}", "-p",
                                  "start_delay:=0.3", log=log)
                trajectory_deadline = now + TRAJECTORY_S + 30.0
            time.sleep(0.2)
    finally:
        if trajectory is not None:
            trajectory.send_signal(signal.SIGTERM)
            trajectory.wait(30)
        stage.send_signal(signal.SIGTERM)
        code = stage.wait(60)
        time.sleep(1.0)
        counter.close()
    after_minute = [m for t, m in rss if t >= 60.0]
    growth = (max(after_minute) - after_minute[0]) if after_minute else float("nan")
    diag = counter.diagnostics
    result = {
        "minutes": args.minutes, "rate_hz": args.rate, "trajectories": trajectories,
        "rss_mb_first": rss[0][1] if rss else None, "rss_mb_at_1_min": after_minute[0]
        if after_minute else None, "rss_mb_max_after_1_min": max(after_minute)
        if after_minute else None, "rss_growth_after_1_min_mb": growth,
        "records_received": counter.records, "gaps": counter.gaps,
        "lost_received": counter.lost, "gap_events": counter.gap_events,
        "node_samples_total": float(diag.get("samples_total", "nan")),
        "node_lost_total": float(diag.get("lost_total", "nan")),
        "node_late_samples_total": float(diag.get("late_samples_total", "nan")),
        "node_dry_samples_total": float(diag.get("reference.dry_samples_total", "nan")),
        "node_trajectories_total": float(diag.get("reference.trajectories_total", "nan")),
        "exit_code": code, "rss_trace": rss,
    }
    checks = {"rss growth after the first minute < 2 MB": growth < 2.0,
              "no sample lost (subscriber)": counter.gaps == 0 and counter.records > 0,
              "no sample lost (node)": result["node_lost_total"] == 0,
              "exit 0 on SIGTERM": code == 0}
    result["checks"] = checks
    args.out.write_text(json.dumps(result, indent=1))
    print(json.dumps({k: v for k, v in result.items() if k != "rss_trace"}, indent=1))
    for name, ok in checks.items():
        print(f"{'PASS' if ok else 'FAIL'}  {name}")
    return 0 if all(checks.values()) else 1


if __name__ == "__main__":
    os.environ.setdefault("PEA_STAGE_PROGRESS", "off")
    raise SystemExit(main())
