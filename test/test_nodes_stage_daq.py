"""`stage --ros-args -p backend:=nidaqmx` on the fake DAQmx device with a stage inside
(test/fake_daq.py: a fake, no NI driver or hardware), the trajectory node beside it
streaming the published complex signal, the recorder on: the signal is tracked within
10 % of the RMSE of the same stage simulated offline, every sample is in the bag, and
after the experiment (exit_after_experiment) the device is left at the safe voltage.
A backend without a compiled read/write is refused, naming the plant node."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from nodes_support import ROOT, node_env, script_module, start_node, stop, wait_for_line
from pea_stage.analysis.benchmark import PEAK_TO_PEAK_UM, PERIODIC_WINDOW_S
from pea_stage.backends.fastloop import REF_TRACK
from pea_stage.core.batch.loop import simulate_batch
from pea_stage.core.laws import build_law
from pea_stage.core.reference import published_complex
from pea_stage.params import defaults
from pea_stage.recording.reader import open_bag
from pea_stage.recording.samples import fast_samples

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fake_daq import FakeDaq, FakeStage, build_library  # noqa: E402

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

RATE = 10_000.0
PERIOD = 1.0 / RATE
DURATION = 3.0
U_MAX = 10.0  # V: the DAQ's AO range (±10 V) bounds the shipped file's 20 V


def rmse_pct(y: np.ndarray, xd: np.ndarray) -> float:
    """The measured position's error from 0.5 s on, % of the complex signal's p-p."""
    t = np.arange(y.size) * PERIOD
    window = t >= PERIODIC_WINDOW_S - 1e-12
    return float(100.0 * np.sqrt(np.mean((y[window] - xd[window]) ** 2)) / PEAK_TO_PEAK_UM)


def test_the_stage_node_tracks_on_the_fake_daq_within_10_percent_of_offline(tmp_path):
    fake_stage = FakeStage.from_preset("realistic", second_mode=False, delay_samples=1,
                                       noise_rms_nm=2.0, bits=16)
    fake = FakeDaq(tmp_path / "daq.state", build_library())
    fake.set_stage(fake_stage)
    fake.period_s = PERIOD  # the device's sample clock paces the loop at 10 kHz,
    fake.lockstep = True  # a clock this shared machine misses is counted, not simulated
    params = script_module("bench_fastloop").stage_parameters(1.0, RATE, 0)
    params |= {"backend": "nidaqmx", "reference_source": "topic",
               "exit_after_experiment": True, "rt.lock_memory": False,
               "start_subscribers": 1, "u_max": U_MAX,
               "nidaqmx.ai_channel": "Dev1/ai0", "nidaqmx.ao_channel": "Dev1/ao0",
               "nidaqmx.piezo_limits_v": [-40.0, 200.0],
               "nidaqmx.sensor_um_per_v": fake_stage.sensor_um_per_v}
    for name in ("stage", "initial_position_um", "initial_velocity_um_s", "spin_us"):
        params.pop(name)
    (tmp_path / "stage.yaml").write_text(yaml.safe_dump({"stage": {"ros__parameters": params}}))
    env = node_env() | fake.env()
    recorder = start_node("recorder", "-p", f"output:={tmp_path / 'bag'}", "-p",
                          "topics:=[samples,/diagnostics]", "-p", "stop_on_done:=false",
                          log=tmp_path / "recorder.log")
    stage = subprocess.Popen([sys.executable, "-m", "pea_stage.nodes.stage", "--ros-args",
                              "--params-file", str(tmp_path / "stage.yaml")], cwd=ROOT, env=env,
                             stdout=open(tmp_path / "stage.log", "w"),  # noqa: SIM115
                             stderr=subprocess.STDOUT)
    trajectory = None
    try:
        assert wait_for_line(tmp_path / "stage.log", "connected:", 90), \
            (tmp_path / "stage.log").read_text()
        trajectory = start_node("trajectory", "-p", "timing:=realtime", "-p",
                                "experiment:=complex", "-p", f"complex.duration:={DURATION}",
                                "-p", "start_delay:=0.5", log=tmp_path / "trajectory.log")
        assert stage.wait(90) == 0, (tmp_path / "stage.log").read_text()
    finally:
        if trajectory is not None:
            stop(trajectory)
        stop(stage)
        stop(recorder)
    log = (tmp_path / "stage.log").read_text()
    assert "NI-DAQmx Dev1/ao0" in log, log
    published = int(log.split(" samples published")[0].rsplit("done: ", 1)[1])
    samples = fast_samples(open_bag(tmp_path / "bag"))
    np.testing.assert_array_equal(samples["k"], np.arange(published))  # every sample
    assert not np.any(samples["fault"][samples["ref"] == REF_TRACK])
    tracked = np.flatnonzero(samples["ref"] == REF_TRACK)
    first = tracked[0]
    n = int(round(DURATION * RATE)) + 1
    assert tracked.size >= n - 2  # the whole trajectory (its first point may fall late)
    y = samples["y_m"][first:first + n] * 1e6
    xd = samples["xd_m"][first:first + n] * 1e6
    online = rmse_pct(y, xd)
    config = defaults("stage") | params
    offline = simulate_batch([build_law(config)], published_complex(DURATION),
                             [fake_stage.offline(PERIOD)], period=PERIOD)
    reference = offline.y[0][:n], offline.xd[0][:n]
    expected = rmse_pct(*reference)
    print(f"complex RMSE on the fake DAQ: {online:.5f} % of p-p, offline {expected:.5f} %")
    assert abs(online - expected) <= 0.1 * expected, (online, expected)
    assert fake.ao == config["safe_voltage"]  # ramped there, then the chain closed


def test_a_backend_without_a_compiled_loop_is_refused_naming_the_plant_node(tmp_path):
    run = subprocess.run([sys.executable, "-m", "pea_stage.nodes.stage", "--ros-args", "-p",
                          "backend:=pi_gcs", "-p", "rt.sched_fifo_priority:=0"], cwd=ROOT,
                         env=node_env(), capture_output=True, text=True, timeout=60)
    assert run.returncode == 2, run.stderr
    assert "no compiled read/write" in run.stderr and "plant" in run.stderr, run.stderr
    run = subprocess.run([sys.executable, "-m", "pea_stage.nodes.stage", "--ros-args", "-p",
                          "backend:=no_such_backend"], cwd=ROOT, env=node_env(),
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 2 and "sim or nidaqmx" in run.stderr, run.stderr
