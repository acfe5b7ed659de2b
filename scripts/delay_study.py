#!/usr/bin/env python3
"""The robust NTSMC across a known loop delay: the delay-predicting observer against
the uncompensated law and the tuned baselines (docs/robust_ntsmc.md, "Across a known
delay").

Every case is the published complex signal (from x(0) = 5 µm, x'(0) = −2 µm/s) on the
``realistic`` stage preset with the sensor delay replaced (0 … 3 samples; a fraction is
the preset's Thiran all-pass after the whole samples), 10 kHz,
position only; the laws are built from config/controller/<law>_10khz.yaml by the
controller's own builder, the robust law with ``robust.delay_samples`` set as listed
(STUDY_GAINS: the gains of a design retuned for the delay, if any, are given there and
nowhere else). Printed: RMSE and max error in % of 38 µm p-p after t = 1 s, and "lost"
when the run diverged or the max error exceeded the tracking criterion of
pea_stage.core.tuning. Then the mismatch tables (true delay 2, assumed 1 … 3; assumed 3,
true 0 … 6) and realistic_mode2 (whole delays; with and without a notch on its mode).

Usage: scripts/delay_study.py [--duration S] [--delays 0,0.5,1,1.5,2,2.5,3]
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace

import numpy as np

from pea_stage.core.batch import simulate_batch
from pea_stage.core.laws import build_law
from pea_stage.core.model import StageModel
from pea_stage.core.reference import published_complex
from pea_stage.core.tuning import DIVERGENCE_MARGIN, STABLE_MAX_ERROR_PCT
from pea_stage.stages import load_stage
from pea_stage.tools.simulate import law_config

RATE_HZ = 10_000.0
PERIOD = 1.0 / RATE_HZ
PEAK_TO_PEAK_UM = 38.0
X0_UM, V0_UM_S = 5.0, -2.0
WINDOW_START_S = 1.0
STUDY_GAINS: dict[str, float] = {}
"""Changes to the shipped robust gains for the delayed cases (empty: none needed)."""


def stage(delay: float, name: str = "realistic"):
    """The preset with its sensor delay replaced (a fraction: the preset's Thiran
    all-pass after the whole samples)."""
    config = load_stage(name)
    delay = int(delay) if float(delay).is_integer() else float(delay)
    config = config.with_parts(sensor=replace(config.sensor, delay_samples=delay))
    return config.build(StageModel(), period=PERIOD)


def laws(law: str, count: int, **overrides):
    config = law_config(law, RATE_HZ, None) | overrides
    return [build_law(config) for _ in range(count)]


def run(law_objects, delays, duration: float, name: str = "realistic"):
    """(RMSE %, max %, lost) of each law on stage ``name`` with its sensor delay."""
    reference = published_complex(duration)
    stages = [stage(d, name) for d in delays]
    result = simulate_batch(law_objects, reference, stages, period=PERIOD,
                            x0=X0_UM, v0=V0_UM_S, limit_um=_limit(reference, duration))
    window = result.t >= WINDOW_START_S - 1e-12
    rows = []
    for i in range(len(law_objects)):
        error = (result.x[i] - result.xd[i])[window]
        if result.diverged[i] or not np.all(np.isfinite(error)):
            rows.append((math.inf, math.inf, True))
            continue
        rmse = 100.0 * float(np.sqrt(np.mean(error ** 2))) / PEAK_TO_PEAK_UM
        worst = 100.0 * float(np.max(np.abs(error))) / PEAK_TO_PEAK_UM
        rows.append((rmse, worst, worst > STABLE_MAX_ERROR_PCT))
    return rows


def _limit(reference, duration: float) -> float:
    xd = [reference.sample(k * PERIOD).position for k in range(int(round(duration / PERIOD)) + 1)]
    return max(abs(v) for v in xd) + DIVERGENCE_MARGIN * PEAK_TO_PEAK_UM + abs(X0_UM)


def cell(row) -> str:
    rmse, worst, lost = row
    if not math.isfinite(rmse):
        return "diverged"
    return f"{rmse:.3f} / {worst:.2f}" + (" (lost)" if lost else "")


def robust(delays_assumed, delays_true, duration, name="realistic", notch_hz=0.0):
    objects = [build_law(law_config("robust_ntsmc", RATE_HZ, None)
                         | {f"robust.{k}": v for k, v in STUDY_GAINS.items()}
                         | {"robust.delay_samples": float(d), "robust.notch_hz": notch_hz})
               for d in delays_assumed]
    return run(objects, delays_true, duration, name)


def table(columns: dict, heads: list[str]) -> None:
    print("| law | " + " | ".join(heads) + " |")
    print("|---|" + "---|" * len(heads))
    for name, rows in columns.items():
        print(f"| {name} | " + " | ".join(cell(r) for r in rows) + " |")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=15.5)
    parser.add_argument("--delays", default="0,0.5,1,1.5,2,2.5,3")
    args = parser.parse_args(argv)
    delays = [float(d) for d in args.delays.split(",")]
    n = len(delays)
    columns = {
        "robust_ntsmc, delay_samples = true": robust(delays, delays, args.duration),
        "robust_ntsmc, delay_samples = 0": robust([0] * n, delays, args.duration),
        "pid_ff (tuned)": run(laws("pid_ff", n), delays, args.duration),
        "irc_pi (tuned)": run(laws("irc_pi", n), delays, args.duration),
    }
    print(f"Complex signal, {RATE_HZ:g} Hz, RMSE / max error % of {PEAK_TO_PEAK_UM:g} µm p-p "
          f"after {WINDOW_START_S:g} s ({args.duration:g} s run); realistic, sensor delay:")
    heads = [f"delay {d:g}" for d in delays]
    table(columns, heads)
    assumed = [1.0, 1.5, 2.0, 2.5, 3.0]
    print("\nMismatch on realistic, true sensor delay 2 samples; assumed delay_samples:")
    table({"robust_ntsmc": robust(assumed, [2] * len(assumed), args.duration)},
          [f"{a:g}" for a in assumed])
    print("\nMismatch on realistic, delay_samples = 3; true sensor delay:")
    true = [0, 1, 2, 3, 4, 5, 6]
    table({"robust_ntsmc": robust([3] * len(true), true, args.duration)},
          [f"{d}" for d in true])
    print("\nrealistic_mode2 (a 2 kHz mode in parallel), sensor delay:")
    whole = [d for d in delays if d.is_integer()]
    mode_hz = load_stage("realistic_mode2").second_mode.frequency_hz
    table({"robust_ntsmc, delay_samples = true": robust(whole, whole, args.duration,
                                                        "realistic_mode2"),
           "robust_ntsmc, delay_samples = 0": robust([0] * len(whole), whole, args.duration,
                                                     "realistic_mode2"),
           "robust_ntsmc, delay_samples = true, notch on the mode": robust(
               whole, whole, args.duration, "realistic_mode2", notch_hz=mode_hz)},
          [f"delay {d:g}" for d in whole])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
