#!/usr/bin/env python3
"""The robust NTSMC against a tuned PI + static feedforward, position only.

Every case runs offline (pure core): the stage presets of config/stages/ (realistic
and its uncertainty corners), the controller sees the sensor chain's output only
(1 nm RMS noise, 16-bit ADC; the PI baseline gets nothing else either). Printed:

1. the linearised stability margins of the robust law (closed-loop eigenvalues);
2. the PI + feedforward tuning grid (the same procedure for both rates, see below);
3. one table per rate: law × stage × reference with RMSE and max error (% of the
   38 µm p-p, from t = 1 s for the complex signal, from t = 0.5 s (five periods)
   for the triangle), settling time (±2 %) and overshoot for steps, the voltage range, the
   total variation of u per second (chattering index) and whether it stayed stable
   (tracking: max error below STABLE_MAX_PCT of p-p after the transient; steps:
   below STABLE_MAX_PCT of the step over the last fifth of the record; a step that
   has not entered the ±2 % band by the end has settling time NaN).

Usage: scripts/robust_study.py [--quick] [--rate 10000|1000|both] [--jobs N]
       [--json FILE] [--ablation]. ``--quick``: 3 s of the complex signal instead of
       15.5 s. ``--ablation``: only the table of design variants (one parameter of
       ROBUST_10KHZ changed at a time) that docs/robust_ntsmc.md quotes.

PI + feedforward tuning procedure (documented in docs/robust_ntsmc.md): the law is
:class:`pea_stage.core.pid.Pid` with ``feedforward=True`` (u_ff = xd/(b0/a0)),
anti-windup and the stage's drive limits; the grid ki × kp below is run on the
realistic complex signal (3 s, RMSE from t = 1 s); the best RMSE among the gains
that stay stable on every corner is kept. kd = 0: a derivative term multiplies the
resonance peak and the sensor noise (tried: it only loses).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict

import numpy as np

from pea_stage.core.closed_loop import simulate_position_feedback
from pea_stage.core.estimators import RobustExactDifferentiator
from pea_stage.core.metrics import step_metrics
from pea_stage.core.model import NO_DISTURBANCE, StageModel
from pea_stage.core.pid import Pid, PidGains
from pea_stage.core.reference import TriangleReference, StepReference, published_complex
from pea_stage.core.robust_linear import (TruePlant, closed_loop_matrix, least_damping,
                                          spectral_radius)
from pea_stage.core.robust_ntsmc import ROBUST_1KHZ, ROBUST_10KHZ, RobustDesign, RobustNtsmc
from pea_stage.core.stage import RealisticStage
from pea_stage.stages import load_stage

STAGES = ("realistic", "realistic_a0_plus10", "realistic_a0_minus10", "realistic_a1_plus10",
          "realistic_a1_minus10", "realistic_b0_plus10", "realistic_b0_minus10",
          "realistic_delay", "realistic_mode2")
PEAK_TO_PEAK_UM = 38.0
COMPLEX_X0_UM, COMPLEX_V0_UM_S = 5.0, -2.0
COMPLEX_WINDOW_START_S = 1.0
STEPS_UM = (1.0, 10.0, 100.0)
STEP_DURATION_S = {10_000.0: 0.3, 1_000.0: 1.5}  # PI + feedforward settles in ≈ 0.1–1 s
STABLE_MAX_PCT = 10.0  # "stable": max error after the transient below 10 % of p-p (tracking)
#                        or of the step over the last fifth of the record (steps)
TRIANGLE = dict(low=-19.0, high=19.0, frequency_hz=10.0)
TRIANGLE_DURATION_S = 2.0
TRIANGLE_WINDOW_START_S = 0.5  # five periods: the PI loop needs ≈ 0.4 s to converge
PI_GRID_KI = (10.0, 20.0, 30.0, 40.0, 60.0)
PI_GRID_KP = (0.0, 0.005, 0.01, 0.02)
TUNING_DURATION_S = 3.0
DESIGNS = {10_000.0: ROBUST_10KHZ, 1_000.0: ROBUST_1KHZ}


def drive_limits(config) -> tuple[float, float, float]:
    """(u_min, u_max, slew V/s) the controller is configured with: the amplifier's."""
    drive = config.drive
    low, high = drive.amplifier_limits_v or drive.dac_range_v
    slew = drive.slew_rate_v_per_s or math.inf
    return low, high, slew


