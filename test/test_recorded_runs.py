"""Lockstep runs recorded beside the session's quick reproduction: a recorder killed
with SIGKILL mid-run, and a run driven by the reference replayed from the quick
reproduction's complex bag.

Runs through scripts/run_experiment.sh and the nodes from the source tree; shortened
runs keep the suite quick.
"""

import json
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from nodes_support import (COMPLEX_INITIAL, PERIOD, ROOT, load_samples, node_env,
                           quiet_env, run_experiment, start_node, stop, wait_for_line)
from pea_stage.analysis.report import report
from pea_stage.core.reference import published_complex
from pea_stage.recording.reader import open_bag
from pea_stage.recording.runs import load_run

COMPLEX_S = 1.5  # scripts/reproduce.sh --quick: its complex run


def _recorded_so_far(bag) -> int:
    """The message count of the metadata.yaml the recorder rewrites at every flush."""
    import yaml

    try:
        return yaml.safe_load((bag / "metadata.yaml").read_text())[
            "rosbag2_bagfile_information"]["message_count"]
    except (OSError, TypeError, KeyError, yaml.YAMLError):
        return 0


@pytest.mark.wall_clock
def test_a_recorder_killed_with_sigkill_loses_at_most_the_last_second(tmp_path):
    bag = tmp_path / "killed"
    log = {name: tmp_path / f"{name}.log" for name in ("recorder", "plant", "controller", "trajectory")}
    params = ("--params-file", str(ROOT / "config" / "thesis.yaml"))
    recorder = start_node("recorder", *params, "-p", f"output:={bag}", log=log["recorder"])
    assert wait_for_line(log["recorder"], "recording to")
    # as scripts/run_experiment.sh -r does: the loop at a lower CPU priority
    plant = start_node("plant", *params, "-p", "start_subscribers:=2", log=log["plant"], nice=10)
    controller = start_node("controller", *params, "-p", f"sample_log:={tmp_path / 'samples.csv'}",
                            "-p", "start_subscribers:=2", log=log["controller"], nice=10)
    trajectory = start_node("trajectory", *params, "-p", "step.duration:=60.0",
                            log=log["trajectory"], nice=10)
    try:
        assert wait_for_line(log["trajectory"], "connected:", timeout=60)
        # mid-run: wait until the bag's running metadata counts a few thousand messages
        deadline = time.monotonic() + 120
        while _recorded_so_far(bag) < 6000 and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(1.5)
        killed_at_ns = time.time_ns()
        recorder.send_signal(signal.SIGKILL)
        recorder.wait(5)
        time.sleep(0.5)
    finally:
        for process in (trajectory, controller, plant, recorder):
            stop(process)
    samples = load_samples(tmp_path / "samples.csv")  # every sample the controller computed
    older = samples["stamp_ns"][samples["wall_ns"] <= killed_at_ns - 1_000_000_000]
    assert older.size > 500  # the run was well under way
    recovered = open_bag(bag)
    assert not recovered.complete  # no summary: the writer never closed
    run = load_run(bag)
    # a contiguous prefix from the first sample, holding every sample older than 1 s
    assert run.t.size >= older.size
    np.testing.assert_allclose(np.diff(run.t), PERIOD, rtol=1e-6)
    assert run.t.size < samples["t"].size  # the kill really cut the recording short
    completed = subprocess.run([sys.executable, "-m", "pea_stage.tools.metrics", str(bag)],
                               capture_output=True, text=True, timeout=60, cwd=ROOT, env=quiet_env())
    assert completed.returncode == 0, completed.stderr
    # the figures of the part recorded, and one line saying so (the expected end: the
    # trajectory's parameters if the recorder had read them before the kill, else the
    # reference it had, which runs ahead of the loop)
    assert completed.stderr.count("\n") == 1
    assert re.match(rf"metrics: bag {re.escape(str(bag))} is incomplete: recovered \d+ messages, "
                    r"the run ends at t = [\d.]+ s of [\d.]+ s \(expected end: (the experiment's "
                    r"duration|the last recorded reference point)", completed.stderr)
    assert "the file has no footer" in completed.stderr


def test_replayed_reference_drives_a_run_with_other_gains(quick_complex, tmp_path):
    # the quick reproduction's complex run (thesis gains) replayed into finite_time's
    first, second = quick_complex, tmp_path / "b"
    result = run_experiment(second, "finite_time", *COMPLEX_INITIAL, bag=second / "bag",
                            reference_bag=first / "bag")
    assert result.returncode == 0, result.stdout + result.stderr
    a, b = load_run(first / "bag"), load_run(second / "bag")
    assert a.t.size == b.t.size == int(round(COMPLEX_S / PERIOD)) + 1
    np.testing.assert_array_equal(a.xd, b.xd)  # the same recorded reference
    reference = published_complex()
    assert a.xd[1234] == pytest.approx(reference.sample(a.t[1234]).position, abs=1e-9)
    assert report(b)["tracking"]["whole"]["rmse_um"] > 5 * report(a)["tracking"]["whole"]["rmse_um"]
    completed = subprocess.run(
        [sys.executable, "-m", "pea_stage.tools.metrics", str(first / "bag"), str(second / "bag"),
         "--format", "json"], capture_output=True, text=True, timeout=60, cwd=ROOT, env=node_env())
    assert completed.returncode == 0, completed.stderr
    difference = json.loads(completed.stdout)["difference_b_minus_a"]
    assert difference["RMSE µm"] > 0
