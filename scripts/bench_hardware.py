#!/usr/bin/env python3
"""The hardware path in closed loop, recorded and scored: plant (backend pi_gcs) ↔ GCS
emulator (realistic stage, in this process), controller (law pid_ff, position only,
config/controller/pid_ff_1khz.yaml) and trajectory (a 10 µm step) in real time, started
by scripts/run_experiment.sh with the recorder (-r), then the bag scored by `metrics`.

Prints, per run: the plant loop's rate and jitter (from the measured_state stamps in
the bag), the controller's rate and jitter (its timing file), the plant's latency
(measurement → write, and the command's age at arrival; from the plant's /diagnostics
windows in the bag: median of the windows' p50, largest p99, largest max), the step
metrics, and whether every voltage the emulator received was within its limits and
the slew limit. Runs at 1 kHz without and with the real-time options (plant:
SCHED_FIFO, CPU affinity, mlockall, gc freeze; a refused option is reported), in the
same invocation, then the rates of --scan without them; "holds" means the plant's
rate is within 2 % of the stated one and its p99 jitter below one period.

The emulator stands in for the controller, which answers from a processor of its
own: its threads run SCHED_FIFO at --emulator-fifo (default 60; 0: off) on CPU 0,
the one the plant's rt options leave free (it is pinned to CPU 1), so on a loaded
machine the replies are not held up by the scheduler (what it got is printed per run). The pi_gcs path costs one GCS round trip per period: the position
query with its ERR? (pi_gcs.error_check_periods, default 1); voltages go out without
waiting.

    .venv/bin/python scripts/bench_hardware.py [--duration S] [--scan 500,1000,2000]
                                               [--emulator-fifo 60] [--out DIR] [--keep]

Figures depend on the machine and its load: compare the runs of one invocation.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pea_stage.backends.gcs_emulator import GcsEmulator, voltage_violations  # noqa: E402

LIMITS = (-4.0, 20.0)
RT_ON = {"rt.sched_fifo_priority": 50, "rt.cpu_affinity": "1", "rt.lock_memory": True,
         "rt.gc": "freeze"}


def _yaml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    return repr(value)


def preset(rate_hz: float, port: int, duration: float, rt: bool, slew: float) -> str:
    """The run's parameters file: plant, controller (pid_ff_1khz.yaml, at rate_hz) and
    trajectory."""
    controller = (ROOT / "config" / "controller" / "pid_ff_1khz.yaml").read_text()
    controller = controller.replace("rate_hz: 1000.0", f"rate_hz: {rate_hz}")
    # the tuned derivative filter (167 Hz) must stay below Nyquist at a low rate
    cutoff = re.search(r"derivative_cutoff_hz: ([0-9.eE+-]+)", controller)
    if cutoff and float(cutoff.group(1)) >= 0.4 * rate_hz:
        controller = controller.replace(cutoff.group(0),
                                        f"derivative_cutoff_hz: {0.4 * rate_hz:g}")
    controller += "    timing: realtime\n    measurement_timeout_periods: 50\n"
    plant = {"timing": "realtime", "rate_hz": rate_hz, "backend": "pi_gcs",
             "pi_gcs.port": port, "pi_gcs.max_rate_hz": max(rate_hz, 1000.0),
             "pi_gcs.timeout_s": 0.25, "u_min": LIMITS[0], "u_max": LIMITS[1],
             "safety.slew_rate": slew, "diagnostics_period": 0.5, **(RT_ON if rt else {})}
    trajectory = {"timing": "realtime", "experiment": "step", "sample_rate_hz": rate_hz,
                  "start_delay": 0.5, "chunk_duration": 0.02, "step.amplitude_um": 10.0,
                  "step.duration": duration}
    lines = [controller.rstrip("\n")]
    for node, values in (("plant", plant), ("trajectory", trajectory)):
        lines += [f"{node}:", "  ros__parameters:"]
        lines += [f"    {key}: {_yaml_value(value)}" for key, value in values.items()]
    return "\n".join(lines) + "\n"


def _stamps_s(bag: Path) -> tuple[np.ndarray, list[dict]]:
    """measured_state stamps (s) and the plant's backend diagnostics from the bag
    (BagError naming the topic if the bag holds no measurement)."""
    from pea_stage.recording.reader import open_bag
    from pea_stage.recording.runs import measured_states

    recorded = open_bag(bag)
    stamps = measured_states(recorded).stamp_ns * 1e-9
    diagnostics = []
    if "/diagnostics" in recorded.topics:
        for msg in recorded.messages("/diagnostics"):
            for status in msg.status:
                if status.name.endswith("plant: backend"):
                    diagnostics.append({kv.key: kv.value for kv in status.values})
    return stamps, diagnostics


def _latency(diagnostics: list[dict]) -> dict:
    out = {}
    for key in ("measurement_to_write_us", "command_age_us"):
        p50 = [float(d[f"{key}_p50"]) for d in diagnostics if f"{key}_p50" in d]
        p99 = [float(d[f"{key}_p99"]) for d in diagnostics if f"{key}_p99" in d]
        top = [float(d[f"{key}_max"]) for d in diagnostics if f"{key}_max" in d]
        if p50:
            out[key] = (float(np.median(p50)), max(p99), max(top))
    return out


def run_once(rate_hz: float, duration: float, out: Path, *, rt: bool = False,
             slew: float = 1.0e4, emulator_fifo: int = 60) -> dict:
    """One recorded closed-loop run; its figures (see the module's text)."""
    out.mkdir(parents=True, exist_ok=True)
    bag = out / "bag"
    with GcsEmulator("realistic", port=0, rate_hz=10_000.0, servo_on=True,
                     limits=LIMITS, sched_fifo_priority=emulator_fifo,
                     cpu_affinity=(0,) if emulator_fifo and (os.cpu_count() or 1) > 1
                     else ()) as emulator:
        params = out / "params.yaml"
        params.write_text(preset(rate_hz, emulator.address[1], duration, rt, slew))
        env = dict(os.environ, PYTHON=sys.executable, PEA_STAGE_PROGRESS="off")
        result = subprocess.run(
            ["bash", str(ROOT / "scripts" / "run_experiment.sh"), "-p", str(params),
             "-o", str(out), "-r", str(bag), "-t", "120"],
            cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
        records = emulator.voltage_log()
        status = emulator.status()
    figures: dict = {"rate_hz": rate_hz, "rt": rt, "returncode": result.returncode,
                     "stderr": result.stderr[-2000:], "emulator_fifo": status["sched_fifo"]}
    if result.returncode != 0 or not bag.exists():
        return figures
    stamps, diagnostics = _stamps_s(bag)
    periods = np.diff(stamps)
    jitter = np.abs(periods - 1.0 / rate_hz) * 1e6
    figures["plant_rate_hz"] = (stamps.size - 1) / (stamps[-1] - stamps[0])
    figures["plant_jitter_us"] = (float(np.percentile(jitter, 50)),
                                  float(np.percentile(jitter, 99)), float(jitter.max()))
    figures["latency_us"] = _latency(diagnostics)
    figures["rt_outcomes"] = {k: v for k, v in (diagnostics[-1] if diagnostics else {}).items()
                              if k.startswith("rt.")}
    timing = out / "samples.csv.timing.json"
    if timing.exists():
        figures["controller"] = json.loads(timing.read_text())
    metrics = subprocess.run([sys.executable, "-m", "pea_stage.tools.metrics", str(bag)],
                             cwd=ROOT, capture_output=True, text=True, timeout=300)
    figures["metrics"] = metrics.stdout or f"metrics exit {metrics.returncode}: " \
        f"{metrics.stderr.strip()[-500:]}"
    figures["voltage_violations"] = voltage_violations(
        records, low=LIMITS[0], high=LIMITS[1], max_step=slew / rate_hz * (1 + 1e-9))
    figures["voltages_received"] = len(records)
    period_us = 1e6 / rate_hz
    figures["holds"] = bool(abs(figures["plant_rate_hz"] / rate_hz - 1) <= 0.02
                            and figures["plant_jitter_us"][1] < period_us)
    return figures


def describe(f: dict) -> str:
    head = f"{f['rate_hz']:g} Hz, rt options {'on' if f['rt'] else 'off'}: "
    if f["returncode"] != 0 or "plant_rate_hz" not in f:
        return head + f"run failed (exit {f['returncode']}): {f['stderr'][-400:]}"
    j = f["plant_jitter_us"]
    lines = [head + f"plant {f['plant_rate_hz']:.1f} Hz, jitter p50/p99/max "
             f"{j[0]:.0f}/{j[1]:.0f}/{j[2]:.0f} µs ({'holds' if f['holds'] else 'does NOT hold'})"]
    c = f.get("controller")
    if c:
        lines.append(f"  controller {c['achieved_rate_hz']:.1f} Hz, jitter p50/p99/max "
                     f"{c['jitter_p50_us']:.0f}/{c['jitter_p99_us']:.0f}/"
                     f"{c['jitter_max_us']:.0f} µs, overruns {c['overruns']}")
    for key, (p50, p99, top) in f["latency_us"].items():
        lines.append(f"  {key}: p50 {p50:.0f} µs, p99 {p99:.0f} µs, max {top:.0f} µs")
    for key, value in f["rt_outcomes"].items():
        lines.append(f"  {key}: {value}")
    lines.append(f"  emulator: {f['voltages_received']} voltages received, "
                 f"{len(f['voltage_violations'])} outside the limits or the slew limit; "
                 f"SCHED_FIFO {f['emulator_fifo']}")
    lines.append("  metrics:\n" + "\n".join("    " + l for l in f["metrics"].splitlines()))
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=10.0, help="s of the step")
    parser.add_argument("--scan", default="500,1000,2000",
                        help="rates (Hz) to try without rt options, comma-separated")
    parser.add_argument("--emulator-fifo", type=int, default=60, metavar="PRIORITY",
                        help="the emulator's connection threads under SCHED_FIFO at this "
                             "priority (default %(default)s; 0: off)")
    parser.add_argument("--out", type=Path, default=None, help="keep the runs here")
    parser.add_argument("--keep", action="store_true", help="keep the temporary runs")
    args = parser.parse_args(argv)
    base = args.out or Path(tempfile.mkdtemp(prefix="bench_hardware_"))
    runs = [(1000.0, False), (1000.0, True)]
    runs += [(float(r), False) for r in args.scan.split(",") if r and float(r) != 1000.0]
    results = []
    for rate, rt in runs:
        f = run_once(rate, args.duration, base / f"{rate:g}hz_{'rt' if rt else 'plain'}",
                     rt=rt, emulator_fifo=args.emulator_fifo)
        results.append(f)
        print(describe(f), flush=True)
    held = [f["rate_hz"] for f in results if f.get("holds") and not f["rt"]]
    print(f"highest rate held without rt options: {max(held):g} Hz" if held
          else "no rate held")
    if args.out is None and not args.keep:
        shutil.rmtree(base, ignore_errors=True)
    else:
        print(f"runs kept in {base}")
    return 0 if all(f["returncode"] == 0 for f in results) else 1


if __name__ == "__main__":
    raise SystemExit(main())