def make_law(law: str, rate_hz: float, config, pi_gains: PidGains | None = None):
    period = 1.0 / rate_hz
    low, high, slew = drive_limits(config)
    if law == "robust_ntsmc":
        return RobustNtsmc(DESIGNS[rate_hz], StageModel(), period=period, u_min=low, u_max=high,
                           slew_rate=slew), None
    if law == "pi_ff":
        # Pid has kd = 0 here: the velocity it is given is not used; a differentiator
        # supplies it so that the law sees position only like the others.
        return (Pid(pi_gains, period=period, u_min=low, u_max=high, feedforward=True),
                RobustExactDifferentiator(period=period, lipschitz=1e6, order=2))
    raise ValueError(f"unknown law {law!r}")


def _run(law: str, stage_name: str, reference, rate_hz: float, pi_gains, x0=0.0, v0=0.0,
         duration=None):
    config = load_stage(stage_name)
    period = 1.0 / rate_hz
    stage = RealisticStage(StageModel(), period=period, config=config, disturbance=NO_DISTURBANCE)
    controller, differentiator = make_law(law, rate_hz, config, pi_gains)
    return simulate_position_feedback(controller, reference, stage, period=period,
                                      duration=duration, x0=x0, v0=v0,
                                      differentiator=differentiator)


def _chattering(run, t0: float) -> float:
    window = run.t >= t0
    u = run.u[window]
    span = run.t[window][-1] - run.t[window][0]
    return float(np.sum(np.abs(np.diff(u))) / span) if span > 0 else math.nan


def _tracking(run, t0: float) -> tuple[float, float]:
    window = run.t >= t0
    error = run.error[window]
    return (100.0 * float(np.sqrt(np.mean(error**2))) / PEAK_TO_PEAK_UM,
            100.0 * float(np.max(np.abs(error))) / PEAK_TO_PEAK_UM)


def case(task: tuple) -> dict:
    law, stage_name, reference_name, rate_hz, pi_gains, complex_s = task
    row = dict(law=law, stage=stage_name, reference=reference_name, rate_hz=rate_hz,
               rmse_pct=math.nan, max_pct=math.nan, settling_s=math.nan,
               overshoot_pct=math.nan, tv_u_per_s=math.nan, u_min=math.nan, u_max=math.nan)
    start = time.perf_counter()
    if reference_name == "complex":
        run = _run(law, stage_name, published_complex(complex_s), rate_hz, pi_gains,
                   COMPLEX_X0_UM, COMPLEX_V0_UM_S)
        t0 = COMPLEX_WINDOW_START_S
    elif reference_name == "triangle_10hz":
        run = _run(law, stage_name, TriangleReference(**TRIANGLE, duration=TRIANGLE_DURATION_S),
                   rate_hz, pi_gains, x0=TRIANGLE["low"])
        t0 = TRIANGLE_WINDOW_START_S
    else:  # step_<A>
        amplitude = float(reference_name.split("_")[1])
        run = _run(law, stage_name, StepReference(amplitude, duration=STEP_DURATION_S[rate_hz]),
                   rate_hz, pi_gains)
        t0 = 0.0
        if not run.diverged:
            metrics = step_metrics(run.t, run.x, initial=0.0, final=amplitude)
            row.update(settling_s=metrics.settling_time, overshoot_pct=metrics.overshoot_pct)
    stable = not run.diverged
    if stable and reference_name.startswith("step"):
        tail = run.t >= 0.8 * run.t[-1]
        stable = float(np.max(np.abs(run.error[tail]))) < STABLE_MAX_PCT / 100.0 * amplitude
    elif stable:
        row["rmse_pct"], row["max_pct"] = _tracking(run, t0)
        # a sustained oscillation is not stable tracking
        stable = row["max_pct"] < STABLE_MAX_PCT
    if not run.diverged:
        row.update(tv_u_per_s=_chattering(run, t0), u_min=float(np.min(run.u)),
                   u_max=float(np.max(run.u)))
    row["stable"] = bool(stable)
    row["seconds"] = time.perf_counter() - start
    return row


