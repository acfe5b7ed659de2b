#!/usr/bin/env python3
"""Writes docs/foxglove/pea_stage_layout.json with foxglove-sdk's layout types.

    .venv/bin/python docs/foxglove/make_layout.py

Plots of tracking and error, voltage and its limits, the sliding variable and the
loop's timing; a gauge and an indicator of the safety state; the diagnostics panels;
the parameters. The panels read /measured_state, /controller_state and
/diagnostics, which a live server and a recorded bag both have (docs/ros_interface.md,
*Live view*); the error, limits and timing series read /live/*, live only.
"""

from __future__ import annotations

import json
from pathlib import Path

import foxglove.layouts as fl

OUT = Path(__file__).with_name("pea_stage_layout.json")


def plot(title: str, y_label: str, *series: tuple[str, str, str]) -> fl.PlotPanel:
    return fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=path, label=label, enabled=True, line_style=style,
                             timestamp_method="receiveTime") for path, label, style in series],
        y_axis_label=y_label, show_legend=True, legend_display="floating", is_synced=True,
        x_axis_val="timestamp", time_window_mode="sliding", following_view_width=5.0))


def safety_panels() -> fl.SplitContainer:
    gauge = fl.GaugePanel(title="safety level (0 ok, 1 warn, 2 error)", config=fl.GaugeConfig(
        path="/diagnostics.status[0].level", min_value=0, max_value=2, tick_interval=1,
        show_ticks=True, color_mode="colormap", color_map="red-yellow-green", reverse=True))
    indicator = fl.IndicatorPanel(title="safety state", config=fl.IndicatorConfig(
        path="/live/safety.state", style="background", rules=[
            fl.IndicatorRule(operator="=", raw_value="ok", color="#2e9e44", label="OK"),
            fl.IndicatorRule(operator="=", raw_value="warn", color="#e0a800", label="WARN"),
            fl.IndicatorRule(operator="=", raw_value="error", color="#d32f2f",
                             label="SAFE VOLTAGE")],
        fallback_color="#808080", fallback_label="no safety state"))
    return fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=gauge), fl.SplitItem(content=indicator),
        fl.SplitItem(proportion=2, content=fl.DiagnosticsSummaryPanel(
            title="diagnostics", config=fl.DiagnosticsSummaryConfig(
                topic_to_render="/diagnostics", sort_by_level=True, seconds_until_stale=5))),
        fl.SplitItem(proportion=2, content=fl.ParametersPanel(title="parameters (read-only)"))])


def layout() -> fl.Layout:
    plots = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=plot("tracking", "m",
                                  ("/measured_state.position[0]", "y (measured)", "solid"),
                                  ("/controller_state.position[0]", "xd (reference)", "dashed"))),
        fl.SplitItem(content=plot("tracking error (live)", "m",
                                  ("/live/error.error_m", "e = y − xd", "solid"))),
        fl.SplitItem(content=plot("voltage and its limits", "V",
                                  ("/measured_state.effort[0]", "u", "solid"),
                                  ("/live/safety.u_min_v", "u_min", "dotted"),
                                  ("/live/safety.u_max_v", "u_max", "dotted"))),
        fl.SplitItem(content=plot("sliding variable", "law's unit",
                                  ("/controller_state.effort[0]", "s", "solid"))),
        fl.SplitItem(content=plot("loop timing (live)", "µs / Hz",
                                  ("/live/timing.lateness_us_p99", "lateness p99 µs", "solid"),
                                  ("/live/timing.lateness_us_max", "lateness max µs", "dotted"),
                                  ("/live/timing.achieved_rate_hz", "rate Hz", "dashed")))])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=plots),
        fl.SplitItem(proportion=1, content=safety_panels())]))


def main() -> None:
    OUT.write_text(json.dumps(json.loads(layout().to_json()), indent=1) + "\n")
    print(OUT)


if __name__ == "__main__":
    main()
