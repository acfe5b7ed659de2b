#!/usr/bin/env python3
"""Samples per second per core of the batch loop against the single-run loop.

    python scripts/bench_batch.py [--quick]

Stage ``realistic`` (hysteresis, creep, noise, ADC/DAC, slew) at 10 kHz, the complex
signal, laws robust_ntsmc (ROBUST_10KHZ) and pid_ff (config/controller/pid_ff_10khz.yaml). Every figure
is measured in this run: the single-run loop
(:func:`~pea_stage.core.closed_loop.simulate_position_feedback`, one run at a time),
then :func:`~pea_stage.core.batch.simulate_batch` with N = 1, 10, 100, 1000 runs
(each its own noise seed and gains) on the numba backend and, for N <= 10 and few
samples, the same loop uncompiled ("python", a machine without numba); numba's
compilation is timed apart, once. Time is the process's CPU time (one core: nothing
here runs threads), so the figures are per core even on a loaded machine.

The physical reference: the arithmetic itself, ARITHMETIC_OPS floating-point
operations per run and sample (an estimate counted from the kernels, see below) of
which TRANSCENDENTAL_OPS are pow/exp/log/sin/cos, run as one compiled loop over
independent runs (numba), each run's operations a dependent chain as in the loop
(every sub-step needs the last): what a sample costs with no interpreter, no
temporaries, no masks and no memory traffic.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pea_stage.core.baselines import make_baseline  # noqa: E402
from pea_stage.core.batch import available_backends, simulate_batch  # noqa: E402
from pea_stage.core.closed_loop import simulate_position_feedback  # noqa: E402
from pea_stage.core.reference import published_complex  # noqa: E402
from pea_stage.core.robust_ntsmc import ROBUST_10KHZ, RobustDesign, RobustNtsmc  # noqa: E402
from pea_stage.presets import law_gains  # noqa: E402
from pea_stage.stages import load_stage  # noqa: E402

PERIOD = 1e-4
SLEW = 1e4
# Operations per run and sample, counted from the kernels (core/kernels/) for
# realistic + robust_ntsmc: per sub-step (2 per sample) the drive ≈ 25, two Bouc–Wen
# increments ≈ 2 × 25, the disturbance 5, 6 creep modes into 2 states ≈ 24 and their
# own update ≈ 30, the two modes ≈ 40 → ≈ 175; DAC, ADC, noise ≈ 15; the ESO ≈ 44,
# the implicit feedback ≈ 20 + 3 Newton iterations × 25, the reaching step ≈ 10 +
# 3 × 20, the rest ≈ 30. Transcendental: 2 × (sin, cos, 2 log1p, 4 expm1) per sample
# in the stage, ≈ 2 + 3 × 2 pow in the feedback, 3 × 2 pow in the reaching step.
ARITHMETIC_OPS = 2 * 175 + 15 + 44 + 95 + 70 + 30
TRANSCENDENTAL_OPS = 2 * 8 + 8 + 6


def stages(count: int):
    config = load_stage("realistic")
    return [replace(config, sensor=replace(config.sensor, seed=1 + i)).build(period=PERIOD)
            for i in range(count)]


def laws(kind: str, count: int):
    if kind == "robust_ntsmc":  # without the gain adaptation (as measured before the kernels)
        design = replace(ROBUST_10KHZ, gain_adaptation_s=0.0)
        return [RobustNtsmc(replace(design, control_bandwidth_hz=240.0 + 20.0 * i / count)
                            if count > 1 else design, period=PERIOD, u_min=-4.0,
                            u_max=20.0, slew_rate=SLEW) for i in range(count)]
    gains, _ = law_gains("pid_ff", 10_000.0)
    return [make_baseline("pid_ff", {**gains, "ki": gains["ki"] * (0.9 + 0.2 * i / count)},
                          period=PERIOD) for i in range(count)]


def cpu(function) -> float:
    start = time.process_time()
    function()
    return time.process_time() - start


def single_rate(kind: str, samples: int) -> float:
    """Samples per CPU second of the single-run loop."""
    reference = published_complex(samples * PERIOD)
    law, stage = laws(kind, 1)[0], stages(1)[0]
    # warm: the stage's compiled step is loaded (or compiled) at its first advance
    simulate_position_feedback(law, published_complex(10 * PERIOD), stage, period=PERIOD)
    seconds = cpu(lambda: simulate_position_feedback(law, reference, stage, period=PERIOD))
    return (samples + 1) / seconds


def batch_rate(kind: str, count: int, samples: int, backend: str) -> float:
    reference = published_complex(samples * PERIOD)
    batch_laws, batch_stages = laws(kind, count), stages(count)
    seconds = cpu(lambda: simulate_batch(batch_laws, reference, batch_stages, period=PERIOD,
                                         backend=backend))
    return count * (samples + 1) / seconds


def arithmetic_rate(elements: int, repeats: int) -> float:
    """Run-samples per CPU second of ARITHMETIC_OPS operations in one compiled loop."""
    import numba

    mul_adds = (ARITHMETIC_OPS - TRANSCENDENTAL_OPS) // 2
    transcendental = TRANSCENDENTAL_OPS // 5

    @numba.njit(cache=False)
    def kernel(x, repeats):
        for _ in range(repeats):
            for i in range(x.shape[0]):
                v = x[i]
                for _ in range(mul_adds):
                    v = v * 0.999999 + 1e-7
                for _ in range(transcendental):
                    v = math.sin(v) + math.cos(v) + math.log1p(abs(v)) + math.expm1(-abs(v)) \
                        + abs(v) ** 0.9
                x[i] = v

    x = np.linspace(0.1, 1.0, elements)
    kernel(x, 1)  # compile
    seconds = cpu(lambda: kernel(x, repeats))
    return elements * repeats / seconds


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="N = 1, 10, 100 and fewer samples")
    args = parser.parse_args(argv)
    sizes = (1, 10, 100) if args.quick else (1, 10, 100, 1000)
    budget = 20_000 if args.quick else 1_000_000  # run-samples per batch measurement
    backends = available_backends()
    print(f"realistic stage, complex signal, {1 / PERIOD:.0f} Hz; CPU time of one process; "
          f"backends: {', '.join(backends)}")
    if "numba" in backends:
        start = time.perf_counter()
        for kind in ("robust_ntsmc", "pid_ff"):
            batch_rate(kind, 2, 20, "numba")
        print(f"numba compilation (or load from its cache): {time.perf_counter() - start:.1f} s "
              "wall, both laws")
    for kind in ("robust_ntsmc", "pid_ff"):
        base = single_rate(kind, 400 if args.quick else 1000)
        print(f"\n{kind}: single-run loop {base:,.0f} samples/s/core "
              f"({1e6 / base:.1f} µs per sample)")
        print(f"{'N':>6} {'backend':>8} {'samples/s/core':>16} {'µs/run-sample':>14} "
              f"{'× single':>9}")
        for count in sizes:
            samples = max(100 if args.quick else 1000, min(2000, budget // count))
            for backend in backends:
                if backend == "python" and count > 10:
                    continue  # hundreds of times slower: N <= 10 tells its rate
                rate = batch_rate(kind, count, 100 if backend == "python" else samples, backend)
                print(f"{count:6d} {backend:>8} {rate:16,.0f} {1e6 / rate:14.3f} "
                      f"{rate / base:9.1f}")
    if "numba" in backends:
        rate = arithmetic_rate(1000, 50 if args.quick else 200)
        print(f"\narithmetic alone ({ARITHMETIC_OPS} ops, {TRANSCENDENTAL_OPS} transcendental, "
              f"per run-sample; compiled loop): {rate:,.0f} run-samples/s/core "
              f"({1e6 / rate:.3f} µs per run-sample)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
