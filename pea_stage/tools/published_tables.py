"""The published tables, computed from recorded runs (no ROS graph).

    published_tables BAG... [--format text|markdown|json]

Each bag is one run: a step run becomes a row of the step table (matched to the
published row by its amplitude), a tracking run of the complex signal a row of the
complex table; both beside the published values with the differences. An
incomplete bag gets one line on stderr and ``"complete": false`` in the JSON, as in
``metrics``; ``--strict`` makes it an error (exit 2).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..analysis.tables import Table
from ..published import published_complex_metrics, published_steps
from .metrics import add_strict, read_runs


def tables(reports: list[dict]) -> tuple[Table, Table]:
    published = published_steps()
    steps = Table("Step experiment from the recorded runs", [
        "bag", "step µm", "rise s", "pub", "Δ", "settling s", "pub", "Δ", "OS %", "pub", "Δpp"])
    complex_table = Table("Complex signal from the recorded runs (RMSE, MAE over the whole "
                          "run; max error after the first zero crossing of e)", [
        "bag", "duration s", "max err µm", "pub", "RMSE µm", "pub", "MAE µm", "pub"])
    pub = published_complex_metrics()
    for r in reports:
        if r["kind"] == "step":
            row = r["steps"][0]
            ref = published.get(round(row["step_um"], 9))
            cells = [f"{row['rise_s']:.4f}", f"{row['settling_s']:.4f}", f"{row['overshoot_pct']:.4f}"]
            if ref is None:
                steps.add([r["source"], f"{row['step_um']:g}", cells[0], "-", "-", cells[1], "-",
                           "-", cells[2], "-", "-"])
                continue
            steps.add([r["source"], f"{row['step_um']:g}",
                       cells[0], f"{ref.rise_time:g}", f"{row['rise_s'] - ref.rise_time:+.4f}",
                       cells[1], f"{ref.settling_time:g}", f"{row['settling_s'] - ref.settling_time:+.4f}",
                       cells[2], f"{ref.overshoot_pct:g}", f"{row['overshoot_pct'] - ref.overshoot_pct:+.4f}"])
        else:
            whole, after = r["tracking"]["whole"], r["tracking"]["after_transient"]
            complex_table.add([r["source"], f"{r['duration_s']:.3f}",
                               f"{after['max_error_um']:.4f}", f"{pub['max_error_um']:g}",
                               f"{whole['rmse_um']:.4f}", f"{pub['rmse_um']:g}",
                               f"{whole['mae_um']:.4f}", f"{pub['mae_um']:g}"])
    return steps, complex_table


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="published_tables", description=__doc__.split("\n\n")[0])
    parser.add_argument("bags", nargs="+", type=Path, metavar="BAG")
    parser.add_argument("--format", choices=("text", "markdown", "json"), default="text")
    add_strict(parser)
    args = parser.parse_args(argv)
    read = read_runs(args.bags, tool="published_tables", strict=args.strict)
    if read is None:
        return 2
    _, reports = read
    if args.format == "json":
        print(json.dumps(reports, indent=2))
        return 0
    for table in tables(reports):
        if table.rows:
            print(table.markdown() if args.format == "markdown" else table.text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
