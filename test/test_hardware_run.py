"""The hardware path recorded: plant (backend pi_gcs) ↔ GCS emulator with the controller
(config/controller/pid_ff_1khz.yaml) and a step, in real time, started by
scripts/run_experiment.sh with the recorder, as scripts/bench_hardware.py runs it (a
short run here). The bag opens, holds the position-only measurements, the commands
and the plant's latency figures; every voltage the emulator received was within its
limits and the slew limit. No wall-clock speed is asserted."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from nodes_support import ROOT, script_module
from pea_stage.recording.reader import open_bag

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

RATE_HZ = 500.0


def bench():
    return script_module("bench_hardware")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("hardware")
    # 1.5 s is enough however late the plant connects to the emulator on a loaded
    # machine: the trajectory starts the step only after the plant's first measurement
    figures = bench().run_once(RATE_HZ, 1.5, out, rt=False)
    assert figures["returncode"] == 0, figures["stderr"]
    return out, figures


def test_the_recorded_run_opens_and_holds_the_loop_and_the_plants_figures(run):
    out, figures = run
    bag = open_bag(out / "bag")
    assert {"/measured_state", "/command", "/controller_state", "/diagnostics"} <= \
        set(bag.topics)
    states = bag.columns("/measured_state")
    assert states["position"].shape[0] > 100
    assert "velocity" not in states or np.size(states["velocity"]) == 0  # position only
    x = states["position"][:, 0] * 1e6
    assert abs(np.median(x[-50:]) - 10.0) < 1.0  # the 10 µm step reached
    latency = figures["latency_us"]
    assert set(latency) == {"measurement_to_write_us", "command_age_us"}
    assert all(0 < p50 <= p99 <= top for p50, p99, top in latency.values())
    assert figures["plant_rate_hz"] > 0 and figures["plant_jitter_us"][1] >= 0
    assert figures["voltages_received"] > 100
    assert figures["voltage_violations"] == []
    text = (out / "plant.log").read_text()
    assert "backend pi_gcs:" in text and "stopping at" in text


def test_metrics_prints_the_step_table_of_the_recorded_run(run):
    out, _ = run
    result = subprocess.run([sys.executable, "-m", "pea_stage.tools.metrics",
                             str(out / "bag")], cwd=ROOT, capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stderr
    assert "step µm" in result.stdout and "settling s" in result.stdout
    print(result.stdout)


def test_a_bag_without_measurements_is_said_plainly_not_a_stop_iteration(tmp_path):
    from pea_stage.recording.errors import BagError
    from pea_stage.recording.writer import BagWriter

    with BagWriter(tmp_path / "bag") as writer:  # the topic is there, no message came
        writer.add_connection("/measured_state", "sensor_msgs/msg/JointState")
    with pytest.raises(BagError, match="measured_state has no messages"):
        bench()._stamps_s(tmp_path / "bag")


def test_a_real_time_run_starts_only_once_the_recorder_has_the_loop(tmp_path):
    from nodes_support import run_experiment

    # the recorder told to leave measured_state out: the experiment never starts, and
    # the script says what the recorder did not get (-t 12: seconds without progress,
    # the controller's start on a loaded machine included)
    result = run_experiment(tmp_path, "realtime_1khz", "trajectory:step.duration:=0.2",
                            "recorder:topics:=[command,reference,experiment_done]",
                            bag=tmp_path / "bag", timeout=12)
    assert result.returncode == 1, result.stdout + result.stderr
    assert "the recorder received no measured_state in 12 s" in result.stderr, result.stderr
    assert not (tmp_path / "trajectory.log").exists()  # the experiment was not started
