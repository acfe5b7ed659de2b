#!/usr/bin/env python3
"""Tune the baselines and the robust NTSMC by one procedure and budget, write their gains, measure them.

The baselines (pea_stage.core.baselines, all from the measured position only):
``pid_ff`` (PID + static feedforward + anti-windup, derivative on a filtered
difference), ``irc_pi`` (integral resonant control of the first mode + outer PI),
``sign_smc`` (first-order sign SMC); and ``robust_ntsmc`` (pea_stage.core.robust_ntsmc,
the law the baselines are compared with: tuned the same way, over the design parameters
of RobustDesign). For each law and rate:

1. tuning (pea_stage.core.tuning.tune): the same search (budget, seed, global and
   local phases) over the ranges declared in spaces() below, on the same objective:
   the complex signal from x(0) = 5 µm, x'(0) = −2 µm/s, errors from T_START to
   TUNE_DURATION (one whole period of the signal after the transient); cost = RMSE
   (% of p-p) on `realistic` + 10 × the excess of each corner's RMSE (a0, a1, b0
   ±10 %, one sample of delay, the second mode) over CORNER_BOUND_PCT + chattering
   penalty + 0.1 × the relative excess of the 10 µm step's overshoot over 2 % and of
   its ±2 % settling time over 20 ms on each stage (the step specification;
   ``--tracking-only`` leaves it out) + for robust_ntsmc 1 × each sample its delay
   margin on `realistic` falls short of 3 at 10 kHz, 6 at 1 kHz and at 20 kHz
   (DELAY_MARGIN_BOUND_SAMPLES); unstable on
   any of them, or on the 10 µm step, = 1000 + 100 × the fraction of runs not passed;
   the hand design (initial()) is the first candidate (robust_ntsmc at 20 kHz, the
   E-727's servo rate: the shipped 10 kHz design, START_FROM_RATE_HZ);
2. the tuned gains go to the law's params file config/controller/<law>_<rate>.yaml
   (``<rate>``: 10khz, 1khz, and 20khz for robust_ntsmc; robust_ntsmc: every
   RobustDesign field, the untuned ones the hand design's), the one file of those gains
   (the controller loads it, the benchmark and ``tune`` start from it, the 10 kHz ones
   are the parameters' defaults), and the objective and the search beside it, in
   <law>_<rate>.tuning.yaml;
3. the report: every law on REPORT_STAGES, the complex signal over REPORT_DURATION
   (errors after T_START) and a 10 µm step from rest (STEP_DURATION), with
   chattering index and stability; and for the linear laws the closed-loop poles,
   damping and bandwidth from the discrete closed-loop matrices.

Usage:
  scripts/tune_baselines.py [--laws pid_ff irc_pi sign_smc robust_ntsmc] [--rates 10000 1000]
      [--budget 160] [--seed 7] [--global-fraction 0.5] [--start-from FILE] [--workers 2]
      [--no-tune] [--quick] [--config-dir DIR] [--json runs/baselines/results.json]
``--global-fraction``: the share of the budget the Latin hypercube takes (the rest:
the local phase around the best). ``--start-from FILE``: the search starts from that
params file's gains (one law and rate; e.g. a longer search from a shipped file, which
the record names). ``--no-tune`` measures the params files already in
--config-dir (default: config/controller). ``--quick``: the report
runs 3 s of the complex signal and the realistic stage only.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from the source tree

from pea_stage.analysis.gain_search import search_space  # noqa: E402
from pea_stage.core import damping  # noqa: E402
from pea_stage.core.baselines import BASELINE_LAWS, make_baseline  # noqa: E402
from pea_stage.core.model import StageModel  # noqa: E402
from pea_stage.core.position_pid import PositionPid, PositionPidGains  # noqa: E402
from pea_stage.core.reference import published_complex  # noqa: E402
from pea_stage.core.robust_ntsmc import (ROBUST_1KHZ, ROBUST_10KHZ, RobustDesign,  # noqa: E402
                                         RobustNtsmc)
from pea_stage.core.tuning import (CHATTER_FREE_RATIO, CHATTER_WEIGHT,  # noqa: E402
                                   CORNER_WEIGHT, STEP_WEIGHT, Parameter, UNSTABLE_COST,
                                   UNSTABLE_SPAN,
                                   step_case, tracking_case, tune)
from pea_stage.presets import (PresetError, law_file_name, node_parameters,  # noqa: E402
                               read_law_gains)
from pea_stage.stages import load_stage  # noqa: E402
from pea_stage.tools.controller_params import write_law_file  # noqa: E402

MODEL = StageModel()
G = MODEL.static_gain
# the primary stage first, then the uncertainty corners (the ones the robust NTSMC must meet)
TUNING_STAGES = ("realistic", "realistic_delay", "realistic_mode2", "realistic_b0_plus10",
                 "realistic_b0_minus10", "realistic_a0_plus10", "realistic_a0_minus10",
                 "realistic_a1_plus10", "realistic_a1_minus10")
STEP_STAGES = TUNING_STAGES  # the 10 µm step's specification is met on each (a constraint)
# pid_ff's and irc_pi's tracking also on what real loops have (a real loop's delay, a
# series mode the sensor sees, a payload, more noise; steps on STEP_STAGES only, which
# keeps the weights of tracking and steps in the objective); robust_ntsmc is not
# re-searched on them: the benchmark runs it with its known parts (the delay predicted, a
# notch on the mode), which one law object for every stage cannot give it, and at the
# shipped designs every one of them is under CORNER_BOUND_PCT (docs/baselines.md). Left
# out: the weak-drive preset, whose travel the published signal leaves (its RMSE is the
# saturation's, 2.4-2.7 % for every law).
REAL_LOOP_STAGES = ("realistic_delay_0p5", "realistic_delay_1p5", "realistic_delay_3",
                    "realistic_mode2_series_1p5k", "realistic_mode2_series",
                    "realistic_mode2_series_2p5k", "realistic_payload", "realistic_noise_4nm")


def tuning_stages(law: str) -> tuple[str, ...]:
    """The stages ``law``'s tracking is tuned on (the primary first): the real-loop
    presets too for the two baselines the robust NTSMC is compared with (the sign SMC
    is the chattering reference, tuned on tracking alone: docs/baselines.md)."""
    return (*TUNING_STAGES, *REAL_LOOP_STAGES) if law in ("pid_ff", "irc_pi") \
        else TUNING_STAGES


CORNER_BOUND_PCT = 0.4  # target: complex-signal RMSE <= 0.4 % of p-p on every corner
STEP_OVERSHOOT_BOUND_PCT = 2.0  # target: steps settle within ±2 % in <= 20 ms with
STEP_SETTLING_BOUND_S = 0.02  # <= 2 % overshoot
# the robust NTSMC's linearised loop on `realistic` must tolerate this much more delay
# (samples): a real loop's sensor, computation and DAC put it one to three samples behind.
# At 1 kHz 6: across the 3 samples of realistic_delay_3, which the law predicts across,
# it keeps 3.35 more (the quasi-static observer is an integral loop whose margin the
# prediction does not raise; tuned for 3 on `realistic` it kept none there)
# At 20 kHz 6: the same 300 µs as 3 samples at 10 kHz
DELAY_MARGIN_BOUND_SAMPLES = {("robust_ntsmc", 10000.0): 3.0, ("robust_ntsmc", 1000.0): 6.0,
                              ("robust_ntsmc", 20000.0): 6.0}
# a rate whose search starts from the shipped design at another rate instead of the hand
# design: robust_ntsmc at 20 kHz from the 10 kHz file (the same loop in continuous time;
# run at 20 kHz it already keeps 6.1 samples of delay margin)
START_FROM_RATE_HZ = {("robust_ntsmc", 20000.0): 10000.0}
# parameters searched at one rate beyond those of search_space: at 20 kHz the reaching
# law's gains, which trade delay margin against the observer's bandwidth there (k1 = k2 =
# 250 with a 425 Hz observer: 0.00199 % at 6.19 samples, where the 10 kHz k1 = k2 = 1000
# keep 6.07 samples at 392 Hz and 0.00219 %)
EXTRA_PARAMETERS = {("robust_ntsmc", 20000.0): (Parameter("k1", 10.0, 5000.0),
                                                Parameter("k2", 10.0, 5000.0))}
REPORT_STAGES = ("nominal", "realistic", "realistic_a0_plus10", "realistic_a0_minus10",
                 "realistic_a1_plus10", "realistic_a1_minus10", "realistic_b0_plus10",
                 "realistic_b0_minus10", "realistic_delay", "realistic_mode2")
X0, V0 = 5.0, -2.0  # the published initial state of the complex-signal experiment
T_START = 0.2
TUNE_DURATION = 2.2
REPORT_DURATION = 15.5
QUICK_DURATION = 3.0
STEP_UM = 10.0
STEP_DURATION = 1.0
P2P_UM = 38.0  # the complex signal's peak-to-peak (12 + 6 + 1 sines)


def spaces(rate_hz: float) -> dict[str, tuple[Parameter, ...]]:
    """The declared search ranges of every law (pea_stage.analysis.gain_search, which
    the Monte Carlo search of `tune` uses too)."""
    return {law: (*search_space(law, rate_hz), *EXTRA_PARAMETERS.get((law, float(rate_hz)), ()))
            for law in LAWS}


def robust_preset(rate_hz: float) -> RobustDesign:
    """The robust NTSMC's hand design at this rate (docs/robust_ntsmc.md)."""
    return ROBUST_10KHZ if rate_hz >= 5000.0 else ROBUST_1KHZ


