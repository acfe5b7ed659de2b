"""The reference shaped at a second mode: a triangle learned with and without the shaping
(the scan's content in the mode's stop band taken out of the position and velocity the
law is given), and with the position's content alone taken out; and what ``design``
chose.

    PYTHONPATH=. python scripts/learning_shaping.py [--stage realistic_mode2_series]
                                                    [--frequencies 10 50 100]

robust_ntsmc at 10 kHz, 10 … 48 µm triangles, 12 passes offline (2 of the law alone):
the RMS error of the last pass, % of p-p, and its part in the stop band (nm); what the
design chose, and its trial's worst family member (the error with the shaping over
without; kept at most 0.8).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, replace

import numpy as np

import pea_stage as ps
from pea_stage.core.kernels.learning import SHAPE_AT
from pea_stage.core.learning.design import MODE_STOP, LearningDesign, design
from pea_stage.core.learning.run import learn_offline
from pea_stage.core.reference import TriangleReference
from pea_stage.tools.learn import build_law

RATE = 10_000.0
PASSES = 12


@dataclass(frozen=True)
class PositionOnly:
    """A shaped design whose shaping leaves the velocity as it is."""

    design: LearningDesign

    def parameter_column(self, n: int, reference_pass, **options) -> np.ndarray:
        column = self.design.parameter_column(n, reference_pass, **options)
        at = int(column[SHAPE_AT])
        column[at + n:at + 2 * n] = 0.0
        return column


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--stage", default="realistic_mode2_series")
    parser.add_argument("--frequencies", nargs="+", type=float, default=[10.0, 50.0, 100.0])
    args = parser.parse_args(argv)
    config = ps.load_stage(args.stage)
    if config.second_mode is None:
        parser.error(f"{args.stage} has no second mode")
    band = tuple(f * config.second_mode.frequency_hz for f in MODE_STOP)
    law = build_law("robust_ntsmc", config)
    period = 1.0 / RATE
    print(f"{args.stage}: the stop band {band[0]:.0f}-{band[1]:.0f} Hz; last of {PASSES} "
          "passes, % of p-p (the stop band's part, nm)")
    print("| f (Hz) | no shaping | shaped: position and velocity | position only | design chose |")
    print("|---|---|---|---|---|")
    for frequency in args.frequencies:
        reference = TriangleReference(10.0, 48.0, frequency, duration=PASSES / frequency)
        n = int(round(RATE / frequency))
        chosen = design(law, config, reference, period=period)
        plain = replace(chosen, shaping_hz=None)
        shaped = replace(chosen, shaping_hz=band)
        cells = []
        for variant in (plain, shaped, PositionOnly(shaped)):
            run = learn_offline(law, config.build(ps.StageModel(), period=period), reference,
                                variant, passes=PASSES, period=period)
            error = (run.record.x[0] - run.record.xd[0])[-n:] * 1e3
            spectrum = np.fft.rfft(error)
            frequency_hz = np.fft.rfftfreq(n, period)
            inside = (frequency_hz >= band[0]) & (frequency_hz <= band[1])
            in_band = np.sqrt(np.mean(np.fft.irfft(np.where(inside, spectrum, 0.0), n) ** 2))
            cells.append(f"{run.passes[-1].rmse_pct:.4f} ({in_band:.1f})")
        print(f"| {frequency:g} | " + " | ".join(cells) + " | "
              + ("shaped" if chosen.shaping_hz else "no shaping")
              + f" (worst member {chosen.shaping_ratio:.2f}) |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
