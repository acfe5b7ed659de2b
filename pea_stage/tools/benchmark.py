"""benchmark: every law × stage × reference × rate, offline; results.json, report.md, plots.

    benchmark [--out-dir DIR] [--quick] [--workers N] [--laws L ...] [--stages S ...]
              [--references R ...] [--rates 10000 1000] [--seed N] [--force] [--no-plots]
              [--complex-duration S] [--step-duration S]
    benchmark --monte-carlo N [--stage S] [--seed N] [--laws L ...] [--references R ...]
              [--rates HZ] [--workers N | --dask ADDRESS] [--chunk K] [--out-dir DIR] ...

The suite of issue 7 (the grid and the figures: :mod:`pea_stage.analysis.benchmark`;
the report: :mod:`pea_stage.analysis.benchmark_report`). Laws: ``robust_ntsmc`` and the
tuned baselines ``pid_ff``, ``irc_pi``, ``sign_smc`` (the gains of the params file
config/controller/<law>_<10khz|1khz>.yaml, required) and the published ``ntsmc``
(config/thesis.yaml gains, state feedback, on ``nominal`` only). ``--quick``: realistic
and two corners (b0 −10 %, one sample of delay), the complex signal for 3 s, the 10 µm
step and the 10 Hz triangle, 10 kHz only; it prints the robust-vs-baselines summary
table on stdout. The filters narrow the grid (with ``--quick`` they replace the quick
defaults they name). ``--seed`` is the sensor-noise seed of every stage preset.

Writes DIR/results.json (a header: versions, command, seed, wall time; one row per
case; the claim runs), DIR/report.md and, unless --no-plots, DIR/*.png. An existing
DIR/results.json is not overwritten without --force. Exit status: 0 done, 1 a case
failed, 2 bad arguments or a results.json in the way.

``--monte-carlo N`` (issue 10): N plants drawn from the uncertainty of the ``--stage``
preset (default realistic; seeded by ``--seed``, the ranges in
:mod:`pea_stage.analysis.monte_carlo`), every law of the suite (``--laws``; the
published ntsmc excluded) at one rate (``--rates``, default 10000) on the complex signal
and the 10 µm step (``--references``), in chunks of ``--chunk`` plants through the
batch loop: in this process, in ``--workers`` local processes, or with ``--dask
ADDRESS`` on a Dask distributed cluster (the optional dependency ``distributed``,
imported only then; its workers need this pea_stage installed). The results are the
same whatever runs them. Writes DIR/monte_carlo.json (header, the uncertainty, the
plants drawn, the per-law distributions, the per-plant rows), DIR/monte_carlo.md and,
unless --no-plots, DIR/monte_carlo_<law>.png and DIR/monte_carlo_box.png; an existing
monte_carlo.json needs --force.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import multiprocessing
import platform
import shlex
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from ..analysis import benchmark as bm
from ..analysis import benchmark_report as report
from ..analysis import monte_carlo as mc
from ..analysis import monte_carlo_report as mc_report
from ..core.errors import ParameterError
from ..presets import PresetError, law_gains, preset_gains
from ..progress import Progress
from ..stages import StageError, load_stage

PUBLISHED_PRESET = "thesis"
FINITE_TIME_PRESET = "finite_time"
DECAY_DURATION_S = {"robust": 0.3, "published": 12.0}  # the published law settles in seconds


class BenchmarkError(Exception):
    """A preset the benchmark needs is missing or malformed (exit status 2)."""


# -- the law presets ------------------------------------------------------------------

def law_spec(law: str, rate_hz: float) -> bm.LawSpec:
    """The law at a rate from its preset (see the module text)."""
    rate_hz = float(rate_hz)
    if law == bm.ROBUST_LAW or law in bm.BASELINES:
        try:
            gains, path = law_gains(law, rate_hz)
        except PresetError as error:
            raise BenchmarkError(str(error)) from None
        return bm.LawSpec(law, rate_hz, gains, f"config/controller/{path.name}")
    if law == bm.REFERENCE_LAW:
        return _published(PUBLISHED_PRESET, rate_hz)
    raise BenchmarkError(f"unknown law {law!r}: expected one of {', '.join(bm.ALL_LAWS)}")


def _published(preset: str, rate_hz: float) -> bm.LawSpec:
    try:
        gains = dataclasses.asdict(preset_gains(preset))
    except PresetError as error:
        raise BenchmarkError(str(error)) from None
    return bm.LawSpec(bm.REFERENCE_LAW, float(rate_hz), gains,
                      f"config/{preset}.yaml (published structure, state feedback)")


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


def _versions() -> dict:
    import matplotlib

    out = {"python": platform.python_version(), "numpy": np.__version__,
           "matplotlib": matplotlib.__version__}
    try:
        from importlib.metadata import version

        out["pea_stage"] = version("pea_stage")
    except Exception:  # noqa: BLE001 - not installed (run from the source tree)
        pass
    root = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
                                capture_output=True, text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
        out["git"] = commit + (" with local changes" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return out


# -- the command line -------------------------------------------------------------------------

def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, found {text!r}")
    return value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, found {text!r}")
    return value


def _rate(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if value not in bm.RATES_HZ:
        raise argparse.ArgumentTypeError(
            f"expected one of {', '.join(f'{r:g}' for r in bm.RATES_HZ)} Hz, found {text!r}")
    return value


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a duration > 0 s, found {text!r}")
    return value


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="benchmark", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="\n\n".join(__doc__.split("\n\n")[2:]))
    p.add_argument("--out-dir", type=Path, default=Path("runs/benchmark"),
                   help="where results.json, report.md and the plots go (default runs/benchmark)")
    p.add_argument("--quick", action="store_true", help="the short version (under a minute)")
    p.add_argument("--workers", type=_positive_int, default=1, help="worker processes")
    p.add_argument("--laws", nargs="+", choices=bm.ALL_LAWS, metavar="LAW",
                   help=f"laws ({', '.join(bm.ALL_LAWS)})")
    p.add_argument("--stages", nargs="+", metavar="STAGE",
                   help="stage presets (names in config/stages/ or YAML paths)")
    p.add_argument("--references", nargs="+", metavar="REF", help=bm.REFERENCE_FORMS)
    p.add_argument("--rates", nargs="+", type=_rate, metavar="HZ", help="10000 and/or 1000")
    p.add_argument("--seed", type=_seed, default=1, help="sensor-noise seed of every stage (1)")
    p.add_argument("--force", action="store_true", help="overwrite an existing results.json")
    p.add_argument("--no-plots", action="store_true", help="write no PNG plots")
    p.add_argument("--complex-duration", type=_seconds, metavar="S",
                   help="complex-signal duration (15.5 s, 3 s with --quick)")
    p.add_argument("--step-duration", type=_seconds, metavar="S", help="step duration (1 s)")
    mcg = p.add_argument_group("Monte Carlo (issue 10)")
    mcg.add_argument("--monte-carlo", type=_positive_int, metavar="N",
                     help="draw N plants from the --stage preset's uncertainty and run every law")
    mcg.add_argument("--stage", metavar="STAGE",
                     help="the preset the plants are drawn around (realistic)")
    mcg.add_argument("--dask", metavar="ADDRESS",
                     help="run the chunks on the Dask scheduler at ADDRESS (e.g. tcp://host:8786)")
    mcg.add_argument("--chunk", type=_positive_int, metavar="K",
                     help=f"plants per chunk of the batch loop ({mc.DEFAULT_CHUNK})")
    return p


def _settings(args, p) -> bm.Settings:
    base = bm.Settings.quick() if args.quick else bm.Settings()
    try:
        return dataclasses.replace(
            base, complex_duration_s=args.complex_duration or base.complex_duration_s,
            step_duration_s=args.step_duration or base.step_duration_s)
    except ParameterError as error:
        p.error(str(error))


def _selection(args, p):
    quick = args.quick
    laws = tuple(args.laws) if args.laws else bm.LAWS if quick else bm.ALL_LAWS
    stages = tuple(args.stages) if args.stages else bm.QUICK_STAGES if quick else bm.STAGES
    references = tuple(args.references) if args.references else \
        bm.QUICK_REFERENCES if quick else bm.REFERENCES
    rates = tuple(args.rates) if args.rates else bm.QUICK_RATES_HZ if quick else bm.RATES_HZ
    settings = _settings(args, p)
    configs = {}
    for stage in dict.fromkeys(stages):
        try:
            configs[stage] = load_stage(stage)
        except StageError as error:
            p.error(f"--stages: {error}")
    for name in references:
        try:
            bm.reference_spec(name, settings)
        except ParameterError as error:
            p.error(f"--references: {name!r}: expected {bm.REFERENCE_FORMS}")
    try:
        cases = bm.grid(laws, tuple(configs), tuple(dict.fromkeys(references)),
                        tuple(dict.fromkeys(rates)))
    except ParameterError as error:
        p.error(str(error))
    return cases, configs, settings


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


# -- Monte Carlo -----------------------------------------------------------------------------

class _DaskSubmitter:
    """``submit(fn, task)`` onto a distributed.Client (every chunk is new work)."""

    def __init__(self, client) -> None:
        self.client = client

    def submit(self, fn, task):
        return self.client.submit(fn, task, pure=False)


def dask_client(address: str, timeout_s: float = 30.0):
    """A distributed.Client on ``address``; BenchmarkError if distributed is missing or
    the scheduler cannot be reached."""
    try:
        from distributed import Client
    except ImportError:
        raise BenchmarkError("--dask needs the optional dependency distributed: expected it "
                             "importable, found it missing (pip install 'pea_stage[dask]', or "
                             "dask[distributed])") from None
    try:
        return Client(address, timeout=f"{timeout_s:g}s")
    except (OSError, TimeoutError, ValueError) as error:
        raise BenchmarkError(f"--dask {address}: cannot reach a Dask scheduler there: "
                             f"{type(error).__name__}: {error}") from None


def monte_carlo_executor(workers: int, dask: str | None):
    """(executor for :func:`~pea_stage.analysis.monte_carlo.monte_carlo`, the object to
    close after, where the work runs): a Dask cluster at ``dask``, ``workers`` local
    processes, or this process (None). BenchmarkError if the cluster is unreachable."""
    if dask is not None:
        client = dask_client(dask)
        count = len(client.scheduler_info().get("workers", {}))
        return _DaskSubmitter(client), client, f"a Dask cluster at {dask} ({count} worker(s))"
    if workers > 1:
        pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork"))
        return pool, pool, f"{workers} local processes"
    return None, None, "one process"


def close_executor(owner) -> None:
    """Shut down what :func:`monte_carlo_executor` made (a pool or a client), if any."""
    if isinstance(owner, ProcessPoolExecutor):
        owner.shutdown(cancel_futures=True)
    elif owner is not None:  # a distributed.Client: close it, leave the cluster running
        owner.close()


def _monte_carlo_selection(args, p):
    """(base config, law specs, references, settings, rate) of a Monte Carlo run, or exit 2."""
    for flag, value in (("--stages", args.stages),):
        if value:
            p.error(f"{flag}: a Monte Carlo run draws its plants around one preset: expected "
                    "--stage NAME")
    if args.dask is not None and args.workers > 1:
        p.error("--workers: with --dask the cluster's workers run the chunks: expected one of "
                "--workers N or --dask ADDRESS")
    laws = tuple(dict.fromkeys(args.laws)) if args.laws else bm.LAWS
    if bm.REFERENCE_LAW in laws:
        p.error(f"--laws: expected laws of the suite ({', '.join(bm.LAWS)}), found "
                f"{bm.REFERENCE_LAW} (the published law runs on the nominal stage only)")
    rates = tuple(dict.fromkeys(args.rates)) if args.rates else (10_000.0,)
    if len(rates) != 1:
        p.error(f"--rates: a Monte Carlo run is at one rate: expected one of "
                f"{', '.join(f'{r:g}' for r in bm.RATES_HZ)}, found {len(rates)} rates")
    rate = rates[0]
    settings = _settings(args, p)
    references = tuple(dict.fromkeys(args.references)) if args.references else \
        mc.DEFAULT_REFERENCES
    for name in references:
        try:
            bm.reference_spec(name, settings)
        except ParameterError:
            p.error(f"--references: {name!r}: expected {bm.REFERENCE_FORMS}")
    stage = args.stage or "realistic"
    try:
        base = load_stage(stage)
    except StageError as error:
        p.error(f"--stage: {error}")
    specs = []
    try:
        for law in laws:
            spec = law_spec(law, rate)
            mc.check_law(spec)
            specs.append(spec)
    except BenchmarkError as error:
        p.error(str(error))
    except ParameterError as error:
        p.error(f"--laws {law} at {rate:g} Hz: the batch loop cannot run it: {error}")
    return stage, base, specs, references, settings, rate


def monte_carlo_main(args, p, argv) -> int:
    """``benchmark --monte-carlo N`` (see the module text)."""
    from ..core.batch import available_backends

    stage, base, specs, references, settings, rate = _monte_carlo_selection(args, p)
    out_dir = args.out_dir
    results_path = out_dir / "monte_carlo.json"
    if results_path.exists() and not args.force:
        p.error(f"{results_path} exists: pass --force to overwrite it (or choose another --out-dir)")
    chunk = args.chunk or mc.DEFAULT_CHUNK
    backend = "numba" if "numba" in available_backends() else "numpy"  # the same everywhere
    try:
        plants = mc.draw_plants(base, args.monte_carlo, args.seed)
    except ParameterError as error:
        p.error(f"--stage {stage}: {error}")
    try:
        executor, owner, where = monte_carlo_executor(args.workers, args.dask)
    except BenchmarkError as error:
        p.error(str(error))
    tasks = mc.chunk_tasks(plants, specs, references, settings, chunk=chunk, backend=backend)
    started = time.perf_counter()
    started_utc = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    try:
        with Progress("monte carlo", total=sum(t.samples for t in tasks),
                      unit="run samples") as progress:
            done = [0]

            def on_chunk(task):
                done[0] += 1
                progress.update(task.samples)
                progress.note(f"{done[0]}/{len(tasks)} chunks")

            result = mc.monte_carlo(base, specs, args.monte_carlo, seed=args.seed,
                                    references=references, settings=settings, chunk=chunk,
                                    backend=backend, executor=executor, on_chunk=on_chunk)
    except Exception as error:  # noqa: BLE001 - a chunk failed: say which error, exit 1
        print(f"benchmark: a Monte Carlo chunk failed: {type(error).__name__}: {error}",
              file=sys.stderr)
        return 1
    finally:
        close_executor(owner)
    wall = time.perf_counter() - started
    header = {
        "command": "benchmark" + ("" if not argv else " " + shlex.join(argv)),
        "versions": _versions(),
        "seed": args.seed,
        "plants": args.monte_carlo,
        "stage": stage,
        "rate_hz": rate,
        "laws": [s.law for s in specs],
        "references": list(references),
        "settings": dataclasses.asdict(settings),
        "chunk": chunk,
        "chunks": len(tasks),
        "backend": backend,
        "executor": where,
        "workers": args.workers if args.dask is None else None,
        "dask": args.dask,
        "wall_time_s": round(wall, 3),
        "started_utc": started_utc,
        "law_sources": {s.law: s.source for s in specs},
        "law_gains": {s.law: dict(s.gains) for s in specs},
    }
    document = {"header": header, **result.document()}
    out_dir.mkdir(parents=True, exist_ok=True)
    plots = [] if args.no_plots else mc_report.write_plots(document, out_dir)
    results_path.write_text(json.dumps(document, indent=1, allow_nan=False) + "\n")
    (out_dir / "monte_carlo.md").write_text(mc_report.markdown_section(document, plots))
    print(mc_report.summary_text(document))
    print(f"benchmark: Monte Carlo, {args.monte_carlo} plants x {len(specs)} law(s) x "
          f"{len(references)} reference(s) in {wall:.1f} s on {where}; wrote {results_path}, "
          f"{out_dir / 'monte_carlo.md'} and {len(plots)} plot(s)")
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    p = parser()
    args = p.parse_args(argv)
    if args.monte_carlo is not None:
        return monte_carlo_main(args, p, argv)
    for flag, value in (("--stage", args.stage), ("--dask", args.dask), ("--chunk", args.chunk)):
        if value is not None:
            p.error(f"{flag} belongs to a Monte Carlo run: expected it with --monte-carlo N")
    cases, configs, settings = _selection(args, p)
    out_dir = args.out_dir
    results_path = out_dir / "results.json"
    if results_path.exists() and not args.force:
        p.error(f"{results_path} exists: pass --force to overwrite it (or choose another --out-dir)")
    specs = {}
    try:
        for case in cases:
            if (case.law, case.rate_hz) not in specs:
                specs[(case.law, case.rate_hz)] = law_spec(case.law, case.rate_hz)
        decay = []
        laws = {c.law for c in cases}
        if 10_000.0 in {c.rate_hz for c in cases}:
            nominal = load_stage("nominal")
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
                    spec = _published(preset, 10_000.0)
                    n = float(spec.gains["alpha1"])
                    decay.append(("decay", f"published ntsmc ({preset} gains, N = {n:.4g})", n, spec, nominal,
                                  DECAY_DURATION_S["published"]))
    except BenchmarkError as error:
        p.error(str(error))
    keep = _plot_keys(cases) if not args.no_plots else {}
    keep_traces = dict(keep)
    if bm.ROBUST_LAW in {c.law for c in cases}:
        keep_traces.setdefault("complex", "complex")  # the non-singular figures
    tasks = [("case", c, configs[c.stage], specs[(c.law, c.rate_hz)], settings, args.seed,
              c.stage == "realistic" and c.reference in keep_traces) for c in cases] + decay
    costs = [_cost(t, settings) for t in tasks]
    started = time.perf_counter()
    started_utc = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    results = [None] * len(tasks)
    pool = None
    if args.workers > 1:
        pool = ProcessPoolExecutor(args.workers, mp_context=multiprocessing.get_context("fork"))
        futures = {pool.submit(_work, task): i for i, task in enumerate(tasks)}
    try:
        with Progress("benchmark", total=sum(c[0] for c in costs),
                      time_total_s=sum(c[1] for c in costs), time_label="simulated") as progress:
            done = 0
            if pool is None:
                iterator = ((i, _work(task)) for i, task in enumerate(tasks))
            else:
                from concurrent.futures import as_completed

                iterator = ((futures[f], f.result()) for f in as_completed(futures))
            for i, result in iterator:
                results[i] = result
                done += 1
                progress.update(costs[i][0], time_s=costs[i][1])
                progress.note(f"{done}/{len(tasks)} runs")
    except Exception as error:  # noqa: BLE001 - a case failed: say which, exit 1
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)
        print(f"benchmark: a run failed: {type(error).__name__}: {error}", file=sys.stderr)
        return 1
    if pool is not None:
        pool.shutdown()
    case_results = results[:len(cases)]
    decay_runs = results[len(cases):]
    rows = [r.row for r in case_results]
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
    loop = None
    if not args.no_plots and "realistic" in configs:
        loop = report.open_loop(configs["realistic"])
    out_dir.mkdir(parents=True, exist_ok=True)
    plots = []
    if not args.no_plots:
        plots = report.write_plots(traces, out_dir, loop=loop)
    wall = time.perf_counter() - started
    command = "benchmark" + ("" if not argv else " " + shlex.join(argv))
    header = {
        "command": command,
        "versions": _versions(),
        "seed": args.seed,
        "workers": args.workers,
        "wall_time_s": round(wall, 3),
        "started_utc": started_utc,
        "cases": len(cases),
        "quick": bool(args.quick),
        "settings": dataclasses.asdict(settings),
        "law_sources": {f"{law}@{rate:g}Hz": spec.source for (law, rate), spec in specs.items()},
        "law_gains": {f"{law}@{rate:g}Hz": dict(spec.gains) for (law, rate), spec in specs.items()},
        "robust_trace_period_s": float(robust_trace["t"][1] - robust_trace["t"][0])
        if robust_trace is not None else None,
    }
    claims = {"finite_time": decay_runs}
    if loop is not None:
        claims["open_loop"] = {k: (float(v) if isinstance(v, (float, np.floating)) else
                                   [float(x) for x in v]) for k, v in loop.items()
                               if k in ("width_pct", "width_um", "range_um", "voltages",
                                        "frequency_hz", "full_width_pct", "full_range_um",
                                        "full_voltages")}
    document = {"header": header, "rows": rows, "claims": claims}
    results_path.write_text(json.dumps(document, indent=1, allow_nan=False) + "\n")
    text = report.markdown_report(rows, header, decay_runs=decay_runs, robust_trace=robust_trace,
                                  loop=loop, plots=plots)
    (out_dir / "report.md").write_text(text)
    if args.quick:
        print(report.summary_text(rows))
    else:
        print(report.headline(rows))
        print(report.targets(rows))
    print(f"benchmark: {len(cases)} cases in {wall:.0f} s with {args.workers} worker(s); wrote "
          f"{results_path}, {out_dir / 'report.md'} and {len(plots)} plot(s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
