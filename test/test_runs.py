"""Runs read from bags (ROS-free): the applied voltage beside the commanded one, the
plant's measurements and the commands on their own stamps, and bags recorded before
measured_state carried the applied voltage (effort)."""

import numpy as np
import pytest

from pea_stage.analysis.run import RecordedRun
from pea_stage.recording.errors import MissingTopicError
from pea_stage.recording.reader import open_bag
from pea_stage.recording.runs import commands, load_run, measured_states
from pea_stage.recording.writer import TYPESTORE, BagWriter

JointState = TYPESTORE.types["sensor_msgs/msg/JointState"]
Header = TYPESTORE.types["std_msgs/msg/Header"]
Time = TYPESTORE.types["builtin_interfaces/msg/Time"]
START_NS = 1_000_000_000
PERIOD_NS = 100_000
U_MAX = 2.0  # the plant's clamp in the synthetic runs


def joint_state(t_ns, position=(), velocity=(), effort=()):
    message = JointState(
        header=Header(stamp=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id=""),
        name=["stage_x"], position=np.array(position, float),
        velocity=np.array(velocity, float), effort=np.array(effort, float))
    return TYPESTORE.serialize_cdr(message, "sensor_msgs/msg/JointState")


def write_lockstep(path, n=50, *, effort=True, namespace=""):
    """A synthetic lockstep run as the plant and controller publish it: command k
    (a ramp 0.1·k V) stamped t_k, then the measurement of t_k+1 carrying command k as
    the plant applied it (clamped to U_MAX). ``effort`` False: measured_state as the
    plant published it before it carried the applied voltage (effort empty)."""
    u = 0.1 * np.arange(n)
    applied = np.minimum(u, U_MAX)
    with BagWriter(path) as writer:
        state = writer.add_connection(f"{namespace}/measured_state", "sensor_msgs/msg/JointState")
        command = writer.add_connection(f"{namespace}/command", "sensor_msgs/msg/JointState")
        law = writer.add_connection(f"{namespace}/controller_state", "sensor_msgs/msg/JointState")
        writer.write(state, 0, joint_state(START_NS, [0.0], [0.0], [0.0] if effort else []))
        for k in range(n):
            t = START_NS + k * PERIOD_NS
            writer.write(command, t, joint_state(t, effort=[u[k]]))
            writer.write(law, t, joint_state(t, [1e-6], [0.0], [0.0]))
            x = 1e-7 * applied[k]
            writer.write(state, t + 1, joint_state(t + PERIOD_NS, [x], [0.0],
                                                   [applied[k]] if effort else []))
            if k == n // 2:  # a lockstep re-send of the same state: dropped
                writer.write(state, t + 2, joint_state(t + PERIOD_NS, [x], [0.0],
                                                       [applied[k]] if effort else []))
    return u, applied


def test_a_run_carries_the_applied_voltage_beside_the_commanded_one(tmp_path):
    u, applied = write_lockstep(tmp_path / "bag")
    run = load_run(tmp_path / "bag")
    assert isinstance(run, RecordedRun)
    np.testing.assert_array_equal(run.u, u)
    np.testing.assert_array_equal(run.u_applied, applied)  # the clamp shows
    assert np.any(run.u_applied < run.u)
    np.testing.assert_allclose(run.x, 0.1 * np.r_[0.0, applied[:-1]], rtol=1e-12)


def test_the_measurements_and_commands_on_their_own_stamps(tmp_path):
    u, applied = write_lockstep(tmp_path / "bag", namespace="/s1")
    states = measured_states(tmp_path / "bag")
    assert states.stamp_ns.dtype == np.int64 and states.has_applied_voltage
    np.testing.assert_array_equal(states.stamp_ns,
                                  START_NS + PERIOD_NS * np.arange(u.size + 1))
    np.testing.assert_array_equal(states.u_applied, np.r_[0.0, applied])
    np.testing.assert_array_equal(states.v, 0.0)
    stamps, commanded = commands(open_bag(tmp_path / "bag"), namespace="/s1")
    np.testing.assert_array_equal(stamps, START_NS + PERIOD_NS * np.arange(u.size))
    np.testing.assert_array_equal(commanded, u)
    with pytest.raises(MissingTopicError, match="no topic /s2/measured_state"):
        measured_states(tmp_path / "bag", namespace="/s2")


def test_a_bag_recorded_before_measured_state_had_effort_reads_nan(tmp_path):
    u, applied = write_lockstep(tmp_path / "old", effort=False)
    run = load_run(tmp_path / "old")
    np.testing.assert_array_equal(run.u, u)
    assert np.all(np.isnan(run.u_applied))
    np.testing.assert_allclose(run.x, 0.1 * np.r_[0.0, applied[:-1]], rtol=1e-12)
    states = measured_states(tmp_path / "old")
    assert not states.has_applied_voltage and np.all(np.isnan(states.u_applied))
    assert states.x.size == u.size + 1


def test_the_last_sample_has_no_applied_voltage_when_no_measurement_follows(tmp_path):
    with BagWriter(tmp_path / "bag") as writer:
        state = writer.add_connection("/measured_state", "sensor_msgs/msg/JointState")
        command = writer.add_connection("/command", "sensor_msgs/msg/JointState")
        law = writer.add_connection("/controller_state", "sensor_msgs/msg/JointState")
        for k in range(3):
            t = START_NS + k * PERIOD_NS
            writer.write(state, t, joint_state(t, [0.0], [], [0.5 * k]))
            writer.write(command, t, joint_state(t, effort=[1.0]))
            writer.write(law, t, joint_state(t, [0.0], [0.0], [0.0]))
    run = load_run(tmp_path / "bag")
    np.testing.assert_array_equal(run.u_applied[:2], [0.5, 1.0])
    assert np.isnan(run.u_applied[2]) and np.all(np.isnan(run.v))


def test_a_bag_run_refuses_an_applied_series_of_another_length():
    t = np.arange(4.0)
    with pytest.raises(ValueError, match=r"u_applied: expected shape \(4,\) like t, found \(3,\)"):
        RecordedRun(t, t, t, t, t, t, u_applied=np.zeros(3))
    assert np.all(np.isnan(RecordedRun(t, t, t, t, t, t).u_applied))