def tune_pi(rate_hz: float, jobs: int) -> tuple[PidGains, list[dict]]:
    tasks, keys = [], []
    for ki in PI_GRID_KI:
        for kp in PI_GRID_KP:
            gains = PidGains(kp=kp, ki=ki, kd=0.0)
            for stage_name in STAGES:
                tasks.append(("pi_ff", stage_name, "complex", rate_hz, gains, TUNING_DURATION_S))
                keys.append((ki, kp, stage_name))
    rows = _map(case, tasks, jobs)
    grid = {}
    for (ki, kp, stage_name), row in zip(keys, rows):
        entry = grid.setdefault((ki, kp), dict(ki=ki, kp=kp, stable_everywhere=True))
        entry["stable_everywhere"] &= row["stable"]
        if stage_name == "realistic":
            entry["rmse_pct"] = row["rmse_pct"]
    table = list(grid.values())
    candidates = [e for e in table if e["stable_everywhere"] and math.isfinite(e["rmse_pct"])]
    if not candidates:
        raise SystemExit(f"no PI gains of the grid are stable on every corner at {rate_hz} Hz")
    best = min(candidates, key=lambda e: e["rmse_pct"])
    return PidGains(kp=best["kp"], ki=best["ki"], kd=0.0), table


def _map(function, tasks, jobs):
    if jobs <= 1:
        return [function(t) for t in tasks]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        return list(pool.map(function, tasks, chunksize=1))


def margins(design: RobustDesign, rate_hz: float) -> dict:
    """Linearised closed-loop stability ranges of the robust law (see the design note)."""
    period = 1.0 / rate_hz
    law = RobustNtsmc(design, period=period)
    scales = [(k, c1, c2) for k in (0.01, 1.0) for c1 in (0.63, 1.5) for c2 in (0.7, 1.8)]

    def stable(plant: TruePlant) -> bool:
        return all(spectral_radius(closed_loop_matrix(law, plant, reaching_gain=k, c1_scale=c1,
                                                      c2_scale=c2)) < 1.0
                   for k, c1, c2 in scales)

    def interval(make, values):
        ok = [stable(make(v)) for v in values]
        inside = [v for v, s in zip(values, ok) if s]
        return (min(inside), max(inside)) if inside else (math.nan, math.nan)

    nominal = StageModel()
    ratios = np.round(np.arange(0.05, 4.0001, 0.05), 3)
    factors = np.round(np.arange(0.1, 3.0001, 0.05), 3)
    out = {
        "input_gain_ratio": interval(
            lambda r: TruePlant(input_gain=r * design.b0_scale), ratios),
        "input_gain_ratio_delay": interval(
            lambda r: TruePlant(input_gain=r * design.b0_scale, delay_samples=1), ratios),
        "input_gain_ratio_mode2": interval(
            lambda r: TruePlant(input_gain=r * design.b0_scale, second_mode_hz=2000.0), ratios),
        "a0_factor": interval(
            lambda f: TruePlant(model=StageModel(nominal.a1, nominal.a0 * f, nominal.b0)), factors),
        "a1_factor": interval(
            lambda f: TruePlant(model=StageModel(nominal.a1 * f, nominal.a0, nominal.b0)), factors),
    }
    zeta, hz = least_damping(closed_loop_matrix(law, TruePlant(), reaching_gain=0.05), period)
    out["nominal_least_damping"] = (zeta, hz)
    return out


