"""tune: search a law's gains on a Monte Carlo set of plants, write a controller
parameter file, and compare it with the starting gains on a fresh Monte Carlo set.

    tune LAW [--rate 10000] [--stage realistic | --family NAME] [--plants 32] [--plant-seed 1]
         [--worst-weight W] [--delay-margin-bound SAMPLES [--margin-stage realistic]]
         [--budget 60] [--seed 7] [--workers N | --dask ADDRESS]
         [--evaluate 200] [--evaluate-seed 2] [--out FILE.yaml] [--force]

LAW is one of the laws the batch loop runs (robust_ntsmc at 10 kHz, pid_ff, irc_pi,
sign_smc). The search (:mod:`pea_stage.analysis.gain_search`): ``--budget`` trials of
optuna's TPE sampler seeded with ``--seed`` over the law's declared ranges, the first
trial the shipped gains (config/controller/<law>_<rate>.yaml); each trial runs the law on
the same ``--plants`` plants drawn around ``--stage`` with ``--plant-seed``, on the
complex signal (3 s) and the 10 µm step (0.5 s); objective: p95 of the complex-signal
RMSE (% of p-p) + chattering penalty + step-specification penalty, unstable runs worse
than anything stable. With ``--family`` the plants are the family's draw (each reference
in its plant's reach), ``--worst-weight W`` adds W × the worst complex RMSE, and
``--delay-margin-bound`` makes a linearised delay margin under it on ``--margin-stage``
cost as unstable. The same budget, plants and seeds for every law make their
results comparable.

Writes ``--out`` (default ``runs/tune/<law>_<rate>hz.yaml``), a parameter file the
controller loads as it is (``controller --ros-args --params-file FILE``), and beside it
``FILE.json`` (every trial, the best, the evaluation) and ``FILE.md`` (the evaluation
table). It refuses to overwrite them without ``--force``. The evaluation
(``--evaluate N``, 0 to skip): the starting and the tuned gains on N plants drawn with
``--evaluate-seed`` (not the tuning set), the complex signal's full 15.5 s and the 10 µm
step (1 s), their distributions side by side. Progress goes to stderr. Exit status: 0
done, 1 a run failed, 2 bad arguments or presets.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from ..analysis import benchmark as bm
from ..analysis import families
from ..analysis import gain_search as gs
from ..analysis import monte_carlo as mc
from ..analysis.monte_carlo_report import distribution_table
from ..core.errors import ParameterError
from ..progress import Progress
from .argtypes import (control_rate, family_of, non_negative_int, positive_int,
                       refuse_overwrite, stage_config)
from .benchmark_monte_carlo import close_executor, open_executor
from .law_presets import BenchmarkError, law_spec
from .provenance import command_line, versions
from .controller_params import render_parameters


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="tune", description=__doc__.split("\n\n")[0])
    p.add_argument("law", choices=bm.LAWS, help="the law whose gains are searched")
    p.add_argument("--rate", type=control_rate, default=10_000.0, help="control rate, Hz")
    p.add_argument("--stage", default=None, help="stage preset the plants are drawn around "
                   "(realistic)")
    p.add_argument("--family", default=None, metavar="FAMILY",
                   help="draw the plants from a plant family instead (config/families/); its "
                        "rate must be --rate")
    p.add_argument("--worst-weight", type=float, default=0.0, metavar="W",
                   help="add W x the worst complex RMSE to the objective's p95 (0)")
    p.add_argument("--delay-margin-bound", type=float, default=None, metavar="SAMPLES",
                   help="trials whose linearised delay margin on --margin-stage is under "
                        "this cost as unstable")
    p.add_argument("--blind-notch", action="store_true",
                   help="robust_ntsmc: also search the measurement notch's centre and width "
                        "(a wide notch over a family's second-mode band)")
    p.add_argument("--start-set", nargs="+", default=[], metavar="NAME=VALUE",
                   help="override starting gains of the shipped file (the first trial)")
    p.add_argument("--margin-stage", default="realistic",
                   help="the stage of --delay-margin-bound (realistic)")
    p.add_argument("--plants", type=positive_int, default=32, help="plants of the tuning set")
    p.add_argument("--plant-seed", type=non_negative_int, default=1,
                   help="seed of the tuning set's draws")
    p.add_argument("--budget", type=positive_int, default=60, help="trials (objective evaluations)")
    p.add_argument("--seed", type=non_negative_int, default=7, help="the sampler's seed")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=positive_int, default=1,
                       help="local processes that run the Monte Carlo chunks")
    where.add_argument("--dask", metavar="ADDRESS", help="a Dask scheduler that runs them")
    p.add_argument("--chunk", type=positive_int, default=None,
                   help="plants per chunk (default: plants / workers, at most "
                        f"{mc.DEFAULT_CHUNK})")
    p.add_argument("--evaluate", type=int, default=200,
                   help="plants of the evaluation set (0: no evaluation)")
    p.add_argument("--evaluate-seed", type=non_negative_int, default=2)
    p.add_argument("--out", type=Path, default=None,
                   help="the parameter file (default runs/tune/<law>_<rate>hz.yaml)")
    p.add_argument("--force", action="store_true", help="overwrite the output files")
    return p


def evaluation(base, start_gains: dict, tuned_gains: dict, law: str, rate: float, n: int,
               seed: int, *, chunk: int, executor, on_chunk=None, family=None) -> dict:
    """The starting and the tuned gains on one fresh Monte Carlo set (full durations),
    labelled ``<law> (start)`` and ``<law> (tuned)``; with ``family``, its draw."""
    specs = [bm.LawSpec(law, rate, start_gains, "start"), bm.LawSpec(law, rate, tuned_gains, "tuned")]
    plants = None if family is None else families.draw_family(family, n, seed)
    rows = []
    for spec in specs:
        result = mc.monte_carlo(base, [spec], n, seed=seed, chunk=chunk, executor=executor,
                                on_chunk=on_chunk, plants=plants)
        rows += [{**row, "law": f"{law} ({spec.source})"} for row in result.rows]
    return {"plants": n, "seed": seed, "settings": bm.Settings().__dict__,
            "distributions": mc.distributions(rows)}


def _table_text(document: dict, *, markdown: bool) -> str:
    ev = document["evaluation"]
    out = []
    for reference in ("complex", "step_10um"):
        title = (f"{reference.replace('_', ' ')}: {ev['plants']} plants "
                 f"{_drawn(document)} (seed {ev['seed']}, not the tuning set), "
                 f"{document['rate_hz'] / 1000:g} kHz")
        table = distribution_table(ev["distributions"], reference, title)
        out.append(table.markdown() if markdown else table.text())
    return "\n".join(out)


def _drawn(document: dict) -> str:
    family = document.get("family")
    return f"of the family {family}" if family else f"around {document['stage']}"


def _outputs(args, p) -> tuple[Path, Path, Path]:
    """(the parameter file, its .json, its .md), or exit 2 if one is in the way."""
    out = args.out or Path("runs") / "tune" / f"{args.law}_{int(args.rate)}hz.yaml"
    if out.suffix not in (".yaml", ".yml"):
        p.error(f"--out: expected a .yaml file name, found {str(out)!r}")
    outputs = (out, out.with_suffix(".json"), out.with_suffix(".md"))
    refuse_overwrite(p, outputs, args.force, choose="--out")
    return outputs


def _overrides(p, args, start) -> dict:
    """--start-set NAME=VALUE ... as {name: float}, names of the law's gains; or exit 2."""
    out = {}
    for item in args.start_set:
        name, _, value = item.partition("=")
        if name not in start.gains:
            p.error(f"--start-set: expected NAME=VALUE with NAME one of "
                    f"{', '.join(start.gains)}, found {item!r}")
        try:
            out[name] = float(value)
        except ValueError:
            p.error(f"--start-set: expected a number after {name}=, found {value!r}")
    return out


