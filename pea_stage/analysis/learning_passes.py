"""The RMS error per learning pass of a recorded run (the fast loop's ``pass`` column):
what the metrics tool tabulates and the report plots against the pass."""

from __future__ import annotations

import numpy as np

from ..core.learning.run import linear_mask
from .run import RecordedRun


def pass_rows(run: RecordedRun) -> list[dict]:
    """One row per pass of each learned trajectory (a run of samples whose pass column
    counts up from 0): trajectory and pass (both from 1), samples, whether the pass is
    whole (as long as the trajectory's first), the RMS error over the pass and over the
    linear 80 % of its ramps (nm and % of the trajectory's p-p) and the max |error| (nm),
    of the true position where the bag has it, else the measured one. [] without a pass
    column or a learned sample."""
    if run.learning_pass is None:
        return []
    passes = np.asarray(run.learning_pass)
    position = run.x_true if run.x_true is not None else run.x
    begins = (passes == 0) & np.r_[True, passes[:-1] != 0]  # a trajectory's pass 0
    trajectory = np.cumsum(begins)
    rows = []
    for number in range(1, int(trajectory.max()) + 1):
        mine = (trajectory == number) & (passes >= 0)
        p, xd, e = passes[mine], run.xd[mine], (position - run.xd)[mine]
        span = float(np.ptp(xd)) or 1.0
        length = int(np.sum(p == 0))
        mask = linear_mask(xd[:length])
        for index in range(int(p.max()) + 1):
            err = e[p == index]
            if err.size == 0:
                continue
            linear = err[mask[:err.size]]
            rows.append({"trajectory": number, "pass": index + 1, "samples": int(err.size),
                         "whole": bool(err.size == length),
                         "rmse_nm": 1e3 * float(np.sqrt(np.mean(err ** 2))),
                         "rmse_pct": 100.0 * float(np.sqrt(np.mean(err ** 2))) / span,
                         "rmse_linear_pct": 100.0 * float(np.sqrt(np.mean(linear ** 2))) / span
                         if linear.size else float("nan"),
                         "max_nm": 1e3 * float(np.max(np.abs(err)))})
    return rows


__all__ = ["pass_rows"]
