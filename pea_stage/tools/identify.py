"""Identify a stage's model from an open-loop experiment run through a backend.

    identify --stage NAME|PATH --out-dir D [--backend sim|pi_gcs|nidaqmx] [--rate-hz 10000]
             [--option KEY=VALUE ...] [--bias-v V] [--range-um 0 100] [--force]

The experiment (open loop, every voltage through the backend's safety layer: its
voltage range and slew limit):

1. hold 0 V (the sensor's noise at rest), then a step to the bias voltage held for
   ``--creep-s`` s (creep);
2. a periodic multisine around the bias, small amplitude, up to 0.45 × the rate
   (≤ 5 kHz at 10 kHz): the small-signal frequency response;
3. a ramp to the loop's low voltage, then 3 cycles of a triangle at 1 Hz between
   the voltages that span ``--range-um`` (corrected after the first cycle by its
   chord, as ``characterize`` calibrates its loop; the last two are fitted): the
   hysteresis loop. Its width is reported as ``characterize`` measures it on the
   fitted model (calibrated to the range from rest), and as measured.

It is recorded to D/identify_bag (rosbag2/MCAP, topic /identify/samples), fitted
(:mod:`pea_stage.analysis.identification`, ``..identification_nonlinear``) and written
as D/identify.json, D/stage.yaml (a complete stage preset: ``tune --stage
D/stage.yaml``), D/controller.yaml (``controller --ros-args --params-file
D/controller.yaml``) and the plots D/bode.png, D/loop.png, D/creep.png.
``--stage``: the simulated stage (sim); for another backend a name for the results.
Exit status 2: bad arguments, an unknown stage, an out dir that is not empty without
``--force``, a backend that cannot be configured.
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from ..analysis import identification as lin
from ..analysis import identification_nonlinear as nonlin
from ..backends import registry
from ..backends.errors import BackendError
from ..core.errors import ParameterError
from ..core.model import StageModel
from ..core.stage import Creep, Hysteresis, StageConfig
from ..core.stage.openloop import calibrate_loop, loop_width
from ..stages import StageError, find_stage
from . import identify_outputs as outputs
from .identify_experiment import IdentifyError, Options, Runner, run_experiment

BAG_NAME = "identify_bag"
ALIAS_BAND = 0.8  # of the Nyquist frequency: a first mode fitted above it is not trusted
SEGMENTS = ("rest", "step", "multisine", "ramp", "loop")


class FitError(RuntimeError):
    """The experiment ran but a fit failed (the bag is written)."""


def _segment(arrays: dict, index: int) -> np.ndarray:
    return np.nonzero(arrays["segment"] == index)[0]


def _creep(arrays: dict, rate: float, y_rest: float) -> tuple[dict, tuple]:
    rows = _segment(arrays, 1)
    t = arrays["t"][rows] - arrays["t"][rows[0]] + 1.0 / rate  # the backend's stamps
    y = arrays["y"][rows]
    fit = nonlin.fit_creep_step(t, y, y_rest)
    figures = {"per_decade": fit.per_decade, "per_decade_pct": 100.0 * fit.per_decade,
               "model": "equal-weight first-order modes, tau 0.03 ... 3000 s, one per decade",
               "step_response_um": fit.position_um, "duration_s": float(t[-1])}
    if t[-1] >= 10 * 0.1:  # characterize's figure: the log-law slope over 0.1 s ... end
        from ..core.stage.openloop import fit_creep
        figures["log_slope_pct_per_decade"] = 100.0 * fit_creep(t, y - y_rest).per_decade
    return figures, (t, y - y_rest, fit)


def _loop(arrays: dict, meta: dict) -> dict:
    rows = _segment(arrays, 4)[-(meta["per_cycle"] + 1):]
    u, y = arrays["u"][rows], arrays["y"][rows]
    width = loop_width(u, y)
    span = float(y.max() - y.min())
    return {"rows": rows, "u": u, "y": y, "width_um": width,
            "width_pct": 100.0 * width / span if span > 0 else 0.0,
            "range_um": [float(y.min()), float(y.max())],
            "u_range_v": [float(u.min()), float(u.max())],
            "chord_gain_um_per_v": span / float(u.max() - u.min())}


def _hysteresis(arrays: dict, meta: dict, creep: float, loop: dict, min_width_pct: float):
    """(Bouc–Wen fit or None, the drive's gain K·d in µm/V) from the last two cycles."""
    rate = meta["rate_hz"]
    rows = _segment(arrays, 4)[-2 * meta["per_cycle"]::10]
    if loop["width_pct"] < min_width_pct:
        gain, _ = nonlin.fit_static_line(arrays["u"], arrays["y"], rows, rate_hz=rate,
                                         creep_per_decade=creep)
        return None, gain
    bw = nonlin.fit_bouc_wen(arrays["u"], arrays["y"], rows, rate_hz=rate,
                             creep_per_decade=creep)
    return bw, bw.drive_gain


def _model_loop(bw, drive_gain: float, creep: float, fit, meta: dict) -> dict:
    """The loop the fitted model makes as ``characterize`` measures it: calibrated to
    span the range, 3 cycles from rest, the last one measured (at 2 kHz: the
    hysteresis is rate-independent and the loop slow) to 0.1 µm."""
    gain = StageModel().static_gain  # any split of K·d: K = nominal, d = K·d / K
    config = StageConfig(
        hysteresis=None if bw is None else Hysteresis(bw.A, bw.beta, bw.gamma,
                                                       drive_gain / gain),
        creep=Creep(per_decade=creep) if creep > 1e-4 else None)
    model = StageModel(a1=fit.a1, a0=fit.a0, b0=(drive_gain if bw is None else gain) * fit.a0)
    loop = calibrate_loop(config, meta["range_um"], voltage_limits=meta["limits_v"],
                          frequency_hz=meta["loop_hz"], rate_hz=2000.0, cycles=3,
                          model=model, tolerance_um=0.1)
    (low, high), (y_low, y_high) = (loop.cycle[0].min(), loop.cycle[0].max()), loop.range_um
    chord = (y_high - y_low) / (high - low)
    return {"width_pct": float(loop.width_pct), "chord_gain_um_per_v": float(chord),
            "u_range_v": [float(low), float(high)], "range_um": [y_low, y_high],
            "d": None if bw is None else float(drive_gain / chord)}


def analyse(arrays: dict, meta: dict, *, min_width_pct: float = 1.0) -> tuple[dict, dict]:
    """Every fit of the experiment; the figures of identify.json and what the plots need."""
    rate = meta["rate_hz"]
    rest = arrays["y"][_segment(arrays, 0)][10:]
    y_rest = float(np.mean(rest))
    creep, creep_curves = _creep(arrays, rate, y_rest)
    rows = _segment(arrays, 2)
    fr = lin.frequency_response(arrays["u"][rows], arrays["y"][rows], meta["excitation"])
    fit = lin.fit_linear(fr, rate)
    loop = _loop(arrays, meta)
    bw, drive_gain = _hysteresis(arrays, meta, creep["per_decade"], loop, min_width_pct)
    model_loop = _model_loop(bw, drive_gain, creep["per_decade"], fit, meta)
    chord = model_loop["chord_gain_um_per_v"]
    hysteresis = None
    if bw is not None:
        hysteresis = {"A": bw.A, "beta": bw.beta, "gamma": bw.gamma, "d": model_loop["d"],
                      "drive_gain_um_per_v": bw.drive_gain, "rms_um": bw.rms_um,
                      "assumed": "beta = gamma (symmetric loop); W = d u - h"}
    b0_chord = chord * fit.a0
    results = {
        "a0": fit.a0, "a1": fit.a1, "b0": b0_chord,
        "b0_kind": "chord: the chord gain (µm/V) of the fitted model's 1 Hz loop over the "
                   "range x a0 (the presets' b0); b0_small_signal: the multisine's gain x a0",
        "b0_small_signal": fit.b0,
        "static_gain_chord_um_per_v": chord, "static_gain_small_signal_um_per_v": fit.static_gain,
        "natural_frequency_hz": math.sqrt(fit.a0) / (2 * math.pi),
        "damping_ratio": fit.a1 / (2 * math.sqrt(fit.a0)),
        "delay_samples": fit.delay_samples, "rate_hz": rate,
        "second_mode_hz": fit.second_mode["frequency_hz"] if fit.second_mode else None,
        "second_mode": fit.second_mode,
        "hysteresis_loop_pct": model_loop["width_pct"],
        "hysteresis_loop": {"model": model_loop,
                            "measured": {k: loop[k] for k in ("width_pct", "width_um",
                                                              "range_um", "u_range_v",
                                                              "chord_gain_um_per_v")}},
        "hysteresis": hysteresis,
        "creep": creep,
        "noise_rms_nm": 1e3 * float(np.std(rest)),
        "bias_v": meta["bias_v"],
        "excitation": {"multisine_hz": [float(fr.frequencies[0]), float(fr.frequencies[-1])],
                       "tones": int(len(fr.frequencies)), "periods_averaged": fr.periods,
                       "peak_v": float(np.max(np.abs(meta["excitation"].u)))},
        "residuals": {"frf_relative_rms": fit.residual_rms, "frf_relative_max": fit.residual_max,
                      "creep_rms_um": creep_curves[2].rms_um,
                      "loop_rms_um": hysteresis["rms_um"] if hysteresis else None},
    }
    if bw is not None:
        loop["model"] = nonlin.predict_bouc_wen(arrays["u"], loop["rows"], bw) + \
            nonlin.creep_of(arrays["y"], rate, creep["per_decade"])[loop["rows"]]
    curves = {"fr": fr, "fit": fit, "loop": loop, "creep": creep_curves}
    return results, curves


def _backend(name: str, stage: str | None, rate: float, options: dict):
    values = dict(options)
    if name == "sim":
        values.setdefault("stage", stage)
        values.setdefault("rate_hz", rate)
    return registry.create(name, values)


def _check_out_dir(out_dir: Path, force: bool) -> None:
    if out_dir.exists() and not out_dir.is_dir():
        raise IdentifyError(f"--out-dir {out_dir} exists and is not a directory")
    if out_dir.is_dir() and any(out_dir.iterdir()):
        if not force:
            raise IdentifyError(f"--out-dir {out_dir} exists and is not empty: refusing to "
                                "overwrite an identification (use --force)")
        bag = out_dir / BAG_NAME
        if bag.is_dir():
            shutil.rmtree(bag)


def _add_warnings(results: dict, stamps: np.ndarray, rate_hz: float) -> None:
    """The achieved rate, whether the linear fit holds, and warnings when not."""
    achieved = (len(stamps) - 1) / float(stamps[-1] - stamps[0])
    results["achieved_rate_hz"] = achieved
    results["warnings"] = []
    if abs(achieved / rate_hz - 1.0) > 0.02:
        results["warnings"].append(
            f"the loop ran at {achieved:.0f} Hz on average, not {rate_hz:g} Hz: the "
            "frequency-response fit (a0, a1, delay, second mode) assumes uniform sampling")
    residual = results["residuals"]["frf_relative_rms"]
    mode_hz = math.sqrt(max(results["a0"], 0.0)) / (2.0 * math.pi)
    # above the loop's Nyquist frequency the mode is seen aliased only: through a 1 kHz
    # GCS link the 522 Hz mode came back 0.1-12 % off in a0 and 3-22 % in a1, run to run,
    # and on a loaded machine at its 478 Hz image. A fitted mode in the top fifth of the
    # band cannot be told from the image of one above it.
    aliased = mode_hz >= ALIAS_BAND * 0.5 * rate_hz
    results["linear_fit_ok"] = bool(residual < 0.2 and not aliased)
    if aliased:
        results["warnings"].append(
            f"the first mode ({mode_hz:.0f} Hz) lies at or above {ALIAS_BAND:.0%} of the "
            f"loop's Nyquist frequency ({0.5 * rate_hz:g} Hz), where it cannot be told from "
            "an aliased image: a0, a1, the delay and the second mode are not identified "
            "reliably (run at a rate above 2.5 times the mode)")
    elif not results["linear_fit_ok"]:
        results["warnings"].append(
            f"the linear model misses the frequency response ({100 * residual:.0f} % RMS): "
            "a0, a1, the delay and the second mode are not identified (is the first mode "
            f"above the excited band, ≤ {results['excitation']['multisine_hz'][1]:.0f} Hz, "
            f"or above the loop's Nyquist frequency, {0.5 * rate_hz:g} Hz? Then run at a "
            "rate above 2.5 times the mode)")


def identify(stage: str | None, out_dir: Path, *, backend: str = "sim",
             opts: Options | None = None, backend_options: dict | None = None,
             force: bool = False, plots: bool = True) -> dict:
    """Run, record, fit and write (see the module); the identify.json figures."""
    opts = opts or Options()
    if backend == "sim":
        if not stage:
            raise IdentifyError("--stage is required with --backend sim")
        try:
            stage_file = str(find_stage(stage))
        except StageError as error:
            raise IdentifyError(str(error)) from None
    else:
        stage_file = None
    _check_out_dir(out_dir, force)
    device = _backend(backend, stage, opts.rate_hz, backend_options or {})
    simulated = backend == "sim" or getattr(device, "simulated", False) is True
    start = time.monotonic()
    runner = Runner(device, opts, simulated)
    try:
        meta = run_experiment(runner, opts)
    finally:
        runner.stop()
    experiment_s = time.monotonic() - start
    arrays = runner.record.arrays()
    out_dir.mkdir(parents=True, exist_ok=True)
    outputs.write_bag(out_dir / BAG_NAME, arrays, {"stage": stage or "", "backend": backend,
                                                   "rate_hz": opts.rate_hz})
    try:
        results, curves = analyse(arrays, meta)
    except (ValueError, np.linalg.LinAlgError) as error:
        raise FitError(f"the fit failed ({error}); the experiment is in "
                       f"{out_dir / BAG_NAME}") from None
    results.update({"stage": stage, "stage_file": stage_file, "backend": backend,
                    "device": runner.info.description,
                    "safety_limits_v": [runner.limits.u_min, runner.limits.u_max],
                    "device_limits_v": [runner.info.u_min, runner.info.u_max],
                    "slew_rate_v_per_s": opts.slew_v_per_s, "samples": int(len(arrays["u"])),
                    "experiment_s": float(len(arrays["u"]) / opts.rate_hz),
                    "experiment_wall_s": experiment_s})
    _add_warnings(results, arrays["t"], opts.rate_hz)
    if meta.get("range_note"):
        results["warnings"].append(meta["range_note"])
    results["loop_range_um"] = list(meta["range_um"])
    outputs.write_all(out_dir, results, curves, plots=plots)
    return results


def _option(text: str) -> tuple[str, object]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, found {text!r}")
    for kind in (int, float):
        try:
            return key, kind(value)
        except ValueError:
            pass
    return key, {"true": True, "false": False}.get(value.lower(), value)


def _parser() -> argparse.ArgumentParser:
    o = Options()  # the defaults, declared once there
    p = argparse.ArgumentParser(prog="identify", description=__doc__.split("\n\n")[0])
    p.add_argument("--stage", help="stage preset name or YAML path (sim: the stage simulated)")
    p.add_argument("--out-dir", type=Path, required=True)
    p.add_argument("--backend", default="sim", help="sim, pi_gcs, nidaqmx or an installed one")
    p.add_argument("--option", type=_option, action="append", default=[], metavar="KEY=VALUE",
                   help="a backend option (e.g. host=127.0.0.1 port=50000 for pi_gcs)")
    p.add_argument("--rate-hz", type=float, default=o.rate_hz, help="loop rate, Hz")
    p.add_argument("--bias-v", type=float, help="step and multisine bias (default 0.3 u_max)")
    p.add_argument("--range-um", type=float, nargs=2, default=o.range_um,
                   metavar=("LOW", "HIGH"), help="position range of the hysteresis loop")
    p.add_argument("--creep-s", type=float, default=o.creep_s, help="step held for creep, s (>= 1)")
    p.add_argument("--slew-v-per-s", type=float, default=o.slew_v_per_s, help="safety slew limit")
    p.add_argument("--u-limits", type=float, nargs=2, default=o.u_limits,
                   metavar=("LOW", "HIGH"), help="safety voltage range (and the device's)")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--force", action="store_true", help="overwrite a previous identification")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if not (math.isfinite(args.rate_hz) and args.rate_hz >= 1000.0):
        print(f"identify: --rate-hz {args.rate_hz:g}: expected >= 1000 Hz", file=sys.stderr)
        return 2
    if not args.creep_s >= 1.0 or not args.range_um[1] > args.range_um[0]:
        print("identify: --creep-s must be >= 1 s and --range-um LOW < HIGH", file=sys.stderr)
        return 2
    opts = Options(rate_hz=args.rate_hz, bias_v=args.bias_v, range_um=tuple(args.range_um),
                   creep_s=args.creep_s, slew_v_per_s=args.slew_v_per_s,
                   u_limits=tuple(args.u_limits))
    try:
        results = identify(args.stage, args.out_dir, backend=args.backend, opts=opts,
                           backend_options=dict(args.option), force=args.force,
                           plots=not args.no_plots)
    except (IdentifyError, BackendError, ParameterError) as error:
        print(f"identify: {error}", file=sys.stderr)
        return 2
    except FitError as error:
        print(f"identify: {error}", file=sys.stderr)
        return 1
    sys.stdout.write(outputs.summary(results, args.out_dir))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