def print_margins(rate_hz: float) -> dict:
    design = DESIGNS[rate_hz]
    result = margins(design, rate_hz)
    print(f"\n== linearised stability of the robust law at {rate_hz:g} Hz "
          f"(all eigenvalues inside the unit circle for κ ∈ {{0.01, 1}}, "
          f"c1 × {{0.63, 1.5}}, c2 × {{0.7, 1.8}})")
    print(f"   design: {design}")
    print("   (scanned: gain ratios 0.05 … 4, factors 0.1 … 3 in steps of 0.05; a bound equal"
          " to a scan end means stable to the end of the scan)")
    labels = {
        "input_gain_ratio": "true/assumed input gain",
        "input_gain_ratio_delay": "  … with one sample of delay",
        "input_gain_ratio_mode2": "  … with the 2 kHz mode",
        "a0_factor": "true/nominal a0",
        "a1_factor": "true/nominal a1",
    }
    for key, label in labels.items():
        low, high = result[key]
        print(f"   {label:32s} stable for {low:g} … {high:g}")
    zeta, hz = result["nominal_least_damping"]
    print(f"   least damped closed-loop pole, nominal model: ζ = {zeta:.3f} at {hz:.0f} Hz "
          f"(open loop: ζ = 0.028 at 522 Hz)")
    return {k: list(v) for k, v in result.items()}


ABLATIONS = {
    "preset": {},
    "damping 1": dict(damping=1.0),
    "damping 1.5": dict(damping=1.5),
    "control 400 Hz": dict(control_bandwidth_hz=400.0),
    "N 0.8": dict(exponent_n=0.8),
    "N 1 (linear)": dict(exponent_n=1.0),
    "error scale 0.05 um": dict(error_scale_um=0.05),
    "observer 300 Hz": dict(observer_bandwidth_hz=300.0),
    "observer 600 Hz": dict(observer_bandwidth_hz=600.0),
    "1 extended state": dict(extended_states=1),
    "k1 = k2 = 0": dict(k1=0.0, k2=0.0),
    "k1 = k2 = 3000": dict(k1=3000.0, k2=3000.0),
    "b0_scale 1.0": dict(b0_scale=1.0),
    "b0_scale 1.2": dict(b0_scale=1.2),
}
ABLATION_CASES = (("realistic", "complex"), ("realistic", "triangle_10hz"),
                  ("realistic", "step_1"), ("realistic", "step_10"), ("realistic", "step_100"),
                  ("realistic_mode2", "complex"), ("realistic_mode2", "step_100"))


def _ablation_case(task):
    name, stage_name, reference_name = task
    design = dataclasses.replace(ROBUST_10KHZ, **ABLATIONS[name])
    DESIGNS[10_000.0] = design  # this worker process only
    try:
        return name, case(("robust_ntsmc", stage_name, reference_name, 10_000.0, None, 3.0))
    finally:
        DESIGNS[10_000.0] = ROBUST_10KHZ


def print_ablation(jobs: int) -> list[dict]:
    """One design parameter changed at a time from ROBUST_10KHZ (10 kHz, 3 s complex)."""
    tasks = [(name, stage_name, reference) for name in ABLATIONS
             for stage_name, reference in ABLATION_CASES]
    results = _map(_ablation_case, tasks, jobs)
    print("\n== robust law, one design parameter changed at a time (10 kHz; complex 3 s, "
          "RMSE % from 1 s; steps: settling ms / overshoot %; m2 = realistic_mode2)")
    print(f"{'variant':22s} {'complex':>8s} {'triangle':>9s} {'step 1':>13s} {'step 10':>13s} "
          f"{'step 100':>13s} {'m2 complex':>10s} {'m2 step 100':>13s}")
    rows = []
    for name in ABLATIONS:
        cells = []
        for stage_name, reference in ABLATION_CASES:
            row = next(r for n, r in results if n == name and r["stage"] == stage_name
                       and r["reference"] == reference)
            rows.append(dict(row, variant=name))
            if not row["stable"]:
                cells.append("unstable")
            elif reference.startswith("step"):
                cells.append(f"{row['settling_s'] * 1e3:5.1f}/{row['overshoot_pct']:5.2f}")
            else:
                cells.append(f"{row['rmse_pct']:.4f}")
        print(f"{name:22s} {cells[0]:>8s} {cells[1]:>9s} {cells[2]:>13s} {cells[3]:>13s} "
              f"{cells[4]:>13s} {cells[5]:>10s} {cells[6]:>13s}")
    return rows