def start_file(law: str, rate_hz: float, start_from: Path | None = None) -> Path | None:
    """The params file the search of ``law`` at ``rate_hz`` starts from: ``start_from``
    (--start-from, a file of this law and rate), or at a rate of START_FROM_RATE_HZ the
    law's shipped file at the rate it names; None: the hand design."""
    if start_from is not None:
        return start_from
    start_rate = START_FROM_RATE_HZ.get((law, float(rate_hz)))
    return None if start_rate is None else preset_path(None, law, start_rate)


def start_name(path: Path | None) -> str:
    """How the record names the start: config/controller/<file> (its name elsewhere)."""
    if path is None:
        return "hand design"
    inside = path.resolve().parent == (ROOT / "config" / "controller").resolve()
    return f"config/controller/{path.name}" if inside else path.name


def initial(law: str, rate_hz: float, start_from: Path | None = None) -> dict:
    """The hand designs, each the first candidate of its search (or the searched gains
    of :func:`start_file`)."""
    path = start_file(law, rate_hz, start_from)
    if path is not None:
        names = {p.name for p in spaces(rate_hz)[law]}
        gains = read_law_gains(path, law, path_rate(path))
        return {k: float(v) for k, v in gains.items() if k in names}
    return {
        "pid_ff": {"kp": 1e-3, "ki": 10.0, "kd": 1e-8,
                   "derivative_cutoff_hz": min(1000.0, 0.2 * rate_hz)},   # SPEC 5's I + FF
        "irc_pi": {"irc_gain": 540.0, "feedthrough": 1.5 * G, "kp": 1e-3 * G, "ki": 300.0},
        # found by hand: stable on every corner and step at 10 kHz; at 1 kHz no point of
        # a small grid (λ 10-100, K 0.2-0.5, ω_o 20-150 Hz) is, this one gets furthest
        "sign_smc": ({"lam": 2000.0, "k_switch": 0.2, "observer_bandwidth_hz": 300.0}
                     if rate_hz >= 5000.0 else
                     {"lam": 10.0, "k_switch": 0.2, "observer_bandwidth_hz": 50.0}),
        "robust_ntsmc": {p.name: getattr(robust_preset(rate_hz), p.name)
                         for p in spaces(rate_hz)["robust_ntsmc"]},
    }[law]


