"""Learning in the stage node (issue 33, point 4): a learned file made by the learn tool
(3 passes offline), the stage node on the simulated realistic stage with
``learning.file``, the trajectory node streaming the file's scan (a 100 Hz triangle,
10 … 48 µm) for 30 passes, then another scan (a sawtooth); the recorder on.

The streamed scan learns pass by pass from the file's pass on: its last passes' RMS error
is a fraction of its first's, the pass column of the samples in the bag numbers every
learned sample, ``metrics`` tabulates the same passes from the bag, the /diagnostics
learning status counts them; the other scan is not learned (the log says why, its samples
have no pass); at the end the file holds the new pass and the passes' errors. A node
given the file for another stage exits 2 naming the stage."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from nodes_support import ROOT, script_module, start_node, stop, wait_for_line
from pea_stage.core.learning import store
from pea_stage.recording.reader import open_bag
from pea_stage.recording.samples import fast_samples
from pea_stage.tools import learn

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

RATE = 10_000.0
LOW, HIGH, HZ = 10.0, 48.0, 100.0
PASSES = 30
N = int(RATE / HZ)


def stage_params(path) -> dict:
    params = script_module("bench_fastloop").stage_parameters(1.0, RATE, 0)
    return params | {"reference_source": "topic", "exit_after_experiment": False,
                     "rt.lock_memory": False, "start_subscribers": 1,
                     "initial_position_um": LOW, "initial_velocity_um_s": 0.0,
                     "reference_timeout_s": 5.0, "learning.file": str(path),
                     "robust.gain_adaptation_s": 0.0}  # off while learning (docs/learning.md)


def run_trajectory(log, *params, timeout=60.0):
    node = start_node("trajectory", "-p", "timing:=realtime", "-p", "start_delay:=0.3",
                      "-p", "preview:=1.0", *params, log=log)
    try:
        assert wait_for_line(log, "experiment done at", timeout), log.read_text()
    finally:
        assert stop(node, timeout=30) == 0, log.read_text()


def triangle():
    return ("-p", "experiment:=triangle", "-p", f"triangle.low_um:={LOW}", "-p",
            f"triangle.high_um:={HIGH}", "-p", f"triangle.frequency_hz:={HZ}", "-p",
            f"triangle.duration:={PASSES / HZ}")


def test_the_stage_node_learns_a_streamed_scan_pass_by_pass(tmp_path):
    path = tmp_path / "scan.npz"
    assert learn.main(["--triangle", str(LOW), str(HIGH), str(HZ), "--passes", "3",
                       "--file", str(path)]) == 0
    before = store.read(path)
    (tmp_path / "stage.yaml").write_text(yaml.safe_dump(
        {"stage": {"ros__parameters": stage_params(path)}}))
    recorder = start_node("recorder", "-p", f"output:={tmp_path / 'bag'}", "-p",
                          "topics:=[samples,/diagnostics]", "-p", "stop_on_done:=false",
                          log=tmp_path / "recorder.log")
    stage_log = tmp_path / "stage.log"
    stage = start_node("stage", "--params-file", str(tmp_path / "stage.yaml"), log=stage_log)
    try:
        assert wait_for_line(stage_log, "connected:", 90), stage_log.read_text()
        run_trajectory(tmp_path / "a.log", *triangle())
        assert wait_for_line(stage_log, "passes learned", 10), stage_log.read_text()
        run_trajectory(tmp_path / "b.log", "-p", "experiment:=sawtooth", "-p",
                       f"sawtooth.low_um:={LOW}", "-p", f"sawtooth.high_um:={HIGH}", "-p",
                       f"sawtooth.frequency_hz:={HZ}", "-p", f"sawtooth.duration:={5 / HZ}")
        assert wait_for_line(stage_log, "not learned", 10), stage_log.read_text()
        time.sleep(1.5)  # a diagnostics period after it
    finally:
        assert stop(stage, timeout=30) == 0, stage_log.read_text()
        assert stop(recorder, timeout=30) == 0, (tmp_path / "recorder.log").read_text()
    log = stage_log.read_text()
    assert "learning: trajectory 1: learning from sample" in log, log
    assert "input-gain adaptation on" not in log, log

    bag = open_bag(tmp_path / "bag")
    records = fast_samples(bag)
    statuses = [s for msg in bag.messages("/diagnostics") for s in msg.status
                if s.name.endswith(": learning")]
    passes = records["pass"]
    learned = passes >= 0
    counts = np.bincount(passes[learned].astype(int))
    assert counts.size >= PASSES - 2 and np.all(counts[:-1] == N), counts  # every pass whole
    k = records["k"][learned]
    assert np.all(np.diff(k) == 1), "the learned samples are one run of the first scan"
    xd = records["xd_m"][learned] * 1e6
    e = records["x_m"][learned] * 1e6 - xd
    rmse = np.array([np.sqrt(np.mean(e[passes[learned] == p] ** 2))
                     for p in range(counts.size - 1)]) / np.ptp(xd) * 100.0
    # measured (scripts/scan_learning.sh from a fresh file, as here): the first pass
    # 5.7 %, from pass 10 on 0.19 %; from reloaded files 0.12-0.19 % (docs/learning.md).
    # Before the growth freeze resumed, one CI run froze at its best pass and stayed at
    # 0.49 % from pass 13 on; the bound catches that
    print("pass RMSE %", np.round(rmse, 4))
    assert rmse.min() < 0.3, rmse
    assert np.median(rmse[9:]) < 0.45, rmse
    # the second scan (a sawtooth, 90 % rise) followed without learning
    second = (records["ref"] == 0) & (records["k"] > k[-1] + N)
    assert second.sum() > 4 * N and np.all(passes[second] == -1)

    out = subprocess.run([sys.executable, "-m", "pea_stage.tools.metrics", str(tmp_path / "bag"),
                          "--format", "json"], capture_output=True, text=True, cwd=ROOT,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    rows = json.loads(out.stdout)["learning_passes"]
    assert [r["pass"] for r in rows] == list(range(1, counts.size + 1))
    assert min(r["rmse_linear_pct"] for r in rows) < 0.2, rows  # measured 0.06-0.09
    np.testing.assert_allclose([r["rmse_pct"] for r in rows[:-1]], rmse, rtol=1e-6)
    said = [{kv.key: kv.value for kv in status.values} for status in statuses]
    done = [values for values in said if values["learning.state"] == "done"]
    assert done and int(done[0]["learning.passes"]) >= PASSES - 2, said
    assert float(done[0]["learning.best_rmse_pct"]) < 0.3, done[0]
    assert said[-1]["learning.state"] == "differs", said[-1]

    learned_pass, _, meta = store.read(path)
    assert len(meta["rmse_per_pass"]) > len(before[2]["rmse_per_pass"])
    assert not np.array_equal(learned_pass, before[0])


def test_a_learned_file_for_another_stage_stops_the_node(tmp_path):
    path = tmp_path / "scan.npz"
    reference = np.zeros((3, N))
    store.save(path, np.zeros(N), reference=reference, rate_hz=RATE,
               stage_config=learn.load_stage("realistic_delay_3"), channel="reference",
               law="robust_ntsmc", design={}, rmse_per_pass=[], status={})
    log = tmp_path / "stage.log"
    node = start_node("stage", "-p", "stage:=realistic", "-p", f"learning.file:={path}",
                      "-p", "rt.sched_fifo_priority:=0", "-p", "rt.lock_memory:=false",
                      log=log)
    assert node.wait(60) == 2, log.read_text()
    text = log.read_text()
    assert "learned file" in text and "sensor.delay_samples" in text, text
