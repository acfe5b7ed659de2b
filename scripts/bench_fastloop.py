#!/usr/bin/env python3
"""The fast loop on the wall clock, recorded through ROS, against the machine's limit.

One invocation:
1. the bare loop: the compiled pacing alone (no law, no stage, no ROS), at the
   same rate and with the same real-time options, in this process: the machine's
   limit for these deadlines;
2. the fast loop: the `stage` node (simulated `realistic` stage, the shipped robust
   law of the rate, config/controller/robust_ntsmc_<10khz|20khz|1khz>.yaml, the 10 kHz
   one at a rate without a file; the complex signal from x(0) = 5 µm, x'(0) = −2 µm/s)
   with a recorder node taking its `samples` topic into a bag;
3. the same law, stage and seed offline (the batch loop, no clock).

It prints the figures and the checks of the fast-loop issue, and writes them to
--out as JSON (keys: target_rate_hz, achieved_rate_hz, samples, late_samples,
lateness_p50_us, lateness_p99_us, lateness_max_us, bare_lateness_p99_us,
latency_p99_us, rmse_pct, offline_rmse_pct, recorded_samples, and more). Lateness
is the wake-up after each deadline; latency is measurement → write inside the loop;
RMSE is the true position's error over t ≥ 0.5 s in % of the 38 µm p-p.

    .venv/bin/python scripts/bench_fastloop.py [--duration S] [--out F.json]
        [--rate HZ] [--hog] [--keep DIR] [--priority P] [--live]

--hog runs a busy Python loop beside it (`python3 -c 'while True: pass'`). --live
runs the fast loop once more with the `live` node (Foxglove server) and a client
subscribed to all its channels, and prints the lateness p99 both ways.
Both loops pace with the spin the period gives (rt_clock.spin_ns_for: 50 µs at 10 kHz,
35 µs at 20 kHz; --spin-us sets another). Figures depend on the machine and its load:
compare the runs of one invocation.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pea_stage.analysis.steady import steady_rmse_pct  # noqa: E402
from pea_stage.backends.fastloop import bare_lateness_us  # noqa: E402
from pea_stage.backends.rt_clock import spin_ns_for  # noqa: E402
from pea_stage.core.batch.loop import simulate_batch  # noqa: E402
from pea_stage.core.model import StageModel  # noqa: E402
from pea_stage.core.laws import build_law  # noqa: E402
from pea_stage.nodes.rt_options import apply_options, tight_timer_slack  # noqa: E402
from pea_stage.nodes.trajectory import build_reference  # noqa: E402
from pea_stage.params import defaults  # noqa: E402
from pea_stage.presets import PresetError, find_law_file, flatten  # noqa: E402
from pea_stage.recording.reader import open_bag  # noqa: E402
from pea_stage.recording.samples import fast_samples  # noqa: E402
from pea_stage.stages import load_stage  # noqa: E402

LAW = "robust_ntsmc"
FALLBACK_RATE_HZ = 10_000.0  # the law file of a rate that has none
X0, V0 = 5.0, -2.0  # µm, µm/s: the published complex experiment's initial state
# the complex-signal RMSE a rate's own law file must reach, offline and in the loop (% of
# p-p): 20 kHz, the E-727's servo rate
RMSE_TARGET_PCT = {20_000.0: 0.002}


def law_file(rate_hz: float) -> Path:
    """The shipped robust law's params file at ``rate_hz`` (pea_stage.presets), or the
    10 kHz one at a rate without a file."""
    try:
        return find_law_file(LAW, rate_hz)
    except PresetError:
        return find_law_file(LAW, FALLBACK_RATE_HZ)


def spin_us_for(rate_hz: float) -> float:
    """The spin before each deadline the period gives (rt_clock.spin_ns_for), µs."""
    return spin_ns_for(int(round(1e9 / rate_hz))) / 1e3


def stage_parameters(duration: float, rate_hz: float, priority: int,
                     spin_us: float | None = None) -> dict:
    """The stage node's parameters: the shipped law's file of the rate, the complex
    signal, the spin (default: the period's)."""
    law = yaml.safe_load(law_file(rate_hz).read_text())["/**/controller"]["ros__parameters"]
    law = flatten(law)
    spin = spin_us_for(rate_hz) if spin_us is None else spin_us
    return law | {"rate_hz": rate_hz, "stage": "realistic", "experiment": "complex",
                  "complex.duration": duration, "initial_position_um": X0,
                  "initial_velocity_um_s": V0, "start_subscribers": 1,
                  "rt.sched_fifo_priority": priority, "rt.lock_memory": priority > 0,
                  "spin_us": spin, "reference_source": "parameters",
                  "exit_after_experiment": True}


rmse_pct = steady_rmse_pct  # the one formula; the run report's headline is the same


def offline_rmse_pct(params: dict) -> float:
    """The same law, stage, seed and initial state, offline (the batch loop)."""
    config = defaults("stage") | params
    law = build_law(config)
    period = 1.0 / config["rate_hz"]
    stage = load_stage(config["stage"]).build(StageModel(), period=period)
    run = simulate_batch([law], build_reference(config), [stage], period=period, x0=X0, v0=V0)
    return rmse_pct(run.t, run.x[0], run.xd[0])


def bare_p99_us(rate_hz: float, duration: float, priority: int,
                spin_us: float) -> tuple[float, list[str]]:
    """The bare loop's lateness p99 (µs) with ``spin_us``, and the outcomes of its rt
    options."""
    outcomes: list[str] = []

    def setup():
        tight_timer_slack()
        outcomes.extend(o.line() for o in apply_options(sched_fifo_priority=priority))

    lateness = bare_lateness_us(rate_hz, duration, spin_us=spin_us, thread_setup=setup)
    return float(np.percentile(lateness, 99)), outcomes


def _node(name: str, *ros_args: str, log: Path, options=()) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1", RCUTILS_LOGGING_BUFFERED_STREAM="0",
               RCUTILS_COLORIZED_OUTPUT="0")
    return subprocess.Popen([sys.executable, "-m", f"pea_stage.nodes.{name}", *options,
                             "--ros-args", *ros_args], cwd=ROOT, env=env, stdout=log.open("w"),
                            stderr=subprocess.STDOUT, start_new_session=True)


