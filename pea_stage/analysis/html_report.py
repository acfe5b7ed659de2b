"""One self-contained HTML page of a recorded run: the metrics tables (beside the
published values where they apply), the figures as base64 PNG (matplotlib), then the
run's parameters and versions.

:func:`render_html` takes what :mod:`pea_stage.analysis.report` computed, the run,
and what the caller read from the bag (parameters, timing, safety events: any object
with the attributes of :class:`pea_stage.recording.details.RunDetails`, or None).
No file is read here and nothing outside the page is referenced.
"""

from __future__ import annotations

import base64
import html
import io
from datetime import datetime, timezone

import numpy as np

from .plots import pyplot
from .run import RecordedRun
from .tables import CONTROL_ROWS, STEP_COLUMNS, TRACKING_ROWS, _fmt, incomplete_note, window_note

STYLE = """body{font-family:system-ui,sans-serif;margin:1.5em auto;max-width:980px;color:#222}
table{border-collapse:collapse;margin:.6em 0 1.4em}th,td{border:1px solid #bbb;
padding:.25em .6em;text-align:right}th{background:#eee}td:first-child,th:first-child{
text-align:left}figure{margin:1em 0}img{max-width:100%;border:1px solid #ddd}
figcaption{font-size:.9em;color:#555}.note{font-size:.9em;color:#555}
.params td{font-family:monospace;font-size:.85em}"""
SAFETY_SUFFIXES = ("safety", "fast loop", "measurement")
TIMING_SUFFIXES = ("fast loop", "loop timing")


def _table(title: str, columns: list[str], rows: list[list[str]], css: str = "") -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>"
                   for row in rows)
    cls = f' class="{css}"' if css else ""
    return (f"<h3>{html.escape(title)}</h3><table{cls}><thead><tr>{head}</tr></thead>"
            f"<tbody>{body}</tbody></table>")


def _pub(value, pattern="{:g}") -> str:
    return "-" if value is None else pattern.format(value)


def metric_tables(report: dict, published_steps: dict | None = None,
                  published_complex: dict | None = None, experiment: str | None = None
                  ) -> list[str]:
    """The metric tables: steps or tracking (with the published values: a complex-signal
    run's, by its experiment or its 38 µm peak-to-peak), control, timing."""
    out = []
    if report["kind"] == "step":
        columns, rows = ["step µm"], []
        for _, label, _ in STEP_COLUMNS[1:4]:
            columns += [label, "published"]
        columns.append(STEP_COLUMNS[4][1])
        fields = ("rise_time", "settling_time", "overshoot_pct")
        for step in report["steps"]:
            ref = (published_steps or {}).get(round(step["step_um"], 9))
            row = [f"{step['step_um']:g}"]
            for (key, _, pattern), field in zip(STEP_COLUMNS[1:4], fields):
                row += [_fmt(step[key], pattern), _pub(getattr(ref, field, None))]
            rows.append(row + [_fmt(step["final_error_um"], STEP_COLUMNS[4][2])])
        out.append(_table("step response (published: the thesis' step table)", columns, rows))
    else:
        whole = report["tracking"]["whole"]
        complex_run = published_complex is not None and (experiment == "complex" or abs(
            whole["peak_to_peak_um"] - published_complex["peak_to_peak_um"]) < 0.5)
        published = {"RMSE µm": "rmse_um", "RMSE %": "rmse_pct", "MAE µm": "mae_um",
                     "MAE %": "mae_pct", "max error µm (after transient)": "max_error_um",
                     "max error % (after transient)": "max_error_pct"}
        rows = [[label, _fmt(report["tracking"][section][key]),
                 _pub(published_complex.get(published.get(label)) if complex_run
                      and label in published else None)]
                for section, key, label in TRACKING_ROWS]
        out.append(_table("tracking (published: the complex signal)" if complex_run
                          else "tracking", ["metric", "value", "published"], rows))
    control = report["control"]
    out.append(_table(f"control signal (chattering above {control['chatter_cutoff_Hz']:g} Hz)",
                      ["metric", "value"], [[label, _fmt(control[key])]
                                            for key, label in CONTROL_ROWS]))
    if report.get("timing"):
        out.append(_table("loop timing (last diagnostics)", ["key", "value"],
                          [[k, v] for k, v in sorted(report["timing"].items())]))
    return out