def _objective(args, p, base, family=None):
    """(the starting spec, the search space, the objective), or exit 2."""
    margin_stage = None
    if args.delay_margin_bound is not None:
        if not args.delay_margin_bound > 0:
            p.error(f"--delay-margin-bound: expected samples > 0, found "
                    f"{args.delay_margin_bound:g}")
        margin_stage = stage_config(p, args.margin_stage, "--margin-stage")
    if not (args.worst_weight >= 0 and args.worst_weight < float("inf")):
        p.error(f"--worst-weight: expected a finite weight >= 0, found {args.worst_weight:g}")
    try:
        start = law_spec(args.law, args.rate)
        if args.start_set:
            start = bm.LawSpec(start.law, start.rate_hz, {**start.gains, **_overrides(p, args,
                                                                                   start)},
                               f"{start.source} with {' '.join(args.start_set)}")
        try:
            space = gs.search_space(args.law, args.rate, blind_notch=args.blind_notch)
        except ParameterError as error:
            p.error(f"--blind-notch: {error}")
        workers = 1 if args.dask else args.workers
        chunk = args.chunk or min(mc.DEFAULT_CHUNK, -(-args.plants // workers))
        objective = gs.MonteCarloObjective(args.law, args.rate, start.gains, base,
                                           plants=args.plants, seed=args.plant_seed, chunk=chunk,
                                           family=family, worst_weight=args.worst_weight,
                                           margin_stage=margin_stage,
                                           delay_margin_bound=args.delay_margin_bound)
    except BenchmarkError as error:
        p.error(str(error))
    except ParameterError as error:
        p.error(f"{args.law} at {args.rate:g} Hz: the batch loop cannot run it: {error}")
    return start, space, objective


def _search(args, base, start, space, objective, executor, family=None) -> tuple:
    """(search result, search seconds, evaluation or {}), progress on stderr."""
    started = time.perf_counter()
    with Progress("tune", total=args.budget, unit="trials") as progress:
        best = [float("inf")]

        def on_trial(trial: gs.Trial) -> None:
            best[0] = min(best[0], trial.value)
            progress.update(1)
            progress.note(f"best {best[0]:.4g}")

        result = gs.gain_search(objective, space, budget=args.budget, seed=args.seed,
                                on_trial=on_trial)
    search_s = time.perf_counter() - started
    evaluated = {}
    if args.evaluate:
        workers = 1 if args.dask else args.workers
        chunk = min(mc.DEFAULT_CHUNK, -(-args.evaluate // workers))
        chunks = 2 * len(mc.DEFAULT_REFERENCES) * -(-args.evaluate // chunk)
        with Progress("evaluate", total=chunks, unit="chunks") as progress:
            evaluated = evaluation(base, dict(start.gains), result.gains, args.law, args.rate,
                                   args.evaluate, args.evaluate_seed, chunk=chunk,
                                   executor=executor, on_chunk=lambda _: progress.update(1),
                                   family=family)
    return result, search_s, evaluated


def _document(args, command, where, start, space, result, search_s, wall, evaluated) -> dict:
    """FILE.json: the run, every trial, the best, the evaluation."""
    document = {
        "command": command, "versions": versions(), "law": args.law, "rate_hz": args.rate,
        "stage": _stage(args), "family": args.family, "plants": args.plants,
        "plant_seed": args.plant_seed, "worst_weight": args.worst_weight,
        "delay_margin_bound": args.delay_margin_bound,
        "margin_stage": args.margin_stage if args.delay_margin_bound is not None else None,
        "budget": args.budget, "seed": args.seed, "executor": where,
        "blind_notch": args.blind_notch, "start_set": list(args.start_set),
        "objective": (f"p{gs.QUANTILE:g} complex RMSE % + {args.worst_weight:g} x worst + "
                      "chattering + step penalties (pea_stage.analysis.gain_search)"),
        "tuning_settings": gs.TUNING_SETTINGS.__dict__,
        "start": {"source": start.source, "value": result.start.value,
                  "figures": result.start.figures._asdict()},
        "best": {"trial": result.best.number, "value": result.best.value,
                 "figures": result.best.figures._asdict(), "searched": _searched(result, space)},
        "gains": result.gains,
        "space": [{"name": q.name, "low": q.low, "high": q.high, "log": q.log} for q in space],
        "trials": [{"number": t.number, "params": t.params, "value": t.value,
                    "figures": t.figures._asdict()} for t in result.trials],
        "search_s": round(search_s, 1), "wall_time_s": round(wall, 1),
    }
    if evaluated:
        document["evaluation"] = evaluated
    return document


def _stage(args) -> str:
    """The stage the plants are drawn around (a family's base preset)."""
    return getattr(args, "base_name", None) or args.stage or "realistic"


def _searched(result, space) -> dict:
    return {q.name: result.gains[q.name] for q in space}


def _write(args, outputs, command, where, start, space, result, search_s, wall, evaluated):
    """The parameter file, FILE.json and FILE.md; the summary on stdout."""
    out = outputs[0]
    document = _document(args, command, where, start, space, result, search_s, wall, evaluated)
    searched = _searched(result, space)
    drawn = (f"plants of the family {args.family}" if args.family else
             f"plants around {_stage(args)}")
    bound = "" if args.delay_margin_bound is None else \
        f", delay margin >= {args.delay_margin_bound:g} samples on {args.margin_stage}"
    worst = f" + {args.worst_weight:g} x worst" if args.worst_weight else ""
    source = (f"tune (optuna TPE, {args.budget} trials, seed {args.seed}) on {args.plants} "
              f"{drawn} (seed {args.plant_seed}; p95{worst}{bound}): objective "
              f"{result.best.value:.6g} at trial {result.best.number}, start "
              f"{result.start.value:.6g} ({start.source})")
    text = render_parameters(args.law, args.rate, result.gains, source=source, use=str(out),
                             written_by=command)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    outputs[1].write_text(json.dumps(document, indent=1, allow_nan=False, default=float) + "\n")
    markdown = [f"# {args.law} at {args.rate:g} Hz tuned by `{command}`", "",
                f"Objective {result.best.value:.6g} (trial {result.best.number} of "
                f"{args.budget}), start {result.start.value:.6g}; search {search_s:.1f} s on "
                f"{where}.", "", "Searched gains: "
                + ", ".join(f"`{k}` = {v:.6g}" for k, v in searched.items()), ""]
    if evaluated:
        markdown.append(_table_text(document, markdown=True))
    outputs[2].write_text("\n".join(markdown) + "\n")
    print(f"tune: objective {result.best.value:.6g} at trial {result.best.number} of "
          f"{args.budget} (start {result.start.value:.6g}) in {search_s:.1f} s")
    print("tuned gains: " + ", ".join(f"{k} = {v:.6g}" for k, v in searched.items()))
    if evaluated:
        print(_table_text(document, markdown=False))
    print(f"tune: wrote {out}, {outputs[1]} and {outputs[2]}; load it with: controller "
          f"--ros-args --params-file {out}")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    p = parser()
    args = p.parse_args(argv)
    if args.evaluate < 0:
        p.error(f"--evaluate: expected an integer >= 0 (plants), found {args.evaluate}")
    outputs = _outputs(args, p)
    family = family_of(p, args)
    if family is not None:
        if family.rate_hz != args.rate:
            p.error(f"--rate: family {family.name} is seen at {family.rate_hz:g} Hz: expected "
                    f"--rate {family.rate_hz:g}, found {args.rate:g}")
        args.base_name = family.base_name
    base = family.base if family is not None else stage_config(p, _stage(args))
    start, space, objective = _objective(args, p, base, family)
    executor, owner, where = open_executor(p, args.workers, args.dask)
    objective.executor = executor
    drawn = f"of {args.family}" if args.family else f"around {_stage(args)}"
    print(f"tune: {args.law} at {args.rate:g} Hz, {args.budget} trials on {args.plants} plants "
          f"{drawn} (seed {args.plant_seed}), sampler seed {args.seed}, on {where}; "
          f"start: {start.source}", file=sys.stderr, flush=True)
    started = time.perf_counter()
    try:
        result, search_s, evaluated = _search(args, base, start, space, objective, executor,
                                              family)
    except Exception as error:  # noqa: BLE001 - a run failed: say which, exit 1
        print(f"tune: a run failed: {type(error).__name__}: {error}", file=sys.stderr)
        return 1
    finally:
        close_executor(owner)
    _write(args, outputs, command_line("tune", argv), where, start, space, result, search_s,
           time.perf_counter() - started, evaluated)
    return 0


if __name__ == "__main__":
    sys.exit(main())