def _started(process: subprocess.Popen, log: Path, line: str, what: str) -> None:
    """Wait (60 s at most) for the node to log ``line``."""
    deadline = time.monotonic() + 60
    while line not in log.read_text():
        if process.poll() is not None or time.monotonic() > deadline:
            raise RuntimeError(f"{what} did not start: {log}")
        time.sleep(0.05)


def with_live_client(out: Path, params: dict, timeout: float) -> dict:
    """:func:`recorded_run` beside the live node, a Foxglove client subscribed to all."""
    from pea_stage.live.client import FoxgloveClient

    out.mkdir(parents=True, exist_ok=True)
    live = _node("live", log=out / "live.log", options=("--port", "0"))
    try:
        _started(live, out / "live.log", "serving on ws://", "the live node")
        url = (out / "live.log").read_text().split("serving on ", 1)[1].split()[0]
        client = FoxgloveClient(url)
        client.wait(lambda: len(client.channels) >= 7)
        client.subscribe(sorted(client.channels))
        try:
            records = recorded_run(out, params | {"start_subscribers": 2}, timeout)
            time.sleep(0.5)  # the last batches
            return records
        finally:
            client.close()
            print(f"the live client received {sum(map(len, client.messages.values()))} "
                  f"messages on {len(client.messages)} channels")
    finally:
        os.killpg(live.pid, signal.SIGTERM)
        live.wait(10)


def recorded_run(out: Path, params: dict, timeout: float) -> dict:
    """Recorder + stage node; the records found in the bag."""
    params_file = out / "params.yaml"
    params_file.write_text(yaml.safe_dump({"stage": {"ros__parameters": params}}))
    recorder = _node("recorder", "-p", f"output:={out / 'bag'}",
                     "-p", "topics:=[samples,measured_state,/diagnostics,experiment_done]",
                     log=out / "recorder.log")
    try:
        _started(recorder, out / "recorder.log", "recording to", "the recorder")
        stage = _node("stage", "--params-file", str(params_file), log=out / "stage.log")
        try:
            code = stage.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(stage.pid, signal.SIGTERM)
            stage.wait(10)
            raise RuntimeError(f"the stage node ran over {timeout:g} s: {out / 'stage.log'}")
        if code != 0:
            raise RuntimeError(f"the stage node exited {code}: {out / 'stage.log'}")
        recorder.wait(60)
    finally:
        if recorder.poll() is None:
            os.killpg(recorder.pid, signal.SIGTERM)
            recorder.wait(10)
    return fast_samples(open_bag(out / "bag"))


def figures(records: dict, rate_hz: float, threshold_us: float) -> dict:
    lateness = records["lateness_s"] * 1e6
    woke = records["t_s"] + records["lateness_s"]
    return {
        "achieved_rate_hz": float((woke.size - 1) / (woke[-1] - woke[0])),
        "late_samples": int(np.count_nonzero(lateness > threshold_us)),
        "lateness_p50_us": float(np.percentile(lateness, 50)),
        "lateness_p99_us": float(np.percentile(lateness, 99)),
        "lateness_max_us": float(lateness.max()),
        "latency_p99_us": float(np.percentile(records["latency_s"] * 1e6, 99)),
        "law_p99_us": float(np.percentile(records["law_s"] * 1e6, 99)),
        "rmse_pct": rmse_pct(records["t_s"], records["x_m"] * 1e6, records["xd_m"] * 1e6),
        "recorded_samples": int(records["k"].size),
        "faults": int(np.count_nonzero(records["fault"])),
    }


