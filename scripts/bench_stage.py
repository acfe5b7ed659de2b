#!/usr/bin/env python3
"""Benchmark of the realistic stage. Prints measured figures; asserts nothing.

One 10 kHz run of 15 s (150,000 calls of ``advance``) per stage, open loop, driven by
the static inversion of the published complex signal (so the hysteresis moves at
every sample), with SimulatedStage as the baseline measured in the same process.
Rounds are interleaved (baseline, then each preset, repeated) so that a loaded
machine slows them alike; the figures are the median and the best round.
Target: a few seconds at most for the realistic stage's 150 k steps.

    .venv/bin/python scripts/bench_stage.py [--rounds 3] [--duration 15]
"""

from __future__ import annotations

import argparse
import statistics
import time

from pea_stage.core.model import SimulatedStage, StageModel
from pea_stage.core.reference import published_complex
from pea_stage.stages import load_stage

RATE_HZ = 10_000.0
PRESETS = ("nominal", "realistic", "realistic_delay", "realistic_mode2")


def _time_run(stage, commands: list[float]) -> float:
    advance = stage.advance
    measure = getattr(stage, "measure", None)
    start = time.perf_counter()
    if measure is None:
        for u in commands:
            advance(u)
    else:
        for u in commands:
            advance(u)
            measure()
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--duration", type=float, default=15.0, help="simulated seconds")
    args = parser.parse_args()
    model = StageModel()
    period = 1.0 / RATE_HZ
    n = int(round(args.duration * RATE_HZ))
    reference = published_complex(args.duration)
    # static inversion about mid-range: 50 µm + the complex signal (±19 µm)
    commands = [(50.0 + reference.sample(k * period).position) / model.static_gain
                for k in range(n)]
    factories = {"SimulatedStage": lambda: SimulatedStage(model, period=period)}
    for name in PRESETS:
        config = load_stage(name)
        factories[name] = lambda config=config: config.build(model, period=period)
    times: dict[str, list[float]] = {name: [] for name in factories}
    for _ in range(args.rounds):
        for name, make in factories.items():
            times[name].append(_time_run(make(), commands))
    base = statistics.median(times["SimulatedStage"])
    print(f"{n} steps ({args.duration:g} s at {RATE_HZ:g} Hz), {args.rounds} interleaved rounds"
          " (advance + measure per step):")
    for name, values in times.items():
        median = statistics.median(values)
        print(f"  {name:16s} median {median:6.3f} s = {median / n * 1e6:6.2f} µs/step "
              f"(best {min(values) / n * 1e6:6.2f}), {median / base:5.2f}x SimulatedStage")


if __name__ == "__main__":
    main()