def _png(figure) -> str:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    pyplot().close(figure)
    return base64.b64encode(buffer.getvalue()).decode("ascii")


def _axes(xlabel: str, ylabel: str):
    figure, axes = pyplot().subplots(figsize=(9, 3.6), dpi=100)
    axes.set_xlabel(xlabel)
    axes.set_ylabel(ylabel)
    axes.grid(True, alpha=0.3)
    return figure, axes


def _finish(figure, axes) -> str:
    if axes.get_legend_handles_labels()[0]:
        axes.legend(fontsize=8, loc="best")
    figure.tight_layout()
    return _png(figure)


def _clip(axes, t: np.ndarray, y: np.ndarray, after: float | None) -> str:
    """Clip the y axis to the signal after ``after`` when the initial transient is more
    than 5 times larger (it would flatten the rest); the caption's note, or ""."""
    if after is None or not t.size:
        return ""
    late = np.abs(y[t >= after])
    peak = float(np.nanmax(late)) if late.size else 0.0
    if not 0.0 < 5.0 * peak < float(np.nanmax(np.abs(y))):
        return ""
    axes.set_ylim(-1.2 * peak, 1.2 * peak)
    return f" (y clipped to its range after t = {after:.3g} s; the initial transient leaves the plot)"


def _signal_figures(run: RecordedRun, limits, after: float | None) -> list[tuple[str, str]]:
    out = []
    figure, axes = _axes("t (s)", "position (µm)")
    axes.plot(run.t, run.x, lw=0.9, label="x (measured)")
    axes.plot(run.t, run.xd, "k--", lw=0.8, label="xd (reference)")
    out.append(("tracking: measured position and reference", _finish(figure, axes)))
    figure, axes = _axes("t (s)", "e1 = x − xd (µm)")
    axes.plot(run.t, run.error, lw=0.8)
    out.append(("tracking error" + _clip(axes, run.t, run.error, after), _finish(figure, axes)))
    figure, axes = _axes("t (s)", "u (V)")
    axes.plot(run.t, run.u, lw=0.8, label="u (commanded)")
    if limits is not None:
        for value, name in zip(limits, ("u_min", "u_max")):
            axes.axhline(value, color="r", ls=":", lw=1.0, label=f"{name} = {value:g} V")
    out.append(("voltage and its limits", _finish(figure, axes)))
    if run.s is not None:
        figure, axes = _axes("t (s)", "s (law's unit)")
        axes.plot(run.t, run.s, lw=0.8)
        out.append(("sliding variable" + _clip(axes, run.t, run.s, after),
                    _finish(figure, axes)))
    rate, derived = run.error_rate, False
    if not np.any(np.isfinite(rate)) and run.t.size > 2:  # position only: the derivative
        rate, derived = np.gradient(run.error, run.t), True
    figure, axes = _axes("e1 (µm)", "e2 = x' − xd' (µm/s)")
    axes.plot(run.error, rate, lw=0.6)
    out.append(("phase plane (e1, e2)" + (" — e2 from the derivative of e1" if derived else ""),
                _finish(figure, axes)))
    return out


