"""One self-contained HTML page of one recorded run, or of several side by side.

First what ran (law, stage or backend and device, rate, timing, experiment, duration,
start, version and commit: the run's context, any object with the attributes of
:class:`pea_stage.tools.run_context.RunContext`), the headline steady-state RMSE, then
the metrics with their windows stated (one column per run, and beside every run after
the first its ratio to the first), the published figures only for the published
experiments on the published model, the loop's timing as the run kept it (real time:
lateness; lockstep: its pace on the wall clock, there is no deadline to miss), the
figures (pea_stage.analysis.html_figures) and the parameters that differ from the
shipped ones. The spectra's data are embedded as JSON (``<script id="report-data">``).
No file is read here and nothing outside the page is referenced.
"""

from __future__ import annotations

import html
import json
from dataclasses import dataclass

import numpy as np

from .html_figures import (error_figure, lateness_figures, passes_figure, phase_figure,
                           safety_figure, spectrum_figure, tracking_figure, voltage_figure)
from .run import RecordedRun
from .tables import CONTROL_ROWS, STEP_COLUMNS, _fmt, incomplete_note

STYLE = """body{font-family:system-ui,sans-serif;margin:1.5em auto;max-width:1000px;color:#222}
table{border-collapse:collapse;margin:.6em 0 1.4em}th,td{border:1px solid #bbb;
padding:.25em .6em;text-align:right}th{background:#eee}td:first-child,th:first-child{
text-align:left}figure{margin:1em 0}img{max-width:100%;border:1px solid #ddd}
figcaption{font-size:.9em;color:#555}.note{font-size:.9em;color:#555}
.headline{font-size:1.25em;margin:.4em 0 1em}.params td{font-family:monospace;font-size:.85em}
table.what td{text-align:left}"""
SAFETY_SUFFIXES = ("safety", "fast loop", "measurement")
LATE_THRESHOLD_US = 10.0  # the stage node's default late_threshold_us

WINDOW_ROWS = [("rmse_nm", "RMSE nm"), ("rmse_pct", "RMSE % of p-p"),
               ("rmse_over_noise", "RMSE × sensor noise"), ("mae_nm", "MAE nm"),
               ("max_error_nm", "max |e| nm"), ("max_error_pct", "max |e| % of p-p")]


@dataclass
class ReportRun:
    """One run of the page: its samples, its metrics (pea_stage.analysis.report), what
    the bag says beside them (pea_stage.recording.details.RunDetails) and its context."""

    run: RecordedRun
    report: dict
    details: object | None = None
    context: object | None = None
    label: str = ""

    def __post_init__(self) -> None:
        if not self.label:
            self.label = getattr(self.context, "label", "") or self.report.get("source", "run")


def _cell(text) -> str:
    return f"<td>{html.escape(str(text))}</td>"


def _table(title: str, columns: list[str], rows: list[list], css: str = "", ident: str = "") -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
    body = "".join("<tr>" + "".join(c if str(c).startswith("<td") else _cell(c) for c in row)
                   + "</tr>" for row in rows)
    attributes = (f' class="{css}"' if css else "") + (f' id="{ident}"' if ident else "")
    return (f"<h3>{html.escape(title)}</h3><table{attributes}><thead><tr>{head}</tr></thead>"
            f"<tbody>{body}</tbody></table>")


def _lookup(report: dict, key: str):
    value = report
    for part in key.split("."):
        if isinstance(value, list):
            value = value[int(part)] if part.isdigit() and int(part) < len(value) else None
        elif isinstance(value, dict):
            value = value.get(part)
        else:
            return None
        if value is None:
            return None
    return value


def metric_rows(report: dict) -> list[tuple[str, str]]:
    """(JSON key in the report, label) of every metric the page tabulates."""
    rows = []
    if report["kind"] == "tracking" and "windows" in report:
        w = report["windows"]
        steady = f"steady state (t ≥ {w['steady']['t_start_s']:.4g} s)"
        whole = f"whole run (t ≥ {w['whole']['t_start_s']:.4g} s, transient included)"
        for section, name in (("steady", steady), ("whole", whole)):
            rows += [(f"windows.{section}.{key}", f"{name}: {label}") for key, label in WINDOW_ROWS
                     if key != "rmse_over_noise" or w[section][key] is not None]
    for i, step in enumerate(report.get("steps", [])):
        rows += [(f"steps.{i}.{key}", f"step {step['step_um']:g} µm at {step['t_step_s']:g} s: "
                  f"{label}") for key, label, _ in STEP_COLUMNS[1:]]
    cutoff = report["control"]["chatter_cutoff_Hz"]
    rows += [(f"control.{key}", f"control signal: {label}" + (
        f" (above {cutoff:g} Hz)" if "cutoff" in key else "")) for key, label in CONTROL_ROWS]
    return rows


def _number_cell(key: str, value) -> str:
    if value is None or isinstance(value, bool) or not isinstance(value, (int, float)):
        return _cell("-")
    return (f'<td data-key="{html.escape(key)}" data-value="{float(value)!r}">'
            f"{html.escape(_fmt(float(value), '{:.4g}'))}</td>")


