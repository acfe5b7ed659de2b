#!/usr/bin/env python3
"""Benchmark of the numerical core. Prints measured figures; asserts nothing.

  1. the sampled NTSMC law update: median µs per call (and p90), with a bare Python
     function call measured in the same process as the baseline;
  2. the full offline reproduction at 10 kHz (14 steps × 12 s + the 15.5 s complex
     run, sampled-data form), in one process and in two worker processes, with the
     ratio of simulated time to wall time.
Targets: law update ≤ 10 µs median; full reproduction ≤ 10 s.
"""

from __future__ import annotations

import statistics
import time
from concurrent.futures import ProcessPoolExecutor

from pea_stage.core.experiments import (
    COMPLEX_DURATION_S,
    STEP_DURATION_S,
    LoopSpec,
    complex_run,
    step_row,
)
from pea_stage.core.gains import THESIS
from pea_stage.core.ntsmc import SampledNtsmc
from pea_stage.core.reference import PUBLISHED_STEPS_UM, ReferenceSample

LOOP = LoopSpec("sampled", 10_000.0)


def _time_calls(function, args_list, repeats: int = 7) -> list[float]:
    per_call = []
    for _ in range(repeats):
        start = time.perf_counter()
        for args in args_list:
            function(*args)
        per_call.append((time.perf_counter() - start) / len(args_list) * 1e6)
    return per_call


def bench_law() -> None:
    controller = SampledNtsmc(THESIS, period=1e-4)
    samples = [(0.01 * k, 0.5 * k, ReferenceSample(10.0, 0.0, 0.0)) for k in range(20_000)]
    law = _time_calls(controller.update, samples)
    bare = _time_calls(lambda x, v, r: None, samples)
    print(f"law update (SampledNtsmc.update): median {statistics.median(law):.2f} µs/call, "
          f"max of 7 batches {max(law):.2f} µs; bare call {statistics.median(bare):.3f} µs; "
          f"ratio {statistics.median(law) / statistics.median(bare):.0f}x")


def _job(task):
    kind, amplitude = task
    if kind == "step":
        return step_row(THESIS, amplitude, LOOP)
    return complex_run(THESIS, LOOP)


def bench_reproduction() -> None:
    tasks = [("step", a) for a in PUBLISHED_STEPS_UM] + [("complex", None)]
    simulated = len(PUBLISHED_STEPS_UM) * STEP_DURATION_S + COMPLEX_DURATION_S
    start = time.perf_counter()
    for task in tasks:
        _job(task)
    serial = time.perf_counter() - start
    start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=2) as pool:
        list(pool.map(_job, tasks))
    parallel = time.perf_counter() - start
    samples = simulated * LOOP.rate_hz
    print(f"full reproduction at 10 kHz ({simulated:g} s simulated, {samples:.3g} samples): "
          f"1 process {serial:.2f} s (sim/wall {simulated / serial:.1f}, "
          f"{serial / samples * 1e6:.2f} µs/sample); 2 processes {parallel:.2f} s "
          f"(sim/wall {simulated / parallel:.1f}); speed-up {serial / parallel:.2f}x")


if __name__ == "__main__":
    bench_law()
    bench_reproduction()
