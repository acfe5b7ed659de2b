"""Print the stability margins of the shipped laws (10 kHz, 1 kHz, and the robust law's
20 kHz file) on every stage preset: the markdown section the benchmark report carries,
over all of config/stages/.

    python scripts/margins_table.py [--rates 10000 1000 20000] [--stages realistic ...]
        [--laws L ...] [--json FILE] [--report DIR]

The laws are built as the benchmark builds them (pea_stage.tools.law_presets.law_spec:
the tuned presets of config/, the controller limits of the realistic drive). At a rate
only some laws have a params file for (analysis.benchmark.EXTRA_RATES_HZ: 20 kHz, the
robust law), the laws without one are left out. ``--report DIR``: the rows computed
replace those of the same law and rate in DIR/results.json's ``margins`` (the others are
kept) and DIR/report.md's margins section is written again from them (e.g.
``--rates 20000 --report docs/benchmark`` adds the 20 kHz file's table to the report
without running the suite again).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from the source tree

from pea_stage.analysis import benchmark as bm  # noqa: E402
from pea_stage.analysis import margins_report  # noqa: E402
from pea_stage.stages import load_stage, stage_names  # noqa: E402
from pea_stage.tools.law_presets import law_specs  # noqa: E402

SECTION = "## Stability margins of the linearised loop"


def update_report(directory: Path, rows: list[dict]) -> None:
    """Replace ``rows``' (law, rate) rows in DIR/results.json and rewrite the margins
    section (from its heading to the end) of DIR/report.md."""
    results_path, report_path = directory / "results.json", directory / "report.md"
    document = json.loads(results_path.read_text())
    done = {(r["law"], float(r["rate_hz"])) for r in rows}
    kept = [r for r in document.get("margins", []) if (r["law"], float(r["rate_hz"])) not in done]
    document["margins"] = kept + rows
    results_path.write_text(json.dumps(document, indent=1, allow_nan=False) + "\n")
    text = report_path.read_text()
    head = text.split(SECTION, 1)[0] if SECTION in text else text + "\n"
    report_path.write_text(head + margins_report.margins_section(document["margins"]))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rates", type=float, nargs="+", default=list(bm.ACCEPTED_RATES_HZ),
                   choices=bm.ACCEPTED_RATES_HZ)
    p.add_argument("--laws", nargs="+", default=list(bm.LAWS), choices=bm.LAWS)
    p.add_argument("--stages", nargs="+", default=None, help="default: every preset")
    p.add_argument("--json", type=Path, default=None, help="also write the rows here")
    p.add_argument("--report", type=Path, default=None, metavar="DIR",
                   help="update DIR/results.json's margins and DIR/report.md's section")
    args = p.parse_args(argv)
    configs = {name: load_stage(name) for name in (args.stages or stage_names())}
    specs = law_specs(args.laws, args.rates)
    rows = margins_report.margin_rows(specs, configs)
    print(margins_report.margins_section(rows))
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1, allow_nan=False) + "\n")
    if args.report is not None:
        update_report(args.report, rows)
        print(f"updated {args.report / 'results.json'} and {args.report / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