SLEW_V_PER_S = load_stage("realistic").drive.slew_rate_v_per_s  # the drive's (sign_smc)


LAWS = (*BASELINE_LAWS, "robust_ntsmc")
LIMITS_V = load_stage("realistic").drive.amplifier_limits_v


def factory(name: str, params, period: float):
    if name == "robust_ntsmc":
        rate_hz = 1.0 / period
        design = dataclasses.replace(robust_preset(rate_hz), **dict(params))
        return RobustNtsmc(design, MODEL, period=period, u_min=LIMITS_V[0], u_max=LIMITS_V[1],
                           slew_rate=SLEW_V_PER_S)
    return make_baseline(name, params, period=period, model=MODEL, slew_rate=SLEW_V_PER_S)


def preset_path(config_dir: Path | None, law: str, rate_hz: float) -> Path:
    return (config_dir or ROOT / "config" / "controller") / law_file_name(law, rate_hz)


def write_preset(path: Path, law: str, rate_hz: float, result, *, seconds: float,
                 step_spec: bool = True, global_fraction: float = 0.5,
                 start: str = "hand design") -> None:
    """The params file of the tuned gains (robust_ntsmc: over the hand design's other
    fields) and its tuning record beside it (``start``: what the search started from)."""
    best = result.best_evaluation
    tuning = {
        "objective": round(float(result.value), 6),
        "stable_on_every_run": bool(result.value < UNSTABLE_COST),
        "per_stage_rmse_pct": {s: round(c.rmse_pct, 6)
                               for s, c in zip(tuning_stages(law), best.cases)},
        "worst_rmse_pct": round(max(c.rmse_pct for c in best.cases), 6),
        "corner_bound_pct": CORNER_BOUND_PCT,
        "step_overshoot_bound_pct": STEP_OVERSHOOT_BOUND_PCT if step_spec else None,
        "step_settling_bound_s": STEP_SETTLING_BOUND_S if step_spec else None,
        "step_overshoot_pct": {s: round(c.overshoot_pct, 4)
                               for s, c in zip(STEP_STAGES, best.steps)},
        "step_settling_s": {s: round(c.settling_s, 6) for s, c in zip(STEP_STAGES, best.steps)},
        "delay_margin_bound_samples": DELAY_MARGIN_BOUND_SAMPLES.get((law, float(rate_hz))),
        "delay_margin_samples": None if best.delay_margin_samples is None
        else round(best.delay_margin_samples, 4),
        "budget": result.budget,
        "seed": result.seed,
        "global_fraction": global_fraction,
        "start": start,
        "best_index": result.best_index,
        "stages": list(tuning_stages(law)),
        "reference": f"published complex signal from x(0) = {X0} um, x'(0) = {V0} um/s",
        "window_s": [T_START, TUNE_DURATION],
    }
    gains = dict(result.best)
    if law == "robust_ntsmc":
        gains = {**robust_preset(rate_hz).as_dict(), **gains}
    note = (f"# Tuning record of {path.name} (beside it): {law} at {rate_hz:g} Hz, tuned by\n"
            "# scripts/tune_baselines.py (procedure and ranges: docs/baselines.md); the objective\n"
            "# (RMSE % of p-p on realistic, corners bounded, chattering penalised) and the\n"
            f"# search that found the gains ({result.budget} evaluations, {seconds:.0f} s).\n")
    write_law_file(path.parent, law, rate_hz, gains, tuning=tuning, note=note)


