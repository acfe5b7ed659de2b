"""Recording runs of the ROS graph, replaying them, and metrics from the bags.

The recorded 10 µm step of the session's quick reproduction (conftest.py): its bag,
replayed, cut short, read by metrics. Runs of their own: test_recorded_runs.py.
"""

import json
import re
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest

from nodes_support import (PERIOD, ROOT, load_samples, node_env, quiet_env, relative,
                           start_node)
from pea_stage.analysis.report import step_rows
from pea_stage.analysis.run import RecordedRun
from pea_stage.core.gains import THESIS
from pea_stage.core.ntsmc import SampledNtsmc
from pea_stage.core.reference import StepReference
from pea_stage.core.simulate import simulate_sampled
from pea_stage.recording.reader import open_bag
from pea_stage.recording.runs import commands, load_run
from pea_stage.recording.writer import TYPESTORE

STEP_S = 6.0  # the step of reproduce.sh --quick


@pytest.fixture(scope="module")
def step_bag(quick_step_10, quick_reproduction):
    """The quick reproduction's recorded 10 µm step (conftest.py), with the stderr of the
    reproduction (each run's progress lines start with the run's name)."""
    (quick_step_10 / "run_experiment.stderr").write_text(quick_reproduction[1].stderr)
    return quick_step_10


def test_recorded_step_reproduces_the_offline_metrics_from_the_bag_alone(step_bag):
    run = load_run(step_bag / "bag")
    n = int(round(STEP_S / PERIOD)) + 1
    assert run.t.size == n  # every sample recorded: messages recorded = samples run
    offline = simulate_sampled(SampledNtsmc(THESIS, period=PERIOD),
                               StepReference(10.0, duration=STEP_S), period=PERIOD)
    mine = step_rows(run)[0]
    theirs = step_rows(RecordedRun.from_simulation(offline))[0]
    for key in ("rise_s", "settling_s", "final_error_um"):
        assert relative(mine[key], theirs[key]) < 1e-6, key
    np.testing.assert_allclose(run.x, offline.x, rtol=0, atol=1e-6)
    # s is a difference quotient over one period: it magnifies the m<->µm rounding
    np.testing.assert_allclose(run.s, offline.s, rtol=1e-6, atol=1e-4)


def test_the_bag_records_what_ran(step_bag):
    bag = open_bag(step_bag / "bag")
    assert bag.complete
    assert bag.custom_data["pea_stage.version"]
    controller = json.loads(bag.custom_data["parameters:/controller"])
    assert json.loads(controller["ntsmc.alpha1"]) == pytest.approx(7 / 6)
    trajectory = json.loads(bag.custom_data["parameters:/trajectory"])
    assert json.loads(trajectory["experiment"]) == "step"
    assert "parameters:/plant" in bag.custom_data
    samples = load_samples(step_bag / "samples.csv")
    # one command per sample; a lockstep command sent again for a re-sent state (a
    # stalled plant) repeats an earlier stamp, which the readers drop
    stamps, _ = commands(bag)
    assert stamps.size == samples["t"].size
    assert samples["t"].size <= bag.message_count("/command") <= samples["t"].size + 10


def test_the_recorded_bag_opens_with_rosbags_anyreader(step_bag):
    from rosbags.highlevel import AnyReader

    with AnyReader([step_bag / "bag"], default_typestore=TYPESTORE) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        command = [c for c in reader.connections if c.topic == "/command"]
        first = next(reader.messages(connections=command))
        message = reader.deserialize(first[2], first[0].msgtype)
    assert counts["/command"] == open_bag(step_bag / "bag").message_count("/command")
    assert counts["/command"] >= int(round(STEP_S / PERIOD)) + 1  # (+ any re-sent)
    assert {"/measured_state", "/controller_state", "/reference", "/experiment_done"} <= set(counts)
    assert message.header.stamp.sec == 1 and len(message.effort) == 1


def test_metrics_cli_prints_the_step_table_and_writes_plots(step_bag, tmp_path):
    completed = subprocess.run(
        [sys.executable, "-m", "pea_stage.tools.metrics", str(step_bag / "bag"), "--format",
         "json", "--plots", str(tmp_path / "plots")], capture_output=True, text=True, timeout=120,
        cwd=ROOT, env=node_env())
    assert completed.returncode == 0, completed.stderr
    document = json.loads(completed.stdout)
    assert document["kind"] == "step" and document["steps"][0]["step_um"] == 10.0
    assert document["timing"]["target_rate_hz"] == "10000"
    for name in ("tracking", "error", "control", "sliding", "phase"):
        assert (tmp_path / "plots" / f"{name}.png").stat().st_size > 10_000


def test_run_experiment_shows_the_progress_of_the_run_on_a_pipe(step_bag):
    """stderr not a terminal: plain lines from the trajectory's progress, the last at the end."""
    stderr = (step_bag / "run_experiment.stderr").read_text()
    assert "\r" not in stderr
    lines = [line for line in stderr.splitlines() if line.startswith(f"{step_bag.name}: ")]
    n = int(round(STEP_S / PERIOD)) + 1
    assert re.fullmatch(
        rf"{step_bag.name}: {n / 1000:.1f}k/{n / 1000:.1f}k samples \(100 %\), t = {STEP_S:g}/"
        rf"{STEP_S:g} s, done, [\d.]+[kMG]? samples/s, elapsed \d\d:\d\d, ETA 00:00", lines[-1]), lines


