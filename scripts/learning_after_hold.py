"""A scan learned after the stage has been held: what the `stage` node meets (it holds
between trajectories), offline in the compiled loop (unpaced, the same samples).

    PYTHONPATH=. python scripts/learning_after_hold.py [--file scan.npz] [--holds 0 0.5 3]
                                                       [--passes 30]

The 10 … 48 µm, 100 Hz triangle on `realistic` after a hold of H s at 10 µm, by the
shipped robust law with its input-gain adaptation and without it
(robust.gain_adaptation_s 0), alone and learning from the file (made by `learn
--passes 3` when it is not there): the RMS error of every pass, % of p-p, and the
learning's freeze.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pea_stage.analysis import benchmark as bm
from pea_stage.backends.fastloop import F_X, F_XD, FastLoop
from pea_stage.backends.safety_config import SafetyConfig
from pea_stage.backends.streamed_learning import StreamedLearning
from pea_stage.core.reference import ReferenceSample, TriangleReference
from pea_stage.stages import load_stage
from pea_stage.tools import learn
from pea_stage.tools.law_presets import law_spec

PERIOD = 1e-4
LOW, HIGH, HZ = 10.0, 48.0, 100.0


@dataclass(frozen=True)
class HeldScan:
    """LOW for ``hold`` s, then the triangle."""

    hold: float
    duration: float
    scan: TriangleReference

    def sample(self, t: float) -> ReferenceSample:
        return ReferenceSample(LOW, 0.0, 0.0) if t < self.hold else self.scan.sample(t - self.hold)


def pass_errors(law, config, hold: float, passes: int, path: Path | None):
    """(RMS error per pass % p-p, the learning's status or None)."""
    n = int(round(1.0 / (HZ * PERIOD)))
    scan = TriangleReference(LOW, HIGH, HZ, duration=passes / HZ)
    learning = StreamedLearning.open(path, rate_hz=1.0 / PERIOD, stage_config=config,
                                     save=False) if path else None
    loop = FastLoop(law, config.build(period=PERIOD),
                    HeldScan(hold, hold + passes / HZ - PERIOD, scan),
                    limits=SafetyConfig(PERIOD, law.u_min, law.u_max, 0.0,
                                        law.max_step / PERIOD), x0=LOW, paced=False,
                    learning=learning.tables if learning else None)
    k0 = int(round(hold / PERIOD))
    if learning:
        loop.learn_from(k0, learning.file_pass)
    loop.run()
    records = loop.drain()
    e = (records[k0:k0 + passes * n, F_X] - records[k0:k0 + passes * n, F_XD]).reshape(passes, n)
    return np.sqrt(np.mean(e ** 2, axis=1)) / (HIGH - LOW) * 100.0, \
        learning.tables.status() if learning else None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--file", type=Path, default=Path("runs/after_hold/scan.npz"))
    parser.add_argument("--holds", type=float, nargs="+", default=[0.0, 0.5, 3.0])
    parser.add_argument("--passes", type=int, default=30)
    args = parser.parse_args()
    if not args.file.exists():
        learn.main(["--triangle", str(LOW), str(HIGH), str(HZ), "--passes", "3",
                    "--file", str(args.file)])
    config = load_stage("realistic")
    spec = bm.known_parts(law_spec("robust_ntsmc", 1.0 / PERIOD), config)
    laws = {"adaptation on": bm.build_law(spec)[0],
            "adaptation off": bm.build_law(spec._replace(
                gains=dict(spec.gains) | {"gain_adaptation_s": 0.0}))[0]}
    print(f"RMS error per pass, % of p-p ({LOW:g} … {HIGH:g} µm, {HZ:g} Hz, realistic)")
    for name, law in laws.items():
        for path, what in ((None, "alone"), (args.file, "learning")):
            for hold in args.holds:
                rmse, status = pass_errors(law, config, hold, args.passes, path)
                freeze = "" if status is None or not status["frozen"] else \
                    f"  frozen after pass {status['frozen_at_pass']}: {status['freeze_reason']}"
                if status is not None and status["resumed"]:
                    freeze += f"  resumed {status['resumed']}x"
                print(f"{name:15s} {what:8s} hold {hold:4.1f} s: "
                      + " ".join(f"{v:.2f}" for v in rmse) + freeze)


if __name__ == "__main__":
    main()
