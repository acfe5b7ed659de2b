"""Tables: the plain-text / Markdown :class:`Table` every tool prints, and the metric
reports (from :func:`pea_stage.analysis.report.report`) rendered as tables."""

from __future__ import annotations

import csv
import io
import json
import math


class Table:
    """A titled table of string cells, rendered as aligned text or Markdown."""

    def __init__(self, title: str, columns: list[str]) -> None:
        self.title = title
        self.columns = columns
        self.rows: list[list[str]] = []

    def add(self, row: list[str]) -> None:
        if len(row) != len(self.columns):
            raise ValueError(f"expected {len(self.columns)} cells, found {len(row)}")
        self.rows.append([str(cell) for cell in row])

    def text(self) -> str:
        widths = [max(len(c), *(len(r[i]) for r in self.rows)) if self.rows else len(c)
                  for i, c in enumerate(self.columns)]
        line = lambda cells: "  ".join(cell.rjust(w) for cell, w in zip(cells, widths))  # noqa: E731
        rule = "-" * len(line(self.columns))
        body = "\n".join(line(r) for r in self.rows)
        return f"{self.title}\n{rule}\n{line(self.columns)}\n{rule}\n{body}\n"

    def markdown(self) -> str:
        head = "| " + " | ".join(self.columns) + " |"
        rule = "|" + "|".join("---" for _ in self.columns) + "|"
        body = "\n".join("| " + " | ".join(r) + " |" for r in self.rows)
        return f"**{self.title}**\n\n{head}\n{rule}\n{body}\n"


STEP_COLUMNS = [("step_um", "step µm", "{:g}"), ("rise_s", "rise s", "{:.4f}"),
                ("settling_s", "settling s", "{:.4f}"), ("overshoot_pct", "overshoot %", "{:.4f}"),
                ("final_error_um", "final e µm", "{:.2e}")]
TRACKING_ROWS = [("whole", "rmse_um", "RMSE µm"), ("whole", "rmse_pct", "RMSE %"),
                 ("whole", "mae_um", "MAE µm"), ("whole", "mae_pct", "MAE %"),
                 ("after_transient", "max_error_um", "max error µm (after transient)"),
                 ("after_transient", "max_error_pct", "max error % (after transient)"),
                 ("late", "rmse_um", "RMSE µm (last 5 s)")]
CONTROL_ROWS = [("u_rms_V", "u RMS V"), ("u_peak_V", "u peak V"),
                ("u_total_variation_per_s_V", "u total variation V/s"),
                ("u_rms_above_cutoff_V", "u RMS above cutoff V"),
                ("u_energy_fraction_above_cutoff", "u energy fraction above cutoff"),
                ("effort_integral_V2s", "∫u² dt V²s")]


PASS_COLUMNS = (("trajectory", "trajectory", "{:d}"), ("pass", "pass", "{:d}"),
                ("samples", "samples", "{:d}"), ("rmse_nm", "RMSE nm", "{:.2f}"),
                ("rmse_pct", "RMSE % p-p", "{:.4f}"),
                ("rmse_linear_pct", "linear 80 % RMSE % p-p", "{:.4f}"),
                ("max_nm", "max |e| nm", "{:.1f}"))


def tracking_rows(report: dict) -> list[tuple[str, str, str]]:
    """TRACKING_ROWS without the last-5-s row when the run is no longer than 5 s (its
    window would be the whole run's, the same number under another name)."""
    tracking = report["tracking"]
    repeats = tracking["late"]["t_start_s"] <= tracking["whole"]["t_start_s"]
    return [row for row in TRACKING_ROWS if not (repeats and row[0] == "late")]


def _fmt(value, pattern="{:.6g}") -> str:
    if value is None:
        return "-"
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    return pattern.format(value)


def _metric_rows(report: dict) -> list[tuple[str, float]]:
    """(label, value) pairs for one report, steps flattened."""
    rows: list[tuple[str, float]] = []
    if report["kind"] == "step":
        for step in report["steps"]:
            for key, label, _ in STEP_COLUMNS[1:]:
                rows.append((f"{step['step_um']:g} µm @ {step['t_step_s']:g} s: {label}", step[key]))
    else:
        for section, key, label in tracking_rows(report):
            rows.append((label, report["tracking"][section][key]))
    for key, label in CONTROL_ROWS:
        rows.append((label, report["control"][key]))
    for key, value in sorted(report.get("timing", {}).items()):
        try:
            rows.append((f"timing {key}", float(value)))
        except ValueError:
            pass
    return rows


