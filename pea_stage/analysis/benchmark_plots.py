"""The benchmark's figures, from the traces the tool keeps: complex_<rate>.png and
step_<rate>.png (x, x − xd and u against t), hysteresis.png (the open loop y vs u and
the closed loop x vs xd) and hysteresis_error.png (the closed loop x − xd vs xd); and
:func:`open_loop`, the open-loop hysteresis loop they show."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core.model import StageModel
from ..core.stage.openloop import calibrate_loop, loop_width, measure_loop
from .benchmark import COMPLEX_WINDOW_S, PEAK_TO_PEAK_UM
from .benchmark_tables import LAW_ORDER, ordered, rate_label
from .plots import pyplot, save_figure


def open_loop(config, *, frequency_hz: float = 1.0, rate_hz: float = 10_000.0,
              span_um: tuple[float, float] = (-PEAK_TO_PEAK_UM / 2, PEAK_TO_PEAK_UM / 2),
              full_range_um: tuple[float, float] | None = (0.0, 100.0),
              model: StageModel = StageModel()) -> dict:
    """Open-loop loops y vs u at ``frequency_hz`` (triangles, the last of two cycles):
    between the static inverses of ``span_um`` (the benchmark's references), and the
    one calibrated to span ``full_range_um`` (the stage's range, as ``characterize``)."""
    low, high = span_um[0] / model.static_gain, span_um[1] / model.static_gain
    loop = measure_loop(config, low, high, frequency_hz=frequency_hz, rate_hz=rate_hz, cycles=2,
                        model=model)
    u, y = loop.cycle
    out = dict(u=u, y=y, width_pct=loop.width_pct, width_um=loop_width(u, y),
               range_um=loop.range_um, voltages=(low, high), frequency_hz=frequency_hz)
    if full_range_um is not None:
        full = calibrate_loop(config, full_range_um, frequency_hz=frequency_hz, rate_hz=rate_hz,
                              cycles=2, model=model,
                              voltage_limits=config.drive.amplifier_limits_v)
        fu, fy = full.cycle
        out.update(full_u=fu, full_y=fy, full_width_pct=full.width_pct,
                   full_range_um=full.range_um,
                   full_voltages=(float(np.min(fu)), float(np.max(fu))))
    return out


def write_plots(traces: dict, out_dir: Path, *, loop: dict | None = None) -> list[Path]:
    """traces: {(kind, rate_hz): {law: trace}} with kind complex, step or periodic.
    Writes complex_<rate>.png, step_<rate>.png, hysteresis.png (open loop y vs u, closed
    loop x vs xd) and hysteresis_error.png (closed loop x − xd vs xd); returns the paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for (kind, rate), by_law in sorted(traces.items(), key=lambda kv: (kv[0][0], -kv[0][1])):
        if kind in ("complex", "step") and by_law:
            paths.append(_time_figure(kind, rate, by_law, out_dir))
    periodic = sorted(((rate, by_law) for (kind, rate), by_law in traces.items()
                       if kind == "periodic" and by_law), key=lambda item: -item[0])
    if loop is not None or periodic:
        paths.append(_hysteresis_figure(loop, periodic, out_dir))
    if periodic:  # the residual loops: the closed-loop error against the reference
        paths.append(_residual_figure(periodic, out_dir))
    return paths


def _time_figure(kind: str, rate: float, by_law: dict, out_dir: Path) -> Path:
    """<kind>_<rate>.png: x (and xd), x − xd and u against t, one line per law (a step:
    its first 0.2 s)."""
    plt = pyplot()
    tag = f"{int(rate / 1000)}khz" if rate >= 1000 else f"{int(rate)}hz"
    laws = ordered(by_law, LAW_ORDER)
    figure, axes = plt.subplots(3, 1, figsize=(9, 8), dpi=100, sharex=True)
    first = by_law[laws[0]]
    end = first["t"][-1] if kind == "complex" else min(first["t"][-1], 0.2)
    for law in laws:
        tr = by_law[law]
        keep = tr["t"] <= end
        axes[0].plot(tr["t"][keep], tr["x"][keep], lw=0.8, label=law)
        axes[1].plot(tr["t"][keep], (tr["x"] - tr["xd"])[keep], lw=0.8, label=law)
        axes[2].plot(tr["t"][keep], tr["u"][keep], lw=0.8, label=law)
    keep = first["t"] <= end
    axes[0].plot(first["t"][keep], first["xd"][keep], "k--", lw=0.8, label="xd")
    axes[0].set_ylabel("true position x (µm)")
    axes[1].set_ylabel("error x − xd (µm)")
    axes[2].set_ylabel("u (V)")
    axes[2].set_xlabel("t (s)")
    if kind == "complex":
        axes[1].set_ylim(*_robust_limits([(by_law[law]["x"] - by_law[law]["xd"])[
            by_law[law]["t"] >= COMPLEX_WINDOW_S] for law in laws]))
        title = f"published complex signal on realistic, {rate_label(rate)}"
    else:
        title = f"10 µm step on realistic, {rate_label(rate)} (first 0.2 s)"
    axes[0].set_title(title)
    for a in axes:
        a.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8, ncol=3)
    return save_figure(figure, out_dir / f"{kind}_{tag}.png")


def _robust_limits(errors) -> tuple[float, float]:
    """y limits that show every stable law's error (an unstable one may leave them)."""
    peaks = sorted(float(np.max(np.abs(e[np.isfinite(e)]))) for e in errors if np.isfinite(e).any())
    if not peaks:
        return (-1.0, 1.0)
    top = peaks[-1] if len(peaks) < 2 or peaks[-1] < 10 * peaks[-2] else 2 * peaks[-2]
    return (-1.1 * top, 1.1 * top)


def _hysteresis_figure(loop: dict | None, periodic: list, out_dir: Path) -> Path:
    """hysteresis.png: the open loop (if measured), then per rate the closed loop x vs xd
    over the last period of the periodic reference."""
    plt = pyplot()
    columns = 1 + len(periodic)
    figure, axes = plt.subplots(1, columns, figsize=(5 * columns, 4.5), dpi=100, squeeze=False)
    axes = axes[0]
    if loop is not None:
        _open_loop_panel(axes[0], loop)
    for a, (rate, by_law) in zip(axes[1:] if loop is not None else axes, periodic):
        name = _last_periods(a, by_law, residual=False)
        a.plot([-PEAK_TO_PEAK_UM / 2, PEAK_TO_PEAK_UM / 2],
               [-PEAK_TO_PEAK_UM / 2, PEAK_TO_PEAK_UM / 2], "k--", lw=0.6, label="x = xd")
        a.set_xlabel("reference xd (µm)")
        a.set_ylabel("true position x (µm)")
        a.set_title(f"closed loop, realistic, {name}, {rate_label(rate)}\n(last period)")
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    return save_figure(figure, out_dir / "hysteresis.png")


def _open_loop_panel(axis, loop: dict) -> None:
    if "full_u" in loop:
        axis.plot(loop["full_u"], loop["full_y"], lw=1.0,
                  label=f"full range: width {loop['full_width_pct']:.1f} %")
    axis.plot(loop["u"], loop["y"], lw=1.0, label=f"±19 µm drive: width {loop['width_pct']:.1f} %")
    axis.set_xlabel("u (V)")
    axis.set_ylabel("measured position y (µm)")
    axis.set_title(f"open loop, realistic, {loop['frequency_hz']:g} Hz triangle\n"
                   f"(loop width in % of each loop's range)")
    axis.legend(fontsize=8)
    axis.grid(True, alpha=0.3)


def _residual_figure(periodic: list, out_dir: Path) -> Path:
    """hysteresis_error.png: per rate the closed-loop error (nm) vs xd over the last
    period, on a symmetric log scale."""
    plt = pyplot()
    columns = len(periodic)
    figure, axes = plt.subplots(1, columns, figsize=(6 * columns, 4.5), dpi=100, squeeze=False)
    for a, (rate, by_law) in zip(axes[0], periodic):
        name = _last_periods(a, by_law, residual=True)
        a.set_yscale("symlog", linthresh=10.0)
        a.set_xlabel("reference xd (µm)")
        a.set_ylabel("error x − xd (nm, symmetric log)")
        a.set_title(f"closed-loop residual, realistic, {name}, {rate_label(rate)}\n"
                    "(last period)")
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    return save_figure(figure, out_dir / "hysteresis_error.png")


def _last_periods(axis, by_law: dict, *, residual: bool) -> str:
    """Plot each law's last period against xd: x, or (``residual``) x − xd in nm; returns
    the reference's name."""
    name = ""
    for law in ordered(by_law, LAW_ORDER):
        tr = by_law[law]
        name = tr.get("reference", "")
        period_s = tr.get("period_s") or (tr["t"][-1] - tr["t"][0])
        keep = tr["t"] >= tr["t"][-1] - period_s
        y = 1000.0 * (tr["x"] - tr["xd"]) if residual else tr["x"]
        axis.plot(tr["xd"][keep], y[keep], lw=0.9, label=law)
    return name


__all__ = ["open_loop", "write_plots"]
