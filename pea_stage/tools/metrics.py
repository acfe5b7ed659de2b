"""Metrics of recorded runs, computed from the bag alone (no ROS graph).

    metrics BAG [BAG2] [--format text|markdown|csv|json] [--plots DIR] [--namespace NS]

Recognises the experiment from the recorded reference: a step experiment gets the
published step table (rise 10–90 %, settling ±2 %, overshoot), a tracking run max
error, RMSE and MAE (absolute and in % of the reference peak-to-peak) over the stated
window. Both get the control effort, the chattering of u (total variation, content
above 100 Hz) and the loop timing when the bag has /diagnostics. With two bags the
metrics are printed side by side with the difference b − a. ``--plots DIR`` writes
tracking, error, control, sliding-variable and phase-plane PNGs (two bags overlaid).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..analysis.report import report
from ..analysis.tables import render_one, render_pair
from ..recording.errors import BagError
from ..recording.runs import load_run


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="metrics", description=__doc__.split("\n\n")[0])
    parser.add_argument("bags", nargs="+", type=Path, metavar="BAG",
                        help="one bag, or two to compare")
    parser.add_argument("--format", choices=("text", "markdown", "csv", "json"), default="text")
    parser.add_argument("--plots", type=Path, metavar="DIR", help="write PNG figures here")
    parser.add_argument("--namespace", help="the stage's namespace when a bag holds several")
    parser.add_argument("--output", type=Path, help="write the table here instead of stdout")
    args = parser.parse_args(argv)
    if len(args.bags) > 2:
        parser.error("give one bag, or two to compare")
    try:
        runs = [load_run(path, namespace=args.namespace) for path in args.bags]
        reports = [report(run) for run in runs]
    except BagError as error:
        print(f"metrics: {error}", file=sys.stderr)
        return 2
    if len(reports) == 2 and reports[0]["kind"] != reports[1]["kind"]:
        print(f"metrics: cannot compare a {reports[0]['kind']} run with a "
              f"{reports[1]['kind']} run", file=sys.stderr)
        return 2
    text = render_one(reports[0], args.format) if len(reports) == 1 else \
        render_pair(reports[0], reports[1], args.format)
    if args.output:
        args.output.write_text(text)
    else:
        sys.stdout.write(text)
    if args.plots:
        from ..analysis.plots import write_plots

        paths = write_plots(runs, args.plots)
        print(f"plots: {', '.join(str(p) for p in paths)}",
              file=sys.stderr if args.format in ("csv", "json") and not args.output else sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
