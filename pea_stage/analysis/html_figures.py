"""The figures of the run report (pea_stage.analysis.html_report), one run or several
overlaid, as base64 PNG (matplotlib): tracking, the error zoomed on the steady state,
the error's amplitude spectrum with the noise floor and the stage's modes, the voltage
against its limits, and for real-time runs the loop's lateness histogram and the late
samples in time. Each figure function returns (caption, png); :func:`spectrum_figure`
also returns the data it plotted (the page embeds it as JSON).
"""

from __future__ import annotations

import base64
import io

import numpy as np

from .plots import pyplot
from .spectrum import error_spectrum, noise_floor_asd

COLOURS = ("C0", "C3", "C2", "C1", "C4", "C5", "C6", "C7")


def png(figure) -> str:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    pyplot().close(figure)
    return base64.b64encode(buffer.getvalue()).decode("ascii")


def axes(xlabel: str, ylabel: str, *, height: float = 3.4):
    figure, ax = pyplot().subplots(figsize=(9, height), dpi=100)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    return figure, ax


def finish(figure, ax) -> str:
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, loc="best")
    figure.tight_layout()
    return png(figure)


def _label(item, many: bool, what: str = "") -> str:
    return f"{item.label}{': ' + what if what else ''}" if many else what


def tracking_figure(items) -> tuple[str, str]:
    figure, ax = axes("t (s)", "position (µm)")
    many = len(items) > 1
    for i, item in enumerate(items):
        ax.plot(item.run.t, item.run.x, lw=0.9, color=COLOURS[i % 8],
                label=_label(item, many, "x (measured)"))
    ax.plot(items[0].run.t, items[0].run.xd, "k--", lw=0.8, label="xd (reference)")
    return "tracking: measured position and reference", finish(figure, ax)


def error_of(item) -> tuple[np.ndarray, str]:
    """The error the metrics are of (the true position's where the bag has it)."""
    run = item.run
    if run.x_true is not None:
        return (run.x_true - run.xd) * 1e3, "true position (simulated stage)"
    return run.error * 1e3, "measured position"


def error_figure(items) -> tuple[str, str]:
    """e in nm; the y axis zoomed on the steady-state window (where the error lives),
    the window's start marked."""
    figure, ax = axes("t (s)", "e = x − xd (nm)")
    many, peak, starts, which = len(items) > 1, 0.0, [], set()
    for i, item in enumerate(items):
        error, what = error_of(item)
        which.add(what)
        ax.plot(item.run.t, error, lw=0.7, color=COLOURS[i % 8], label=_label(item, many))
        windows = item.report.get("windows")
        if windows:
            start = windows["steady"]["t_start_s"]
            starts.append(start)
            late = np.abs(error[item.run.t >= start])
            peak = max(peak, float(np.max(late)) if late.size else 0.0)
    caption = f"tracking error of the {' / '.join(sorted(which))}"
    whole = max(float(np.max(np.abs(error_of(item)[0]))) for item in items)
    if starts:
        ax.axvline(min(starts), color="k", ls=":", lw=0.9,
                   label=f"steady state from {min(starts):g} s")
        if 0.0 < 1.25 * peak < whole:
            ax.set_ylim(-1.25 * peak, 1.25 * peak)
            caption += (f" — y zoomed on the steady state (from t = {min(starts):g} s); the "
                        f"initial transient (up to {whole:.4g} nm) leaves the plot")
    return caption, finish(figure, ax)


def spectrum_figure(items) -> tuple[str, str, list[dict]]:
    """The ASD of the measured error over each run's steady-state window, the sensor's
    noise floor and the stage's modes; the caption, the PNG and the plotted data."""
    figure, ax = axes("frequency (Hz)", "ASD of e (nm/√Hz)", height=3.8)
    many, data, floors, modes = len(items) > 1, [], set(), {}
    for i, item in enumerate(items):
        windows = item.report.get("windows")
        start = windows["steady"]["t_start_s"] if windows else 0.0
        spectrum = error_spectrum(item.run.t, item.run.error, t_start=start)
        keep = spectrum.freq_hz > 0
        ax.loglog(spectrum.freq_hz[keep], spectrum.asd_nm_rthz[keep], lw=0.8,
                  color=COLOURS[i % 8], label=_label(item, many, "measured e"))
        context = item.context
        noise = getattr(context, "noise_rms_nm", None)
        floor = noise_floor_asd(noise, spectrum.rate_hz) if noise else None
        if floor is not None:
            floors.add((noise, spectrum.rate_hz, floor))
        for name, hz in getattr(context, "modes_hz", []) or []:
            modes[round(hz, 3)] = name
        data.append({"label": item.label, "t_start_s": start, **spectrum.as_dict(),
                     "noise_rms_nm": noise, "noise_floor_nm_rthz": floor,
                     "modes_hz": [[name, hz] for name, hz in
                                  (getattr(context, "modes_hz", []) or [])]})
    for noise, rate, floor in sorted(floors):
        ax.axhline(floor, color="0.4", ls="--", lw=0.9,
                   label=f"sensor noise {noise:g} nm RMS at {rate:g} Hz: {floor:.3g} nm/√Hz")
    for hz, name in sorted(modes.items()):
        ax.axvline(hz, color="m", ls=":", lw=1.0, label=f"{name} {hz:.4g} Hz")
    caption = ("amplitude spectrum of the measured error over the steady-state window "
               "(Welch, Hann, 0.2 s segments)"
               + ("; dashed: the sensor's noise floor" if floors else "")
               + ("; dotted: the stage's modes" if modes else ""))
    return caption, finish(figure, ax), data


