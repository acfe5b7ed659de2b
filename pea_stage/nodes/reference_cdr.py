"""The ``reference`` chunks as CDR bytes, without one Python message object per point.

A chunk (trajectory_msgs/JointTrajectory) carries one JointTrajectoryPoint per control
sample. rclpy builds a Python object per point to publish one and another to receive
one: measured here ≈ 20 µs per point in the trajectory node and ≈ 10 µs in the
controller, i.e. per lockstep sample, on the controller's critical path. The chunks
the trajectory node sends have one regular shape (every point: one position, one
velocity, one acceleration, no effort); :class:`ChunkCodec` writes and reads that shape
directly in CDR (little endian, the encoding of rmw_fastrtps) with precompiled
``struct`` layouts. The bytes on the wire are the standard message: any subscriber,
the recorder and the rosbag2 tools read them as JointTrajectory. ``decode`` returns
None for a message of any other shape (a point with other array lengths, another
publisher's encoding); the caller then lets rclpy deserialize it.

The codec checks itself against rclpy's serializer when it is built (``verified``);
if the two disagree it is never used (the nodes fall back to rclpy messages).
"""

from __future__ import annotations

import math
import struct

BODY = 4  # the CDR encapsulation header; alignment counts from its end
LITTLE_ENDIAN_CDR = b"\x00\x01\x00\x00"
POINT_FIELDS = 9  # n, position, n, velocity, n, acceleration, n_effort, sec, nanosec


def _align(position: int, size: int) -> int:
    return position + (-(position - BODY) % size)


def _point_struct(phase: int) -> tuple[struct.Struct, int]:
    """The layout of one point whose first byte is at ``phase`` (body offset mod 8):
    three float64 sequences of length 1, an empty one (no padding: nothing follows
    its length), a Duration (int32 sec, uint32 nanosec); and the next point's phase."""
    fmt, position = ["<"], phase
    for size, code in ((4, "I"), (8, "d")) * 3 + ((4, "I"), (4, "i"), (4, "I")):
        pad = -position % size
        fmt.append("x" * pad + code)
        position += pad + size
    return struct.Struct("".join(fmt)), position % 8


