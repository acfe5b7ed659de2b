"""What ``identify`` writes: the bag of the experiment, identify.json, the stage
preset (stage.yaml), the controller parameters (controller.yaml), the plots and the
printed summary. ROS-free (the bag is written with rosbags' CDR serializer)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import yaml

from ..analysis.identification_nonlinear import creep_shape
from ..analysis.plots import pyplot
from ..core.model import StageModel
from ..core.kernels.robust import MAX_DELAY_SAMPLES
from ..core.robust_ntsmc import notch_for
from ..params import check_all
from ..recording.writer import TYPESTORE, BagWriter
from . import controller_params

SAMPLES_TOPIC = "/identify/samples"
SAMPLES_TYPE = "std_msgs/msg/Float64MultiArray"
FIELDS = ("k", "t_s", "u_v", "y_m", "segment")
RECORDS_PER_MESSAGE = 1000


def write_bag(path: Path, arrays: dict, custom: dict) -> None:
    """The experiment on /identify/samples (fields k, t_s, u_v, y_m, segment; SI)."""
    types = TYPESTORE.types
    columns = np.stack([np.arange(len(arrays["u"]), dtype=float), arrays["t"], arrays["u"],
                        1e-6 * arrays["y"], arrays["segment"].astype(float)], axis=1)
    with BagWriter(path, custom_data={f"identify.{k}": v for k, v in custom.items()}) as bag:
        connection = bag.add_connection(SAMPLES_TOPIC, SAMPLES_TYPE)
        for start in range(0, len(columns), RECORDS_PER_MESSAGE):
            block = columns[start:start + RECORDS_PER_MESSAGE]
            rows, width = block.shape
            layout = types["std_msgs/msg/MultiArrayLayout"](dim=[
                types["std_msgs/msg/MultiArrayDimension"](label="samples", size=rows,
                                                          stride=rows * width),
                types["std_msgs/msg/MultiArrayDimension"](label=",".join(FIELDS), size=width,
                                                          stride=width)], data_offset=0)
            message = types[SAMPLES_TYPE](layout=layout, data=block.ravel())
            stamp = int(round(block[-1, 1] * 1e9))
            bag.write(connection, stamp, bytes(TYPESTORE.serialize_cdr(message, SAMPLES_TYPE)))


def stage_document(results: dict) -> dict:
    """A complete, base-less stage preset of the identified figures."""
    nominal = StageModel()
    second = results["second_mode"]
    hysteresis = results["hysteresis"]
    creep = results["creep"]["per_decade"]
    sensor = {"noise_rms_nm": round(results["noise_rms_nm"], 4),
              "delay_samples": int(round(results["delay_samples"]))}
    drive = {}
    low, high = results["device_limits_v"]
    if math.isfinite(low) and math.isfinite(high):
        drive["amplifier_limits_v"] = [low, high]
    return {
        "description": f"identified from {results['stage'] or results['backend']} "
                       f"({results['backend']}, {results['rate_hz']:g} Hz) by identify",
        "hysteresis": None if hysteresis is None else
        {k: round(float(hysteresis[k]), 6) for k in ("A", "beta", "gamma", "d")},
        "creep": None if not creep > 1e-4 else
        {"per_decade": round(creep, 6), "tau_min_s": 0.03, "tau_max_s": 3000.0,
         "modes_per_decade": 1},
        "second_mode": None if second is None else
        {k: v if isinstance(v, str) else round(float(v), 6) for k, v in second.items()},
        "sensor": sensor,
        "drive": drive,
        "model_error": {"a0": round(results["a0"] / nominal.a0, 6),
                        "a1": round(results["a1"] / nominal.a1, 6),
                        "b0": round(results["b0"] / nominal.b0, 6)},
    }


def controller_document(results: dict) -> dict:
    """robust_ntsmc's shipped gains for the rate (config/controller's, where the rate has
    them) with the identified model, the experiment's drive limits, the identified loop
    delay for the observer to predict across, and a notch on the second mode when one
    was found below NOTCH_NYQUIST_FRACTION × the rate (the dynamic discretisation:
    a quasi-static law's rate is below the first mode, let alone a second)."""
    rate = float(results["rate_hz"])
    low, high = results["safety_limits_v"]
    flat = {"law": "robust_ntsmc", "rate_hz": rate}
    if rate in controller_params.RATES_HZ:
        flat = controller_params.parameters("robust_ntsmc", rate)
    flat.update({"u_min": float(low), "u_max": float(high),
                 "slew_rate": float(results["slew_rate_v_per_s"]),
                 "model.a0": float(results["a0"]), "model.a1": float(results["a1"]),
                 "model.b0": float(results["b0"]),
                 "robust.delay_samples": round(min(max(float(results["delay_samples"]), 0.0),
                                                   MAX_DELAY_SAMPLES), 2)})
    notch = notch_for(results["second_mode_hz"], rate,
                      flat.get("robust.discretisation", "dynamic"))
    if notch:
        flat["robust.notch_hz"] = round(notch, 1)
    section: dict = {}
    for name, value in check_all("controller", flat).items():
        head, _, tail = name.partition(".")
        if tail:
            section.setdefault(head, {})[tail] = value
        else:
            section[name] = value
    return {"/**/controller": {"ros__parameters": section}}


HEADER = ("# Written by identify from an open-loop experiment (D/identify.json has the fit).\n"
          "# a0, a1, b0 are given as factors of the nominal StageModel (model_error);\n"
          "# b0 is the chord gain of the 1 Hz loop x a0 (see identify.json b0_kind).\n")


def write_all(out_dir: Path, results: dict, curves: dict, *, plots: bool = True) -> None:
    files = {"json": out_dir / "identify.json", "stage": out_dir / "stage.yaml",
             "controller": out_dir / "controller.yaml"}
    if plots:
        files.update(write_plots(out_dir, results, curves))
    results["files"] = {k: str(v) for k, v in files.items()}
    warnings = "".join(f"# WARNING: {text}\n" for text in results.get("warnings", []))
    files["stage"].write_text(HEADER + warnings
                              + yaml.safe_dump(stage_document(results), sort_keys=False))
    files["controller"].write_text(
        "# Controller parameters written by identify: robust_ntsmc's shipped gains for the\n"
        "# rate (config/controller) with the identified model and the drive limits used.\n"
        f"# Use: controller --ros-args --params-file {files['controller']}\n"
        + yaml.safe_dump(controller_document(results), sort_keys=False))
    files["json"].write_text(json.dumps(results, indent=2) + "\n")


def _finish(plt, fig, axes, path: Path, legend: str | None) -> None:
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
    if legend:
        axes[0].legend(loc=legend)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_plots(out_dir: Path, results: dict, curves: dict) -> dict[str, Path]:
    plt = pyplot()
    paths = {"bode": out_dir / "bode.png", "loop": out_dir / "loop.png",
             "creep": out_dir / "creep.png"}
    fr, fit = curves["fr"], curves["fit"]
    fig, (mag, phase) = plt.subplots(2, 1, figsize=(7, 6), dpi=100, sharex=True)
    mag.loglog(fr.frequencies, np.abs(fr.H), ".", ms=3, label="measured")
    mag.loglog(fit.model_hz, np.abs(fit.model_H), "-", lw=1, label="fit")
    phase.semilogx(fr.frequencies, np.degrees(np.unwrap(np.angle(fr.H))), ".", ms=3)
    phase.semilogx(fit.model_hz, np.degrees(np.unwrap(np.angle(fit.model_H))), "-", lw=1)
    mag.set_ylabel("|H| (µm/V)")
    phase.set_ylabel("phase (°)")
    phase.set_xlabel("frequency (Hz)")
    mag.set_title(f"small-signal response around {results['bias_v']:.2f} V: fn "
                  f"{results['natural_frequency_hz']:.1f} Hz, ζ {results['damping_ratio']:.4f}, "
                  f"delay {results['delay_samples']:.2f} samples")
    _finish(plt, fig, (mag, phase), paths["bode"], "lower left")

    loop = curves["loop"]
    fig, ax = plt.subplots(figsize=(7, 5.5), dpi=100)
    ax.plot(loop["u"], loop["y"], label="measured (last cycle)")
    if "model" in loop:
        ax.plot(loop["u"], loop["model"], "--", label="Bouc–Wen fit")
    ax.set_xlabel("applied voltage (V)")
    ax.set_ylabel("measured position (µm)")
    ax.set_title(f"hysteresis loop: width {results['hysteresis_loop_pct']:.2f} % of the range")
    _finish(plt, fig, (ax,), paths["loop"], "upper left")

    t, y, creep = curves["creep"]
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=100)
    keep = t >= 0.01
    ax.semilogx(t[keep], y[keep], label="measured")
    model = creep.position_um * (1.0 + creep.per_decade * creep_shape(t[keep]))
    ax.semilogx(t[keep], model, "--", label=f"fit: {100 * creep.per_decade:.2f} % per decade")
    ax.set_xlabel("time after the step (s)")
    ax.set_ylabel("position − rest (µm)")
    ax.set_title(f"creep after the step to {results['bias_v']:.2f} V")
    _finish(plt, fig, (ax,), paths["creep"], "lower right")
    return paths


