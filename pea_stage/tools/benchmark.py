"""benchmark: every law × stage × reference × rate, offline; results.json, report.md, plots.

    benchmark suite [--out-dir DIR] [--quick] [--workers N] [--laws L ...] [--stages S ...]
                    [--references R ...] [--rates 10000 1000] [--seed N] [--force]
                    [--no-plots] [--complex-duration S] [--step-duration S]
    benchmark monte-carlo N [--stage S] [--seed N] [--laws L ...] [--references R ...]
                    [--rates HZ] [--workers N | --dask ADDRESS] [--chunk K] [--out-dir DIR] ...

Without a subcommand the arguments are those of ``suite`` (``benchmark --quick`` is
``benchmark suite --quick``), and ``benchmark --monte-carlo N ...`` is ``benchmark
monte-carlo N ...``, the forms before the subcommands. ``benchmark SUBCOMMAND -h``
lists a subcommand's options.

``suite``: the grid and the figures: :mod:`pea_stage.analysis.benchmark`; the report:
:mod:`pea_stage.analysis.benchmark_report`; the law presets:
:mod:`pea_stage.tools.law_presets` (``robust_ntsmc``, the tuned baselines ``pid_ff``,
``irc_pi``, ``sign_smc``, and the published ``ntsmc`` on ``nominal`` only).
``--quick``: realistic and two corners (b0 −10 %, one sample of delay), the complex
signal for 3 s, the 10 µm step and the 10 Hz triangle, 10 kHz only; it prints the
robust-vs-baselines summary table on stdout. The filters narrow the grid (with
``--quick`` they replace the quick defaults they name). ``--seed`` is the sensor-noise
seed of every stage preset. Writes DIR/results.json (a header: versions, command, seed,
wall time; one row per case; the claim runs; the stability margins per law × stage ×
rate, :mod:`pea_stage.analysis.margins_report`, with the default rates also of the law
files at the rates only some laws have, the robust law's 20 kHz), DIR/report.md and,
unless --no-plots, DIR/*.png. An existing DIR/results.json is not overwritten without
--force. Exit status: 0 done, 1 a case failed, 2 bad arguments or a results.json in the
way.

``monte-carlo N``: N plants drawn from the uncertainty of the ``--stage`` preset, every
law of the suite on each, in chunks through the batch loop, locally or on a Dask
cluster; DIR/monte_carlo.json, DIR/monte_carlo.md and plots (see
:mod:`pea_stage.tools.benchmark_monte_carlo`); ``--html OUT.html``: also a page with the
distribution of the RMSE per law and its p50 / p95 / worst.

``case --law L --stage S --reference R --rate HZ --html OUT.html``: one case simulated
offline and its page, the run report of ``metrics BAG --html`` (see
:mod:`pea_stage.tools.case_report`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed

import numpy as np

from ..analysis import benchmark as bm
from ..analysis import benchmark_report as report
from ..analysis import margins_report
from ..core.errors import ParameterError
from ..progress import Progress
from ..stages import load_stage
from . import benchmark_monte_carlo, case_report
from .argtypes import refuse_overwrite, stage_config
from .benchmark_args import (check_references, common_parser, hide_options, refuse_options,
                             settings)
from .law_presets import (FINITE_TIME_PRESET, PUBLISHED_PRESET, BenchmarkError, law_spec,
                          law_specs, published_spec)
from .provenance import command_line, utc_stamp, versions

SUBCOMMANDS = ("suite", "monte-carlo", "case")
MONTE_CARLO_ONLY = ("--stage", "--dask", "--chunk")
DECAY_DURATION_S = {"robust": 0.3, "published": 12.0}  # the published law settles in seconds
OPEN_LOOP_CLAIMS = ("width_pct", "width_um", "range_um", "voltages", "frequency_hz",
                    "full_width_pct", "full_range_um", "full_voltages")


# -- the work in the worker processes ----------------------------------------------------

def _work(task):
    kind = task[0]
    if kind == "case":
        _, case, config, spec, settings, seed, keep = task
        result = bm.run_case(case, config, spec, settings, seed=seed, keep_trace=keep)
        if result.trace is not None:
            result.trace["reference"] = case.reference
            ref = bm.reference_spec(case.reference, settings)
            result.trace["period_s"] = 1.0 / ref.frequency_hz if ref.frequency_hz else None
        return result
    _, label, exponent, spec, config, duration = task  # a decay run
    reference = bm.reference_spec("step_10um", duration_s=duration)
    result = bm.run_reference(spec, config, reference, stage="nominal", keep_trace=True)
    tr = result.trace
    return dict(label=label, exponent_n=exponent, source=spec.source, duration_s=duration,
                levels=list(bm.DECAY_LEVELS),
                times=bm.decay_times(tr["t"], tr["x"] - tr["xd"], 10.0),
                stable=result.row["stable"])


def _cost(task, settings) -> tuple[int, float]:
    if task[0] == "case":
        case = task[1]
        duration = bm.reference_spec(case.reference, settings).duration_s
        return int(round(duration * case.rate_hz)) + 1, duration
    duration = task[5]
    return int(round(duration * task[3].rate_hz)) + 1, duration


def _plot_keys(cases) -> dict:
    """Which cases keep their arrays: realistic complex, 10 µm step and one periodic."""
    references = {c.reference for c in cases if c.stage == "realistic"}
    periodic = next((r for r in ("sine_1hz", "triangle_1hz", *sorted(references))
                     if r in references and r.split("_")[0] in ("sine", "triangle")), None)
    keys = {}
    for kind, reference in (("complex", "complex"), ("step", "step_10um"), ("periodic", periodic)):
        if reference is not None:
            keys[reference] = kind
    return keys


# -- the suite ------------------------------------------------------------------------------

def _selection(args, p):
    """(cases, stage configs, settings) of ``benchmark suite``, or exit 2."""
    refuse_options(p, args, MONTE_CARLO_ONLY,
                   " belongs to a Monte Carlo run: expected it with benchmark monte-carlo N")
    quick = args.quick
    laws = tuple(args.laws) if args.laws else bm.LAWS if quick else bm.ALL_LAWS
    stages = tuple(args.stages) if args.stages else bm.QUICK_STAGES if quick else bm.STAGES
    references = tuple(args.references) if args.references else \
        bm.QUICK_REFERENCES if quick else bm.REFERENCES
    rates = tuple(args.rates) if args.rates else bm.QUICK_RATES_HZ if quick else bm.RATES_HZ
    run_settings = settings(args, p)
    configs = {stage: stage_config(p, stage, "--stages") for stage in dict.fromkeys(stages)}
    check_references(p, references, run_settings)
    try:
        cases = bm.grid(laws, tuple(configs), tuple(dict.fromkeys(references)),
                        tuple(dict.fromkeys(rates)))
    except ParameterError as error:
        p.error(str(error))
    return cases, configs, run_settings


def _decay_tasks(specs: dict, laws: set) -> list[tuple]:
    """The finite-time claim runs at 10 kHz on ``nominal``: the robust law with its N and
    with N = 1, the published law with both presets."""
    nominal = load_stage("nominal")
    decay = []
    if bm.ROBUST_LAW in laws:
        robust = specs[(bm.ROBUST_LAW, 10_000.0)]
        n = float(dict(robust.gains).get("exponent_n", 0.9))
        decay.append(("decay", f"robust_ntsmc (N = {n:g})", n, robust, nominal,
                      DECAY_DURATION_S["robust"]))
        decay.append(("decay", "robust_ntsmc (N = 1, linear)", 1.0,
                      bm.robust_variant(robust, exponent_n=1.0), nominal,
                      DECAY_DURATION_S["robust"]))
    if bm.REFERENCE_LAW in laws:
        for preset in (PUBLISHED_PRESET, FINITE_TIME_PRESET):
            spec = published_spec(preset, 10_000.0)
            n = float(spec.gains["alpha1"])
            decay.append(("decay", f"published ntsmc ({preset} gains, N = {n:.4g})", n, spec,
                          nominal, DECAY_DURATION_S["published"]))
    return decay


def _law_specs(p, cases) -> tuple[dict, list[tuple]]:
    """({(law, rate): spec} of the cases, the decay runs), or exit 2."""
    specs = {}
    try:
        for case in cases:
            if (case.law, case.rate_hz) not in specs:
                specs[(case.law, case.rate_hz)] = law_spec(case.law, case.rate_hz)
        decay = _decay_tasks(specs, {c.law for c in cases}) \
            if 10_000.0 in {c.rate_hz for c in cases} else []
    except BenchmarkError as error:
        p.error(str(error))
    return specs, decay


def _run_tasks(tasks: list, costs: list, workers: int) -> list:
    """Every task's result in order, in this process or ``workers`` processes, with the
    progress on stderr; a failed task's error is raised."""
    results = [None] * len(tasks)
    pool = None
    if workers > 1:
        pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork"))
        futures = {pool.submit(_work, task): i for i, task in enumerate(tasks)}
    try:
        with Progress("benchmark", total=sum(c[0] for c in costs),
                      time_total_s=sum(c[1] for c in costs), time_label="simulated") as progress:
            if pool is None:
                iterator = ((i, _work(task)) for i, task in enumerate(tasks))
            else:
                iterator = ((futures[f], f.result()) for f in as_completed(futures))
            for done, (i, result) in enumerate(iterator, 1):
                results[i] = result
                progress.update(costs[i][0], time_s=costs[i][1])
                progress.note(f"{done}/{len(tasks)} runs")
    except BaseException:
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)
        raise
    if pool is not None:
        pool.shutdown()
    return results


