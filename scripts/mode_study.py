#!/usr/bin/env python3
"""The robust NTSMC against a second mode the sensor sees: the measurement notch and
the observer's bandwidth, measured (docs/robust_ntsmc.md, "A second mode").

Every case is the published complex signal (from x(0) = 5 µm, x'(0) = −2 µm/s), 10 kHz,
position only, on each stage of STAGES; the laws are built from
config/controller/<law>_10khz.yaml by the controller's own builder, the robust law with
the changes of its row (VARIANTS) and the baselines as tuned. Printed per row: the delay
margin of the linearised loop on ``realistic`` and on ``realistic_mode2_series``
(samples, pea_stage.core.margins; "unstable": the linearised loop diverges there), then
per stage the RMSE and max error in % of 38 µm p-p after t = 1 s, "lost" when the run
diverged or the max error exceeded the tracking criterion of pea_stage.core.tuning.

Usage: scripts/mode_study.py [--duration S]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from pea_stage.core.batch import simulate_batch
from pea_stage.core.laws import build_law
from pea_stage.core.margins import margins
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
STAGES = ("realistic", "realistic_mode2_series_1p5k", "realistic_mode2_series",
          "realistic_mode2_series_2p5k", "realistic_mode2")
MARGIN_STAGES = ("realistic", "realistic_mode2_series_1p5k", "realistic_mode2_series")
AT_THE_MODE = "at the stage's mode"
VARIANTS = {
    "robust_ntsmc as shipped": {},
    "notch at 1.8 kHz, ζ 0.3": {"notch_hz": 1800.0, "notch_damping": 0.3},
    "notch at 1.8 kHz, ζ 0.5": {"notch_hz": 1800.0, "notch_damping": 0.5},
    "notch at the mode, ζ 0.3": {"notch_hz": AT_THE_MODE, "notch_damping": 0.3},
    "observer 400 Hz": {"observer_bandwidth_hz": 400.0},
    "observer 400 Hz, notch at the mode, ζ 0.3": {"observer_bandwidth_hz": 400.0,
                                                 "notch_hz": AT_THE_MODE,
                                                 "notch_damping": 0.3},
}
"""Changes to the shipped robust design; a notch ``AT_THE_MODE`` sits on the stage's
second mode, where identify places it (none on a stage without one)."""


def robust(changes: dict, config=None):
    """The shipped robust law with ``changes`` for the stage ``config``."""
    changes = dict(changes)
    if changes.get("notch_hz") == AT_THE_MODE:
        mode = None if config is None else config.second_mode
        changes["notch_hz"] = 0.0 if mode is None else mode.frequency_hz
    return build_law(law_config("robust_ntsmc", RATE_HZ, None)
                     | {f"robust.{k}": v for k, v in changes.items()})


def baseline(law: str, config=None):  # noqa: ARG001 - the same law on every stage
    return build_law(law_config(law, RATE_HZ, None))


def run(make, duration: float) -> list[str]:
    """One cell per stage: 'RMSE / max' (% of p-p) or 'lost'; ``make(config)`` builds
    the law for the stage preset ``config``."""
    reference = published_complex(duration)
    xd = np.array([reference.sample(k * PERIOD).position
                   for k in range(int(round(duration / PERIOD)) + 1)])
    limit = float(np.max(np.abs(xd))) + DIVERGENCE_MARGIN * PEAK_TO_PEAK_UM + abs(X0_UM)
    configs = [load_stage(s) for s in STAGES]
    result = simulate_batch([make(c) for c in configs], reference,
                            [c.build(StageModel(), period=PERIOD) for c in configs],
                            period=PERIOD, x0=X0_UM, v0=V0_UM_S, limit_um=limit)
    window = result.t >= WINDOW_START_S
    cells = []
    for i in range(len(STAGES)):
        error = (result.x[i] - result.xd[i])[window]
        if not np.all(np.isfinite(error)):
            cells.append("lost")
            continue
        rmse = 100 * float(np.sqrt(np.mean(error**2))) / PEAK_TO_PEAK_UM
        worst = 100 * float(np.max(np.abs(error))) / PEAK_TO_PEAK_UM
        cells.append("lost" if worst > STABLE_MAX_ERROR_PCT else f"{rmse:.3f} / {worst:.2f}")
    return cells


def margin_cells(make) -> list[str]:
    cells = []
    for name in MARGIN_STAGES:
        config = load_stage(name)
        found = margins(make(config), config, StageModel(), period=PERIOD)
        margin = found.delay_margin_samples
        cells.append("unstable" if not found.stable else
                     "none" if margin is None or not math.isfinite(margin) else f"{margin:.2f}")
    return cells


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=15.5, help="s (default 15.5)")
    args = parser.parse_args(argv)
    rows = [(label, lambda config, c=changes: robust(c, config))
            for label, changes in VARIANTS.items()]
    rows += [(f"{law} (tuned)", lambda config, law=law: baseline(law, config))
             for law in ("pid_ff", "irc_pi")]
    print(f"Complex signal {args.duration:g} s, 10 kHz, position only; RMSE / max error % of "
          f"{PEAK_TO_PEAK_UM:g} µm p-p after {WINDOW_START_S:g} s; delay margin in samples.\n")
    print("| law | delay margin " + " | delay margin ".join(MARGIN_STAGES) + " | "
          + " | ".join(STAGES) + " |")
    print("|---" * (1 + len(MARGIN_STAGES) + len(STAGES)) + "|")
    for label, make in rows:
        cells = margin_cells(make) + run(make, args.duration)
        print(f"| {label} | " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
