"""The run report of a lockstep run: its timing section shows what a lockstep run has
(samples per wall second, the longest gap between samples on the wall clock), not the
deadline counters its diagnostics carry (a run on simulated time has no deadline to
miss); the published figures appear beside the published experiment on the published
model only; no row repeats the whole-run figure under another window's name."""

from __future__ import annotations

import json

import numpy as np

from pea_stage.recording.writer import TYPESTORE, BagWriter

T = TYPESTORE.types
PERIOD_NS = 100_000  # 10 kHz simulated
WALL_NS = 50_000  # the lockstep loop: a sample every 50 µs of wall time
GAP_AT, GAP_NS = 3000, 40_000_000  # and one 40 ms pause (the machine busy)
START_NS = 1_000_000_000


def _state(k: int, position=(), velocity=(), effort=()) -> bytes:
    t = START_NS + k * PERIOD_NS
    message = T["sensor_msgs/msg/JointState"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
            sec=t // 10**9, nanosec=t % 10**9), frame_id=""),
        name=["stage_x"], position=np.array(position, float), velocity=np.array(velocity, float),
        effort=np.array(effort, float))
    return TYPESTORE.serialize_cdr(message, "sensor_msgs/msg/JointState")


def _timing(wall: int) -> bytes:
    values = {"achieved_rate_hz": "0", "overruns_total": "282030", "stalls_total": "10126"}
    status = T["diagnostic_msgs/msg/DiagnosticStatus"](
        level=0, name="/controller: loop timing", message="lockstep", hardware_id="stage_x",
        values=[T["diagnostic_msgs/msg/KeyValue"](key=k, value=v) for k, v in values.items()])
    message = T["diagnostic_msgs/msg/DiagnosticArray"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
            sec=wall // 10**9, nanosec=wall % 10**9), frame_id=""), status=[status])
    return TYPESTORE.serialize_cdr(message, "diagnostic_msgs/msg/DiagnosticArray")


def write_lockstep_bag(path, *, stage="realistic", n=20_000, experiment="complex"):
    """2 s at 10 kHz simulated: x follows a sine of 19 µm with a decaying offset."""
    t = np.arange(n) * PERIOD_NS / 1e9
    xd = 19e-6 * np.sin(2 * np.pi * t)
    x = xd + 2e-6 * np.exp(-t / 0.05) + 3e-9 * np.sin(2 * np.pi * 700 * t)
    recorded = {"/plant": {"timing": "lockstep", "stage": stage, "backend": "sim"},
                "/controller": {"law": "ntsmc", "rate_hz": 10000.0, "timing": "lockstep"},
                "/trajectory": {"experiment": experiment, f"{experiment}.duration": 2.0}}
    custom = {"pea_stage.version": "0.1.0", "pea_stage.commit": "abc1234",
              "pea_stage.started_unix_ns": str(1_700_000_000 * 10**9)}
    custom |= {f"parameters:{node}": json.dumps({k: json.dumps(v) for k, v in values.items()})
               for node, values in recorded.items()}
    with BagWriter(path, custom_data=custom) as writer:
        topics = {name: writer.add_connection(f"/{name}", "sensor_msgs/msg/JointState")
                  for name in ("measured_state", "command", "controller_state")}
        diagnostics = writer.add_connection("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
        wall = START_NS
        for k in range(n):
            wall += WALL_NS + (GAP_NS if k == GAP_AT else 0)
            writer.write(topics["measured_state"], wall, _state(k, [x[k]], [0.0]))
            writer.write(topics["command"], wall + 1000, _state(k, effort=[1.0]))
            writer.write(topics["controller_state"], wall + 1000,
                         _state(k, [xd[k]], [0.0], [0.0]))
            if k % 5000 == 0:
                writer.write(diagnostics, wall, _timing(wall))
    return path


def _page(tmp_path, **options) -> tuple[str, dict]:
    from pea_stage.tools.metrics import main

    bag = write_lockstep_bag(tmp_path / "bag", **options)
    out = tmp_path / "report.html"
    json_out = tmp_path / "report.json"
    assert main([str(bag), "--html", str(out), "--format", "json", "--output", str(json_out)]) == 0
    return out.read_text(), json.loads(json_out.read_text())


def test_a_lockstep_runs_timing_is_its_pace_not_deadline_counters(tmp_path):
    page, report = _page(tmp_path)
    assert report["run"]["timing"] == "lockstep"
    assert "lockstep (simulated time" in page
    assert "samples per wall second" in page and "longest gap between samples (wall)" in page
    for counter in ("overruns_total", "stalls_total", "achieved_rate_hz", "282030", "282,030"):
        assert counter not in page, counter
    # 20 000 samples over 20 000 × 50 µs + 40 ms of wall time; the gap after sample 3000
    wall_s = (20_000 - 1) * WALL_NS / 1e9 + GAP_NS / 1e9
    assert f"<td>{20_000 / wall_s:.4g}</td>" in page
    assert "<td>40.05 ms, after" in page
    assert "lateness histogram" not in page  # no per-sample lateness in a lockstep run


def test_no_row_repeats_a_number_under_a_name_that_does_not_fit(tmp_path):
    page, report = _page(tmp_path)
    assert "last 5 s" not in page  # a 2 s run: that window would be the whole run's
    windows = report["windows"]
    assert windows["steady"]["t_start_s"] == 0.5 and windows["whole"]["t_start_s"] == 0.0
    steady, whole = windows["steady"]["rmse_nm"], windows["whole"]["rmse_nm"]
    assert whole > 10 * steady  # the transient is in the whole run only
    assert f"{steady:.4g}" in page and f"{whole:.4g}" in page
    # the realistic stage is not the published model: no published column, no thesis
    assert "beside the published" not in page and "<th>published</th>" not in page
    assert report["windows"]["steady"]["rmse_over_noise"] == \
        report["windows"]["steady"]["rmse_nm"] / 1.0  # the realistic sensor's 1 nm RMS


def test_published_figures_beside_the_published_experiment_on_the_published_model(tmp_path):
    page, report = _page(tmp_path, stage="nominal")
    assert report["run"]["published_experiment"] is True
    assert "beside the published figures" in page and "0.2208" in page
    assert report["windows"]["steady"]["rmse_over_noise"] is None  # an ideal sensor
    other, _ = _page(tmp_path / "sine", stage="nominal", experiment="sine")
    # not a published experiment
    assert "beside the published" not in other and "<th>published</th>" not in other
