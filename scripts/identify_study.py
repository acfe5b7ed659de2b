#!/usr/bin/env python3
"""identify on every stage preset: what it recovers against the preset's truth, and
how the robust law designed from it tracks against the law designed from the truth
(docs/identify.md; docs/robust_ntsmc.md, "A second mode").

Per preset (config/stages/, the simulated backend at 10 kHz, identify's default
experiment): the errors of a0, a1, b0 (%), the second mode (%, or found/none), the
delay (samples) and the loop width (percentage points), each against the issue's
tolerance (2 %, 15 %, 6 %, 3 %, 0.3 sample, 1.5 pp); then the complex-signal RMSE
(% of 38 µm p-p after 1 s, 15.5 s) of the robust law from identify's controller.yaml
and of the same shipped gains with the preset's true model, delay and notch, and their
ratio (target ≤ 1.2).

Usage: scripts/identify_study.py [--stages NAME ...] [--duration S]
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from pea_stage.core.batch import simulate_batch
from pea_stage.core.laws import build_law
from pea_stage.core.model import StageModel
from pea_stage.core.reference import published_complex
from pea_stage.core.stage.openloop import calibrate_loop
from pea_stage.stages import load_stage, stage_names
from pea_stage.tools import identify as tool
from pea_stage.tools.simulate import law_config

RATE_HZ = 10_000.0
PEAK_TO_PEAK_UM = 38.0
TOLERANCES = {"a0": 2.0, "a1": 15.0, "b0": 6.0, "mode": 3.0, "delay": 0.3, "loop": 1.5}
DESIGN_RATIO = 1.2


def truth(name: str, range_um) -> dict:
    config = load_stage(name)
    plant = config.model_error.apply(StageModel())
    loop = 0.0 if config.hysteresis is None else calibrate_loop(
        config, tuple(range_um), voltage_limits=config.drive.amplifier_limits_v,
        rate_hz=2000.0, cycles=3).width_pct
    mode = config.second_mode
    return {"a0": plant.a0, "a1": plant.a1, "b0": plant.b0,
            "delay": float(config.sensor.delay_samples), "loop": loop,
            "mode": None if mode is None else mode.frequency_hz}


def true_design(name: str) -> dict:
    """The shipped 10 kHz gains with the preset's true model, delay and notch."""
    true = truth(name, (0.0, 1.0)) | {"loop": None}
    config = law_config("robust_ntsmc", RATE_HZ, None)
    return config | {"model.a0": true["a0"], "model.a1": true["a1"], "model.b0": true["b0"],
                     "robust.delay_samples": true["delay"],
                     "robust.notch_hz": true["mode"] or 0.0}


def rmse(configs: list[dict], name: str, duration: float) -> list[float]:
    stages = [load_stage(name).build(StageModel(), period=1 / RATE_HZ) for _ in configs]
    run = simulate_batch([build_law(c) for c in configs], published_complex(duration), stages,
                         period=1 / RATE_HZ, x0=5.0, v0=-2.0, limit_um=100.0)
    window = run.t >= 1.0
    out = []
    for i in range(len(configs)):
        error = (run.x[i] - run.xd[i])[window]
        out.append(100 * float(np.sqrt(np.mean(error**2))) / PEAK_TO_PEAK_UM
                   if np.all(np.isfinite(error)) else math.inf)
    return out


def row(name: str, duration: float) -> tuple[str, bool]:
    with tempfile.TemporaryDirectory() as directory:
        out = Path(directory) / "id"
        result = tool.identify(name, out, plots=False)
        identified = law_config("robust_ntsmc", RATE_HZ, out / "controller.yaml")
    true = truth(name, result["loop_range_um"])
    errors = {k: 100 * (result[k] / true[k] - 1) for k in ("a0", "a1", "b0")}
    errors["delay"] = result["delay_samples"] - true["delay"]
    errors["loop"] = result["hysteresis_loop_pct"] - true["loop"]
    found = result["second_mode_hz"]
    cells, ok = [], True
    for key in ("a0", "a1", "b0"):
        ok &= abs(errors[key]) <= TOLERANCES[key]
        cells.append(f"{errors[key]:+.2f}")
    if true["mode"] is None or found is None:
        mode_ok = (true["mode"] is None) == (found is None)
        cells.append("none" if found is None else f"found {found:.0f} Hz")
    else:
        error = 100 * (found / true["mode"] - 1)
        mode_ok = abs(error) <= TOLERANCES["mode"]
        cells.append(f"{error:+.2f}")
    ok &= mode_ok
    for key, form in (("delay", "{:+.3f}"), ("loop", "{:+.2f}")):
        ok &= abs(errors[key]) <= TOLERANCES[key]
        cells.append(form.format(errors[key]))
    from_id, from_truth = rmse([identified, true_design(name)], name, duration)
    ratio = from_id / from_truth
    ok &= ratio <= DESIGN_RATIO
    cells += [f"{from_id:.4f}", f"{from_truth:.4f}", f"{ratio:.2f}", "yes" if ok else "**no**"]
    return f"| {name} | " + " | ".join(cells) + " |", ok


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stages", nargs="+", default=None, help="default: every preset")
    parser.add_argument("--duration", type=float, default=15.5, help="s (default 15.5)")
    args = parser.parse_args(argv)
    names = args.stages or [n for n in stage_names() if n != "nominal"]
    print("| stage | a0 % | a1 % | b0 % | second mode % | delay samples | loop pp | "
          "RMSE from identify % | RMSE from the truth % | ratio | within |")
    print("|---" * 11 + "|")
    failed = 0
    for name in names:
        line, ok = row(name, args.duration)
        failed += not ok
        print(line, flush=True)
    print(f"\ntolerances: a0 {TOLERANCES['a0']:g} %, a1 {TOLERANCES['a1']:g} %, b0 "
          f"{TOLERANCES['b0']:g} %, second mode {TOLERANCES['mode']:g} %, delay "
          f"{TOLERANCES['delay']:g} sample, loop {TOLERANCES['loop']:g} pp, RMSE ratio "
          f"≤ {DESIGN_RATIO:g}; {len(names) - failed} of {len(names)} presets within")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
