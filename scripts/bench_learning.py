#!/usr/bin/env python3
"""The learned reference in the fast loop, on the wall clock: what it costs per sample
and whether the paced loop learns the offline samples.

One invocation, one process, at --rate (10 kHz): the bare pacing loop (the machine's
limit), the fast loop with the robust law on the simulated `realistic` stage along a
38 µm p-p triangle at --frequency without learning, and the same with the learning
(designed for that scan). Printed: lateness after each deadline (p50, p99, max µs),
the law's time per sample (read → law done, p50, p99 µs; the learning's step runs in
it), the ratio of learning to no learning, and the RMS error of the last pass paced
and offline (the batch loop: equal when the samples are). Figures depend on the
machine and its load: compare the runs of one invocation.

    PYTHONPATH=. python scripts/bench_learning.py [--seconds 2] [--frequency 50]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pea_stage.backends.fastloop import F_LATE, F_LAW, F_U, F_X, FastLoop, bare_lateness_us  # noqa: E402
from pea_stage.backends.safety_config import SafetyConfig  # noqa: E402
from pea_stage.core.kernels.learning import LearningTables  # noqa: E402
from pea_stage.core.learning.design import design  # noqa: E402
from pea_stage.core.learning.run import learn_offline, pass_metrics  # noqa: E402
from pea_stage.core.reference import TriangleReference  # noqa: E402
from pea_stage.nodes.rt_options import apply_options, tight_timer_slack  # noqa: E402
from pea_stage.stages import load_stage  # noqa: E402
from pea_stage.tools.learn import build_law  # noqa: E402


def figures(values) -> dict:
    return {"p50": float(np.percentile(values, 50)), "p99": float(np.percentile(values, 99)),
            "max": float(np.max(values))}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=2.0)
    parser.add_argument("--frequency", type=float, default=50.0)
    parser.add_argument("--rate", type=float, default=10_000.0)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--priority", type=int, default=80,
                        help="SCHED_FIFO priority of every loop (0: off; refused: reported)")
    args = parser.parse_args(argv)
    period = 1.0 / args.rate
    config = load_stage("realistic")
    law = build_law("robust_ntsmc", config)
    n = int(round(args.rate / args.frequency))
    passes = max(3, int(round(args.seconds * args.frequency)))
    reference = TriangleReference(10.0, 48.0, args.frequency, duration=(passes * n - 1) * period)
    learning = design(law, config, dataclasses.replace(reference, duration=passes / args.frequency),
                      period=period)
    limits = SafetyConfig(period=period, u_min=law.u_min, u_max=law.u_max,
                          slew_rate=law.max_step / period)
    out = {"rate_hz": args.rate, "samples": passes * n, "cutoff_hz": learning.cutoff_hz,
           "taps": int(learning.f_taps.size + learning.q_taps.size)}
    outcomes: list[str] = []

    def setup():  # the stage node's real-time options, in each loop's thread
        tight_timer_slack()
        outcomes.extend(o.line() for o in apply_options(sched_fifo_priority=args.priority))

    out["bare_lateness_us"] = figures(bare_lateness_us(args.rate, passes * n * period,
                                                       thread_setup=setup))
    records = {}
    for name, tables in (("without", None),
                         ("with", LearningTables([learning.parameter_column(n)]))):
        loop = FastLoop(law, config.build(period=period), reference, limits=limits, x0=10.0,
                        learning=tables)
        loop.start(thread_setup=setup).join()
        rec = loop.drain()
        records[name] = rec
        out[name] = {"lateness_us": figures(rec[:, F_LATE]), "law_us": figures(rec[:, F_LAW]),
                     "late_samples": loop.late_samples}
    offline = learn_offline(law, config.build(period=period), reference, learning,
                            passes=passes, period=period)
    paced = pass_metrics(records["with"][:, F_X], offline.record.xd[0],
                         records["with"][:, F_U], n, u_limits=(law.u_min, law.u_max),
                         max_step=law.max_step)
    out["last_pass_rmse_pct"] = {"paced": paced[-1].rmse_pct,
                                 "offline": offline.passes[-1].rmse_pct}
    out["rt_outcomes"] = sorted(set(outcomes))
    out["same_samples"] = bool(np.array_equal(records["with"][:, F_U], offline.record.u[0]))
    out["law_us_ratio_p50"] = out["with"]["law_us"]["p50"] / out["without"]["law_us"]["p50"]
    out["lateness_us_ratio_p99"] = (out["with"]["lateness_us"]["p99"]
                                    / max(out["without"]["lateness_us"]["p99"], 1e-9))
    print(json.dumps(out, indent=1))
    if args.out is not None:
        args.out.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