def path_rate(path: Path) -> float:
    """The rate_hz a params file states."""
    return float(node_parameters(path, "controller")["rate_hz"])


def read_preset(path: Path, law: str, rate_hz: float) -> dict:
    """The gains of the params file ``path`` (for ``law`` at ``rate_hz``)."""
    try:
        return read_law_gains(path, law, rate_hz)
    except PresetError as error:
        raise SystemExit(str(error)) from None


# -- the report ----------------------------------------------------------------------

def _case(task):
    law, gains, rate_hz, stage_name, kind, duration = task
    period = 1.0 / rate_hz
    controller = factory(law, gains, period)
    stage = load_stage(stage_name).build(MODEL, period=period)
    if kind == "complex":
        case = tracking_case(controller, stage, published_complex(duration), period=period,
                             x0=X0, v0=V0, t_start=T_START, model=MODEL, peak_to_peak=P2P_UM)
        return {"law": law, "stage": stage_name, "reference": "complex", "rate_hz": rate_hz,
                "rmse_pct": case.rmse_pct, "max_pct": case.max_pct, "settling_s": None,
                "overshoot_pct": None, "tv_u_per_s": case.tv_u_per_s,
                "hf_fraction": case.hf_fraction, "tv_ratio": case.tv_ratio,
                "at_limit_pct": 100.0 * case.at_limit_fraction, "stable": case.stable}
    case = step_case(controller, stage, amplitude=STEP_UM, period=period, duration=STEP_DURATION)
    return {"law": law, "stage": stage_name, "reference": f"step_{STEP_UM:g}um",
            "rate_hz": rate_hz, "rmse_pct": None, "max_pct": None,
            "settling_s": case.settling_s, "overshoot_pct": case.overshoot_pct,
            "tv_u_per_s": case.tv_u_per_s, "hf_fraction": case.hf_fraction,
            "tv_ratio": None, "at_limit_pct": None, "stable": case.stable}


