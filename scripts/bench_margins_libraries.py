"""The stability margins' two numerical steps, hand-written (pea_stage.core.margins) and
python-control's, on the same loops, in the same run: time and largest difference.

    python scripts/bench_margins_libraries.py [--laws pid_ff irc_pi robust_ntsmc]
        [--stages realistic realistic_mode2] [--rate 10000] [--repeat 3]

For each law (its shipped controller params, as the benchmark builds it) × stage:

* margins of L(e^{jω}) on margins.GRID points: ``margins.loop_margins`` (crossings of
  the grid, linear interpolation) against ``control.stability_margins`` of the same
  data as an FRD (a cubic spline through every point, its roots by brentq; the
  ``returnall`` crossings reduced as loop_margins reduces them);
* P(e^{jω}) of the linear stage on the same grid: ``margins.plant_response`` (the
  ZOH model's modal residues) against ``control.ss(Φ, Γ, c, 0, dt)`` evaluated on the
  unit circle (one solve per frequency).

The benchmark suite computes one of each per law × stage × rate (190 rows): these
timings are why pea_stage.core.margins keeps its own (see its module text).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from the source tree

import control  # noqa: E402

from pea_stage.analysis.benchmark import build_law  # noqa: E402
from pea_stage.core import margins as mg  # noqa: E402
from pea_stage.core.model import StageModel  # noqa: E402
from pea_stage.stages import load_stage  # noqa: E402
from pea_stage.tools.law_presets import law_spec  # noqa: E402


def best_of(repeat: int, function):
    """(the smallest wall time of ``repeat`` calls, s; the last result)."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - start)
    return min(times), result


def control_margins(loop: np.ndarray, omega: np.ndarray, period: float) -> dict:
    """loop_margins' figures from control.stability_margins(returnall=True)."""
    with np.errstate(all="ignore"):
        gm, pm, _, wpc, wgc, _ = control.stability_margins(
            control.frd(loop, omega / period), returnall=True)
    lag = np.remainder(pm, 360.0)  # the lag that puts L(ω_c) on −1, as loop_margins
    delay = np.radians(lag) / (np.asarray(wgc) * period)
    db = 20.0 * np.log10(gm)
    return {"gain_margin_db": float(db[db > 0].min()) if np.any(db > 0) else None,
            "phase_margin_deg": float(lag.min()) if lag.size else None,
            "delay_margin_samples": float(delay.min()) if delay.size else None}


def relative(a, b) -> float:
    if a is None or b is None:
        return 0.0 if a is b else math.inf
    return abs(a - b) / abs(a)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--laws", nargs="+", default=["pid_ff", "irc_pi", "robust_ntsmc"])
    p.add_argument("--stages", nargs="+", default=["realistic", "realistic_mode2"])
    p.add_argument("--rate", type=float, default=10_000.0)
    p.add_argument("--repeat", type=int, default=3, help="best of N (hand-written)")
    args = p.parse_args(argv)
    period, model = 1.0 / args.rate, StageModel()
    omega = mg.frequency_grid()
    print(f"| law | stage | loop_margins s | control.stability_margins s | ratio | "
          f"largest rel. difference (GM, PM, DM) | plant_response s | control.ss s | ratio "
          f"| P rel. difference |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for law_name in args.laws:
        law, _ = build_law(law_spec(law_name, args.rate), model)
        controller = mg.identify_controller(law, model, period=period)
        for stage in args.stages:
            config = load_stage(stage)
            t_hand_p, plant = best_of(args.repeat, lambda: mg.plant_response(
                config, model, period, omega))
            phi, gamma = mg.linear_stage(config, model, period).linear_zoh()
            out = np.zeros(phi.shape[0])
            out[0] = 1.0
            if config.second_mode is not None:
                out[2] = 1.0  # x = x1 + x2, as plant_response
            system = control.ss(phi, gamma[:, None], out[None, :], 0.0, dt=period)
            delay = mg.delay_response(config.sensor.delay_samples, omega)
            t_lib_p, library_plant = best_of(1, lambda: system(np.exp(1j * omega)) * delay)
            p_diff = float(np.max(np.abs(library_plant - plant) / np.abs(plant)))
            loop = -controller.response(mg.GRID) * plant
            t_hand, hand = best_of(args.repeat, lambda: mg.loop_margins(loop, omega, period))
            t_lib, library = best_of(1, lambda: control_margins(loop, omega, period))
            diff = [relative(getattr(hand, k), library[k]) for k in library]
            print(f"| {law_name} | {stage} | {t_hand:.4f} | {t_lib:.2f} | {t_lib / t_hand:.0f} | "
                  + ", ".join(f"{d:.1e}" for d in diff)
                  + f" | {t_hand_p:.3f} | {t_lib_p:.2f} | {t_lib_p / t_hand_p:.0f} "
                  f"| {p_diff:.1e} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
