"""How far the benchmark's figures move when every matrix exponential (the ZOH Φ, Γ of
the stage, the observers, the nominal model) is off by a relative ``eps``: a case of
the grid run as it is and with expm(·)·(1 + eps), each in its own process.

    python scripts/roundoff_sensitivity.py [--eps 2.2e-16 1e-12]
        [--cases robust_ntsmc:realistic:complex:10000 ...] [--against results.json]

Prints, per case and figure of its results.json row, the relative change for every
``eps`` (and, with ``--against``, the relative difference of the run as it is from
that file's row). The laws that switch (the robust law's reaching term, the relay of
sign_smc) and the quantisation of the sensor and the DAC turn a change of 1e-12 in Φ
into a change of 1e-3 to 1e-1 of the noise-level figures (a step's RMSE after
settling, overshoot, high-frequency fraction of u); the robust law's even from one
unit in the last place.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ("rmse_pct", "max_pct", "overshoot_pct", "settling_s", "u_rms_v", "u_max_v",
           "tv_u_per_s", "hf_fraction", "at_limit_pct")
CASES = ["robust_ntsmc:realistic:complex:10000", "robust_ntsmc:realistic:step_1um:10000",
         "pid_ff:realistic_payload:step_100um:10000",
         "sign_smc:realistic_mode2_series_2p5k:complex:10000"]


def run(case: str, eps: float) -> dict:
    """The row of ``case`` (law:stage:reference:rate), expm scaled by 1 + eps."""
    law, stage, reference, rate = case.split(":")
    code = f"""
import json, sys
sys.path.insert(0, {str(ROOT)!r})
from pea_stage.core import estimators, model
from pea_stage.core.stage import plant
for module in (model, plant, estimators):
    module.expm = (lambda f: lambda m: f(m) * (1.0 + {eps!r}))(module.expm)
from pea_stage.analysis import benchmark as bm
from pea_stage.stages import load_stage
from pea_stage.tools.law_presets import law_spec
row = bm.run_case(bm.Case({law!r}, {stage!r}, {reference!r}, {float(rate)!r}),
                  load_stage({stage!r}), law_spec({law!r}, {float(rate)!r}), bm.Settings(),
                  seed=1).row
print(json.dumps(row))
"""
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def relative(a, b) -> str:
    if not isinstance(a, float) or not isinstance(b, float):
        return "–" if a == b else "≠"
    return f"{abs(a - b) / max(abs(a), abs(b), 1e-300):.1e}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--eps", type=float, nargs="+", default=[2.0 ** -52, 1e-12])
    p.add_argument("--cases", nargs="+", default=CASES, metavar="LAW:STAGE:REFERENCE:RATE")
    p.add_argument("--against", type=Path, default=None,
                   help="a results.json: also the run's difference from its rows")
    args = p.parse_args(argv)
    rows = {}
    if args.against is not None:
        rows = {(r["law"], r["stage"], r["reference"], float(r["rate_hz"])): r
                for r in json.loads(args.against.read_text())["rows"]}
    head = ["case", "figure", "value"] + [f"×(1 + {e:.3g})" for e in args.eps]
    head += ["vs --against"] if rows else []
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for case in args.cases:
        base = run(case, 0.0)
        moved = [run(case, eps) for eps in args.eps]
        law, stage, reference, rate = case.split(":")
        committed = rows.get((law, stage, reference, float(rate)))
        for figure in FIGURES:
            if not isinstance(base.get(figure), float):
                continue
            cells = [case, figure, f"{base[figure]:.6g}"]
            cells += [relative(base[figure], m[figure]) for m in moved]
            if rows:
                cells.append(relative(base[figure], committed[figure]) if committed else "–")
            print("| " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
