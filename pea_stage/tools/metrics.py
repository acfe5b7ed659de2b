"""Metrics of recorded runs, computed from the bag alone (no ROS graph).

    metrics BAG [BAG2 …] [--format text|markdown|csv|json] [--plots DIR] [--html OUT.html]
            [--steady-from S] [--namespace NS]

Recognises the experiment from the recorded reference: a step experiment gets the
published step table (rise 10–90 %, settling ±2 %, overshoot), a tracking run max
error, RMSE and MAE (absolute and in % of the reference peak-to-peak) over the stated
window. Both get the control effort, the chattering of u (total variation, content
above 100 Hz) and the loop timing when the bag has /diagnostics. With two bags the
metrics are printed side by side with the difference b − a (more bags: one table each).
A tracking run also gets its figures over stated windows (``windows`` in the JSON:
steady state from ``--steady-from`` S, default the benchmark's 0.5 s, and the whole
run, in nm, % of p-p and multiples of the stage's sensor noise) and what ran (``run``:
law, stage, rate, timing, commit, from the recorded parameters). ``--plots DIR`` writes
tracking, error, control, sliding-variable and phase-plane PNGs (two bags overlaid).
``--html OUT.html`` writes one self-contained page: one run, or all the bags side by
side (overlaid figures, each metric per run with its ratio to the first).

A bag cut short (no MCAP footer, fewer messages than its metadata.yaml counts, or a
run that stops before the experiment's end) is read as far as it goes, with one
line on stderr, ``metrics: bag B is incomplete: recovered N messages, the run ends
at t = … s of … s (…)``, and ``"complete": false`` with those figures in the JSON
(``"complete": true`` for a whole run); ``--strict`` makes it an error (exit 2).
Reading a big bag shows its progress on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..analysis.report import report
from ..analysis.run import RecordedRun
from ..analysis.tables import render_one, render_pair
from ..progress import Progress
from ..recording.errors import BagError
from ..recording.details import run_details
from ..recording.runs import load_run
from .run_context import run_context

PROGRESS_DELAY_S = 2.0  # reading a bag that takes longer than this shows its progress


def read_run(path: Path, *, tool: str, namespace: str | None = None,
             steady_from_s: float | None = None) -> tuple[RecordedRun, dict]:
    """The run in bag ``path`` and its report (with what ran, ``run``), with progress
    on stderr for a big bag."""
    with Progress(f"{tool}: reading {path}", unit="B", delay=PROGRESS_DELAY_S,
                  leave=False) as progress:
        def reading(done: int, total: int) -> None:
            progress.set_total(total)
            progress.set(done)
            if done >= total:
                progress.note("decoding the messages")

        run = load_run(path, namespace=namespace, progress=reading)
        progress.note("computing the metrics")
        details = run_details(path)
        context = run_context(details, fast_loop=details.arrival_topic.endswith("/samples"),
                              experiment=run.experiment)
        out = report(run, steady_from_s=steady_from_s, noise_rms_nm=context.noise_rms_nm)
        out["run"] = context.as_dict()
        return run, out


def incomplete_lines(runs: list[RecordedRun]) -> list[str]:
    """One line per run whose bag does not hold the whole run."""
    return [run.completeness.line(run.source) for run in runs
            if run.completeness is not None and not run.completeness.complete]


def add_strict(parser: argparse.ArgumentParser) -> None:
    """``--strict``: an incomplete bag is an error."""
    parser.add_argument("--strict", action="store_true",
                        help="an incomplete bag (cut short, or a run that stops early) is an "
                             "error: exit 2")


def read_runs(paths: list[Path], *, tool: str, namespace: str | None = None,
              strict: bool = False, steady_from_s: float | None = None
              ) -> tuple[list[RecordedRun], list[dict]] | None:
    """(runs, reports) of the bags, one line on stderr per incomplete one; None, with the
    reason on stderr, if a bag cannot be read or (``strict``) one is incomplete."""
    try:
        runs, reports = map(list, zip(*(read_run(path, tool=tool, namespace=namespace,
                                                 steady_from_s=steady_from_s)
                                        for path in paths)))
    except BagError as error:
        print(f"{tool}: {error}", file=sys.stderr)
        return None
    incomplete = incomplete_lines(runs)
    for line in incomplete:
        print(f"{tool}: {line}", file=sys.stderr)
    return None if incomplete and strict else (runs, reports)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="metrics", description=__doc__.split("\n\n")[0])
    parser.add_argument("bags", nargs="+", type=Path, metavar="BAG",
                        help="one bag, or two to compare (more: with --html)")
    parser.add_argument("--format", choices=("text", "markdown", "csv", "json"), default="text")
    parser.add_argument("--plots", type=Path, metavar="DIR", help="write PNG figures here")
    parser.add_argument("--html", type=Path, metavar="OUT.html",
                        help="write the one-page HTML report here (several bags: side by side)")
    parser.add_argument("--steady-from", type=float, metavar="S", default=None,
                        help="the steady-state window starts at S s (default: 0.5 s, the "
                             "benchmark's periodic window and make run's; steps: the second "
                             "half)")
    parser.add_argument("--namespace", help="the stage's namespace when a bag holds several")
    parser.add_argument("--output", type=Path, help="write the table here instead of stdout")
    add_strict(parser)
    args = parser.parse_args(argv)
    if len(args.bags) > 2 and not args.html:
        parser.error("give one bag, or two to compare (more with --html)")
    read = read_runs(args.bags, tool="metrics", namespace=args.namespace, strict=args.strict,
                     steady_from_s=args.steady_from)
    if read is None:
        return 2
    runs, reports = read
    kinds = sorted({r["kind"] for r in reports})
    if len(kinds) > 1:
        print(f"metrics: cannot compare a {kinds[0]} run with a {kinds[1]} run", file=sys.stderr)
        return 2
    if len(reports) == 1:
        text = render_one(reports[0], args.format)
    elif len(reports) == 2:
        text = render_pair(reports[0], reports[1], args.format)
    elif args.format == "json":
        text = json.dumps(reports, indent=2)
    else:
        text = "\n".join(render_one(r, args.format) for r in reports)
    if args.output:
        args.output.write_text(text)
    else:
        sys.stdout.write(text)
    if args.plots:
        from ..analysis.plots import write_plots

        paths = write_plots(runs, args.plots)
        print(f"plots: {', '.join(str(p) for p in paths)}",
              file=sys.stderr if args.format in ("csv", "json") and not args.output else sys.stdout)
    if args.html:
        from .html_report import write_html_report

        print(f"html: {write_html_report(args.html, runs, reports)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