def test_a_recorded_bag_cut_in_half_is_said_incomplete(step_bag, tmp_path):
    whole = step_bag / "bag"
    completed = subprocess.run(
        [sys.executable, "-m", "pea_stage.tools.metrics", str(whole), "--format", "json",
         "--strict"], capture_output=True, text=True, timeout=120, cwd=ROOT, env=quiet_env())
    assert completed.returncode == 0 and completed.stderr == "", completed.stderr
    document = json.loads(completed.stdout)
    assert document["complete"] is True
    assert document["completeness"]["expected_end_from"] == "the recorded experiment_done"
    assert document["completeness"]["end_s"] == pytest.approx(STEP_S)
    cut = tmp_path / "cut"
    cut.mkdir()
    shutil.copy(whole / "metadata.yaml", cut)
    mcap = next(whole.glob("*.mcap"))
    (cut / mcap.name).write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    run = load_run(cut)
    completed = subprocess.run(
        [sys.executable, "-m", "pea_stage.tools.metrics", str(cut), "--format", "json"],
        capture_output=True, text=True, timeout=120, cwd=ROOT, env=quiet_env())
    assert completed.returncode == 0, completed.stderr
    # the expected end: the trajectory's step.duration, or, if the recorder could not read
    # the parameters (a loaded machine), the reference it recorded (ahead of the loop)
    assert re.fullmatch(
        rf"metrics: bag {re.escape(str(cut))} is incomplete: recovered "
        rf"{open_bag(cut).message_total} messages, the run ends at t = {run.t[-1]:.6g} s of "
        rf"({STEP_S:g} s \(expected end: the experiment's duration in the recorded trajectory "
        rf"parameters, step\.duration = {STEP_S:g} s\)|[\d.]+ s \(expected end: the last "
        r"recorded reference point, a lower bound\)); the file has no footer \(the recorder did "
        rf"not close it\); metadata\.yaml counts {open_bag(whole).message_total} messages; the "
        r"run stops before its expected end\n", completed.stderr), completed.stderr
    document = json.loads(completed.stdout)
    assert document["complete"] is False and 0 < document["completeness"]["end_s"] < STEP_S
    strict = subprocess.run(
        [sys.executable, "-m", "pea_stage.tools.metrics", str(cut), "--strict"],
        capture_output=True, text=True, timeout=120, cwd=ROOT, env=quiet_env())
    assert strict.returncode == 2 and strict.stdout == "" and "is incomplete" in strict.stderr


def test_quick_reproduction_prints_the_tables_from_the_recordings(quick_reproduction):
    """What CI runs of the reproduction command: the 10 µm step, 1.5 s of the complex."""
    reproduce, completed = quick_reproduction  # the session's run (conftest.py)
    assert completed.returncode == 0, completed.stdout[-3000:] + completed.stderr[-3000:]
    out = completed.stdout
    assert "Step experiment from the recorded runs" in out and "Complex signal" in out
    rows = {parts[1]: parts for parts in map(str.split, out.splitlines())
            if parts and parts[0].endswith("/bag") and "/step_" in parts[0]}
    assert set(rows) == {"10"}
    assert abs(float(rows["10"][2]) - 2.5) < 0.05  # the published rise time
    assert (reproduce / "plots" / "tracking.png").is_file()
    assert "plots:" in out


def test_replay_with_original_timing_rate_remap_and_clock(step_bag, tmp_path):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from trajectory_msgs.msg import JointTrajectory

    from nodes_support import Listener

    bag = open_bag(step_bag / "bag")
    span_s = (bag.log_times("/reference")[-1] - bag.log_times("/reference")[0]) / 1e9
    listener = Listener("replay_listener")
    latched = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    chunks = listener.collect(JointTrajectory, "/replayed_reference", latched)
    clock = listener.collect(Clock, "/clock")
    try:
        log = tmp_path / "replay.log"
        started = time.monotonic()
        replay = start_node("replay", "-p", f"bag:={step_bag / 'bag'}", "-p", "topics:=[/reference]",
                            "-p", "remap:=[/reference=/replayed_reference]", "-p", "rate:=4.0",
                            "-p", "publish_clock:=true", "-p", "wait_for_subscribers:=1", log=log)
        assert replay.wait(120) == 0, log.read_text()
        elapsed = time.monotonic() - started
        assert listener.wait(lambda: len(chunks) == bag.message_count("/reference"), timeout=10)
    finally:
        listener.close()
    assert elapsed > span_s / 4  # paced by the recorded times, four times faster
    stamps = [(m.header.stamp.sec, m.header.stamp.nanosec) for m in bag.messages("/reference")]
    assert [(c.header.stamp.sec, c.header.stamp.nanosec) for c in chunks] == stamps
    assert len(clock) > 10
    recorded_ns = bag.log_times("/reference")
    clock_ns = [c.clock.sec * 1_000_000_000 + c.clock.nanosec for c in clock]
    assert recorded_ns[0] <= clock_ns[-1] <= recorded_ns[-1] + 1_000_000_000