def _traces(cases, case_results, keep: dict) -> tuple[dict, dict | None]:
    """({(kind, rate): {law: trace}} for the plots, the robust law's complex-signal trace
    (10 kHz if it ran))."""
    traces: dict = {}
    robust_trace = None
    for case, result in zip(cases, case_results):
        if result.trace is None:
            continue
        kind = keep.get(case.reference)
        if kind is not None:
            traces.setdefault((kind, case.rate_hz), {})[case.law] = result.trace
        if case.law == bm.ROBUST_LAW and case.reference == "complex" and \
                (robust_trace is None or case.rate_hz == 10_000.0):
            robust_trace = result.trace
    return traces, robust_trace


def _header(args, argv, cases, specs, run_settings, wall, started_utc, robust_trace) -> dict:
    return {
        "command": command_line("benchmark", argv),
        "versions": versions(),
        "seed": args.seed,
        "workers": args.workers,
        "wall_time_s": round(wall, 3),
        "started_utc": started_utc,
        "cases": len(cases),
        "quick": bool(args.quick),
        "settings": dataclasses.asdict(run_settings),
        "law_sources": {f"{law}@{rate:g}Hz": spec.source for (law, rate), spec in specs.items()},
        "law_gains": {f"{law}@{rate:g}Hz": dict(spec.gains) for (law, rate), spec in specs.items()},
        "robust_trace_period_s": float(robust_trace["t"][1] - robust_trace["t"][0])
        if robust_trace is not None else None,
    }


