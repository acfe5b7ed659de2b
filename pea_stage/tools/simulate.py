"""Offline reproduction of the published results, with no ROS graph.

    simulate [--preset thesis] [--compare finite_time] [--rate-hz 10000]
             [--out-dir DIR] [--format text|markdown] [--check]
    simulate --law robust_ntsmc|pid_ff|irc_pi|sign_smc [--stage nominal|realistic|PATH]
             [--rate-hz 10000|1000] [--params FILE] [--out-dir DIR] [--check]

Runs the step experiment (14 amplitudes) and the complex experiment with the
continuous-time law and with the sampled-data law at ``--rate-hz``, prints each
table beside the published values with the differences, compares the preset with
``--compare`` (effect of N < 1), checks the 100× disturbance claim, and writes
``results.json`` and ``steps.csv`` to ``--out-dir``. ``--check`` exits 1 when a
reproduction tolerance (docs/reproduction.md) is missed. Progress goes to stderr: a bar on a
terminal, a line every 5 s otherwise (see :mod:`pea_stage.progress`).

With ``--law`` (a law that estimates the velocity from the measured position), the
law runs through :func:`~pea_stage.core.closed_loop.simulate_position_feedback` on
``--stage``: ``nominal`` is the published model with an exact position measurement
(:class:`~pea_stage.core.closed_loop.MeasuredStage` around ``SimulatedStage``), any
other name or path a stage preset of config/stages (sensor chain, drive, hysteresis,
…), both with the published disturbance p as the plant node has. The law is built by
the controller node's own builder from a controller params file (default
``config/controller/<law>_<10khz|1khz>.yaml``), so the figures are the node's. Cases:
the published complex signal from x(0) = 5 µm, x'(0) = −2 µm/s (RMSE and max error
in % of 38 µm p-p after ``--transient`` s, chattering: total variation of u per
second and the fraction of u's energy above 100 Hz) and steps of 1, 10 and 100 µm
from rest (settling to ±2 %, overshoot), as in pea_stage.core.tuning; stable as
defined there. ``--check`` then exits 1 if a case is unstable. The published
reproduction (no ``--law``) needs a measured velocity: it runs on ``nominal`` only.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from ..core.experiments import (
    COMPLEX_DURATION_S,
    CONTINUOUS_STEP_S,
    STEP_DURATION_S,
    ComplexResult,
    LoopSpec,
    StepRow,
    complex_metrics,
    complex_run,
    step_row,
)
from ..analysis.tables import Table
from ..core.closed_loop import MeasuredStage
from ..core.errors import ParameterError
from ..core.model import SimulatedStage, StageModel, TrigDisturbance
from ..core.reference import published_complex
from ..core.tuning import step_case, tracking_case
from ..core.laws import POSITION_ONLY_LAWS, build_law
from ..params import check_all, defaults
from ..presets import find_law_file, node_parameters
from ..stages import StageError, load_stage
from .argtypes import positive_float, positive_int
from ..core.reference import PUBLISHED_STEPS_UM
from ..presets import PresetError, preset_gains
from ..progress import Progress
from ..published import published_complex_metrics, published_steps

RISE_TOL_S = 0.05
SETTLING_TOL_S = 0.2
OVERSHOOT_TOL_PP = 0.15
COMPLEX_TOL = 0.15
DISTURBANCE_FACTOR = 100.0


def _step_job(args):
    gains, amplitude, loop = args
    return step_row(gains, amplitude, loop)


def _complex_job(args):
    gains, loop, factor = args
    return complex_metrics(complex_run(gains, loop,
                                       disturbance=TrigDisturbance().scaled(factor)))


def _task_size(duration: float, loop: LoopSpec) -> tuple[int, float]:
    """(samples, simulated s) of one run: control periods, or RK4 steps of the
    continuous form."""
    step = CONTINUOUS_STEP_S if loop.form == "continuous" else 1.0 / loop.rate_hz
    return int(round(duration / step)) + 1, duration


def run_all(gains, compare_gains, rate_hz: float, jobs: int):
    loops = [LoopSpec("continuous"), LoopSpec("sampled", rate_hz)]
    step_tasks = [(g, a, loop) for g, loop in
                  [(gains, loops[0]), (gains, loops[1]), (compare_gains, loops[1])]
                  for a in PUBLISHED_STEPS_UM]
    complex_tasks = [(gains, loops[0], 1.0), (gains, loops[1], 1.0),
                     (compare_gains, loops[1], 1.0), (gains, loops[1], DISTURBANCE_FACTOR)]
    n = len(PUBLISHED_STEPS_UM)
    # submitted interleaved (continuous, sampled, compare, …) so that the rate, and
    # the ETA shown, stay about the same from start to end
    order = [i + k * n for i in range(n) for k in range(3)]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        submitted = {i: pool.submit(_step_job, step_tasks[i]) for i in order}
        step_futures = [submitted[i] for i in range(len(step_tasks))]
        complex_futures = [pool.submit(_complex_job, task) for task in complex_tasks]
        size = {future: _task_size(STEP_DURATION_S, task[2])
                for future, task in zip(step_futures, step_tasks)}
        size |= {future: _task_size(COMPLEX_DURATION_S, task[1])
                 for future, task in zip(complex_futures, complex_tasks)}
        runs = len(size)
        with Progress("simulate", sum(samples for samples, _ in size.values()), unit="samples",
                      time_total_s=sum(t for _, t in size.values()),
                      time_label="simulated") as progress:
            progress.note(f"0/{runs} runs")
            for done, future in enumerate(as_completed(size), 1):
                future.result()  # raises a worker's error here
                samples, simulated = size[future]
                progress.update(samples, time_s=simulated)
                progress.note(f"{done}/{runs} runs")
        steps = [future.result() for future in step_futures]
        complexes = [future.result() for future in complex_futures]
    return {
        "continuous": (steps[:n], complexes[0]),
        "sampled": (steps[n:2 * n], complexes[1]),
        "compare": (steps[2 * n:], complexes[2]),
        "disturbance": complexes[3],
    }


def step_table(rows: list[StepRow], title: str) -> tuple[Table, list[str]]:
    published = published_steps()
    table = Table(title, ["step µm", "rise s", "pub", "Δ", "settle s", "pub", "Δ",
                          "OS %", "pub", "Δpp", "note"])
    failures = []
    for row in rows:
        pub = published[row.amplitude]
        m = row.metrics
        d_rise = m.rise_time - pub.rise_time
        d_settle = m.settling_time - pub.settling_time
        d_os = m.overshoot_pct - pub.overshoot_pct
        checks = [abs(d_rise) <= RISE_TOL_S]
        if row.amplitude >= 2:
            checks += [abs(d_settle) <= SETTLING_TOL_S, abs(d_os) <= OVERSHOOT_TOL_PP]
            note = "ok" if all(checks) else "OUT OF TOLERANCE"
        else:
            outlier = abs(d_settle) > SETTLING_TOL_S or abs(d_os) > OVERSHOOT_TOL_PP
            note = (f"published outlier, not reproduced (Δsettle {d_settle:+.2f} s, "
                    f"ΔOS {d_os:+.2f} pp)" if outlier else "ok")
            if not checks[0]:
                note = "OUT OF TOLERANCE"
        if not all(checks):
            failures.append(f"{title}: {row.amplitude:g} µm")
        table.add([f"{row.amplitude:g}", f"{m.rise_time:.3f}", f"{pub.rise_time:g}",
                   f"{d_rise:+.3f}", f"{m.settling_time:.3f}", f"{pub.settling_time:g}",
                   f"{d_settle:+.3f}", f"{m.overshoot_pct:.3f}", f"{pub.overshoot_pct:g}",
                   f"{d_os:+.3f}", note])
    return table, failures


def complex_table(results: dict[str, ComplexResult]) -> tuple[Table, list[str]]:
    pub = published_complex_metrics()
    table = Table(
        f"Complex signal, x(0) = 5 µm, x'(0) = -2 µm/s, {COMPLEX_DURATION_S:g} s run "
        "(RMSE, MAE over [0, end]; max error from the first zero crossing of e to the end)",
        ["form", "max err µm", "%", "RMSE µm", "%", "MAE µm", "%", "vs published"])
    table.add(["published", f"{pub['max_error_um']:g}", f"{pub['max_error_pct']:g}",
               f"{pub['rmse_um']:g}", f"{pub['rmse_pct']:g}", f"{pub['mae_um']:g}",
               f"{pub['mae_pct']:g}", ""])
    failures = []
    for label, result in results.items():
        w, a = result.whole, result.after_transient
        d_rmse = w.rmse / pub["rmse_um"] - 1.0
        d_mae = w.mae / pub["mae_um"] - 1.0
        d_max = a.max_error / pub["max_error_um"] - 1.0
        if label != "100× disturbance" and max(abs(d_rmse), abs(d_mae)) > COMPLEX_TOL:
            failures.append(f"complex {label}")
        table.add([label, f"{a.max_error:.4f}", f"{a.max_error_pct:.3f}", f"{w.rmse:.4f}",
                   f"{w.rmse_pct:.3f}", f"{w.mae:.4f}", f"{w.mae_pct:.3f}",
                   f"max {d_max:+.1%} RMSE {d_rmse:+.1%} MAE {d_mae:+.1%}"])
    return table, failures


def comparison_table(name, rows, other_name, other_rows, complexes) -> Table:
    table = Table(f"Effect of N: {name} vs {other_name} (sampled form)",
                  ["step µm", f"settle s {name}", f"settle s {other_name}",
                   f"OS % {name}", f"OS % {other_name}",
                   f"final |e| µm {name}", f"final |e| µm {other_name}"])
    for row, other in zip(rows, other_rows):
        table.add([f"{row.amplitude:g}", f"{row.metrics.settling_time:.3f}",
                   f"{other.metrics.settling_time:.3f}", f"{row.metrics.overshoot_pct:.3f}",
                   f"{other.metrics.overshoot_pct:.3f}", f"{row.final_abs_error:.2e}",
                   f"{other.final_abs_error:.2e}"])
    for label, result in zip((name, other_name), complexes):
        table.add([f"complex {label}", "", "", "", "",
                   f"RMSE {result.whole.rmse:.4f}", f"last 5 s RMSE {result.late.rmse:.2e}"])
    return table


def _rows_json(rows: list[StepRow]) -> list[dict]:
    return [{"amplitude_um": r.amplitude, **r.metrics._asdict(),
             "final_abs_error_um": r.final_abs_error} for r in rows]


def _complex_json(result: ComplexResult) -> dict:
    out = {}
    for name in result._fields:
        m = getattr(result, name)
        out[name] = {**m._asdict(), "max_error_pct": m.max_error_pct,
                     "rmse_pct": m.rmse_pct, "mae_pct": m.mae_pct}
    return out


def write_results(out_dir: Path, document: dict, step_rows: dict[str, list[StepRow]]) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "results.json").write_text(json.dumps(document, indent=2, allow_nan=True))
    with open(out_dir / "steps.csv", "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["form", "step_um", "rise_s", "settling_s", "overshoot_pct",
                         "final_abs_error_um"])
        for form, rows in step_rows.items():
            for r in rows:
                writer.writerow([form, r.amplitude, r.metrics.rise_time,
                                 r.metrics.settling_time, r.metrics.overshoot_pct,
                                 r.final_abs_error])


# -- position-only laws on a stage (--law) -----------------------------------------

NOMINAL_STAGE = "nominal"
COMPLEX_X0_UM, COMPLEX_V0_UM_S = 5.0, -2.0
PEAK_TO_PEAK_UM = 38.0  # the published complex signal's p-p
LAW_STEPS_UM = (1.0, 10.0, 100.0)


def law_step_duration(rate_hz: float) -> float:
    """Length of a step run: the 10 kHz laws settle in ms, the 1 kHz ones in 0.1–1 s."""
    return 0.3 if rate_hz >= 5_000.0 else 1.5


def controller_params_path(law: str, rate_hz: float) -> Path:
    """config/controller/<law>_<10khz|1khz>.yaml (source checkout first)."""
    if rate_hz not in (10_000.0, 1_000.0):
        raise PresetError(f"no committed params file for {law} at {rate_hz:g} Hz (there are "
                          "10000 and 1000 Hz): give --params FILE")
    return find_law_file(law, rate_hz)


def law_config(law: str, rate_hz: float, params: Path | None = None) -> dict:
    """The controller's full configuration from a params file (default: the shipped
    config/controller/<law>_<10khz|1khz>.yaml), checked and built once."""
    path = params if params is not None else controller_params_path(law, rate_hz)
    if not Path(path).is_file():
        raise PresetError(f"controller params file {str(path)!r} not found")
    try:
        values = check_all("controller", node_parameters(Path(path), "controller"))
    except ParameterError as error:
        raise PresetError(f"{path}: {error}") from None
    config = defaults("controller") | values
    for name, wanted in (("law", law), ("rate_hz", rate_hz)):
        if config[name] != wanted:
            raise PresetError(f"{path}: {name} = {config[name]!r}, expected {wanted!r} "
                              f"(--{name.replace('_', '-')})")
    try:
        build_law(config)
    except ParameterError as error:
        raise PresetError(f"{path}: {error}") from None
    return config


def make_stage(stage: str, rate_hz: float):
    """``nominal``: MeasuredStage(SimulatedStage); else the stage preset, built."""
    period = 1.0 / rate_hz
    if stage == NOMINAL_STAGE:
        return MeasuredStage(SimulatedStage(StageModel(), period=period))
    return load_stage(stage).build(StageModel(), period=period)


def _law_job(args) -> dict:
    config, stage, case, *run = args
    rate = config["rate_hz"]
    period = 1.0 / rate
    law = build_law(config)
    plant = make_stage(stage, rate)
    row = {"law": config["law"], "stage": stage, "reference": case, "rate_hz": rate,
           "rmse_pct": math.nan, "max_pct": math.nan, "settling_s": math.nan,
           "overshoot_pct": math.nan, "tv_u_per_s": math.nan, "hf_fraction": math.nan}
    if case.startswith("complex"):
        duration, transient = run
        result = tracking_case(law, plant, published_complex(duration), period=period,
                               x0=COMPLEX_X0_UM, v0=COMPLEX_V0_UM_S, t_start=transient,
                               peak_to_peak=PEAK_TO_PEAK_UM)
        row.update(rmse_pct=result.rmse_pct, max_pct=result.max_pct,
                   tv_u_per_s=result.tv_u_per_s, hf_fraction=result.hf_fraction)
    else:
        amplitude = float(case.split("_")[1].removesuffix("um"))
        result = step_case(law, plant, amplitude=amplitude, period=period,
                           duration=law_step_duration(rate))
        row.update(settling_s=result.settling_s, overshoot_pct=result.overshoot_pct,
                   tv_u_per_s=result.tv_u_per_s, hf_fraction=result.hf_fraction)
    row["stable"] = bool(result.stable)
    return row


def run_law(config: dict, stage: str, jobs: int, duration: float, transient: float) -> list[dict]:
    rate = config["rate_hz"]
    tasks = [(config, stage, "complex", duration, transient)] + \
        [(config, stage, f"step_{a:g}um") for a in LAW_STEPS_UM]
    sizes = [int(round(duration * rate)) + 1] + \
        [int(round(law_step_duration(rate) * rate)) + 1] * len(LAW_STEPS_UM)
    with ProcessPoolExecutor(max_workers=jobs) as pool, \
            Progress("simulate", sum(sizes), unit="samples") as progress:
        futures = {pool.submit(_law_job, task): i for i, task in enumerate(tasks)}
        rows: list[dict | None] = [None] * len(tasks)
        for future in as_completed(futures):
            i = futures[future]
            rows[i] = future.result()
            progress.update(sizes[i])
    return rows


def law_table(rows: list[dict], title: str) -> Table:
    table = Table(title, ["case", "RMSE % p-p", "max % p-p", "settling s", "overshoot %",
                          "TV u V/s", "u energy >100 Hz", "stable"])

    def cell(value, pattern):
        return "-" if value is None or (isinstance(value, float) and math.isnan(value)) \
            else pattern.format(value)
    for r in rows:
        table.add([r["reference"], cell(r["rmse_pct"], "{:.4f}"), cell(r["max_pct"], "{:.4f}"),
                   cell(r["settling_s"], "{:.4f}"), cell(r["overshoot_pct"], "{:.3f}"),
                   cell(r["tv_u_per_s"], "{:.4g}"), cell(r["hf_fraction"], "{:.3g}"),
                   "yes" if r["stable"] else "NO"])
    return table


def _renderer(fmt: str):
    """Table -> text in ``--format`` (markdown or text)."""
    return (lambda t: t.markdown()) if fmt == "markdown" else (lambda t: t.text())


def main_law(args) -> int:
    try:
        config = law_config(args.law, args.rate_hz, args.params)
        make_stage(args.stage, args.rate_hz)  # a bad stage name or file: refused here
    except (PresetError, StageError) as error:
        print(f"simulate: {error}", file=sys.stderr)
        return 2
    if not (args.duration > args.transient >= 0.0):
        print(f"simulate: --duration {args.duration:g} must exceed --transient "
              f"{args.transient:g} >= 0", file=sys.stderr)
        return 2
    started = time.monotonic()
    rows = run_law(config, args.stage, args.jobs, args.duration, args.transient)
    wall = time.monotonic() - started
    render = _renderer(args.format)
    print(render(law_table(rows, (
        f"{args.law} at {args.rate_hz:g} Hz on stage {args.stage}, position only "
        f"(complex signal {args.duration:g} s from x(0) = 5 µm, x'(0) = -2 µm/s, errors "
        f"after {args.transient:g} s in % of {PEAK_TO_PEAK_UM:g} µm; steps from rest, "
        f"{law_step_duration(args.rate_hz):g} s, ±2 %)"))))
    print(f"{len(rows)} runs in {wall:.1f} s wall time")
    if args.out_dir is not None:
        args.out_dir.mkdir(parents=True, exist_ok=True)
        document = {"law": args.law, "stage": args.stage, "rate_hz": args.rate_hz,
                    "controller": config, "rows": rows}
        (args.out_dir / "results.json").write_text(json.dumps(document, indent=2,
                                                               allow_nan=True))
        print(f"results: {args.out_dir / 'results.json'}")
    unstable = [r["reference"] for r in rows if not r["stable"]]
    if unstable:
        print("unstable: " + ", ".join(unstable), file=sys.stderr)
        return 1 if args.check else 0
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="simulate", description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", default="thesis", help="preset name or YAML path")
    parser.add_argument("--compare", default="finite_time", help="preset to compare with")
    parser.add_argument("--rate-hz", type=positive_float, default=10_000.0,
                        help="sampled-data controller rate (default 10000)")
    parser.add_argument("--out-dir", type=Path, default=None,
                        help="write results.json and steps.csv here")
    parser.add_argument("--format", choices=("text", "markdown"), default="text")
    parser.add_argument("--jobs", type=positive_int, default=min(2, os.cpu_count() or 1))
    parser.add_argument("--check", action="store_true",
                        help="exit 1 if a reproduction tolerance is missed (with --law: if "
                             "a case is unstable)")
    parser.add_argument("--law", choices=POSITION_ONLY_LAWS, default=None,
                        help="run this position-only law on --stage instead of the "
                             "published reproduction")
    parser.add_argument("--stage", default=NOMINAL_STAGE,
                        help="nominal (default), a stage preset name (realistic, …) or a "
                             "stage YAML path")
    parser.add_argument("--params", type=Path, default=None,
                        help="with --law: controller params file (default "
                             "config/controller/<law>_<10khz|1khz>.yaml)")
    parser.add_argument("--duration", type=float, default=COMPLEX_DURATION_S,
                        help="with --law: length of the complex-signal run, s")
    parser.add_argument("--transient", type=float, default=0.2,
                        help="with --law: errors from this time on, s")
    return parser


def _print_reproduction(args, results: dict) -> list[str]:
    """The step, complex, disturbance and comparison tables on stdout; the tolerances
    missed."""
    sampled_label = f"sampled {args.rate_hz:g} Hz"
    render = _renderer(args.format)
    failures = []
    for key, label in (("continuous", "continuous-time law (RK4, 0.2 ms)"),
                       ("sampled", f"sampled-data law, exact-ZOH design, {sampled_label}")):
        table, missed = step_table(results[key][0], f"Step experiment, {args.preset}, {label}")
        failures += missed
        print(render(table))
    table, missed = complex_table({
        "continuous": results["continuous"][1], sampled_label: results["sampled"][1],
        "100× disturbance": results["disturbance"]})
    failures += missed
    print(render(table))
    nominal, loud = results["sampled"][1].whole, results["disturbance"].whole
    print(f"100× disturbance (20 cos x + 10 sin x'), {sampled_label}: RMSE "
          f"{nominal.rmse:.4f} -> {loud.rmse:.4f} µm ({loud.rmse / nominal.rmse - 1:+.1%}), "
          f"MAE {nominal.mae:.4f} -> {loud.mae:.4f} µm ({loud.mae / nominal.mae - 1:+.1%})\n")
    print(render(comparison_table(args.preset, results["sampled"][0], args.compare,
                                  results["compare"][0],
                                  (results["sampled"][1], results["compare"][1]))))
    return failures


def main_published(args) -> int:
    """The published reproduction (no ``--law``): ntsmc with a measured velocity."""
    if args.stage != NOMINAL_STAGE:
        print(f"simulate: the published reproduction (--preset {args.preset}, law ntsmc) "
              f"needs a measured velocity; stage {args.stage} measures position only: give "
              f"--law {', '.join(POSITION_ONLY_LAWS[:-1])} or {POSITION_ONLY_LAWS[-1]}",
              file=sys.stderr)
        return 2
    try:
        gains = preset_gains(args.preset)
        compare_gains = preset_gains(args.compare)
    except PresetError as error:
        print(f"simulate: {error}", file=sys.stderr)
        return 2
    started = time.monotonic()
    results = run_all(gains, compare_gains, args.rate_hz, args.jobs)
    wall = time.monotonic() - started
    failures = _print_reproduction(args, results)
    print(f"{len(PUBLISHED_STEPS_UM) * 3 + 4} runs in {wall:.1f} s wall time")
    if args.out_dir is not None:
        forms = ("continuous", "sampled", "compare")
        document = {
            "preset": args.preset, "compare": args.compare, "rate_hz": args.rate_hz,
            "steps": {k: _rows_json(results[k][0]) for k in forms},
            "complex": {k: _complex_json(results[k][1]) for k in forms},
            "complex_100x_disturbance": _complex_json(results["disturbance"]),
            "tolerance_failures": failures,
        }
        write_results(args.out_dir, document, {k: results[k][0] for k in forms})
        print(f"results: {args.out_dir / 'results.json'}, {args.out_dir / 'steps.csv'}")
    if failures:
        print("out of tolerance: " + ", ".join(failures), file=sys.stderr)
        return 1 if args.check else 0
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return main_law(args) if args.law is not None else main_published(args)


if __name__ == "__main__":
    sys.exit(main())