def summary(results: dict, out_dir: Path) -> str:
    second = results["second_mode"]
    hysteresis = results["hysteresis"]
    lines = [
        f"identify: {results['stage'] or ''} via {results['backend']} at "
        f"{results['rate_hz']:g} Hz, {results['samples']} samples "
        f"({results['experiment_s']:.2f} s of excitation)",
        f"  a0 {results['a0']:.5g} 1/s² (fn {results['natural_frequency_hz']:.2f} Hz), "
        f"a1 {results['a1']:.4g} 1/s (ζ {results['damping_ratio']:.4f})",
        f"  b0 {results['b0']:.5g} µm/(V·s²) (chord gain "
        f"{results['static_gain_chord_um_per_v']:.4f} µm/V × a0); small-signal b0 "
        f"{results['b0_small_signal']:.5g}",
        f"  delay {results['delay_samples']:.3f} samples; second mode "
        + ((f"{second['frequency_hz']:.1f} Hz (ζ {second['damping']:.4f}, "
            + (f"in parallel, {100 * second['gain_fraction']:.2f} % of the gain)"
               if second["topology"] == "parallel" else "in series: the sensor sees it)"))
           if second else "none"),
        f"  hysteresis loop {results['hysteresis_loop_pct']:.2f} % of the range; Bouc–Wen "
        + (f"A {hysteresis['A']:.3f}, β = γ {hysteresis['beta']:.4f} /V, d {hysteresis['d']:.3f}"
           if hysteresis else "not fitted (no loop)"),
        f"  creep {results['creep']['per_decade_pct']:.3f} % per decade (mode weight); noise "
        f"{results['noise_rms_nm']:.2f} nm RMS; FRF residual "
        f"{100 * results['residuals']['frf_relative_rms']:.2f} % RMS",
        f"  files: {out_dir}/identify.json stage.yaml controller.yaml identify_bag/ and plots",
    ] + [f"  warning: {text}" for text in results.get("warnings", [])]
    return "\n".join(lines) + "\n"