class ChunkCodec:
    """Encode / decode reference chunks of joint ``joint`` (SI units, ns offsets)."""

    def __init__(self, joint: str) -> None:
        self.joint = joint
        name = joint.encode()
        # header (stamp, empty frame_id), joint_names = [joint], then the point count
        prefix = bytearray(LITTLE_ENDIAN_CDR + bytes(8))      # stamp, filled per chunk
        prefix += struct.pack("<I", 1) + b"\x00"              # frame_id ""
        prefix += bytes(_align(len(prefix), 4) - len(prefix))
        prefix += struct.pack("<I", 1)                        # one joint name
        prefix += struct.pack("<I", len(name) + 1) + name + b"\x00"
        prefix += bytes(_align(len(prefix), 4) - len(prefix))
        self._count_at = len(prefix)
        self._prefix = bytes(prefix) + bytes(4)               # count, filled per chunk
        self._structs = {phase: _point_struct(phase) for phase in (0, 4)}
        self.verified = self._verify()

    # -- writing ----------------------------------------------------------------
    def encode(self, stamp_ns: int, points) -> bytes:
        """``points``: (offset_ns, position m, velocity m/s, acceleration m/s²) each."""
        points = list(points)
        buffer = bytearray(self._prefix)
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        struct.pack_into("<iI", buffer, BODY, sec, nanosec)
        struct.pack_into("<I", buffer, self._count_at, len(points))
        phase = (len(buffer) - BODY) % 8
        for offset, position, velocity, acceleration in points:
            layout, next_phase = self._structs[phase]
            seconds, nanoseconds = divmod(offset, 1_000_000_000)
            buffer += layout.pack(1, position, 1, velocity, 1, acceleration, 0, seconds,
                                  nanoseconds)
            phase = next_phase
        return bytes(buffer)

    # -- reading ----------------------------------------------------------------
    def decode(self, data: bytes):
        """(stamp ns, [(offset ns, position, velocity, acceleration), ...]) of a chunk of
        the regular shape for this joint, else None (let rclpy deserialize it)."""
        if len(data) < self._count_at + 4 or data[:4] != LITTLE_ENDIAN_CDR:
            return None
        try:
            sec, nanosec = struct.unpack_from("<iI", data, BODY)
            at = BODY + 8
            (length,) = struct.unpack_from("<I", data, at)   # frame_id: any
            at = _align(at + 4 + length, 4)
            (names,) = struct.unpack_from("<I", data, at)
            at += 4
            if names != 1:
                return None
            (length,) = struct.unpack_from("<I", data, at)
            if data[at + 4:at + 4 + length] != self.joint.encode() + b"\x00":
                return None
            at = _align(at + 4 + length, 4)
            (count,) = struct.unpack_from("<I", data, at)
            at += 4
            phase = (at - BODY) % 8
            out = []
            for _ in range(count):
                layout, next_phase = self._structs[phase]
                n_pos, pos, n_vel, vel, n_acc, acc, n_eff, s, ns = layout.unpack_from(data, at)
                if n_pos != 1 or n_vel != 1 or n_acc != 1 or n_eff != 0:
                    return None
                out.append((s * 1_000_000_000 + ns, pos, vel, acc))
                at += layout.size
                phase = next_phase
        except struct.error:  # shorter than its counts say
            return None
        return sec * 1_000_000_000 + nanosec, out

    # -- self-check -------------------------------------------------------------
    def _verify(self) -> bool:
        """Both directions against rclpy's serializer, on chunks of 1 to 3 points."""
        from builtin_interfaces.msg import Duration, Time
        from rclpy.serialization import deserialize_message, serialize_message
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

        for n in (1, 2, 3):
            points = [(k * 100_000 + 1_000_000_000 * k, 1e-6 * (k + 1.5), -2.5e-6 * k,
                       math.pi * k) for k in range(n)]
            stamp = 12_000_000_345 + n
            decoded = deserialize_message(self.encode(stamp, points), JointTrajectory)
            ok = (decoded.joint_names == [self.joint] and decoded.header.frame_id == ""
                  and decoded.header.stamp.sec * 1_000_000_000 + decoded.header.stamp.nanosec
                  == stamp and len(decoded.points) == n)
            for point, (offset, p, v, a) in zip(decoded.points, points):
                ok = ok and (list(point.positions) == [p] and list(point.velocities) == [v]
                             and list(point.accelerations) == [a] and not point.effort
                             and point.time_from_start.sec * 1_000_000_000
                             + point.time_from_start.nanosec == offset)
            message = JointTrajectory(joint_names=[self.joint], points=[
                JointTrajectoryPoint(positions=[p], velocities=[v], accelerations=[a],
                                     time_from_start=Duration(sec=o // 1_000_000_000,
                                                              nanosec=o % 1_000_000_000))
                for o, p, v, a in points])
            message.header.stamp = Time(sec=stamp // 1_000_000_000,
                                        nanosec=stamp % 1_000_000_000)
            if not ok or self.decode(serialize_message(message)) != (stamp, points):
                return False
        return True


def chunk_points(data: bytes, codec: ChunkCodec | None):
    """(stamp ns, [(offset ns, position, velocity, acceleration), ...] SI) of a serialized
    ``reference`` chunk: the codec's fast path for the regular shape, else rclpy's
    deserializer (a missing velocity or acceleration is 0). Points that are not
    plausible (:func:`~.common.plausible_reference`) or have no position are left out."""
    from .common import plausible_reference, stamp_ns

    chunk = codec.decode(data) if codec is not None else None
    if chunk is None:
        from rclpy.serialization import deserialize_message
        from trajectory_msgs.msg import JointTrajectory

        msg = deserialize_message(data, JointTrajectory)
        points = [(p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec,
                   p.positions[0], p.velocities[0] if p.velocities else 0.0,
                   p.accelerations[0] if p.accelerations else 0.0)
                  for p in msg.points if len(p.positions) >= 1]
        chunk = (stamp_ns(msg.header.stamp), points)
    start, points = chunk
    return start, [point for point in points if plausible_reference(*point[1:])]
