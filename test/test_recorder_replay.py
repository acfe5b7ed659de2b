"""Recording runs of the ROS graph, replaying them, and metrics from the bags.

Lockstep runs through scripts/run_experiment.sh with the recorder (-r) and with a
replayed reference (-y); shortened runs keep the suite quick.
"""

import json
import re
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from nodes_support import (COMPLEX_INITIAL, PERIOD, ROOT, load_samples, node_env, relative,
                           run_experiment, start_node, stop, wait_for_line)
from pea_stage.analysis.report import report, step_rows
from pea_stage.analysis.run import RecordedRun
from pea_stage.core.gains import THESIS
from pea_stage.core.ntsmc import SampledNtsmc
from pea_stage.core.reference import StepReference, published_complex
from pea_stage.core.simulate import simulate_sampled
from pea_stage.recording.reader import open_bag
from pea_stage.recording.runs import load_run
from pea_stage.recording.writer import TYPESTORE

STEP_S = 6.0  # the step of reproduce.sh --quick
COMPLEX_S = 1.5


def quiet_env() -> dict:
    """No progress display: stderr holds only what the tests check."""
    return dict(node_env(), PEA_STAGE_PROGRESS="off")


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
    assert bag.message_count("/command") == samples["t"].size


def test_the_recorded_bag_opens_with_rosbags_anyreader(step_bag):
    from rosbags.highlevel import AnyReader

    with AnyReader([step_bag / "bag"], default_typestore=TYPESTORE) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        commands = [c for c in reader.connections if c.topic == "/command"]
        first = next(reader.messages(connections=commands))
        message = reader.deserialize(first[2], first[0].msgtype)
    assert counts["/command"] == int(round(STEP_S / PERIOD)) + 1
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


def _recorded_so_far(bag) -> int:
    """The message count of the metadata.yaml the recorder rewrites at every flush."""
    import yaml

    try:
        return yaml.safe_load((bag / "metadata.yaml").read_text())[
            "rosbag2_bagfile_information"]["message_count"]
    except (OSError, TypeError, KeyError, yaml.YAMLError):
        return 0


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


def test_replayed_reference_drives_a_run_with_other_gains(tmp_path):
    first, second = tmp_path / "a", tmp_path / "b"
    params = (f"trajectory:complex.duration:={COMPLEX_S}", *COMPLEX_INITIAL)
    result = run_experiment(first, "thesis", *params, experiment="complex", bag=first / "bag")
    assert result.returncode == 0, result.stdout + result.stderr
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


def test_quick_reproduction_prints_the_tables_from_the_recordings(quick_reproduction):
    """What CI runs of the reproduction command: 2 and 10 µm steps, 3 s of the complex."""
    reproduce, completed = quick_reproduction  # the session's run (conftest.py)
    assert completed.returncode == 0, completed.stdout[-3000:] + completed.stderr[-3000:]
    out = completed.stdout
    assert "Step experiment from the recorded runs" in out and "Complex signal" in out
    rows = {parts[1]: parts for parts in map(str.split, out.splitlines())
            if parts and parts[0].endswith("/bag") and "/step_" in parts[0]}
    assert set(rows) == {"2", "10"}
    for amplitude, published_rise in (("2", 1.77), ("10", 2.5)):
        assert abs(float(rows[amplitude][2]) - published_rise) < 0.05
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
