"""Learn a repeated scan: design the learned reference correction for a stage and a law,
run passes of a triangle or a raster's sawtooth, print the RMS error of every pass and
keep what was learned in a file that the next run of the same scan starts from.

    learn --triangle 10 48 50 [--stage realistic] [--law robust_ntsmc] [--passes 12]
    learn --sawtooth 10 48 50 [--rise 0.9] ...
          [--design-stage FILE] [--hysteresis-ff] [--passes-only] [--file PATH] [--fresh]
          [--fast-loop] [--json OUT]

The law is the benchmark's (the shipped params at 10 kHz, told the stage file's delay
and second mode). The learning is designed (:mod:`pea_stage.core.learning.design`) from
``--design-stage`` (a stage file, e.g. identify's stage.yaml; default: the stage's own),
along the scan, and runs on ``--stage`` offline (the batch loop) or, with
``--fast-loop``, in the compiled loop paced at the rate by the wall clock: the same
samples. The file (default ``learned/<stage>_<law>_<rate>hz_<hash12>.npz``) is reloaded
when it exists and is for this scan, stage, rate and channel, with the design it keeps
(no new design); one that is not is refused (exit 2) unless ``--fresh`` (then the
learning is designed again, starts from zero and overwrites it).
``--hysteresis-ff`` adds the inverse of the design stage's Bouc–Wen hysteresis (its
fit) to the law's output in every run, the design's included (docs/learning.md,
"Hysteresis feedforward"); the file records it and is refused by a loop without it.
``--passes-only`` runs the passes without learning (the law alone, or with
``--hysteresis-ff``: the feedforward's effect alone) and keeps no file.
Exit status 0; 2 for bad arguments, a refused design or a refused file.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

from ..core.errors import ParameterError
from ..core.learning import store
from ..core.learning.design import LearningDesign, design
from ..core.learning.run import freeze_text, learn_offline, pass_metrics
from ..core.reference import SawtoothReference, TriangleReference
from ..stages import StageError, load_stage

RATE_HZ = 10_000.0
CHANNEL = "reference"  # the learned value corrects the law's reference (design's default)


def build_law(name: str, config):
    """The benchmark's law for the stage (its delay and second mode told)."""
    from ..analysis import benchmark as bm
    from .law_presets import law_spec
    return bm.build_law(bm.known_parts(law_spec(name, RATE_HZ), config))[0]


def hysteresis_part(config):
    """The stage file's hysteresis (its fit), for the feedforward; ParameterError if it
    has none."""
    if config.hysteresis is None:
        raise ParameterError("--hysteresis-ff", "a stage without hysteresis",
                             "a stage file with a hysteresis part (identify's fit)")
    return config.hysteresis


def print_passes(passes) -> None:
    print(f"{'pass':>4} {'RMSE %':>9} {'linear %':>9} {'max µm':>8} {'range':>5} {'slew':>5}")
    for p in passes:
        print(f"{p.index:4d} {p.rmse_pct:9.4f} {p.rmse_linear_pct:9.4f} {p.max_um:8.4f} "
              f"{p.range_samples:5d} {p.slew_samples:5d}")


def run_passes_only(args, law, config, reference, hysteresis, n: int, period: float) -> int:
    """The passes without learning (the law alone, or with the feedforward): the table."""
    run = learn_offline(law, config.build(period=period), reference, None, passes=args.passes,
                        period=period, hysteresis=hysteresis)
    print(f"learn: no learning{', the hysteresis feedforward' if hysteresis else ''}")
    print_passes(run.passes)
    if args.json is not None:
        args.json.write_text(json.dumps({"passes": [p.as_dict() for p in run.passes]},
                                        indent=1))
    return 0