def _open_loop_claims(loop: dict) -> dict:
    return {k: (float(v) if isinstance(v, (float, np.floating)) else [float(x) for x in v])
            for k, v in loop.items() if k in OPEN_LOOP_CLAIMS}


def run_suite(args, p: argparse.ArgumentParser, argv: list[str]) -> int:
    """``benchmark suite`` (see the module text)."""
    cases, configs, run_settings = _selection(args, p)
    results_path = args.out_dir / "results.json"
    refuse_overwrite(p, [results_path], args.force)
    specs, decay = _law_specs(p, cases)
    keep = _plot_keys(cases) if not args.no_plots else {}
    keep_traces = dict(keep)
    if bm.ROBUST_LAW in {c.law for c in cases}:
        keep_traces.setdefault("complex", "complex")  # the non-singular figures
    tasks = [("case", c, configs[c.stage], specs[(c.law, c.rate_hz)], run_settings, args.seed,
              c.stage == "realistic" and c.reference in keep_traces) for c in cases] + decay
    started, started_utc = time.perf_counter(), utc_stamp()
    try:
        results = _run_tasks(tasks, [_cost(t, run_settings) for t in tasks], args.workers)
    except Exception as error:  # noqa: BLE001 - a case failed: say which, exit 1
        print(f"benchmark: a run failed: {type(error).__name__}: {error}", file=sys.stderr)
        return 1
    case_results, decay_runs = results[:len(cases)], results[len(cases):]
    rows = [r.row for r in case_results]
    traces, robust_trace = _traces(cases, case_results, keep)
    loop = None
    if not args.no_plots and "realistic" in configs:
        loop = report.open_loop(configs["realistic"])
    args.out_dir.mkdir(parents=True, exist_ok=True)
    plots = [] if args.no_plots else report.write_plots(traces, args.out_dir, loop=loop)
    wall = time.perf_counter() - started
    header = _header(args, argv, cases, specs, run_settings, wall, started_utc, robust_trace)
    claims = {"finite_time": decay_runs}
    if loop is not None:
        claims["open_loop"] = _open_loop_claims(loop)
    margin_specs = dict(specs)
    if args.rates is None and not args.quick:  # the law files at the extra rates too
        margin_specs |= law_specs(sorted({law for law, _ in specs if law in bm.LAWS},
                                         key=bm.LAWS.index), bm.EXTRA_RATES_HZ)
    margins = margins_report.margin_rows(margin_specs, configs)
    document = {"header": header, "rows": rows, "claims": claims, "margins": margins}
    results_path.write_text(json.dumps(document, indent=1, allow_nan=False) + "\n")
    text = report.markdown_report(rows, header, decay_runs=decay_runs, robust_trace=robust_trace,
                                  loop=loop, plots=plots)
    text += "\n" + margins_report.margins_section(margins)
    (args.out_dir / "report.md").write_text(text)
    if args.quick:
        print(report.summary_text(rows))
    else:
        print(report.headline(rows))
        print(report.targets(rows))
    print(f"benchmark: {len(cases)} cases in {wall:.0f} s with {args.workers} worker(s); wrote "
          f"{results_path}, {args.out_dir / 'report.md'} and {len(plots)} plot(s)")
    return 0