def voltage_figure(items) -> tuple[str, str]:
    figure, ax = axes("t (s)", "u (V)")
    many, drawn = len(items) > 1, set()
    for i, item in enumerate(items):
        ax.plot(item.run.t, item.run.u, lw=0.7, color=COLOURS[i % 8],
                label=_label(item, many, "u (commanded)"))
        limits = item.details.limits() if item.details is not None else None
        for value, name in zip(limits or (), ("u_min", "u_max")):
            if value not in drawn:
                drawn.add(value)
                ax.axhline(value, color="r", ls=":", lw=1.0, label=f"{name} = {value:g} V")
    return "voltage and its limits", finish(figure, ax)


def lateness_figures(items, threshold_us: float) -> list[tuple[str, str]]:
    """Real-time runs with per-sample lateness: its histogram and the late samples in
    time."""
    timed = [item for item in items if item.details is not None
             and item.details.lateness is not None]
    if not timed:
        return []
    many = len(timed) > 1
    figure, ax = axes("lateness after the deadline (µs)", "samples")
    top = max(float(np.max(item.details.lateness[1])) for item in timed)
    bins = np.linspace(0.0, max(top, threshold_us) * 1.02, 80)
    for i, item in enumerate(timed):
        ax.hist(item.details.lateness[1], bins=bins, histtype="step", log=True,
                color=COLOURS[i % 8], label=_label(item, many, "every sample"))
    ax.axvline(threshold_us, color="r", ls=":", lw=1.0, label=f"late: > {threshold_us:g} µs")
    out = [("loop timing: lateness histogram (log count)", finish(figure, ax))]
    figure, ax = axes("t (s)", "lateness (µs)")
    counts = []
    for i, item in enumerate(timed):
        t, lateness = item.details.lateness
        late = lateness > threshold_us
        counts.append(f"{int(np.count_nonzero(late))} of {lateness.size}")
        ax.plot(t, lateness, lw=0.3, color=COLOURS[i % 8], alpha=0.4)
        ax.plot(t[late], lateness[late], "x", ms=4, color=COLOURS[i % 8],
                label=_label(item, many, f"late samples ({counts[-1]})"))
    ax.axhline(threshold_us, color="r", ls=":", lw=1.0)
    out.append((f"loop timing: late samples in time (> {threshold_us:g} µs: "
                f"{', '.join(counts)})", finish(figure, ax)))
    return out


def safety_figure(details, suffixes) -> list[tuple[str, str]]:
    safety = {n: s for n, s in details.statuses.items() if n.endswith(suffixes)}
    if details.fault is None and not safety:
        return []
    figure, ax = axes("t (s)", "fault code / diagnostics level")
    if details.fault is not None:
        ax.step(*details.fault, where="post", lw=0.9, label="fault code of the sample")
    for name, series in safety.items():
        ax.step(series.t, series.level, where="post", lw=0.9, label=f"{name} level")
    ax.set_ylim(-0.2, max(3.2, ax.get_ylim()[1]))
    return [("safety events (0 ok; levels 1 warn, 2 error; fault codes: 1 e-stop, "
             "2 reference missing, 3 non-finite law output)", finish(figure, ax))]


def phase_figure(item) -> list[tuple[str, str]]:
    """The phase plane (e1, e2) when the bag measured the velocity (a derivative of a
    noisy position would be noise)."""
    run = item.run
    if not np.any(np.isfinite(run.error_rate)):
        return []
    figure, ax = axes("e1 (µm)", "e2 = x' − xd' (µm/s)")
    ax.plot(run.error, run.error_rate, lw=0.6)
    return [("phase plane (e1, e2)", finish(figure, ax))]


__all__ = ["error_figure", "lateness_figures", "phase_figure", "safety_figure",
           "spectrum_figure", "tracking_figure", "voltage_figure"]


def passes_figure(items) -> list[tuple[str, str]]:
    """The RMS error of each learning pass (log scale), per run and trajectory: [] when
    no run learned."""
    learned = [(i, item) for i, item in enumerate(items) if item.report.get("learning_passes")]
    if not learned:
        return []
    figure, ax = axes("pass", "RMSE (% of p-p)")
    many = len(items) > 1
    for i, item in learned:
        rows = item.report["learning_passes"]
        for number in sorted({r["trajectory"] for r in rows}):
            mine = [r for r in rows if r["trajectory"] == number and r["whole"]]
            ax.plot([r["pass"] for r in mine], [r["rmse_pct"] for r in mine], "o-", ms=3,
                    lw=0.9, color=COLOURS[(i + number - 1) % 8],
                    label=_label(item, many, f"trajectory {number}"))
    ax.set_yscale("log")
    return [("learning: the RMS error of each whole pass", finish(figure, ax))]