def compare_table(items: list[ReportRun]) -> str:
    """Every metric, one column per run, and for the runs after the first their ratio
    to the first."""
    keys, seen = [], set()
    for item in items:
        for key, label in metric_rows(item.report):
            if key not in seen:
                seen.add(key)
                keys.append((key, label))
    columns = ["metric"]
    for i, item in enumerate(items):
        columns += [item.label] + ([f"{item.label} / first"] if i else [])
    rows = []
    for key, label in keys:
        first = _lookup(items[0].report, key)
        row = [label]
        for i, item in enumerate(items):
            value = _lookup(item.report, key)
            row.append(_number_cell(key, value))
            if i:
                ratio = value / first if isinstance(value, (int, float)) and \
                    isinstance(first, (int, float)) and first else None
                row.append("-" if ratio is None else f"× {ratio:.3g}")
        rows.append(row)
    title = "metrics" if len(items) == 1 else \
        f"metrics of {len(items)} runs (ratios to the first, {items[0].label})"
    return _table(title, columns, rows, ident="metrics")


def headline(item: ReportRun) -> str:
    w = item.report.get("windows")
    if not w:
        return ""
    s = w["steady"]
    noise = f", {s['rmse_over_noise']:.3g} × the sensor's {w['noise_rms_nm']:g} nm RMS noise" \
        if s["rmse_over_noise"] is not None else ""
    return (f"<p class=\"headline\"><b>steady-state RMSE {s['rmse_pct']:.4g} % of p-p</b> "
            f"({s['rmse_nm']:.4g} nm{noise}) over t ≥ {s['t_start_s']:.4g} s, "
            f"{html.escape(w['steady_from'])}; the {html.escape(w['position'])} position's "
            f"error, % of {html.escape(w['peak_to_peak_from'])}. Whole run (t ≥ 0, the initial "
            f"transient included): RMSE {w['whole']['rmse_pct']:.4g} %.</p>")


def published_tables(item: ReportRun, published_steps, published_complex) -> list[str]:
    """Only beside the published experiments on the published model."""
    context, report = item.context, item.report
    if context is None or not getattr(context, "published_experiment", False):
        return []
    note = "the thesis's figures: its law (ntsmc) on the published model"
    if report["kind"] == "step" and published_steps:
        rows = []
        for step in report["steps"]:
            ref = published_steps.get(round(step["step_um"], 9))
            rows.append([f"{step['step_um']:g}"] + [
                x for key, field in (("rise_s", "rise_time"), ("settling_s", "settling_time"),
                                     ("overshoot_pct", "overshoot_pct"))
                for x in (_fmt(step[key], "{:.4g}"), _fmt(getattr(ref, field, None), "{:.4g}"))])
        return [_table(f"step response beside the published one ({note})",
                       ["step µm", "rise s", "published", "settling s", "published",
                        "overshoot %", "published"], rows)]
    if report["kind"] == "tracking" and published_complex and \
            getattr(context, "experiment", None) == "complex":
        tracking = report["tracking"]
        rows = [[label, _fmt(tracking[section][key], "{:.4g}"), _fmt(published_complex.get(key),
                                                                    "{:.4g}")]
                for section, key, label in (
                    ("whole", "rmse_um", "RMSE µm, whole run"),
                    ("whole", "mae_um", "MAE µm, whole run"),
                    ("after_transient", "max_error_um", "max |e| µm after the transient"))]
        return [_table(f"complex signal beside the published figures ({note})",
                       ["metric", "this run", "published"], rows)]
    return []


def _lockstep_rows(item: ReportRun) -> list[list[str]]:
    arrivals = getattr(item.details, "arrivals_ns", None)
    if arrivals is None or arrivals.size < 2:
        return [["pace", "no per-sample messages with receive times"]]
    span = float(arrivals[-1] - arrivals[0]) / 1e9
    gaps = np.diff(arrivals) / 1e9
    worst = int(np.argmax(gaps))
    per_second = f"{item.report['samples'] / span:.4g}" if span > 0 else "-"
    return [["samples per wall second", per_second],
            ["simulated seconds per wall second", f"{item.report['duration_s'] / span:.4g}"
             if span > 0 else "-"],
            ["wall time of the run", f"{span:.4g} s"],
            ["longest gap between samples (wall)", f"{gaps[worst] * 1e3:.4g} ms, after "
             f"{(arrivals[worst] - arrivals[0]) / 1e9:.4g} s"],
            ["receive times of", item.details.arrival_topic]]


def _realtime_rows(item: ReportRun, threshold_us: float) -> list[list[str]]:
    t, lateness = item.details.lateness
    woke = t + lateness * 1e-6
    rate = (woke.size - 1) / (woke[-1] - woke[0]) if woke.size > 1 and woke[-1] > woke[0] else None
    return [["achieved rate", "-" if rate is None else f"{rate:.6g} Hz"],
            ["lateness p50 / p99 / max", " / ".join(f"{np.percentile(lateness, q):.3g}"
                                                    for q in (50, 99, 100)) + " µs"],
            [f"late samples (> {threshold_us:g} µs)",
             f"{int(np.count_nonzero(lateness > threshold_us))} of {lateness.size}"]]


