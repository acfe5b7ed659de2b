#!/usr/bin/env python3
"""The robust NTSMC's update() from Python: the compiled step against the same step
run as plain Python (what a machine without numba runs, and what the single-run law
computed in Python before it called the compiled kernel), in the same run.

    .venv/bin/python scripts/bench_laws.py [--calls N] [--rounds R]

Prints µs per call (median of the rounds) and the ratio. Both paths give the same
voltages to the last bit (checked here on the first 1,000 calls too).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pea_stage.core.kernels import law as kernel_law  # noqa: E402
from pea_stage.core.reference import ReferenceSample  # noqa: E402
from pea_stage.core.robust_ntsmc import ROBUST_10KHZ, RobustNtsmc  # noqa: E402


def _law() -> RobustNtsmc:
    return RobustNtsmc(ROBUST_10KHZ, period=1e-4, u_min=-4.0, u_max=20.0, slew_rate=1e4)


def _inputs(count: int):
    t = np.arange(count) * 1e-4
    return [(12.0 * math.sin(3.1 * k), ReferenceSample(12.0 * math.sin(3.1 * k), 1.0, 0.0))
            for k in t]


def compiled_calls(inputs) -> tuple[float, list[float]]:
    law = _law()
    update = law.update
    start = time.perf_counter()
    out = [update(y, math.nan, ref) for y, ref in inputs]
    return (time.perf_counter() - start) / len(inputs), out


def python_calls(inputs) -> tuple[float, list[float]]:
    law = _law()
    step, period, k = kernel_law._law_step, law.period, law.KERNEL  # the uncompiled step
    args = (law._parameters, law._flat_state, k.p_rows, k.s_rows, 0.0)
    start = time.perf_counter()
    out = [step(k.kind, y, ref.position, ref.velocity, ref.acceleration, period, *args)
           for y, ref in inputs]
    return (time.perf_counter() - start) / len(inputs), out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--calls", type=int, default=20_000)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args(argv)
    inputs = _inputs(args.calls)
    compiled_calls(inputs[:10])  # compile / load the cache outside the timing
    _, fast = compiled_calls(inputs[:1000])
    _, slow = python_calls(inputs[:1000])
    assert fast == slow, "the compiled and the Python step disagree"
    compiled = statistics.median(compiled_calls(inputs)[0] for _ in range(args.rounds))
    python = statistics.median(python_calls(inputs)[0] for _ in range(args.rounds))
    print(f"robust_ntsmc update(): compiled {compiled * 1e6:.2f} µs per call, plain Python "
          f"{python * 1e6:.2f} µs per call: {python / compiled:.1f}x "
          f"(median of {args.rounds} rounds of {args.calls} calls; identical outputs)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