def linear_summary(law: str, gains: dict, rate_hz: float, *,
                   feedforward: bool = True) -> dict | None:
    """Closed-loop poles and bandwidths of a linear law on the linear stage."""
    if law not in ("pid_ff", "irc_pi"):
        return None
    if feedforward:
        controller = make_baseline(law, gains, period=1.0 / rate_hz, model=MODEL)
    else:  # the PID as a pure feedback loop (the anchor's PI)
        controller = PositionPid(PositionPidGains.from_mapping(gains), period=1.0 / rate_hz,
                                 feedforward=False, model=MODEL)
    period = controller.period
    m, _, _ = damping.closed_loop_matrices(controller, MODEL)
    zeta, f_zeta = damping.least_damped(m, period)
    corners = {}
    for name, model, delay in (
            ("a0+10%", StageModel(MODEL.a1, MODEL.a0 * 1.1, MODEL.b0), 0),
            ("a0-10%", StageModel(MODEL.a1, MODEL.a0 * 0.9, MODEL.b0), 0),
            ("b0+10%", StageModel(MODEL.a1, MODEL.a0, MODEL.b0 * 1.1), 0),
            ("b0-10%", StageModel(MODEL.a1, MODEL.a0, MODEL.b0 * 0.9), 0),
            ("b0x0.6", StageModel(MODEL.a1, MODEL.a0, MODEL.b0 * 0.6), 0),
            ("delay1", MODEL, 1)):
        mc, _, _ = damping.closed_loop_matrices(controller, model, delay_samples=delay)
        corners[name] = damping.spectral_radius(mc)
    b0_low = StageModel(MODEL.a1, MODEL.a0, MODEL.b0 * 0.9)
    return {
        "spectral_radius": damping.spectral_radius(m),
        "least_damping": zeta, "least_damping_hz": f_zeta,
        "tracking_bandwidth_hz": damping.closed_loop_bandwidth(controller, MODEL),
        "feedback_bandwidth_hz": damping.feedback_bandwidth(controller, MODEL),
        "feedback_bandwidth_b0_minus10_hz": damping.feedback_bandwidth(controller, b0_low),
        "sensitivity_at_4_5_hz": float(abs(damping.sensitivity(controller, [4.5], MODEL)[0])),
        "corner_spectral_radius": corners,
    }


def _fmt(value, digits=3) -> str:
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "**no**"
    if isinstance(value, float) and not math.isfinite(value):
        return "∞" if value > 0 else "nan"
    return f"{value:.{digits}g}" if abs(value) >= 1000 else f"{value:.{digits}f}"


def markdown_tables(rows: list[dict], rates, laws) -> str:
    out = []
    for rate in rates:
        out.append(f"\n### {rate / 1000:g} kHz\n")
        out.append("| law | stage | complex RMSE % | max % | u at limit % | step settling s | "
                   "overshoot % | TV(u) V/s | u energy >100 Hz | stable |")
        out.append("|---|---|---|---|---|---|---|---|---|---|")
        for law in laws:
            for stage in dict.fromkeys(r["stage"] for r in rows):
                cx = [r for r in rows if r["law"] == law and r["stage"] == stage
                      and r["rate_hz"] == rate and r["reference"] == "complex"]
                st = [r for r in rows if r["law"] == law and r["stage"] == stage
                      and r["rate_hz"] == rate and r["reference"] != "complex"]
                if not cx or not st:
                    continue
                c, s = cx[0], st[0]
                out.append(f"| {law} | {stage} | {_fmt(c['rmse_pct'])} | {_fmt(c['max_pct'])} | "
                           f"{_fmt(c['at_limit_pct'], 1)} | "
                           f"{_fmt(s['settling_s'], 4)} | {_fmt(s['overshoot_pct'], 2)} | "
                           f"{_fmt(c['tv_u_per_s'], 1)} | {c['hf_fraction']:.2e} | "
                           f"{_fmt(c['stable'] and s['stable'])} |")
    return "\n".join(out)


