#!/usr/bin/env python3
"""Two benchmark results.json files row by row: every figure that differs by more than
``--tolerance`` (relative to the larger magnitude, default 1e-9), per law and metric.

    scripts/compare_results.py docs/benchmark/results.json runs/bench/results.json

Prints how many rows and figures moved, the largest moves, and exits 0 (a report, not a
verdict: a change of the code says why its rows moved)."""

from __future__ import annotations

import argparse
import json
import math
from collections import Counter

FIGURES = ("rmse_pct", "max_pct", "settling_s", "overshoot_pct", "tv_u_per_s", "hf_fraction",
           "u_rms_v", "u_min_v", "u_max_v", "at_limit_pct")


def rows(path: str) -> dict:
    with open(path, encoding="utf-8") as handle:
        data = json.load(handle)
    return {(r["law"], r["stage"], r["reference"], float(r["rate_hz"])): r for r in data["rows"]}


def relative(a, b) -> float:
    if a is None or b is None:
        return 0.0 if a is b else math.inf
    if a == b:
        return 0.0
    return abs(a - b) / max(abs(a), abs(b))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before")
    parser.add_argument("after")
    parser.add_argument("--tolerance", type=float, default=1e-9)
    parser.add_argument("--most", type=int, default=15)
    args = parser.parse_args(argv)
    before, after = rows(args.before), rows(args.after)
    print(f"rows: {len(before)} before, {len(after)} after, "
          f"{len(before.keys() & after.keys())} in both")
    moved, stable_changed, by_law = [], [], Counter()
    for key in sorted(before.keys() & after.keys()):
        a, b = before[key], after[key]
        if a["stable"] != b["stable"]:
            stable_changed.append(key)
        worst = max(FIGURES, key=lambda f: relative(a.get(f), b.get(f)))
        change = relative(a.get(worst), b.get(worst))
        if change > args.tolerance:
            moved.append((change, key, worst, a.get(worst), b.get(worst)))
            by_law[(key[0], key[3])] += 1
    print(f"rows with a figure moved by more than {args.tolerance:g} (relative): {len(moved)}")
    for (law, rate), count in sorted(by_law.items()):
        print(f"  {law} @ {rate:g} Hz: {count}")
    print(f"verdicts (stable) changed: {len(stable_changed)} {stable_changed[:10]}")
    for change, key, figure, a, b in sorted(moved, reverse=True)[:args.most]:
        print(f"  {change:.3g}  {key}  {figure}: {a} -> {b}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