def _status_figures(details) -> list[tuple[str, str]]:
    out = []
    if details.lateness is not None:
        figure, axes = _axes("t (s)", "lateness (µs)")
        axes.plot(*details.lateness, lw=0.5)
        out.append(("loop timing: wake-up lateness of every sample", _finish(figure, axes)))
    else:
        timing = {n: s for n, s in details.statuses.items() if n.endswith(TIMING_SUFFIXES)}
        keys = ("achieved_rate_hz", "jitter_p99_us", "lateness_us_p99")
        if any(k in s.values for s in timing.values() for k in keys):
            figure, axes = _axes("t (s, from the bag's first message)", "value")
            for name, series in timing.items():
                for key in keys:
                    if key in series.values:
                        axes.plot(series.t, series.values[key], ".-", label=f"{name}: {key}")
            out.append(("loop timing (diagnostics)", _finish(figure, axes)))
    safety = {n: s for n, s in details.statuses.items() if n.endswith(SAFETY_SUFFIXES)}
    if details.fault is not None or safety:
        figure, axes = _axes("t (s)", "fault code / diagnostics level")
        if details.fault is not None:
            axes.step(*details.fault, where="post", lw=0.9, label="fault code of the sample")
        for name, series in safety.items():
            axes.step(series.t, series.level, where="post", lw=0.9, label=f"{name} level")
        axes.set_ylim(-0.2, max(3.2, axes.get_ylim()[1]))
        out.append(("safety events (0 ok; levels 1 warn, 2 error; fault codes: 1 e-stop, "
                    "2 reference missing, 3 non-finite law output)", _finish(figure, axes)))
    return out


def _events(details) -> list[list[str]]:
    """Every change of level of a safety status, with its message."""
    rows = []
    for name, series in details.statuses.items():
        if not name.endswith(SAFETY_SUFFIXES):
            continue
        last = None
        for t, level, message in zip(series.t, series.level, series.message):
            if level != last:
                rows.append([f"{t:.3f}", name, str(level), message])
            last = level
    return rows


def _value(value) -> str:
    text = str(value)
    return text if len(text) <= 120 else text[:117] + "..."


def render_html(run: RecordedRun, report: dict, *, details=None, published_steps=None,
                published_complex=None, versions: dict | None = None) -> str:
    """The page, as one string."""
    limits = details.limits() if details is not None else None
    experiment = run.experiment.get("experiment") or next(
        (v["experiment"] for v in (details.parameters.values() if details else [])
         if isinstance(v.get("experiment"), str)), None)
    after = report["tracking"]["after_transient"]["t_start_s"] if report["kind"] == "tracking" \
        else None
    figures = _signal_figures(run, limits, after) + (_status_figures(details) if details else [])
    title = f"{report['source']}: {report['kind']} run"
    parts = [f"<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">"
             f"<title>{html.escape(title)}</title><style>{STYLE}</style></head><body>",
             f"<h1>{html.escape(title)}</h1><p>{report['samples']} samples, "
             f"{report['duration_s']:.3f} s{html.escape(incomplete_note(report))}; "
             f"experiment: {html.escape(str(experiment or '-'))}</p>",
             *metric_tables(report, published_steps, published_complex, experiment),
             f"<p class=\"note\">{html.escape(window_note(report))}</p><h2>Figures</h2>"]
    parts += [f"<figure><img alt=\"{html.escape(caption)}\" src=\"data:image/png;base64,{png}\">"
              f"<figcaption>{html.escape(caption)}</figcaption></figure>"
              for caption, png in figures]
    if details is not None and _events(details):
        parts.append(_table("safety state changes", ["t s", "status", "level", "message"],
                            _events(details)))
    parts.append("<h2>Parameters and versions</h2>")
    for node, values in (details.parameters.items() if details else []):
        parts.append(_table(f"parameters of {node}", ["name", "value"],
                            [[k, _value(v)] for k, v in sorted(values.items())], "params"))
    recorded = dict(details.recorded) if details else {}
    started = recorded.get("pea_stage.started_unix_ns")
    if started and started.isdigit():
        recorded["pea_stage.started_unix_ns"] = f"{started} (" + datetime.fromtimestamp(
            int(started) / 1e9, tz=timezone.utc).isoformat(timespec="seconds") + ")"
    rows = [[f"recorded {k}", v] for k, v in recorded.items()]
    rows += [[f"report made with {k}", v] for k, v in (versions or {}).items()]
    parts.append(_table("versions", ["what", "version"], rows))
    parts.append("</body></html>")
    return "\n".join(parts)


__all__ = ["metric_tables", "render_html"]
