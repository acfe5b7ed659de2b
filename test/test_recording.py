"""The bag writer and reader (ROS-free): layout, refusal to overwrite, recovery."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from pea_stage.recording.errors import BagError, BagExistsError, MissingTopicError
from pea_stage.recording.reader import open_bag
from pea_stage.recording.runs import load_run
from pea_stage.recording.writer import TYPESTORE, BagWriter

JointState = TYPESTORE.types["sensor_msgs/msg/JointState"]
Header = TYPESTORE.types["std_msgs/msg/Header"]
Time = TYPESTORE.types["builtin_interfaces/msg/Time"]
START_NS = 1_000_000_000
PERIOD_NS = 100_000


def joint_state(k, position=(), velocity=(), effort=()):
    t = START_NS + k * PERIOD_NS
    message = JointState(
        header=Header(stamp=Time(sec=t // 10**9, nanosec=t % 10**9), frame_id=""),
        name=["stage_x"], position=np.array(position, float),
        velocity=np.array(velocity, float), effort=np.array(effort, float))
    return TYPESTORE.serialize_cdr(message, "sensor_msgs/msg/JointState")


def write_run(path, n=2000, *, topics=("measured_state", "command", "controller_state"),
              duration=None, velocity=True, early_commands=0, **options):
    """A synthetic 10 kHz step run: x follows a first-order lag to 10 µm. ``duration``:
    record trajectory parameters saying the experiment lasts that long (s). ``velocity``
    False: a position-only plant (empty velocity). ``early_commands``: that many commands
    (the safe output of a real-time controller) before the first measurement."""
    t = np.arange(n) * PERIOD_NS / 1e9
    x = 10e-6 * (1 - np.exp(-t / 0.02))
    custom = {"pea_stage.description": "synthetic"}
    if duration is not None:  # as the recorder stores a node's parameters (JSON of JSON)
        custom["parameters:/trajectory"] = json.dumps(
            {"experiment": json.dumps("step"), "step.duration": json.dumps(duration)})
    with BagWriter(path, custom_data=custom, **options) as writer:
        connections = {name: writer.add_connection(f"/{name}", "sensor_msgs/msg/JointState")
                       for name in topics}
        for k in range(-early_commands, 0):
            writer.write(connections["command"], 0, joint_state(k, effort=[0.0]))
        for k in range(n):
            if "measured_state" in connections:
                writer.write(connections["measured_state"], k,
                             joint_state(k, [x[k]], [0.0] if velocity else []))
            if "command" in connections:
                writer.write(connections["command"], k, joint_state(k, effort=[1.8]))
            if "controller_state" in connections:
                writer.write(connections["controller_state"], k,
                             joint_state(k, [10e-6], [0.0], [0.0]))
    return t, x


def test_layout_is_rosbag2_with_mcap(tmp_path):
    bag = tmp_path / "run"
    write_run(bag)
    information = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    for key in ("version", "storage_identifier", "relative_file_paths", "duration",
                "starting_time", "message_count", "topics_with_message_count", "files",
                "compression_format", "compression_mode", "custom_data", "ros_distro"):
        assert key in information, key
    assert information["storage_identifier"] == "mcap"
    assert information["message_count"] == 6000
    topic = information["topics_with_message_count"][0]
    assert topic["topic_metadata"]["type"] == "sensor_msgs/msg/JointState"
    assert topic["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
    assert information["custom_data"]["pea_stage.complete"] == "true"
    assert (bag / information["relative_file_paths"][0]).is_file()


def test_rosbags_anyreader_reads_the_bag(tmp_path):
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "run"
    _, x = write_run(bag)
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts == {"/measured_state": 2000, "/command": 2000, "/controller_state": 2000}
        state = [c for c in reader.connections if c.topic == "/measured_state"]
        positions = [reader.deserialize(raw, c.msgtype).position[0]
                     for c, _, raw in reader.messages(connections=state)]
    np.testing.assert_array_equal(positions, x)


def test_writer_refuses_to_overwrite(tmp_path):
    bag = tmp_path / "run"
    write_run(bag, n=10)
    with pytest.raises(BagExistsError, match="exists: refusing to overwrite"):
        BagWriter(bag)


def test_load_run_aligns_samples_in_core_units(tmp_path):
    bag = tmp_path / "run"
    t, x = write_run(bag)
    run = load_run(bag)
    np.testing.assert_allclose(run.t, t, atol=1e-12)
    np.testing.assert_allclose(run.x, x * 1e6, rtol=1e-12)
    assert np.all(run.u == 1.8) and np.all(run.xd == 10.0)


def test_a_position_only_run_reads_nan_velocity_and_early_commands_are_dropped(tmp_path):
    bag = tmp_path / "run"
    t, x = write_run(bag, velocity=False, early_commands=3)
    run = load_run(bag)
    assert run.t.size == t.size  # the 3 commands before the first measurement are no samples
    np.testing.assert_allclose(run.x, x * 1e6, rtol=1e-12)
    assert np.all(np.isnan(run.v)) and np.all(run.u == 1.8)
    with pytest.raises(BagError, match=r"measured_state messages have no position\[0\]"):
        load_run(_without_positions(tmp_path / "broken"))


def _without_positions(path):
    with BagWriter(path) as writer:
        state = writer.add_connection("/measured_state", "sensor_msgs/msg/JointState")
        command = writer.add_connection("/command", "sensor_msgs/msg/JointState")
        for k in range(10):
            writer.write(state, k, joint_state(k, [], []))
            writer.write(command, k, joint_state(k, effort=[1.0]))
    return path


def test_a_file_cut_short_is_recovered_up_to_the_last_flush(tmp_path):
    bag = tmp_path / "run"
    write_run(bag, n=20000, chunk_size=4096)  # many small chunks, each complete on disk
    mcap = next(bag.glob("*.mcap"))
    data = mcap.read_bytes()
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / mcap.name).write_bytes(data[: int(len(data) * 0.6)])  # no summary, half a record
    recovered = open_bag(cut)
    assert not recovered.complete
    count = recovered.message_count("/command")
    assert 10000 < count < 20000
    run = load_run(cut)
    assert run.t.size >= count - 1


def test_bad_inputs_give_one_clear_error(tmp_path):
    with pytest.raises(BagError, match="no such file or directory"):
        open_bag(tmp_path / "missing")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(BagError, match="is not a bag: no metadata.yaml and no .mcap file"):
        open_bag(empty)
    corrupt = tmp_path / "corrupt"
    corrupt.mkdir()
    (corrupt / "corrupt_0.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(BagError, match="is not an MCAP file"):
        open_bag(corrupt)
    no_command = tmp_path / "no_command"
    write_run(no_command, n=10, topics=("measured_state",))
    with pytest.raises(MissingTopicError, match="required topic 'command' is missing"):
        load_run(no_command)


@pytest.mark.parametrize("damage", ["truncate_header", "garbage_chunk", "not_a_bag", "missing_topic"])
def test_metrics_cli_reports_bad_bags_without_traceback(tmp_path, damage):
    bag = tmp_path / "run"
    write_run(bag, n=500, topics=("measured_state",) if damage == "missing_topic" else
              ("measured_state", "command", "controller_state"))
    mcap = next(bag.glob("*.mcap"))
    if damage == "truncate_header":
        mcap.write_bytes(mcap.read_bytes()[:5])
    elif damage == "garbage_chunk":
        data = bytearray(mcap.read_bytes())
        data[200:260] = b"\xff" * 60
        mcap.write_bytes(bytes(data))
    elif damage == "not_a_bag":
        shutil.rmtree(bag)
        bag.mkdir()
        (bag / "notes.txt").write_text("hello")
    completed = subprocess.run([sys.executable, "-m", "pea_stage.tools.metrics", str(bag)],
                               capture_output=True, text=True, timeout=60)
    assert completed.returncode == 2, completed.stdout
    assert "Traceback" not in completed.stderr
    assert completed.stderr.startswith("metrics: ") and completed.stderr.count("\n") == 1


QUIET = dict(os.environ, PEA_STAGE_PROGRESS="off")  # stderr: only what these tests check


def metrics_cli(*args):
    return subprocess.run([sys.executable, "-m", "pea_stage.tools.metrics", *map(str, args)],
                          capture_output=True, text=True, timeout=120, env=QUIET)


def cut_in_half(bag, cut):
    """A copy of ``bag`` whose .mcap stops in the middle (metadata.yaml kept whole)."""
    cut.mkdir()
    shutil.copy(bag / "metadata.yaml", cut / "metadata.yaml")
    mcap = next(bag.glob("*.mcap"))
    (cut / mcap.name).write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    return cut


def test_a_complete_bag_says_complete_true_and_nothing_on_stderr(tmp_path):
    bag = tmp_path / "run"
    write_run(bag, n=2001, duration=0.2)
    run = load_run(bag)
    assert run.completeness.complete and run.completeness.expected_end_s == pytest.approx(0.2)
    completed = metrics_cli(bag, "--format", "json", "--strict")
    assert completed.returncode == 0, completed.stderr
    assert completed.stderr == ""
    document = json.loads(completed.stdout)
    assert document["complete"] is True
    assert document["completeness"]["messages"] == 3 * 2001 and document["completeness"]["footer"]


def test_a_bag_cut_in_half_is_read_and_said_incomplete(tmp_path):
    bag = tmp_path / "run"
    write_run(bag, n=20001, duration=2.0, chunk_size=4096)
    cut = cut_in_half(bag, tmp_path / "cut")
    run = load_run(cut)
    recovered = open_bag(cut).message_total
    assert 20000 < recovered < 40000  # about half of the 60003 messages
    completed = metrics_cli(cut, "--format", "json")
    assert completed.returncode == 0, completed.stderr
    lines = completed.stderr.splitlines()
    assert len(lines) == 1, completed.stderr
    assert lines[0].startswith(
        f"metrics: bag {cut} is incomplete: recovered {recovered} messages, the run ends at "
        f"t = {run.t[-1]:.6g} s of 2 s (expected end: the experiment's duration in the "
        "recorded trajectory parameters, step.duration = 2 s)")
    assert "no footer" in lines[0] and "metadata.yaml counts 60003 messages" in lines[0]
    document = json.loads(completed.stdout)
    assert document["complete"] is False
    figures = document["completeness"]
    assert figures["messages"] == recovered and figures["metadata_messages"] == 60003
    assert figures["end_s"] == pytest.approx(run.t[-1]) and figures["expected_end_s"] == 2.0
    assert not figures["footer"]
    assert document["samples"] == run.t.size  # the figures of what was recovered
    text = metrics_cli(cut)
    assert text.returncode == 0 and "INCOMPLETE bag: the run ends at" in text.stdout
    strict = metrics_cli(cut, "--strict")
    assert strict.returncode == 2 and strict.stdout == ""
    assert strict.stderr == completed.stderr


def test_a_closed_bag_of_a_run_that_stops_early_is_incomplete(tmp_path):
    bag = tmp_path / "run"
    write_run(bag, n=2001, duration=12.0)  # the experiment says 12 s, the bag holds 0.2 s
    completed = metrics_cli(bag, "--format", "json")
    assert completed.returncode == 0, completed.stderr
    assert "is incomplete: recovered 6003 messages, the run ends at t = 0.2 s of 12 s" in \
        completed.stderr
    assert "the run stops before its expected end" in completed.stderr
    assert "no footer" not in completed.stderr
    document = json.loads(completed.stdout)
    assert document["complete"] is False and document["completeness"]["footer"] is True


def test_published_tables_says_which_bags_are_incomplete(tmp_path):
    whole = tmp_path / "whole"
    write_run(whole, n=20001, duration=2.0, chunk_size=4096)
    cut = cut_in_half(whole, tmp_path / "cut")
    command = [sys.executable, "-m", "pea_stage.tools.published_tables", str(whole), str(cut)]
    completed = subprocess.run(command + ["--format", "json"], capture_output=True, text=True,
                               timeout=120, env=QUIET)
    assert completed.returncode == 0, completed.stderr
    assert [line.split(" is incomplete")[0] for line in completed.stderr.splitlines()] == \
        [f"published_tables: bag {cut}"]
    assert [r["complete"] for r in json.loads(completed.stdout)] == [True, False]
    strict = subprocess.run(command + ["--strict"], capture_output=True, text=True, timeout=120,
                            env=QUIET)
    assert strict.returncode == 2 and strict.stdout == ""
    assert strict.stderr.startswith(f"published_tables: bag {cut} is incomplete: recovered ")


def test_the_expected_end_comes_from_the_recorded_experiment():
    from pea_stage.recording.runs import experiment_duration

    assert experiment_duration({"experiment": "complex", "complex.duration": 15.5}) == \
        (15.5, "complex.duration = 15.5 s")
    assert experiment_duration({"experiment": "step_series", "step_series.levels_um": [1, 2, 5],
                                "step_series.dwell": 2}) == \
        (6.0, "3 step_series levels × dwell 2 s")
    assert experiment_duration({}) is None  # no description: the end is unknown
    assert experiment_duration({"experiment": "sine"}) is None


def test_a_writer_abandoned_after_a_failed_write_keeps_what_it_flushed(tmp_path):
    """The recorder's path on ENOSPC: abandon() closes without writing more, never
    raises, and the bag reads up to its last flush."""
    writer = BagWriter(tmp_path / "run", chunk_size=4096).open()
    connection = writer.add_connection("/measured_state", "sensor_msgs/msg/JointState")
    for k in range(3000):
        writer.write(connection, START_NS + k * PERIOD_NS, joint_state(k, [1e-6 * k]))
    writer.flush()
    for k in range(3000, 3100):  # written after the last flush: may be lost
        writer.write(connection, START_NS + k * PERIOD_NS, joint_state(k, [1e-6 * k]))
    writer._file.close()  # the file system is gone: every further write fails
    writer.abandon()
    writer.abandon()  # idempotent, never raises
    bag = open_bag(tmp_path / "run")
    assert not bag.complete
    assert 3000 <= bag.message_count("/measured_state") <= 3100
