#!/usr/bin/env python3
"""Wall time of ``benchmark monte-carlo N`` on 2 local processes and on a 2-worker
Dask LocalCluster, and whether both give the same results.

    python scripts/bench_monte_carlo.py [--plants 200] [--stage realistic] [--seed 1]
        [--chunk 25] [--complex-duration S] [--out-dir runs/monte_carlo]

Runs ``benchmark monte-carlo N --stage S --workers 2`` into OUT/local, then starts
``distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1)`` (its
start-up is timed apart) and runs the same with ``--dask <its address>`` into OUT/dask;
prints both wall times (as the command measured them: from the first chunk submitted
to the last row received), their ratio and whether monte_carlo.json is identical apart
from its header. Both runs use the law presets as they are at the start (a snapshot),
so a preset rewritten meanwhile cannot make them differ. Needs ``distributed``.
Exit status: 0 identical, 1 not, 2 bad arguments.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pea_stage import presets  # noqa: E402
from pea_stage.tools import benchmark as tool  # noqa: E402


def _results(path: Path) -> tuple[dict, dict]:
    document = json.loads(path.read_text())
    return document.pop("header"), document


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--plants", type=int, default=200)
    p.add_argument("--stage", default="realistic")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--chunk", type=int, default=None)
    p.add_argument("--complex-duration", type=float, default=None)
    p.add_argument("--out-dir", type=Path, default=Path("runs/monte_carlo"))
    args = p.parse_args(argv)
    try:
        from distributed import LocalCluster
    except ImportError:
        p.error("needs distributed: expected it importable, found it missing")
    common = ["monte-carlo", str(args.plants), "--stage", args.stage, "--seed", str(args.seed),
              "--force"]
    if args.chunk:
        common += ["--chunk", str(args.chunk)]
    if args.complex_duration:
        common += ["--complex-duration", str(args.complex_duration)]
    snapshot = Path(tempfile.mkdtemp(prefix="mc_presets_"))
    shutil.copytree(ROOT / "config" / "controller", snapshot / "controller")
    os.environ[presets.CONFIG_PATH_ENV] = str(snapshot)  # the law presets, searched first
    try:
        local_dir, dask_dir = args.out_dir / "local", args.out_dir / "dask"
        if tool.main([*common, "--workers", "2", "--out-dir", str(local_dir)]) != 0:
            return 1
        start = time.perf_counter()
        with LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                          dashboard_address=None) as cluster:
            startup = time.perf_counter() - start
            if tool.main([*common, "--no-plots", "--dask", cluster.scheduler_address,
                          "--out-dir", str(dask_dir)]) != 0:
                return 1
    finally:
        shutil.rmtree(snapshot, ignore_errors=True)
    local_header, local = _results(local_dir / "monte_carlo.json")
    dask_header, on_dask = _results(dask_dir / "monte_carlo.json")
    same = local == on_dask
    print(f"plants {args.plants}, {local_header['chunks']} chunks of {local_header['chunk']}, "
          f"complex {local_header['settings']['complex_duration_s']:g} s, backend "
          f"{local_header['backend']}")
    print(f"2 local processes:       {local_header['wall_time_s']:8.1f} s")
    print(f"2-worker LocalCluster:   {dask_header['wall_time_s']:8.1f} s "
          f"(+ {startup:.1f} s cluster start-up); ratio dask/local "
          f"{dask_header['wall_time_s'] / max(local_header['wall_time_s'], 1e-9):.2f}")
    print(f"results identical (plants, rows, distributions): {'yes' if same else 'NO'}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
