"""A crash-tolerant rosbag2 writer with MCAP storage.

The layout is rosbag2's: a directory with ``metadata.yaml`` and one ``.mcap`` file
whose header profile is ``ros2``, schemas ``ros2msg``, channels ``cdr`` with
``offered_qos_profiles`` metadata, and a ``rosbag2`` metadata record. Messages are
serialized CDR bytes (as rclpy's serialize_message gives them).

Crash tolerance: every ``flush_period`` seconds of wall time the writer closes the
chunk in progress and flushes it to the file, and rewrites ``metadata.yaml``
(atomically) with the counts so far. If the process dies (SIGKILL, power loss after
the OS wrote the page cache), the file holds every chunk flushed so far; the reader
of this package recovers such a file (no summary, no footer). On a clean
``close()`` the summary, footer and final ``metadata.yaml`` are written.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import NamedTuple

import yaml
from mcap.writer import CompressionType, Writer
from rosbags.typesys import Stores, get_typestore

from .errors import BagError, BagExistsError

TYPESTORE = get_typestore(Stores.ROS2_KILTED)
QOS_RELIABLE_VOLATILE = (
    "- history: keep_last\n  depth: 1000\n  reliability: reliable\n  durability: volatile\n"
    "  deadline: {sec: 0, nsec: 0}\n  lifespan: {sec: 0, nsec: 0}\n  liveliness: automatic\n"
    "  liveliness_lease_duration: {sec: 0, nsec: 0}\n  avoid_ros_namespace_conventions: false\n"
)


class Connection(NamedTuple):
    channel_id: int
    topic: str
    msgtype: str
    offered_qos_profiles: str


class BagWriter:
    """Write a rosbag2/MCAP bag; use as a context manager.

    ``BagWriter(path)`` refuses a ``path`` that already exists. ``custom_data`` (str →
    str) lands in metadata.yaml's ``custom_data`` and in an MCAP metadata record
    ``pea_stage``.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        custom_data: dict[str, str] | None = None,
        flush_period: float = 0.5,
        chunk_size: int = 256 * 1024,
    ) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagExistsError(f"{self.path} exists: refusing to overwrite a bag")
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self.flush_period = float(flush_period)
        self._chunk_size = int(chunk_size)
        self._file = None
        self._writer: Writer | None = None
        self._connections: dict[str, Connection] = {}
        self._schemas: dict[str, int] = {}
        self._counts: dict[int, int] = {}
        self._first_ns: int | None = None
        self._last_ns: int | None = None
        self._last_flush = 0.0

    @property
    def mcap_path(self) -> Path:
        return self.path / f"{self.path.name}_0.mcap"

    def open(self) -> "BagWriter":
        try:
            self.path.mkdir(parents=True, exist_ok=False)
        except FileExistsError:
            raise BagExistsError(f"{self.path} exists: refusing to overwrite a bag") from None
        except OSError as error:
            raise BagError(f"cannot create bag directory {self.path}: {error}") from None
        self._file = open(self.mcap_path, "wb")
        self._writer = Writer(self._file, chunk_size=self._chunk_size,
                              compression=CompressionType.ZSTD)
        self._writer.start(profile="ros2", library="pea_stage")
        self.custom_data["pea_stage.complete"] = "false"
        self._writer.add_metadata("pea_stage", self.custom_data)
        self._last_flush = time.monotonic()
        self._write_metadata(final=False)
        return self

    def __enter__(self) -> "BagWriter":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def add_metadata(self, name: str, values: dict[str, str], *, custom_key: str | None = None) -> None:
        """An MCAP metadata record ``name`` (str → str), also kept in metadata.yaml's
        ``custom_data`` under ``custom_key`` (as JSON) when given."""
        if self._writer is None:
            raise BagError("add_metadata on a writer that is not open")
        values = {str(k): str(v) for k, v in values.items()}
        self._writer.add_metadata(name, values)
        if custom_key is not None:
            import json

            self.custom_data[custom_key] = json.dumps(values, sort_keys=True)
        self.flush()

    def add_connection(self, topic: str, msgtype: str,
                       offered_qos_profiles: str = QOS_RELIABLE_VOLATILE) -> Connection:
        """Register ``topic`` with ROS type ``msgtype`` (e.g. 'std_msgs/msg/Float64')."""
        if self._writer is None:
            raise BagError("add_connection on a writer that is not open")
        if topic in self._connections:
            raise BagError(f"topic {topic} is already registered")
        if msgtype not in self._schemas:
            try:
                msgdef, _ = TYPESTORE.generate_msgdef(msgtype)
            except Exception as error:  # noqa: BLE001 - rosbags raises several kinds
                raise BagError(f"unknown message type {msgtype}: {error}") from None
            self._schemas[msgtype] = self._writer.register_schema(
                msgtype, "ros2msg", msgdef.encode())
        channel_id = self._writer.register_channel(
            topic, "cdr", self._schemas[msgtype],
            {"offered_qos_profiles": offered_qos_profiles})
        connection = Connection(channel_id, topic, msgtype, offered_qos_profiles)
        self._connections[topic] = connection
        self._counts[channel_id] = 0
        return connection

    def write(self, connection: Connection, timestamp_ns: int, cdr: bytes) -> None:
        """Append one serialized message received at ``timestamp_ns``."""
        writer = self._writer
        if writer is None:
            raise BagError("write on a writer that is not open")
        count = self._counts[connection.channel_id]
        writer.add_message(connection.channel_id, timestamp_ns, cdr, timestamp_ns, count)
        self._counts[connection.channel_id] = count + 1
        if self._first_ns is None or timestamp_ns < self._first_ns:
            self._first_ns = timestamp_ns
        if self._last_ns is None or timestamp_ns > self._last_ns:
            self._last_ns = timestamp_ns
        if time.monotonic() - self._last_flush >= self.flush_period:
            self.flush()

    def flush(self) -> None:
        """Put everything written so far into the file and refresh metadata.yaml."""
        if self._writer is None:
            return
        self._writer.flush()
        self._write_metadata(final=False)
        self._last_flush = time.monotonic()

    @property
    def message_count(self) -> int:
        return sum(self._counts.values())

    def abandon(self) -> None:
        """Stop writing after a write failed (e.g. ENOSPC): close the file without
        adding anything; the bag keeps what reached the file (readable as a bag that
        was not closed). Never raises."""
        if self._writer is None:
            return
        self._writer = None
        try:
            self._file.close()
        except OSError:
            pass  # its buffer could not go out either: what is on disk stays

    def close(self) -> None:
        if self._writer is None:
            return
        self.custom_data["pea_stage.complete"] = "true"
        self._writer.add_metadata("pea_stage", self.custom_data)
        self._writer.add_metadata("rosbag2", {"serialized_metadata": self._metadata_text()})
        self._writer.finish()
        self._file.close()
        self._writer = None
        self._write_metadata(final=True)

    def _metadata_text(self) -> str:
        return yaml.safe_dump({"rosbag2_bagfile_information": self._information()},
                              sort_keys=True)

    def _information(self) -> dict:
        start = self._first_ns or 0
        duration = (self._last_ns - self._first_ns) if self._first_ns is not None else 0
        topics = []
        for connection in self._connections.values():
            topics.append({
                "message_count": self._counts[connection.channel_id],
                "topic_metadata": {
                    "name": connection.topic,
                    "offered_qos_profiles": connection.offered_qos_profiles,
                    "serialization_format": "cdr",
                    "type": connection.msgtype,
                    "type_description_hash": TYPESTORE.hash_rihs01(connection.msgtype),
                },
            })
        return {
            "version": 9,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self.message_count,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.mcap_path.name],
            "files": [{
                "path": self.mcap_path.name,
                "starting_time": {"nanoseconds_since_epoch": start},
                "duration": {"nanoseconds": duration},
                "message_count": self.message_count,
            }],
            "custom_data": self.custom_data or None,
            "ros_distro": "kilted",
        }

    def _write_metadata(self, *, final: bool) -> None:
        temporary = self.path / ".metadata.yaml.tmp"
        temporary.write_text(self._metadata_text())
        os.replace(temporary, self.path / "metadata.yaml")