def timing_section(item: ReportRun, threshold_us: float) -> str:
    """What the run's clock was: real time (lateness against the deadlines) or lockstep
    (simulated time; its pace on the wall clock, no deadlines)."""
    timing = getattr(item.context, "timing", "unknown")
    title = f"loop timing of {item.label}"
    if timing == "lockstep":
        return _table(f"{title}: lockstep (simulated time: each sample waits for the last; "
                      "there is no deadline to miss)", ["what", "value"], _lockstep_rows(item))
    if item.details is not None and item.details.lateness is not None:
        return _table(f"{title}: real time, every sample against its deadline", ["what", "value"],
                      _realtime_rows(item, threshold_us))
    if item.report.get("timing"):
        return _table(f"{title}: {timing} (the last loop-timing diagnostics)", ["key", "value"],
                      [[k, v] for k, v in sorted(item.report["timing"].items())])
    return ""


def _events(details) -> list[list[str]]:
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
    text = json.dumps(value) if isinstance(value, (list, dict)) else str(value)
    return text if len(text) <= 120 else text[:117] + "..."


def _what_ran(items: list[ReportRun]) -> str:
    rows_of = [item.context.header_rows(item.report["duration_s"], item.report["samples"])
               if item.context is not None else [("source", item.report["source"])]
               for item in items]
    names = [name for name, _ in rows_of[0]]
    rows = [[name] + [dict(r).get(name, "-") for r in rows_of] for name in names]
    rows.append(["bag"] + [item.report["source"] + incomplete_note(item.report)
                           for item in items])
    return _table("what ran", ["", *(item.label for item in items)], rows, css="what")


def _figures(items: list[ReportRun], threshold_us: float) -> tuple[list[tuple[str, str]], list]:
    figures = [tracking_figure(items), error_figure(items)]
    spectra = []
    if all(item.run.t.size >= 16 for item in items):
        caption, image, spectra = spectrum_figure(items)
        figures.append((caption, image))
    figures.append(voltage_figure(items))
    figures += passes_figure(items)
    figures += lateness_figures(items, threshold_us)
    if len(items) == 1:
        figures += phase_figure(items[0])
        if items[0].details is not None:
            figures += safety_figure(items[0].details, SAFETY_SUFFIXES)
    return figures, spectra


def render_html(items: list[ReportRun], *, published_steps=None, published_complex=None,
                versions: dict | None = None, threshold_us: float = LATE_THRESHOLD_US) -> str:
    """The page of ``items`` (one run, or several side by side), as one string."""
    first = items[0]
    title = first.label + (f": {getattr(first.context, 'experiment', None) or first.report['kind']}"
                           f" run" if len(items) == 1 else f" and {len(items) - 1} more, compared")
    figures, spectra = _figures(items, threshold_us)
    parts = [f"<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">"
             f"<title>{html.escape(title)}</title><style>{STYLE}</style></head><body>",
             f"<h1>{html.escape(title)}</h1>", _what_ran(items)]
    parts += [headline(item) for item in items[:1]] + [compare_table(items)]
    for item in items:
        parts += published_tables(item, published_steps, published_complex)
    parts += [timing_section(item, threshold_us) for item in items]
    parts.append("<h2>Figures</h2>")
    parts += [f"<figure><img alt=\"{html.escape(caption)}\" src=\"data:image/png;base64,{image}\">"
              f"<figcaption>{html.escape(caption)}</figcaption></figure>"
              for caption, image in figures]
    if len(items) == 1 and first.details is not None and _events(first.details):
        parts.append(_table("safety state changes", ["t s", "status", "level", "message"],
                            _events(first.details)))
    parts.append("<h2>Parameters and versions</h2>")
    for item in items:
        rows = [[node, name, _value(value), _value(ship)]
                for node, name, value, ship in getattr(item.context, "differing", [])]
        parts.append(_table(f"parameters of {item.label} that differ from the shipped ones",
                            ["node", "name", "recorded", "shipped"],
                            rows or [["-", "none", "-", "-"]], "params"))
        for node, values in (item.details.parameters.items() if item.details else []):
            parts.append(f"<details><summary>every recorded parameter of {html.escape(node)} "
                         f"({html.escape(item.label)})</summary>" + _table(
                             f"parameters of {node}", ["name", "value"],
                             [[k, _value(v)] for k, v in sorted(values.items())], "params")
                         + "</details>")
    rows = [[f"report made with {k}", v] for k, v in (versions or {}).items()]
    parts.append(_table("versions", ["what", "version"], rows))
    data = {"runs": [{"label": item.label, "source": item.report["source"]} for item in items],
            "spectra": spectra}
    parts.append('<script type="application/json" id="report-data">'
                 + json.dumps(data).replace("</", "<\\/") + "</script>")
    parts.append("</body></html>")
    return "\n".join(parts)


__all__ = ["ReportRun", "compare_table", "metric_rows", "render_html"]
