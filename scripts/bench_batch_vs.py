#!/usr/bin/env python3
"""The batch loop against an earlier commit's, side by side in one run.

    python scripts/bench_batch_vs.py --base REV [--rounds 3] [--full]

Checks REV out into a temporary git worktree, then runs its scripts/bench_batch.py and
this checkout's in turn, ``--rounds`` times each (``--quick`` unless ``--full``), and
prints for every law and N the median samples per second per core of the numba backend
of both and their ratio (> 1: this checkout is faster). Both measure CPU time of one
process, so a loaded machine slows both alike; alternating the rounds spreads drift.
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ROW = re.compile(r"^\s*(\d+)\s+numba\s+([\d,]+)\s")
LAW = re.compile(r"^(\w+): single-run loop ([\d,]+) samples/s/core")


def measure(checkout: Path, full: bool) -> dict:
    """{(law, N): numba samples/s/core} (N 0: the single-run loop) of one bench run."""
    command = [sys.executable, str(checkout / "scripts" / "bench_batch.py")]
    if not full:
        command.append("--quick")
    text = subprocess.run(command, cwd=checkout, check=True, capture_output=True,
                          text=True, env={"PYTHONPATH": str(checkout), "PATH": "/usr/bin:/bin"}
                          ).stdout
    out, law = {}, None
    for line in text.splitlines():
        if match := LAW.match(line):
            law = match.group(1)
            out[(law, 0)] = float(match.group(2).replace(",", ""))
        elif (match := ROW.match(line)) and law:
            out[(law, int(match.group(1)))] = float(match.group(2).replace(",", ""))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", required=True, help="the commit to compare with")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--full", action="store_true", help="bench_batch.py without --quick")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        base = Path(folder) / "base"
        subprocess.run(["git", "worktree", "add", "--detach", "-q", str(base), args.base],
                       cwd=ROOT, check=True)
        try:
            runs = {"base": [], "this": []}
            for _ in range(args.rounds):
                runs["base"].append(measure(base, args.full))
                runs["this"].append(measure(ROOT, args.full))
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT,
                           check=False)
    keys = sorted(set().union(*runs["base"]) & set().union(*runs["this"]))
    print(f"numba backend, samples/s/core, median of {args.rounds} alternating runs; "
          f"base {args.base}, this checkout")
    print(f"{'law':>14} {'N':>6} {'base':>14} {'this':>14} {'this/base':>10}")
    for key in keys:
        old = statistics.median(r[key] for r in runs["base"] if key in r)
        new = statistics.median(r[key] for r in runs["this"] if key in r)
        label = "single" if key[1] == 0 else str(key[1])
        print(f"{key[0]:>14} {label:>6} {old:14,.0f} {new:14,.0f} {new / old:10.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