def checks(f: dict) -> list[tuple[str, bool]]:
    target = RMSE_TARGET_PCT.get(float(f["target_rate_hz"]))
    own = [] if target is None else [
        (f"RMSE <= {target:g} % offline and in the loop (the rate's target)",
         max(f["rmse_pct"], f["offline_rmse_pct"]) <= target)]
    return [
        ("achieved rate within 0.01 % of the target",
         abs(f["achieved_rate_hz"] / f["target_rate_hz"] - 1.0) <= 1e-4),
        ("lateness p99 <= 2 x bare + 10 µs",
         f["lateness_p99_us"] <= 2.0 * f["bare_lateness_p99_us"] + 10.0),
        ("latency p99 <= 20 µs", f["latency_p99_us"] <= 20.0),
        ("RMSE within 5 % of offline",
         abs(f["rmse_pct"] / f["offline_rmse_pct"] - 1.0) <= 0.05),
        ("every sample in the bag", f["recorded_samples"] == f["samples"]),
        *own,
    ]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=10.0, help="s of the complex signal")
    parser.add_argument("--rate", type=float, default=10_000.0, help="Hz")
    parser.add_argument("--priority", type=int, default=80,
                        help="SCHED_FIFO priority of both loops (0: off; refused: reported)")
    parser.add_argument("--spin-us", type=float, default=None,
                        help="µs both loops spin before each deadline (default: the "
                             "period's, rt_clock.spin_ns_for)")
    parser.add_argument("--out", type=Path, default=None, help="write the figures here (JSON)")
    parser.add_argument("--keep", type=Path, default=None, help="keep the run (bag, logs) here")
    parser.add_argument("--hog", action="store_true", help="a busy Python loop beside the run")
    parser.add_argument("--live", action="store_true",
                        help="once more with the live node and a subscribed client")
    args = parser.parse_args(argv)
    params = stage_parameters(args.duration, args.rate, args.priority, args.spin_us)
    threshold = defaults("stage")["late_threshold_us"]
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if args.hog else None
    work = args.keep or Path(tempfile.mkdtemp(prefix="bench_fastloop_"))
    if args.keep and args.keep.exists():
        parser.error(f"{args.keep} exists: give a new directory")
    work.mkdir(parents=True, exist_ok=True)
    try:
        bare, outcomes = bare_p99_us(args.rate, args.duration, args.priority, params["spin_us"])
        records = recorded_run(work, params, timeout=120.0 + 5.0 * args.duration)
        if args.live:
            live = figures(with_live_client(work / "live", params, 120.0 + 5.0 * args.duration),
                           args.rate, threshold)
    finally:
        if hog is not None:
            hog.kill()
            hog.wait()
    result = {"target_rate_hz": args.rate, "samples": int(round(args.duration * args.rate)) + 1,
              "bare_lateness_p99_us": bare, **figures(records, args.rate, threshold),
              "offline_rmse_pct": offline_rmse_pct(params), "duration_s": args.duration,
              "late_threshold_us": threshold, "hog": args.hog,
              "sched_fifo_priority": args.priority, "rt_outcomes": outcomes,
              "spin_us": params["spin_us"], "law_file": law_file(args.rate).name}
    if args.live:
        result["live"] = live
        print(f"lateness p99 / max without a live client {result['lateness_p99_us']:.1f} / "
              f"{result['lateness_max_us']:.1f} µs, with the live node and a subscribed client "
              f"{live['lateness_p99_us']:.1f} / {live['lateness_max_us']:.1f} µs (late samples "
              f"{result['late_samples']} / {live['late_samples']}; {live['recorded_samples']} "
              "samples in its bag)")
    verdicts = checks(result)
    result["checks"] = {name: ok for name, ok in verdicts}
    print(f"fast loop at {args.rate:g} Hz for {args.duration:g} s"
          f"{' beside a CPU hog' if args.hog else ''}: achieved "
          f"{result['achieved_rate_hz']:.3f} Hz, {result['samples']} samples, "
          f"{result['late_samples']} late (> {threshold:g} µs); law "
          f"config/controller/{result['law_file']}, spin {result['spin_us']:g} µs")
    print(f"  lateness p50/p99/max {result['lateness_p50_us']:.1f}/"
          f"{result['lateness_p99_us']:.1f}/{result['lateness_max_us']:.1f} µs; bare loop p99 "
          f"{bare:.1f} µs; latency p99 {result['latency_p99_us']:.1f} µs; law p99 "
          f"{result['law_p99_us']:.1f} µs")
    print(f"  complex RMSE {result['rmse_pct']:.5f} % of p-p (offline, same seed: "
          f"{result['offline_rmse_pct']:.5f} %); {result['recorded_samples']} samples in the bag")
    for line in outcomes:
        print(f"  {line}")
    for name, ok in verdicts:
        print(f"  [{'ok' if ok else 'FAILED'}] {name}")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1) + "\n")
    if args.keep is None:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