def print_table(rows: list[dict]) -> None:
    header = (f"{'law':13s} {'stage':22s} {'reference':14s} {'RMSE %':>8s} {'max %':>8s} "
              f"{'settle ms':>9s} {'over %':>7s} {'u range V':>15s} {'TV V/s':>8s} stable")
    print(header)
    for r in rows:
        settle = r["settling_s"] * 1e3 if math.isfinite(r["settling_s"]) else math.nan
        print(f"{r['law']:13s} {r['stage']:22s} {r['reference']:14s} {r['rmse_pct']:8.4f} "
              f"{r['max_pct']:8.4f} {settle:9.2f} {r['overshoot_pct']:7.2f} "
              f"[{r['u_min']:6.2f},{r['u_max']:6.2f}] {r['tv_u_per_s']:8.1f} "
              f"{'yes' if r['stable'] else 'NO'}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="3 s of the complex signal")
    parser.add_argument("--rate", choices=("10000", "1000", "both"), default="both")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    parser.add_argument("--json", help="write every row and the margins to this file")
    parser.add_argument("--ablation", action="store_true",
                        help="only the one-parameter-at-a-time variants of the 10 kHz design")
    args = parser.parse_args(argv)
    if args.ablation:
        rows = print_ablation(args.jobs)
        if args.json:
            with open(args.json, "w") as handle:
                json.dump({"ablation": rows}, handle, indent=1, default=float)
        return 0
    rates = [10_000.0, 1_000.0] if args.rate == "both" else [float(args.rate)]
    complex_s = 3.0 if args.quick else 15.5
    references = ["complex", "triangle_10hz"] + [f"step_{a:g}" for a in STEPS_UM]
    out = {"margins": {}, "pi_tuning": {}, "rows": []}
    started = time.perf_counter()
    for rate in rates:
        out["margins"][str(rate)] = print_margins(rate)
        pi_gains, grid = tune_pi(rate, args.jobs)
        print(f"\n== PI + static feedforward tuning at {rate:g} Hz (realistic complex signal, "
              f"{TUNING_DURATION_S:g} s, RMSE % from t = 1 s; * = unstable on a corner)")
        for e in grid:
            mark = "" if e["stable_everywhere"] else " *"
            print(f"   ki {e['ki']:5g} kp {e['kp']:6g}: RMSE {e['rmse_pct']:.4f} %{mark}")
        print(f"   chosen: ki = {pi_gains.ki:g} V/(µm·s), kp = {pi_gains.kp:g} V/µm")
        out["pi_tuning"][str(rate)] = dict(chosen=asdict(pi_gains), grid=grid)
        tasks = [(law, stage_name, reference, rate, pi_gains, complex_s)
                 for law in ("robust_ntsmc", "pi_ff") for stage_name in STAGES
                 for reference in references]
        rows = _map(case, tasks, args.jobs)
        print(f"\n== {rate:g} Hz, position only "
              f"(complex: {complex_s:g} s from x0 = 5 µm, x0' = −2 µm/s)")
        print_table(rows)
        out["rows"].extend(rows)
    print(f"\n(total {time.perf_counter() - started:.0f} s)")
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(out, handle, indent=1, default=float)
    return 0


if __name__ == "__main__":
    sys.exit(main())
