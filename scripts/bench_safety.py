#!/usr/bin/env python3
"""Speed benchmark of the plant's safety layer (prints figures; never a timed test).

Per loop period the plant calls the safety layer three times (measurement, command,
output) and its backend three times (read, write, advance). This measures, in the same
run and in alternation (the machine may be shared and noisy), the microseconds per
period of the safety layer with every check on (range, plausibility, stuck sensor,
measurement time-out, watchdog, clamp, slew) and of the nominal simulated backend,
and prints the median of the rounds and the ratio of the two.

Usage: .venv/bin/python scripts/bench_safety.py [--rounds 5] [--periods 100000]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pea_stage.backends.base import Measurement  # noqa: E402
from pea_stage.backends.safety import SafetyLayer  # noqa: E402
from pea_stage.backends.safety_config import SafetyConfig  # noqa: E402
from pea_stage.backends.sim import SimBackend  # noqa: E402

T = 1e-4  # 10 kHz


def safety_us(periods: int) -> float:
    layer = SafetyLayer(SafetyConfig(period=T, position_min=-25.0, position_max=125.0,
                                     max_speed=1e6, jump_tolerance=0.01, stuck_periods=50,
                                     measurement_timeout_periods=10))
    layer.activate(0.0)
    measurement, command, output = layer.measurement, layer.command, layer.output
    t = 0.0
    start = time.perf_counter()
    for k in range(periods):
        t += T
        measurement(Measurement(k * 1e-6, math.nan, t), t)
        command(5.0 + 1e-3 * (k % 7), t)
        output(t)
    elapsed = time.perf_counter() - start
    assert layer.state.value == "active", layer.reason
    return elapsed / periods * 1e6


def sim_us(periods: int) -> float:
    backend = SimBackend(rate_hz=1.0 / T)
    backend.configure()
    backend.activate()
    read, write, advance = backend.read, backend.write, backend.advance
    start = time.perf_counter()
    for k in range(periods):
        read()
        write(5.0 + 1e-3 * (k % 7))
        advance(T)
    return (time.perf_counter() - start) / periods * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--periods", type=int, default=100000)
    args = parser.parse_args()
    safety, sim = [], []
    for _ in range(args.rounds):
        safety.append(safety_us(args.periods))
        sim.append(sim_us(args.periods))
    s, b = statistics.median(safety), statistics.median(sim)
    print(f"safety layer (measurement + command + output): {s:.2f} µs/period "
          f"(rounds: {', '.join(f'{v:.2f}' for v in safety)})")
    print(f"sim backend, nominal (read + write + advance): {b:.2f} µs/period "
          f"(rounds: {', '.join(f'{v:.2f}' for v in sim)})")
    print(f"ratio safety / sim backend: {s / b:.2f}; at 10 kHz the safety layer takes "
          f"{s * 1e-6 * 1e4 * 100:.1f} % of one core")


if __name__ == "__main__":
    main()
