"""The bag writer and reader (ROS-free): layout, refusal to overwrite, recovery."""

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


def write_run(path, n=2000, *, topics=("measured_state", "command", "controller_state"), **options):
    """A synthetic 10 kHz step run: x follows a first-order lag to 10 µm."""
    t = np.arange(n) * PERIOD_NS / 1e9
    x = 10e-6 * (1 - np.exp(-t / 0.02))
    with BagWriter(path, custom_data={"pea_stage.description": "synthetic"}, **options) as writer:
        connections = {name: writer.add_connection(f"/{name}", "sensor_msgs/msg/JointState")
                       for name in topics}
        for k in range(n):
            if "measured_state" in connections:
                writer.write(connections["measured_state"], k, joint_state(k, [x[k]], [0.0]))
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
