"""The stage node as a stage that stays up: the simulated stage fed by the trajectory
node, two trajectories one after the other with a 2 s pause between, then a third
whose publisher is stopped (SIGSTOP) in the middle; the recorder on. Both trajectories
are tracked, the position is held in the pause, the output never steps beyond the
slew limit (at the boundaries neither), the stall shows as dry samples (a reference
fault: flagged, counted on /diagnostics, the last point held) and not as a jump when
the publisher resumes; every sample is in the bag; ~/stop ends the node (exit 0)."""

from __future__ import annotations

import signal
import time

import numpy as np
import pytest
import yaml

from nodes_support import Listener, script_module, start_node, stop, wait_for_line
from pea_stage.backends.fastloop import REF_DRY, REF_HOLD, REF_TRACK
from pea_stage.recording.reader import open_bag
from pea_stage.recording.samples import fast_samples

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

RATE = 10_000.0
SLEW = 1e4  # V/s: the shipped robust file's slew_rate (checked below)


def stage_params() -> dict:
    params = script_module("bench_fastloop").stage_parameters(1.0, RATE, 0)
    params |= {"reference_source": "topic", "exit_after_experiment": False,
               "rt.lock_memory": False, "start_subscribers": 1, "initial_position_um": 5.0,
               "initial_velocity_um_s": 0.0, "reference_timeout_s": 5.0}
    assert params["slew_rate"] == SLEW
    return params


def trajectory(log, *params):
    """The trajectory node in real time, 1 s of points ahead (a loaded machine can delay
    a chunk by more than the default 0.2 s)."""
    return start_node("trajectory", "-p", "timing:=realtime", "-p", "start_delay:=0.3",
                      "-p", "preview:=1.0", *params, log=log)


def run_trajectory(log, *params, timeout=60.0):
    node = trajectory(log, *params)
    try:
        assert wait_for_line(log, "experiment done at", timeout), log.read_text()
    finally:
        assert stop(node, timeout=30) == 0, log.read_text()


def test_two_trajectories_a_pause_and_a_stalled_publisher(tmp_path):
    (tmp_path / "stage.yaml").write_text(yaml.safe_dump(
        {"stage": {"ros__parameters": stage_params()}}))
    recorder = start_node("recorder", "-p", f"output:={tmp_path / 'bag'}", "-p",
                          "topics:=[samples,/diagnostics]", "-p", "stop_on_done:=false",
                          log=tmp_path / "recorder.log")
    stage = start_node("stage", "--params-file", str(tmp_path / "stage.yaml"),
                       log=tmp_path / "stage.log")
    listener = Listener()
    try:
        assert wait_for_line(tmp_path / "stage.log", "connected:", 90), \
            (tmp_path / "stage.log").read_text()
        run_trajectory(tmp_path / "a.log", "-p", "experiment:=sine", "-p",
                       "sine.amplitude_um:=5.0", "-p", "sine.offset_um:=10.0", "-p",
                       "sine.frequency_hz:=2.0", "-p", "sine.duration:=1.0")
        time.sleep(2.0)  # the pause: the position held
        run_trajectory(tmp_path / "b.log", "-p", "experiment:=triangle", "-p",
                       "triangle.low_um:=8.0", "-p", "triangle.high_um:=14.0", "-p",
                       "triangle.frequency_hz:=2.0", "-p", "triangle.duration:=1.0")
        time.sleep(0.5)
        stalled = trajectory(tmp_path / "c.log", "-p", "experiment:=sine", "-p",
                             "sine.amplitude_um:=3.0", "-p", "sine.offset_um:=11.0", "-p",
                             "sine.frequency_hz:=1.0", "-p", "sine.duration:=4.0")
        try:
            assert wait_for_line(tmp_path / "c.log", "starts at", 30)
            time.sleep(1.0)
            stalled.send_signal(signal.SIGSTOP)
            time.sleep(2.5)  # past the 1 s of points it sent ahead
            stalled.send_signal(signal.SIGCONT)
            assert wait_for_line(tmp_path / "c.log", "experiment done at", 30)
        finally:
            stalled.send_signal(signal.SIGCONT)
            assert stop(stalled, timeout=30) == 0
        time.sleep(0.3)
        from std_srvs.srv import Trigger
        reply = listener.call(Trigger, "/stage/stop", Trigger.Request(), timeout=30)
        assert reply.success
        assert stage.wait(30) == 0, (tmp_path / "stage.log").read_text()
    finally:
        listener.close()
        stop(stage)
        stop(recorder)
    log = (tmp_path / "stage.log").read_text()
    assert "trajectory 3 starts" in log and "reference dry" in log, log
    published = int(log.split(" samples published")[0].rsplit("done: ", 1)[1])
    bag = open_bag(tmp_path / "bag")
    samples = fast_samples(bag)
    diagnostics = list(bag.messages("/diagnostics"))
    k = samples["k"].astype(int)
    np.testing.assert_array_equal(k, np.arange(published))  # every sample in the bag
    ref, y, xd, u = (samples[n] for n in ("ref", "y_m", "xd_m", "u_v"))
    y, xd = y * 1e6, xd * 1e6
    assert np.max(np.abs(np.diff(u))) <= SLEW / RATE + 1e-9  # no output step, anywhere
    tracking = ref == REF_TRACK
    tracked = np.flatnonzero(tracking)
    split = np.flatnonzero(np.diff(tracked) > 5000) + 1  # trajectories: 0.5 s apart at least
    starts = tracked[np.concatenate([[0], split])]
    ends = tracked[np.concatenate([split - 1, [tracked.size - 1]])] + 1
    assert starts.size == 3, (starts, ends)
    for first, last in zip(starts[:2], ends[:2]):  # a and b, after 0.1 s of settling
        assert last - first >= 10_000  # their 1 s each
        inside = np.arange(first + 1000, last)
        error = (y - xd)[inside[tracking[inside]]]
        assert np.sqrt(np.mean(error ** 2)) < 0.03, (first, last)  # µm, of 10 and 6 µm p-p
    pause = slice(ends[0] + 2000, starts[1])  # 0.2 s after a's end … b's start
    assert np.all(ref[pause] == REF_HOLD)
    np.testing.assert_array_equal(xd[pause], xd[ends[0] - 1])  # a's last point, held
    assert np.max(np.abs(y[pause] - xd[ends[0] - 1])) < 0.05  # µm: the stage held there
    dry = ref == REF_DRY
    assert dry[starts[2]:].sum() > 5000  # ≥ 0.5 s of the 2.5 s stall flagged
    first_dry = np.flatnonzero(dry)[0]
    held = xd[first_dry:][ref[first_dry:] != REF_TRACK]
    np.testing.assert_array_equal(held, xd[first_dry - 1])  # held, and no jump on resume
    assert not np.any(tracking[first_dry:])  # the rest of the stalled trajectory ignored
    counted = [float(v.value) for m in diagnostics for s in m.status for v in s.values
               if v.key == "reference.dry_samples_total"]
    assert counted and max(counted) == dry.sum()