def tune_all(args) -> dict:
    """Tune every law of ``args.laws`` at every rate of ``args.rates``, write each one's
    params file and tuning record; the log of the searches by "<law>@<rate>"."""
    step_bounds = {} if args.tracking_only else dict(
        step_overshoot_bound_pct=STEP_OVERSHOOT_BOUND_PCT,
        step_settling_bound_s=STEP_SETTLING_BOUND_S)
    tuning_log = {}
    reference = published_complex(TUNE_DURATION)

    def shown(value):
        return f"{value:.4f}" + (" (unstable)" if value >= UNSTABLE_COST else " %")

    for rate in args.rates:
        space = spaces(rate)
        for law in args.laws:
            stages = tuple(load_stage(s) for s in tuning_stages(law))
            step_stages = tuple(load_stage(s) for s in STEP_STAGES)
            start = time.perf_counter()
            result = tune(functools.partial(factory, law), space[law], stages, reference,
                          period=1.0 / rate, budget=args.budget, seed=args.seed,
                          initial=initial(law, rate, args.start_from), x0=X0, v0=V0, t_start=T_START,
                          model=MODEL, corner_bound_pct=CORNER_BOUND_PCT,
                          step_stages=step_stages, step_um=STEP_UM,
                          step_duration=STEP_DURATION, workers=args.workers,
                          delay_margin_bound_samples=DELAY_MARGIN_BOUND_SAMPLES.get((law, rate)),
                          global_fraction=args.global_fraction, **step_bounds)
            seconds = time.perf_counter() - start
            unstable = sum(e.value >= UNSTABLE_COST for e in result.evaluations)
            first = result.evaluations[0].value
            write_preset(preset_path(args.config_dir, law, rate), law, rate, result,
                         seconds=seconds, step_spec=not args.tracking_only,
                         global_fraction=args.global_fraction,
                         start=start_name(start_file(law, rate, args.start_from)))
            tuning_log[f"{law}@{rate:g}"] = {
                "objective_pct": result.value, "hand_design_pct": first,
                "best_index": result.best_index, "unstable_candidates": unstable,
                "gains": result.best, "seconds": seconds}
            print(f"tuned {law} at {rate:g} Hz: objective {shown(result.value)} "
                  f"(hand design {shown(first)}), best at evaluation {result.best_index} "
                  f"of {result.budget}, {unstable} unstable candidates, {seconds:.0f} s; "
                  f"gains {json.dumps({k: float(f'{v:.4g}') for k, v in result.best.items()})}",
                  flush=True)
    return tuning_log


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--laws", nargs="+", default=list(LAWS), choices=list(LAWS))
    parser.add_argument("--rates", nargs="+", type=float, default=[10000.0, 1000.0])
    parser.add_argument("--budget", type=int, default=160)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--global-fraction", type=float, default=0.5,
                        help="the share of the budget the global phase takes")
    parser.add_argument("--start-from", type=Path, default=None, metavar="FILE",
                        help="a params file of the law and rate the search starts from "
                             "(one law, one rate)")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--no-tune", action="store_true")
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--config-dir", type=Path, default=None,
                        help="where the params files are written and read (default: "
                             "config/controller)")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--tracking-only", action="store_true",
                        help="leave the step specification out of the objective")
    args = parser.parse_args(argv)
    if args.start_from is not None and (len(args.laws) != 1 or len(args.rates) != 1):
        parser.error("--start-from takes one law and one rate")
    tuning_log = {} if args.no_tune else tune_all(args)

    presets = {(law, rate): read_preset(preset_path(args.config_dir, law, rate), law, rate)
               for rate in args.rates for law in args.laws}
    stages = ("realistic",) if args.quick else REPORT_STAGES
    duration = QUICK_DURATION if args.quick else REPORT_DURATION
    tasks = [(law, presets[(law, rate)], rate, stage, kind, duration)
             for rate in args.rates for law in args.laws for stage in stages
             for kind in ("complex", "step")]
    start = time.perf_counter()
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as pool:
            rows = list(pool.map(_case, tasks))
    else:
        rows = [_case(t) for t in tasks]
    print(f"\nReport: complex signal {duration:g} s from x(0) = {X0} µm (errors after "
          f"{T_START} s, % of {P2P_UM:g} µm p-p), {STEP_UM:g} µm step from rest "
          f"({STEP_DURATION:g} s, ±2 % settling); chattering: total variation of u per "
          f"second and the fraction of u's energy above 100 Hz (complex signal). "
          f"{len(tasks)} runs in {time.perf_counter() - start:.0f} s.")
    print(markdown_tables(rows, args.rates, args.laws))
    linear = {}
    print("\nLinear analysis (discrete closed loop, nominal linear stage unless named):")
    print("| law | rate kHz | spectral radius | least damped ζ (Hz) | y/xd ±3 dB Hz | "
          "sensitivity −3 dB Hz (nominal / b0 −10 %) | sensitivity at 4.5 Hz | spectral radius a0±10 %, "
          "b0±10 %, b0×0.6, 1-sample delay |")
    print("|---|---|---|---|---|---|---|---|")
    rows_linear = [(f"{law} (tuned)", law, presets[(law, rate)], rate, True)
                   for rate in args.rates for law in args.laws]
    # the anchor (Teo et al. 2014: PID ≈ 26 Hz, damping + tracking ≈ 255 Hz):
    # a PI at ki = 30 V/(µm·s) without feedforward, and the IRC + PI hand design
    rows_linear += [("PI ki=30, no FF (anchor)", "pid_ff", {"ki": 30.0, "kp": 0.0}, rate, False)
                    for rate in args.rates]
    rows_linear += [("irc_pi (hand design)", "irc_pi", initial("irc_pi", rate), rate, True)
                    for rate in args.rates]
    for label, law, gains, rate, feedforward in rows_linear:
        if law not in args.laws:
            continue
        summary = linear_summary(law, gains, rate, feedforward=feedforward)
        if summary is not None:
            linear[f"{label}@{rate:g}"] = summary
            corners = ", ".join(f"{v:.4f}" for v in summary["corner_spectral_radius"].values())
            print(f"| {label} | {rate / 1000:g} | {summary['spectral_radius']:.4f} | "
                  f"{summary['least_damping']:.3f} ({summary['least_damping_hz']:.0f}) | "
                  f"{summary['tracking_bandwidth_hz']:.1f} | "
                  f"{summary['feedback_bandwidth_hz']:.1f} / "
                  f"{summary['feedback_bandwidth_b0_minus10_hz']:.1f} | "
                  f"{summary['sensitivity_at_4_5_hz']:.4f} | {corners} |")
    print(f"\nObjective: RMSE % on {TUNING_STAGES[0]} + {CORNER_WEIGHT:g} × Σ max(0, RMSE % − "
          f"{CORNER_BOUND_PCT}) over {', '.join(TUNING_STAGES[1:])} (and for the baselines "
          f"{', '.join(REAL_LOOP_STAGES)}) + {CHATTER_WEIGHT} × "
          f"max(0, TV ratio − {CHATTER_FREE_RATIO:g})"
          + ("" if args.tracking_only else
             f" + {STEP_WEIGHT:g} × Σ over the {STEP_UM:g} µm steps of the relative excess "
             f"over {STEP_OVERSHOOT_BOUND_PCT:g} % overshoot and {STEP_SETTLING_BOUND_S * 1e3:g} "
             f"ms settling")
          + f"; unstable on any run (or on a 10 µm "
          f"step) = {UNSTABLE_COST:g} + {UNSTABLE_SPAN:g} × the fraction of runs not passed.")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"rows": rows, "linear": linear, "tuning": tuning_log,
                                         "budget": args.budget, "seed": args.seed},
                                        indent=1, default=float))
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