# -- the command line -------------------------------------------------------------------------

def parser() -> argparse.ArgumentParser:
    """``benchmark`` with its subcommands ``suite`` and ``monte-carlo``."""
    paragraphs = __doc__.split("\n\n")
    p = argparse.ArgumentParser(prog="benchmark", description=paragraphs[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="\n\n".join(paragraphs[2:]))
    subs = p.add_subparsers(dest="subcommand", metavar="{suite,monte-carlo,case}")
    common = common_parser()
    suite = subs.add_parser("suite", parents=[common], help="the whole grid (the default)",
                            description=paragraphs[0].partition(": ")[2],
                            formatter_class=argparse.RawDescriptionHelpFormatter,
                            epilog=paragraphs[3])
    suite.add_argument("--stages", nargs="+", metavar="STAGE",
                       help="stage presets (names in config/stages/ or YAML paths)")
    hide_options(suite, MONTE_CARLO_ONLY)
    suite.set_defaults(run=run_suite, command_parser=suite)
    doc = benchmark_monte_carlo.__doc__.split("\n\n")
    monte_carlo = subs.add_parser(
        "monte-carlo", parents=[common], help="N plants around one stage preset",
        description=doc[0].replace("\n", " "), epilog="\n\n".join(doc[1:]),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    benchmark_monte_carlo.add_arguments(monte_carlo)
    monte_carlo.set_defaults(run=benchmark_monte_carlo.run, command_parser=monte_carlo)
    case_doc = case_report.__doc__.split("\n\n")
    case = subs.add_parser("case", help="one case simulated offline, its run report page (--html)",
                           description=case_doc[0].replace("\n", " "),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    case_report.add_arguments(case)
    case.set_defaults(run=case_report.run, command_parser=case)
    return p


def with_subcommand(argv: list[str]) -> list[str]:
    """``argv`` with its subcommand: as given, ``monte-carlo N`` for ``--monte-carlo N``,
    else ``suite`` (the forms before the subcommands)."""
    if argv and argv[0] in (*SUBCOMMANDS, "-h", "--help"):
        return argv
    for i, arg in enumerate(argv):
        if arg == "--monte-carlo" and i + 1 < len(argv):
            return ["monte-carlo", argv[i + 1], *argv[:i], *argv[i + 2:]]
        if arg.startswith("--monte-carlo="):
            return ["monte-carlo", arg.partition("=")[2], *argv[:i], *argv[i + 1:]]
    return ["suite", *argv]


def parse(argv: list[str]) -> tuple[argparse.Namespace, argparse.ArgumentParser]:
    """(arguments, the subcommand's parser, for its errors) of ``benchmark ARGV``."""
    args = parser().parse_args(with_subcommand(argv))
    return args, args.command_parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args, p = parse(argv)
    return args.run(args, p, argv)


if __name__ == "__main__":
    sys.exit(main())
