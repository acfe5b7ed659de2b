"""Learning on streamed trajectories (ROS-free; the stage node's): a learned file's scan
learned pass by pass whenever a trajectory streamed into a continuous
:class:`~.fastloop.FastLoop` repeats it, as the raster lines of a scan do.

The file (the ``learn`` tool's, :mod:`pea_stage.core.learning.store`) brings the scan's
pass (its N reference samples), the design's filters (Q, L: no design at run time) and
the pass learned so far. :meth:`StreamedLearning.open` refuses it (LearnedFileRefused,
naming what differs) when its rate or its stage is not the node's. Then, per trajectory
(:class:`~.reference_stream.ReferenceStream` tells :meth:`started`, :meth:`points`,
:meth:`ended`):

* **checking**: its first N samples, as they arrive, against the file's pass. A streamed
  trajectory lands on the loop's grid by interpolation, up to a sample off the file's
  instants, so a sample matches within one sample's travel at the scan's top speed plus
  1 nm (a scan of another amplitude, rate or phase is off by far more). One that differs
  is not learned ("differs": the sample, the two positions); the law alone tracks it.
* **learning**: armed (:meth:`FastLoop.learn_from`) from the first pass boundary
  (the trajectory's first sample + j·N) still ARM_AHEAD samples ahead of the loop, the
  memory started from the file's pass; the loop learns on the samples that follow the
  trajectory (REF_TRACK), so a pause or its end stops it.
* **its end** (experiment_done, a new trajectory, abandoned, :meth:`close`): the
  learning stops and, with ``save``, the learned pass goes back to the file (written
  whole, then renamed), the RMS errors of this trajectory's passes appended to the
  file's.

:meth:`status` is what the node's ``/diagnostics`` reports: the state, the passes, the
first / last / best pass RMS error (µm and % of the scan's p-p), the freeze and its
reason, the samples of the last pass at the range and at the slew limit.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..core.kernels.learning import LearningTables
from ..core.learning import store
from ..core.learning.design import LearningDesign

ARM_AHEAD = 50
"""Samples ahead of the loop a pass boundary must be for the learning to be armed there."""
MATCH_FLOOR_UM = 1e-3
"""µm: the match's tolerance beyond a sample's travel."""
STATES = ("waiting", "checking", "learning", "differs", "too short", "done")


class StreamedLearning:
    """One learned file's scan, on the trajectories streamed into ``loop`` (module
    text). Made by :meth:`open` before the loop (whose ``learning`` its ``tables``
    are), then :meth:`attach`; ``save``: write the learned pass back at each
    trajectory's end."""

    def __init__(self, path: Path, learned: np.ndarray, reference: np.ndarray, meta: dict,
                 *, period: float, stage_config, save: bool = True, hysteresis=None) -> None:
        self.path = Path(path)
        self.stage_config = stage_config
        self.hysteresis = hysteresis
        self.file_pass = np.asarray(learned, dtype=float)
        self.reference = np.asarray(reference, dtype=float)
        self.meta = meta
        self.n = self.reference.shape[1]
        self.period = float(period)
        self.save = bool(save)
        self.design = LearningDesign.from_summary(meta["design"],
                                                  *store.design_filters(path, meta))
        self.tables = LearningTables([self.design.parameter_column(self.n, self.reference)])
        self.p_p = float(np.ptp(self.reference[0])) or 1.0
        self.tolerance = float(np.max(np.abs(self.reference[1]))) * self.period + MATCH_FLOOR_UM
        self.loop = None
        self.state = "waiting"
        self.detail = ""
        self.trajectories = 0
        self.learned_trajectories = 0
        self.saved = 0
        self.kept = False  # the last trajectory's pass written to the file
        self.save_error: str | None = None
        self._origin: int | None = None
        self._seen = np.zeros(self.n, dtype=bool)
        self._positions = np.full(self.n, np.nan)

    @classmethod
    def open(cls, path: Path, *, rate_hz: float, stage_config, save: bool = True,
             hysteresis=None) -> "StreamedLearning":
        """The learned file at ``path`` for a loop at ``rate_hz`` on the stage
        ``stage_config`` describes, with the hysteresis feedforward of ``hysteresis``
        (the part; None: none); LearnedFileRefused naming what differs."""
        learned, reference, meta = store.read(path)
        store.check(path, meta, rate_hz=rate_hz, stage_config=stage_config,
                    hysteresis_ff=hysteresis)
        return cls(path, learned, reference, meta, period=1.0 / rate_hz,
                   stage_config=stage_config, save=save, hysteresis=hysteresis)

    def attach(self, loop) -> None:
        """The loop it learns in (built with ``learning=self.tables``)."""
        if loop.learning is not self.tables:
            raise ValueError("the loop was not built with this learning's tables")
        self.loop = loop

    # -- the stream's watch ----------------------------------------------------------
    def started(self, origin: int) -> None:
        """A trajectory whose first point is at sample ``origin``."""
        self._end_trajectory()
        self.trajectories += 1
        self._origin = int(origin)
        self._seen[:] = False
        self._positions[:] = np.nan
        self.state, self.detail = "checking", f"trajectory {self.trajectories}"

    def points(self, k0: int, values: np.ndarray) -> None:
        """The trajectory's points for samples k0… (n, 3) µm: checked while its first
        pass is incomplete, then the learning armed."""
        if self.state != "checking":
            return
        index = np.arange(k0, k0 + values.shape[0]) - self._origin
        inside = (index >= 0) & (index < self.n)
        self._positions[index[inside]] = values[inside, 0]
        self._seen[index[inside]] = True
        wrong = np.flatnonzero(self._seen & (np.abs(self._positions - self.reference[0])
                                             > self.tolerance))
        if wrong.size:
            s = int(wrong[0])
            self.state = "differs"
            self.detail = (f"trajectory {self.trajectories}: sample {s} of its first pass at "
                           f"{self._positions[s]:.4f} µm, the file's scan at "
                           f"{self.reference[0, s]:.4f} µm (tolerance {self.tolerance:.4f} µm)"
                           ": not learned")
            return
        if self._seen.all():
            self._arm()

    def ended(self) -> None:
        """The trajectory ended (experiment_done or abandoned)."""
        self._end_trajectory()

    def close(self) -> None:
        """The node stops: the open trajectory's learning ends (and is saved)."""
        self._end_trajectory()

    def _arm(self) -> None:
        ahead = self.loop.next_free_sample
        ahead += ARM_AHEAD if ahead else 0
        passes = max(0, math.ceil((ahead - self._origin) / self.n))
        start = self._origin + passes * self.n
        self.loop.learn_from(start, self.file_pass)
        self.state = "learning"
        self.learned_trajectories += 1
        self.detail = (f"trajectory {self.trajectories}: learning from sample {start} "
                       f"(its pass {passes})")

    def _end_trajectory(self) -> None:
        if self.state == "learning":
            self.loop.stop_learning()
            status = self.tables.status()
            self.kept = False
            if status["passes"] == 0:
                self.state, self.detail = "too short", (
                    f"trajectory {self.trajectories}: ended before its first learned pass "
                    "closed: not learned")
            else:
                self.state, self.detail = "done", (
                    f"trajectory {self.trajectories}: {status['passes']} passes learned")
                if self.save:
                    self._save(status)
        elif self.state == "checking":
            self.state, self.detail = "too short", (
                f"trajectory {self.trajectories}: ended within its first pass: not learned")
        self._origin = None

    def _save(self, status: dict) -> None:
        learned = self.tables.learned_pass()
        rmse = list(self.meta.get("rmse_per_pass", [])) + self.pass_rmse_um()
        try:
            store.save(self.path, learned, reference=self.reference,
                       rate_hz=self.meta["rate_hz"], stage_config=self.stage_config,
                       channel=self.meta["channel"], law=self.meta.get("law", ""),
                       design=self.meta["design"], rmse_per_pass=rmse, status=status,
                       filters=self.meta["filters"], hysteresis_ff=self.hysteresis)
        except OSError as error:  # the learned pass is not lost: it stays the file's next
            self.save_error = f"{self.path}: {error}"
            return
        self.file_pass = learned
        self.meta["rmse_per_pass"] = rmse
        self.saved += 1
        self.kept = True
        self.save_error = None

    def pass_rmse_um(self) -> list[float]:
        """The RMS errors (µm) of this trajectory's passes, each as it closed."""
        return [float(v) for v in self.tables.pass_rmse()]

    # -- reports ----------------------------------------------------------------------
    def status(self) -> dict:
        """The diagnostics' values (module text)."""
        s = self.tables.status()
        pct = 100.0 / self.p_p
        values = {"state": self.state, "detail": self.detail, "file": str(self.path),
                  "pass_samples": self.n, "trajectories_total": self.trajectories,
                  "learned_trajectories_total": self.learned_trajectories,
                  "saved_total": self.saved}
        if self.state in ("learning", "done"):
            values |= {"passes": s["passes"], "first_rmse_um": s["first_rmse_um"],
                       "last_rmse_um": s["last_rmse_um"], "best_rmse_um": s["best_rmse_um"],
                       "last_rmse_pct": s["last_rmse_um"] * pct,
                       "best_rmse_pct": s["best_rmse_um"] * pct,
                       "frozen": s["frozen"], "freeze_reason": s["freeze_reason"] or "none",
                       "reverted": s["reverted"], "resumed": s["resumed"],
                       "range_samples": s["range_samples"],
                       "slew_samples": s["slew_samples"]}
        if self.save_error:
            values["save_error"] = self.save_error
        return values

    def diagnostics(self) -> tuple[str, str, list[tuple[str, str]]]:
        """(level "ok"/"warn", message, [(key, value text)]) of the node's learning
        status: warn when frozen or when the last trajectory was not learned."""
        values = self.status()
        warn = self.frozen or values["state"] in ("differs", "too short")
        message = f"learning {values['state']}"
        if "passes" in values:
            message += f": {values['passes']} passes, the last {values['last_rmse_pct']:.4g} % p-p"
        pairs = [(f"learning.{k}", f"{v:.6g}" if isinstance(v, float) else str(v))
                 for k, v in values.items()]
        return ("warn" if warn else "ok"), message, pairs

    @property
    def frozen(self) -> bool:
        return self.state in ("learning", "done") and self.tables.status()["frozen"]


__all__ = ["ARM_AHEAD", "STATES", "StreamedLearning"]