def incomplete_note(report: dict) -> str:
    """The title's mark "(INCOMPLETE bag: …)" for a bag that does not hold the whole run."""
    if report.get("complete", True):
        return ""
    c = report["completeness"]
    of = f" of {c['expected_end_s']:.4g} s" if c["expected_end_s"] is not None else ""
    return f" (INCOMPLETE bag: the run ends at {c['end_s']:.4g} s{of})"


def window_note(report: dict) -> str:
    if report["kind"] != "tracking":
        return "steps: rise 10–90 %, settling ±2 % band from the step instant, overshoot % of the step"
    w, a = report["tracking"]["whole"], report["tracking"]["after_transient"]
    return (f"window: RMSE/MAE over [{w['t_start_s']:g}, {w['t_end_s']:g}] s; max error over "
            f"[{a['t_start_s']:.4g}, {a['t_end_s']:g}] s (from the first zero crossing of e); "
            f"% of the reference peak-to-peak {w['peak_to_peak_um']:.4g} µm")


def render_one(report: dict, fmt: str) -> str:
    if fmt == "json":
        return json.dumps(report, indent=2)
    if fmt == "csv":
        buffer = io.StringIO()
        writer = csv.writer(buffer)
        writer.writerow(["metric", "value"])
        writer.writerows(_metric_rows(report))
        return buffer.getvalue()
    title = f"{report['source']}: {report['kind']} run, {report['samples']} samples, " \
            f"{report['duration_s']:.3f} s{incomplete_note(report)}"
    parts = []
    if report["kind"] == "step":
        table = Table(title, [label for _, label, _ in STEP_COLUMNS])
        for step in report["steps"]:
            table.add([_fmt(step[key], pattern) for key, _, pattern in STEP_COLUMNS])
        parts.append(table)
    else:
        table = Table(title, ["metric", "value"])
        for section, key, label in tracking_rows(report):
            table.add([label, _fmt(report["tracking"][section][key], "{:.6g}")])
        parts.append(table)
    control = Table(f"control signal (chattering above {report['control']['chatter_cutoff_Hz']:g} Hz)",
                    ["metric", "value"])
    for key, label in CONTROL_ROWS:
        control.add([label, _fmt(report["control"][key])])
    parts.append(control)
    if report.get("learning_passes"):
        passes = Table("learning: RMS error per pass", [label for _, label, _ in PASS_COLUMNS])
        for row in report["learning_passes"]:
            passes.add([_fmt(row[key], pattern) for key, _, pattern in PASS_COLUMNS])
        parts.append(passes)
    if report.get("timing"):
        timing = Table("loop timing (last diagnostics)", ["key", "value"])
        for key, value in sorted(report["timing"].items()):
            timing.add([key, str(value)])
        parts.append(timing)
    render = (lambda t: t.markdown()) if fmt == "markdown" else (lambda t: t.text())
    return "\n".join(render(p) for p in parts) + window_note(report) + "\n"


def render_pair(first: dict, second: dict, fmt: str) -> str:
    a, b = dict(_metric_rows(first)), dict(_metric_rows(second))
    labels = [label for label, _ in _metric_rows(first) if label in b]
    labels += [label for label, _ in _metric_rows(second) if label not in a]
    rows = []
    for label in labels:
        va, vb = a.get(label), b.get(label)
        diff = vb - va if va is not None and vb is not None else None
        rows.append((label, va, vb, diff))
    if fmt == "json":
        return json.dumps({"a": first, "b": second,
                           "difference_b_minus_a": {r[0]: r[3] for r in rows}}, indent=2)
    if fmt == "csv":
        buffer = io.StringIO()
        writer = csv.writer(buffer)
        writer.writerow(["metric", "a", "b", "b_minus_a"])
        writer.writerows(rows)
        return buffer.getvalue()
    table = Table(f"a = {first['source']}{incomplete_note(first)}; "
                  f"b = {second['source']}{incomplete_note(second)}", ["metric", "a", "b", "b − a"])
    for label, va, vb, diff in rows:
        table.add([label, _fmt(va), _fmt(vb), _fmt(diff, "{:+.6g}")])
    text = table.markdown() if fmt == "markdown" else table.text()
    return text + window_note(first) + "\n"
