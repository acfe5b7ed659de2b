"""What bounds a learned triangle's error: the share of the scan above a learning
bandwidth, and the bandwidth the design reaches when allowed more.

    PYTHONPATH=. python scripts/learning_bandwidth.py [--stage realistic]
        [--frequencies 50 100] [--cutoffs 2000 3000 3300 4000] [--fractions 0.3 0.4 0.45]

1. For each triangle (10 … 48 µm, sampled at 10 kHz), the RMS of its content above each
   cutoff, % of p-p: the error that remains if the stage followed the scan perfectly up
   to the cutoff and not at all above it (a brick-wall learning bandwidth).
2. The learning designed with its cap at each fraction of the rate (``design``'s
   ``max_fraction``; the shipped 0.3), with the shipped cap and a sharper Q
   (``--q-half``, the FIR's half-width), and with the cap at 0.45 and more of the
   drive's slew (``--budgets``; the shipped 0.7): the f_Q it reaches and what limits it, and the
   RMS error after 10 learning passes offline (whole, the linear 80 %, and the last
   pass's error below and above f_Q in nm).
"""

from __future__ import annotations

import argparse

import numpy as np

import pea_stage as ps
from pea_stage.core.errors import ParameterError
from pea_stage.core.learning.design import design
from pea_stage.core.learning.run import freeze_text, learn_offline
from pea_stage.core.reference import TriangleReference
from pea_stage.tools.learn import build_law

RATE = 10_000.0
LOW, HIGH = 10.0, 48.0
PASSES = 12  # 2 of the law alone, 10 learning


def above(frequency: float, cutoff_hz: float) -> float:
    """% of p-p: the RMS of one pass of the sampled triangle above ``cutoff_hz``."""
    n = int(round(RATE / frequency))
    reference = TriangleReference(LOW, HIGH, frequency, duration=1.0 / frequency)
    x = np.array([reference.sample(k / RATE).position for k in range(n)])
    spectrum = np.fft.rfft(x)
    spectrum[np.fft.rfftfreq(n, 1.0 / RATE) <= cutoff_hz] = 0.0
    return float(np.sqrt(np.mean(np.fft.irfft(spectrum, n) ** 2)) / (HIGH - LOW) * 100.0)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--stage", default="realistic")
    parser.add_argument("--frequencies", nargs="+", type=float, default=[50.0, 100.0])
    parser.add_argument("--cutoffs", nargs="+", type=float,
                        default=[2000.0, 3000.0, 3300.0, 4000.0])
    parser.add_argument("--fractions", nargs="+", type=float, default=[0.3, 0.4, 0.45])
    parser.add_argument("--q-half", type=int, default=48)
    parser.add_argument("--budgets", nargs="+", type=float, default=[0.85, 1.0])
    args = parser.parse_args(argv)
    print("the scan's content above a cutoff, % of p-p")
    print("| f (Hz) | " + " | ".join(f"above {c:g} Hz" for c in args.cutoffs) + " |")
    for frequency in args.frequencies:
        print(f"| {frequency:g} | " + " | ".join(f"{above(frequency, c):.4f}"
                                                for c in args.cutoffs) + " |")
    config = ps.load_stage(args.stage)
    law = build_law("robust_ntsmc", config)
    period = 1.0 / RATE
    print(f"\nthe design's cap, {args.stage}: f_Q reached and the error after 10 passes, % of p-p")
    print("| f (Hz) | cap (x rate) | Q taps | slew budget | f_Q (Hz), limited by | whole | "
          "linear 80 % | below / above f_Q (nm) |")
    variants = [(fraction, None, 0.7) for fraction in args.fractions] + [
        (0.3, args.q_half, 0.7)] + [(0.45, None, budget) for budget in args.budgets]
    for frequency in args.frequencies:
        reference = TriangleReference(LOW, HIGH, frequency, duration=PASSES / frequency)
        n = int(round(RATE / frequency))
        for fraction, q_half, budget in variants:
            try:
                learning = design(law, config, reference, period=period, max_fraction=fraction,
                                  q_half=q_half, slew_budget=budget)
            except ParameterError as error:
                print(f"| {frequency:g} | {fraction:g} | | {budget:g} | refused: {error} | | | |")
                continue
            run = learn_offline(law, config.build(ps.StageModel(), period=period), reference,
                                learning, passes=PASSES, period=period)
            last = run.passes[-1]
            error = (run.record.x[0] - run.record.xd[0])[-n:] * 1e3  # nm
            spectrum = np.fft.rfft(error)
            high = np.fft.rfftfreq(n, period) > learning.cutoff_hz
            split = [np.sqrt(np.mean(np.fft.irfft(np.where(part, spectrum, 0.0), n) ** 2))
                     for part in (~high, high)]
            frozen = freeze_text(run.status)
            print(f"| {frequency:g} | {fraction:g} | {learning.q_taps.size} | {budget:g} | "
                  f"{learning.cutoff_hz:.0f}, {learning.limited_by} | {last.rmse_pct:.4f} | "
                  f"{last.rmse_linear_pct:.4f} | {split[0]:.1f} / {split[1]:.1f} |"
                  + (f" {frozen}" if frozen else ""), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
