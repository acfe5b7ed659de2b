"""Open-loop characterisation of a stage preset: hysteresis loop and creep.

    characterize [--stage realistic] [--out-dir DIR] [--frequency-hz 1] [--waveform triangle]
                 [--rate-hz 10000] [--cycles 3] [--creep-duration 100] [--quick] [--check]

1. Finds the voltages whose periodic drive (a triangle or sine at ``--frequency-hz``)
   moves the measured position over ``--range-um`` (0–100 µm), draws that loop
   (loop.png) and prints its width: the largest distance between the falling and
   the rising branch at the same voltage, in % of the range.
2. Steps the voltage from 0 V to the middle of that span, draws the measured
   position on a log time axis (creep.png) and prints the creep per decade: the
   slope of y(t)/y(0.1 s) − 1 against log10(t / 0.1 s) over 0.1 s to the end.

Writes loop.png, creep.png and characterize.json (the figures and the plotted
data) to ``--out-dir``. ``--check`` exits 1 when the loop width is outside 10–15 %
or the creep outside 1–2 % per decade (the targets for ``realistic``).
Exit status 2: an unknown or invalid stage preset, or a loop the drive cannot reach.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from ..analysis.plots import pyplot
from ..core.errors import ParameterError
from ..core.model import StageModel
from ..core.stage.openloop import (CREEP_T0_S, WAVEFORMS, calibrate_loop, fit_creep,
                                   step_response)
from ..stages import StageError, find_stage, load_stage, stage_description

LOOP_WIDTH_TARGET_PCT = (10.0, 15.0)
CREEP_TARGET_PCT = (1.0, 2.0)


def _within(value: float, bounds: tuple[float, float]) -> bool:
    return bounds[0] <= value <= bounds[1]


def characterize(stage: str, *, frequency_hz: float = 1.0, waveform: str = "triangle",
                 rate_hz: float = 10_000.0, cycles: int = 3, range_um=(0.0, 100.0),
                 creep_duration: float = 100.0, creep_rate_hz: float = 1000.0,
                 step_v: float | None = None) -> tuple[dict, dict]:
    """(figures, curves): the loop and creep figures of a preset, and the plotted data."""
    config = load_stage(stage)
    model = StageModel()
    limits = config.drive.amplifier_limits_v
    loop = calibrate_loop(config, tuple(range_um), voltage_limits=limits,
                          frequency_hz=frequency_hz, rate_hz=rate_hz, cycles=cycles,
                          waveform=waveform, model=model)
    u, y = loop.cycle
    low_v, high_v = float(np.min(u)), float(np.max(u))
    y_low, y_high = loop.range_um
    step = 0.5 * (low_v + high_v) if step_v is None else float(step_v)
    t, ys = step_response(config, step, duration=creep_duration, rate_hz=creep_rate_hz,
                          model=model)
    fit = fit_creep(t, ys)
    figures = {
        "stage": stage,
        "stage_file": str(find_stage(stage)),
        "description": stage_description(stage),
        "config": config.to_dict(),
        "loop": {
            "waveform": waveform,
            "frequency_hz": frequency_hz,
            "rate_hz": rate_hz,
            "cycles": cycles,
            "u_low_v": low_v,
            "u_high_v": high_v,
            "position_low_um": y_low,
            "position_high_um": y_high,
            "range_um": y_high - y_low,
            "width_um": loop.width_um,
            "width_pct": loop.width_pct,
            "chord_gain_um_per_v": (y_high - y_low) / (high_v - low_v),
            "nominal_gain_um_per_v": model.static_gain,
        },
        "creep": {
            "step_v": step,
            "rate_hz": creep_rate_hz,
            "duration_s": creep_duration,
            "t0_s": fit.t0,
            "position_at_t0_um": float(np.interp(fit.t0, t, ys)),
            "per_decade_pct": 100.0 * fit.per_decade,
            "fit_intercept_pct": 100.0 * fit.intercept,
            "fit_max_deviation_pct": 100.0 * fit.max_deviation,
        },
    }
    figures["checks"] = {
        "loop_width_pct": {"target": list(LOOP_WIDTH_TARGET_PCT),
                           "ok": _within(figures["loop"]["width_pct"], LOOP_WIDTH_TARGET_PCT)},
        "creep_per_decade_pct": {"target": list(CREEP_TARGET_PCT),
                                 "ok": _within(figures["creep"]["per_decade_pct"],
                                               CREEP_TARGET_PCT)},
    }
    every = max(1, len(u) // 2000)
    log_times = CREEP_T0_S * np.logspace(-0.3, np.log10(creep_duration / CREEP_T0_S), 400)
    curves = {
        "loop_all": (loop.u, loop.y),
        "loop_u_v": u[::every],
        "loop_position_um": y[::every],
        "creep_t_s": log_times,
        "creep_position_um": np.interp(log_times, t, ys),
        "fit": fit,
    }
    return figures, curves


def write_plots(figures: dict, curves: dict, out_dir: Path) -> dict[str, Path]:
    plt = pyplot()
    paths = {"loop": out_dir / "loop.png", "creep": out_dir / "creep.png"}
    lp, cp = figures["loop"], figures["creep"]

    fig, ax = plt.subplots(figsize=(7, 5.5), dpi=100)
    all_u, all_y = curves["loop_all"]
    ax.plot(all_u, all_y, color="0.8", lw=0.8, label="lead-in and earlier cycles")
    u, y = curves["loop_u_v"], curves["loop_position_um"]
    top = int(np.argmax(u))
    ax.plot(u[:top + 1], y[:top + 1], color="tab:blue", label="last cycle, rising")
    ax.plot(u[top:], y[top:], color="tab:red", label="last cycle, falling")
    ax.set_xlabel("commanded voltage u (V)")
    ax.set_ylabel("measured position (µm)")
    ax.set_title(f"{figures['stage']}: hysteresis loop, {lp['frequency_hz']:g} Hz "
                 f"{lp['waveform']}\nwidth {lp['width_um']:.2f} µm = {lp['width_pct']:.2f} % "
                 f"of {lp['range_um']:.1f} µm")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left")
    fig.tight_layout()
    fig.savefig(paths["loop"])
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=100)
    t, ys = curves["creep_t_s"], curves["creep_position_um"]
    y0 = cp["position_at_t0_um"]
    ax.semilogx(t, 100.0 * (ys / y0 - 1.0), color="tab:blue", label="measured")
    fit = curves["fit"]
    tf = t[t >= fit.t0]
    ax.semilogx(tf, 100.0 * (fit.per_decade * np.log10(tf / fit.t0) + fit.intercept), "--",
                color="tab:red", label=f"fit: {cp['per_decade_pct']:.2f} % per decade")
    ax.set_xlabel("time after the step (s)")
    ax.set_ylabel(f"y(t) / y({fit.t0:g} s) − 1 (%)")
    ax.set_title(f"{figures['stage']}: creep after a step 0 → {cp['step_v']:.2f} V")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="upper left")
    fig.tight_layout()
    fig.savefig(paths["creep"])
    plt.close(fig)
    return paths


def _summary(figures: dict, paths: dict[str, Path], json_path: Path, elapsed: float) -> str:
    lp, cp, checks = figures["loop"], figures["creep"], figures["checks"]

    def verdict(name: str) -> str:
        low, high = checks[name]["target"]
        return f"target {low:g}–{high:g} %: {'within' if checks[name]['ok'] else 'OUTSIDE'}"

    lines = [
        f"stage {figures['stage']} ({figures['stage_file']}): {figures['description']}",
        f"hysteresis loop, {lp['frequency_hz']:g} Hz {lp['waveform']} at {lp['rate_hz']:g} Hz, "
        f"{lp['u_low_v']:.3f} … {lp['u_high_v']:.3f} V -> "
        f"{lp['position_low_um']:.2f} … {lp['position_high_um']:.2f} µm",
        f"  loop width {lp['width_um']:.3f} µm = {lp['width_pct']:.2f} % of the range "
        f"({verdict('loop_width_pct')})",
        f"  chord gain {lp['chord_gain_um_per_v']:.4f} µm/V "
        f"(nominal b0/a0 = {lp['nominal_gain_um_per_v']:.4f})",
        f"creep after a step 0 -> {cp['step_v']:.3f} V ({cp['duration_s']:g} s at "
        f"{cp['rate_hz']:g} Hz): {cp['per_decade_pct']:.3f} % per decade over "
        f"{cp['t0_s']:g}–{cp['duration_s']:g} s ({verdict('creep_per_decade_pct')})",
        f"  largest deviation from the log law {cp['fit_max_deviation_pct']:.3f} % of "
        f"y({cp['t0_s']:g} s) = {cp['position_at_t0_um']:.3f} µm",
        f"files: {paths['loop']} {paths['creep']} {json_path} ({elapsed:.1f} s)",
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="characterize", description=__doc__.split("\n\n")[0])
    parser.add_argument("--stage", default="realistic", help="stage preset name or YAML path")
    parser.add_argument("--out-dir", type=Path, default=Path("runs/characterize"))
    parser.add_argument("--frequency-hz", type=float, default=1.0, help="loop drive frequency")
    parser.add_argument("--waveform", choices=WAVEFORMS, default="triangle")
    parser.add_argument("--rate-hz", type=float, default=10_000.0,
                        help="sample rate of the loop run")
    parser.add_argument("--cycles", type=int, default=3, help="drive cycles (the last is measured)")
    parser.add_argument("--range-um", type=float, nargs=2, default=(0.0, 100.0),
                        metavar=("LOW", "HIGH"), help="position range the loop must span")
    parser.add_argument("--creep-duration", type=float, default=100.0,
                        help="seconds recorded after the step (>= 1 s)")
    parser.add_argument("--creep-rate-hz", type=float, default=1000.0,
                        help="sample rate of the step run")
    parser.add_argument("--step-v", type=float, help="step voltage (default: mid-span)")
    parser.add_argument("--quick", action="store_true",
                        help="short version: the loop at 2 kHz, 10 s of creep")
    parser.add_argument("--check", action="store_true",
                        help="exit 1 if a figure is outside the targets for realistic")
    args = parser.parse_args(argv)
    if args.quick:
        args.rate_hz, args.creep_duration = 2000.0, 10.0
    if not args.range_um[1] > args.range_um[0]:
        parser.error(f"--range-um: expected LOW < HIGH, found {args.range_um}")
    start = time.monotonic()
    try:
        figures, curves = characterize(
            args.stage, frequency_hz=args.frequency_hz, waveform=args.waveform,
            rate_hz=args.rate_hz, cycles=args.cycles, range_um=args.range_um,
            creep_duration=args.creep_duration, creep_rate_hz=args.creep_rate_hz,
            step_v=args.step_v)
    except (StageError, ParameterError) as error:
        print(f"characterize: {error}", file=sys.stderr)
        return 2
    args.out_dir.mkdir(parents=True, exist_ok=True)
    paths = write_plots(figures, curves, args.out_dir)
    json_path = args.out_dir / "characterize.json"
    figures["files"] = {name: str(path) for name, path in paths.items()}
    figures["curves"] = {
        "loop_u_v": curves["loop_u_v"].tolist(),
        "loop_position_um": curves["loop_position_um"].tolist(),
        "creep_t_s": curves["creep_t_s"].tolist(),
        "creep_position_um": curves["creep_position_um"].tolist(),
    }
    json_path.write_text(json.dumps(figures, indent=2) + "\n")
    sys.stdout.write(_summary(figures, paths, json_path, time.monotonic() - start))
    if args.check and not all(c["ok"] for c in figures["checks"].values()):
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
