"""The per-sample JointState as CDR bytes (nodes.common): what rclpy serializes and
deserializes, for the shapes the nodes send and others."""

from __future__ import annotations

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from pea_stage.nodes.common import JointStateBytes, decode_joint_state
from pea_stage.recording.writer import TYPESTORE


def _state(name, position, velocity, effort, frame_id="", sec=0, nanosec=0):
    msg = JointState(name=name, position=position, velocity=velocity, effort=effort)
    msg.header.frame_id = frame_id
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    return msg


SHAPES = [
    _state(["stage_x"], [1.5e-5], [2.0e-4], [3.25], sec=12, nanosec=345),
    _state([""], [-1.0], [], [0.5], frame_id="frame"),  # position only
    _state(["a", "bcd", "efghi"], [1.0, 2.0], [4.0], [], frame_id="xy"),
    _state([], [], [], []),
    _state(["j"], [float(i) for i in range(7)], [1.0] * 5, [2.0] * 4),
]


@pytest.mark.parametrize("msg", SHAPES)
def test_decode_gives_what_rclpy_deserializes(msg):
    t = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
    assert decode_joint_state(serialize_message(msg)) == (
        t, tuple(msg.position), tuple(msg.velocity), tuple(msg.effort))


def test_decode_refuses_what_it_cannot_read():
    data = serialize_message(SHAPES[0])
    assert decode_joint_state(b"\x00\x00" + data[2:]) is None  # big-endian CDR
    assert decode_joint_state(data[:30]) is None  # truncated


class _Publisher:
    def publish(self, data):
        self.data = data


@pytest.mark.parametrize("msg", SHAPES[:3])
def test_bytes_publish_what_the_message_would(msg):
    publisher = _Publisher()
    out = JointStateBytes(publisher, msg)
    out.set(out.position_at, 7.5)
    out.set(out.velocity_at, -1.25)
    out.set(out.effort_at, 9.0)
    out.publish(3_000_000_123)
    expected = deserialize_message(serialize_message(msg), JointState)
    expected.header.stamp.sec, expected.header.stamp.nanosec = 3, 123
    for field, value in (("position", 7.5), ("velocity", -1.25), ("effort", 9.0)):
        values = getattr(expected, field)
        if len(values):
            values[0] = value
    # rclpy's serialize_message may add unused bytes of its buffer; what is published
    # has the message's own size (rosbags, for one, refuses any other)
    assert publisher.data == serialize_message(expected)[:len(publisher.data)]
    decoded = TYPESTORE.deserialize_cdr(publisher.data, "sensor_msgs/msg/JointState")
    assert (decoded.header.stamp.sec, decoded.header.stamp.nanosec) == (3, 123)
    assert list(decoded.name) == list(msg.name)
    for field in ("position", "velocity", "effort"):
        assert list(getattr(decoded, field)) == list(getattr(expected, field))
