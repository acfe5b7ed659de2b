"""``benchmark monte-carlo N``: N plants drawn from the uncertainty of a stage preset,
every law of the suite on each, through the batch loop.

The plants are drawn around ``--stage`` (default realistic; seeded by ``--seed``, the
ranges in :mod:`pea_stage.analysis.monte_carlo`), or from the plant family
``--family NAME`` (config/families/, :mod:`pea_stage.analysis.families`: a base preset and
distributions for its parts, at the family's rate; each plant's reference moved into its
own reach, the share moved and the plants it could not be moved for reported; with
``--margins`` also each law's gain, phase and delay margins over the draw; ``--tell delay
notch`` tells the robust law each plant's delay and second mode as identify would);
every law of the suite (``--laws``; the published ntsmc excluded) runs at one rate
(``--rates``, default 10000) on the complex signal and the 10 µm step (``--references``),
in chunks of ``--chunk`` plants:
in this process, in ``--workers`` local processes, or with ``--dask ADDRESS`` on a Dask
distributed cluster (the optional dependency ``distributed``, imported only then; its
workers need this pea_stage installed). The results are the same whatever runs them.
Writes DIR/monte_carlo.json (header, the uncertainty, the plants drawn, the per-law
distributions, the per-plant rows), DIR/monte_carlo.md and, unless --no-plots,
DIR/monte_carlo_<law>.png and DIR/monte_carlo_box.png; an existing monte_carlo.json
needs --force. ``--html OUT.html`` also writes a page of the steady-state RMSE's
distribution per law (an ECDF per reference) and its p50 / p95 / worst per law
(:mod:`pea_stage.analysis.monte_carlo_html`). Exit status: 0 done, 1 a chunk failed, 2 bad arguments.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from ..analysis import benchmark as bm
from ..analysis import monte_carlo as mc
from ..analysis import monte_carlo_report as mc_report
from ..analysis import families
from ..analysis import margins_report
from ..core.errors import ParameterError
from ..progress import Progress
from .argtypes import family_of, positive_int, refuse_overwrite, stage_config
from .benchmark_args import check_references, hide_options, refuse_options, settings
from .law_presets import BenchmarkError, law_spec
from .provenance import command_line, utc_stamp, versions

SUITE_ONLY = ("--stages",)


# -- where the chunks run ------------------------------------------------------------------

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


def open_executor(p: argparse.ArgumentParser, workers: int, dask: str | None):
    """:func:`monte_carlo_executor`, or exit 2 with the reason."""
    try:
        return monte_carlo_executor(workers, dask)
    except BenchmarkError as error:
        p.error(str(error))


def close_executor(owner) -> None:
    """Shut down what :func:`monte_carlo_executor` made (a pool or a client), if any."""
    if isinstance(owner, ProcessPoolExecutor):
        owner.shutdown(cancel_futures=True)
    elif owner is not None:  # a distributed.Client: close it, leave the cluster running
        owner.close()


# -- the subcommand ---------------------------------------------------------------------------

def add_arguments(sub: argparse.ArgumentParser) -> None:
    """The options only ``benchmark monte-carlo`` has."""
    sub.add_argument("plants", type=positive_int, metavar="N",
                     help="draw N plants from the --stage preset's uncertainty and run every law")
    sub.add_argument("--stage", default=None, metavar="STAGE",
                     help="the preset the plants are drawn around (realistic)")
    sub.add_argument("--family", default=None, metavar="FAMILY",
                     help="draw the plants from a plant family instead (config/families/: "
                          f"{', '.join(families.family_names())}; or a YAML path); the rate "
                          "is the family's")
    sub.add_argument("--margins", action="store_true",
                     help="with --family: also the distribution of each law's gain, phase and "
                          "delay margins over the plants drawn (the law told nothing of them)")
    sub.add_argument("--tell", nargs="+", choices=mc.TELLABLE, default=[], metavar="PART",
                     help="tell the robust law each plant's PART as identify would (delay: "
                          "its delay_samples is the plant's sensor delay)")
    sub.add_argument("--dask", metavar="ADDRESS",
                     help="run the chunks on the Dask scheduler at ADDRESS (e.g. tcp://host:8786)")
    sub.add_argument("--chunk", type=positive_int, metavar="K",
                     help=f"plants per chunk of the batch loop ({mc.DEFAULT_CHUNK})")
    sub.add_argument("--html", type=Path, metavar="OUT.html",
                     help="also write a page: the RMSE's distribution per law (ECDF) and its "
                          "p50 / p95 / worst")
    hide_options(sub, SUITE_ONLY, nargs="+")


def _law_specs(p, laws, rate: float) -> list[bm.LawSpec]:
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
    return specs


def _selection(args, p):
    """(base config, law specs, references, settings, rate) of a Monte Carlo run, or exit 2."""
    refuse_options(p, args, SUITE_ONLY, ": a Monte Carlo run draws its plants around one preset: "
                   "expected --stage NAME")
    if args.dask is not None and args.workers > 1:
        p.error("--workers: with --dask the cluster's workers run the chunks: expected one of "
                "--workers N or --dask ADDRESS")
    laws = tuple(dict.fromkeys(args.laws)) if args.laws else bm.LAWS
    if bm.REFERENCE_LAW in laws:
        p.error(f"--laws: expected laws of the suite ({', '.join(bm.LAWS)}), found "
                f"{bm.REFERENCE_LAW} (the published law runs on the nominal stage only)")
    family = family_of(p, args)
    default_rate = family.rate_hz if family is not None else 10_000.0
    rates = tuple(dict.fromkeys(args.rates)) if args.rates else (default_rate,)
    if args.margins and family is None:
        p.error("--margins: the margins' distribution is over a family's draw: expected "
                "--family NAME with it")
    if family is not None and rates != (family.rate_hz,):
        p.error(f"--rates: family {family.name} is seen at {family.rate_hz:g} Hz: expected "
                f"no --rates or --rates {family.rate_hz:g}, found "
                f"{', '.join(f'{r:g}' for r in rates)}")
    if len(rates) != 1:
        p.error(f"--rates: a Monte Carlo run is at one rate: expected one of "
                f"{', '.join(f'{r:g}' for r in bm.RATES_HZ)}, found {len(rates)} rates")
    run_settings = settings(args, p)
    references = tuple(dict.fromkeys(args.references)) if args.references else \
        mc.DEFAULT_REFERENCES
    check_references(p, references, run_settings)
    base = family.base if family is not None else stage_config(p, args.stage or "realistic")
    return base, _law_specs(p, laws, rates[0]), references, run_settings, rates[0], family


def _run_chunks(base, specs, references, run_settings, plants, executor, args, chunk, backend,
                family=None):
    """The Monte Carlo result, with the progress of its chunks on stderr."""
    tasks = mc.chunk_tasks(plants, specs, references, run_settings, chunk=chunk, backend=backend,
                           told=args.tell)
    with Progress("monte carlo", total=sum(t.samples for t in tasks),
                  unit="run samples") as progress:
        done = [0]

        def on_chunk(task):
            done[0] += 1
            progress.update(task.samples)
            progress.note(f"{done[0]}/{len(tasks)} chunks")

        result = mc.monte_carlo(base, specs, args.plants, seed=args.seed,
                                references=references, settings=run_settings, chunk=chunk,
                                backend=backend, executor=executor, on_chunk=on_chunk,
                                plants=plants, told=args.tell,
                                family=None if family is None else family.to_dict())
    return result, len(tasks)


MARGINS_TEXT = (
    "\n### Margins over the draw\n\n"
    "Each law's linearised loop on each plant as drawn (pea_stage.core.margins; the law "
    "told nothing of the plant): min / p5 / p50 / p95 over the plants, an unstable loop "
    "ranked under every margin (*unstable*), ∞ a gain margin without a phase crossover. "
    "*delay tolerated*: the plant's own loop delay plus the delay margin.\n\n")


def family_margins(specs, plants, executor, chunk: int) -> tuple[list, dict]:
    """(rows, distribution) of every law's margins over ``plants``, chunk by chunk on
    ``executor`` (None: this process)."""
    pairs = tuple((p.index, p.config) for p in plants)
    tasks = [margins_report.FamilyMarginsTask(spec, pairs[start:start + chunk])
             for spec in specs for start in range(0, len(pairs), chunk)]
    if executor is None:
        results = [margins_report.family_margin_rows(task) for task in tasks]
    else:
        futures = [executor.submit(margins_report.family_margin_rows, task) for task in tasks]
        results = [future.result() for future in futures]
    rows = [row for chunk_rows in results for row in chunk_rows]
    return rows, margins_report.family_margin_distribution(rows)


def run(args, p: argparse.ArgumentParser, argv: list[str]) -> int:
    """``benchmark monte-carlo N`` (see the module text)."""
    from ..core.batch import available_backends

    base, specs, references, run_settings, rate, family = _selection(args, p)
    results_path = args.out_dir / "monte_carlo.json"
    refuse_overwrite(p, [results_path], args.force)
    chunk = args.chunk or mc.DEFAULT_CHUNK
    backend = available_backends()[0]  # the same everywhere
    try:
        plants = mc.draw_plants(base, args.plants, args.seed) if family is None else \
            families.draw_family(family, args.plants, args.seed)
    except ParameterError as error:
        p.error(f"--{'stage' if family is None else 'family'} "
                f"{args.stage if family is None else args.family}: {error}")
    executor, owner, where = open_executor(p, args.workers, args.dask)
    started, started_utc = time.perf_counter(), utc_stamp()
    try:
        result, chunks = _run_chunks(base, specs, references, run_settings, plants, executor,
                                     args, chunk, backend, family)
        margins = family_margins(specs, plants, executor, chunk) if args.margins else None
    except Exception as error:  # noqa: BLE001 - a chunk failed: say which error, exit 1
        print(f"benchmark: a Monte Carlo chunk failed: {type(error).__name__}: {error}",
              file=sys.stderr)
        return 1
    finally:
        close_executor(owner)
    wall = time.perf_counter() - started
    header = {
        "command": command_line("benchmark", argv), "versions": versions(), "seed": args.seed,
        "plants": args.plants, "rate_hz": rate, "margins": bool(args.margins),
        "told": list(args.tell),
        "stage": args.stage or "realistic" if family is None else family.base_name,
        "family": None if family is None else family.name,
        "laws": [s.law for s in specs], "references": list(references),
        "settings": dataclasses.asdict(run_settings), "chunk": chunk, "chunks": chunks,
        "backend": backend, "executor": where,
        "workers": args.workers if args.dask is None else None, "dask": args.dask,
        "wall_time_s": round(wall, 3), "started_utc": started_utc,
        "law_sources": {s.law: s.source for s in specs},
        "law_gains": {s.law: dict(s.gains) for s in specs},
    }
    document = {"header": header, **result.document()}
    if margins is not None:
        document["margins"] = {"distribution": margins_report.json_safe(margins[1]),
                               "rows": margins[0]}
    args.out_dir.mkdir(parents=True, exist_ok=True)
    plots = [] if args.no_plots else mc_report.write_plots(document, args.out_dir)
    results_path.write_text(json.dumps(document, indent=1, allow_nan=False) + "\n")
    markdown = mc_report.markdown_section(document, plots)
    if family is not None:
        markdown += families.markdown_section(document)
    if margins is not None:
        markdown += MARGINS_TEXT + margins_report.family_margins_table(margins[1])
    (args.out_dir / "monte_carlo.md").write_text(markdown)
    if args.html:
        from ..analysis.monte_carlo_html import render_monte_carlo_html

        args.html.parent.mkdir(parents=True, exist_ok=True)
        args.html.write_text(render_monte_carlo_html(document), encoding="utf-8")
        print(f"html: {args.html}", file=sys.stderr)
    print(mc_report.summary_text(document))
    if family is not None:
        print(families.summary_text(document))
    if margins is not None:
        print(margins_report.family_margins_table(margins[1]))
    print(f"benchmark: Monte Carlo, {args.plants} plants x {len(specs)} law(s) x "
          f"{len(references)} reference(s) in {wall:.1f} s on {where}; wrote {results_path}, "
          f"{args.out_dir / 'monte_carlo.md'} and {len(plots)} plot(s)")
    return 0
