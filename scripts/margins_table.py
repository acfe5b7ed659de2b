"""Print the stability margins of the shipped laws (10 kHz and 1 kHz) on every stage
preset: the markdown section the benchmark report carries, over all of config/stages/.

    python scripts/margins_table.py [--rates 10000 1000] [--stages realistic ...]
        [--json FILE]

The laws are built as the benchmark builds them (pea_stage.tools.law_presets.law_spec:
the tuned presets of config/, the controller limits of the realistic drive).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pea_stage.analysis import benchmark as bm
from pea_stage.analysis import margins_report
from pea_stage.stages import load_stage, stage_names
from pea_stage.tools.law_presets import law_spec


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rates", type=float, nargs="+", default=list(bm.RATES_HZ))
    p.add_argument("--laws", nargs="+", default=list(bm.LAWS), choices=bm.LAWS)
    p.add_argument("--stages", nargs="+", default=None, help="default: every preset")
    p.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = p.parse_args(argv)
    configs = {name: load_stage(name) for name in (args.stages or stage_names())}
    specs = {(law, rate): law_spec(law, rate) for rate in args.rates for law in args.laws}
    rows = margins_report.margin_rows(specs, configs)
    print(margins_report.margins_section(rows))
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1, allow_nan=False) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