def run_fast_loop(law, stage, reference, tables, passes: int, n: int, period: float,
                  hysteresis=None):
    """The passes in the compiled loop, paced at the rate: (x, xd, u) records, late."""
    from ..core.kernels.hysteresis import HysteresisFeedforward
    from ..backends.fastloop import F_U, F_X, F_XD, FastLoop
    from ..backends.safety_config import SafetyConfig
    limits = SafetyConfig(period=period, u_min=law.u_min, u_max=law.u_max,
                          slew_rate=law.max_step / period)
    bounded = dataclasses.replace(reference, duration=(passes * n - 1) * period)
    loop = FastLoop(law, stage, bounded, limits=limits, x0=reference.sample(0.0).position,
                    learning=tables, hysteresis=HysteresisFeedforward([hysteresis]))
    loop.start().join()
    if loop.error is not None:
        raise loop.error
    records = loop.drain()
    return records[:, F_X], records[:, F_XD], records[:, F_U], loop.late_samples


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    shape = parser.add_mutually_exclusive_group(required=True)
    shape.add_argument("--triangle", nargs=3, type=float, metavar=("LOW", "HIGH", "HZ"))
    shape.add_argument("--sawtooth", nargs=3, type=float, metavar=("LOW", "HIGH", "HZ"))
    parser.add_argument("--rise", type=float, default=0.9, help="the sawtooth's rise share")
    parser.add_argument("--stage", default="realistic")
    parser.add_argument("--design-stage", default=None)
    parser.add_argument("--law", default="robust_ntsmc")
    parser.add_argument("--passes", type=int, default=12)
    parser.add_argument("--file", type=Path, default=None)
    parser.add_argument("--fresh", action="store_true")
    parser.add_argument("--hysteresis-ff", action="store_true",
                        help="the design stage's hysteresis inverse in the loop")
    parser.add_argument("--passes-only", action="store_true",
                        help="the passes without learning; no file")
    parser.add_argument("--fast-loop", action="store_true")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    period = 1.0 / RATE_HZ
    try:
        config = load_stage(args.stage)
        model_config = load_stage(args.design_stage) if args.design_stage else config
        if args.passes < 3:
            raise ParameterError("--passes", args.passes, "at least 3 (2 settle, then learn)")
        low, high, hz = args.triangle or args.sawtooth
        reference = TriangleReference(low, high, hz, duration=args.passes / hz) \
            if args.triangle else SawtoothReference(low, high, hz, rise=args.rise,
                                                    duration=args.passes / hz)
        law = build_law(args.law, config)
        hysteresis = hysteresis_part(model_config) if args.hysteresis_ff else None
        n = int(round(1.0 / (hz * period)))
        pass_reference = store.reference_pass(reference, n, period)
        path = args.file or Path("learned") / (
            f"{args.stage}_{args.law}_{RATE_HZ:.0f}hz_"
            f"{store.trajectory_hash(pass_reference)[:12]}.npz")
        started = time.perf_counter()
        learned = learning = None
        if args.passes_only:
            return run_passes_only(args, law, config, reference, hysteresis, n, period)
        if path.exists() and not args.fresh:  # the file's design, if it is this scan's
            learned, meta = store.load(path, reference=pass_reference, rate_hz=RATE_HZ,
                                       stage_config=config, channel=CHANNEL,
                                       hysteresis_ff=hysteresis)
            learning = LearningDesign.from_summary(meta["design"],
                                                   *store.design_filters(path, meta))
            print(f"learn: starting from {path} ({meta['passes']} passes, {meta['date']})")
        if learning is None:
            learning = design(law, model_config, reference, period=period,
                              hysteresis=hysteresis)
    except store.LearnedFileRefused as error:
        print(f"learn: {error} (--fresh starts from zero)", file=sys.stderr)
        return 2
    except (ParameterError, StageError, ValueError, KeyError) as error:
        print(f"learn: {error}", file=sys.stderr)
        return 2
    how = "the file's design" if learned is not None else \
        f"designed in {time.perf_counter() - started:.1f} s"
    print(f"learn: {how}: f_Q "
          f"{learning.cutoff_hz:.0f} Hz ({learning.limited_by}), gain {learning.gain:.2f}, "
          f"rho {learning.rho:.2f}, {learning.f_taps.size} taps, lead {learning.lead}"
          + ("" if learning.shaping_hz is None else ", the reference shaped over "
             f"{learning.shaping_hz[0]:.0f}-{learning.shaping_hz[1]:.0f} Hz")
          + ("" if learning.shaping_ratio is None else
             f" (shaping trial, worst member {learning.shaping_ratio:.2f})"))
    stage = config.build(period=period)
    late = None
    if args.fast_loop:
        from ..core.kernels.learning import LearningTables
        tables = LearningTables([learning.parameter_column(n, pass_reference)])
        if learned is not None:
            tables.load(learned)
        x, xd, u, late = run_fast_loop(law, stage, reference, tables, args.passes, n, period,
                                       hysteresis)
        passes = pass_metrics(x, xd, u, n, u_limits=(law.u_min, law.u_max),
                              max_step=law.max_step)
        status, learned_now = tables.status(), tables.learned_pass()
    else:
        run = learn_offline(law, stage, reference, learning, passes=args.passes,
                            period=period, learned=learned, hysteresis=hysteresis)
        passes, status, learned_now = run.passes, run.status, run.learned
    print_passes(passes)
    freezes = freeze_text(status)
    if freezes:
        print(f"learn: {freezes}")
    if late is not None:
        print(f"learn: fast loop at {RATE_HZ:.0f} Hz, {late} late samples")
    store.save(path, learned_now, reference=pass_reference, rate_hz=RATE_HZ,
               stage_config=config, channel=CHANNEL, law=args.law, design=learning.summary(),
               rmse_per_pass=[p.rmse_um for p in passes], status=status,
               filters={"q_taps": learning.q_taps, "f_taps": learning.f_taps},
               hysteresis_ff=hysteresis)
    print(f"learn: kept in {path}")
    if args.json is not None:
        args.json.write_text(json.dumps({"passes": [p.as_dict() for p in passes],
                                         "status": status, "file": str(path),
                                         "late_samples": late}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
