"""Writing a bag: MCAP records through the mcap library, chunks flushed and fsynced."""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9

from .topics import BagError, BagTopic, package_version

ROSBAG2_VERSION = 9
"""``metadata.yaml`` version written (the newest rosbags reads; ROS 2 Jazzy's)."""

def _qos_yaml(qos: Sequence[Qos]) -> str:
    return yaml.safe_dump(dump_qos_v9(list(qos)), sort_keys=False).strip() if qos else ""


@dataclass
class _Counts:
    messages: dict[str, int] = field(default_factory=dict)
    start: int = 2**63 - 1
    end: int = 0


class BagWriter:
    """Writes one rosbag2/MCAP bag directory; use as a context manager or call :meth:`close`.

    Args:
        path: bag directory to create (its parents are created; it must not exist).
        flush_period: wall-clock seconds between forced chunk flushes (with fsync).
        chunk_size: a chunk is also closed when it grows beyond this many bytes.

    Raises:
        BagError: ``path`` exists (a bag is never overwritten) or cannot be created.
    """

    def __init__(self, path: str | os.PathLike, *, flush_period: float = 1.0,
                 chunk_size: int = 1 << 20) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"{self.path} already exists: a bag is never overwritten; choose a "
                           "new output path")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.path.mkdir()
            self.file_name = f"{self.path.name}_0.mcap"
            self._stream = open(self.path / self.file_name, "xb")  # noqa: SIM115 - see close()
        except OSError as error:
            raise BagError(f"cannot create bag {self.path}: {error}") from error
        self.flush_period = flush_period
        self._mcap = McapWriter(self._stream, chunk_size=chunk_size,
                                compression=CompressionType.NONE)
        self._mcap.start(profile="ros2", library=f"kideepc_ros {package_version()} (mcap-python)")
        self._topics: dict[str, tuple[BagTopic, int]] = {}
        self._schemas: dict[str, int] = {}
        self._counts = _Counts()
        self._last_flush = time.monotonic()
        self.closed = False

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        if not self.closed:
            self.close()

    @property
    def topics(self) -> list[BagTopic]:
        """Topics added so far."""
        return [topic for topic, _ in self._topics.values()]

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return dict(self._counts.messages)

    def has_topic(self, name: str) -> bool:
        """Whether topic ``name`` was added."""
        return name in self._topics

    def add_topic(self, topic: BagTopic) -> None:
        """Register ``topic`` (schema once per type, one channel per topic)."""
        if topic.name in self._topics:
            raise BagError(f"{self.path}: topic {topic.name} added twice")
        if topic.msgtype not in self._schemas:
            self._schemas[topic.msgtype] = self._mcap.register_schema(
                topic.msgtype, "ros2msg", topic.msgdef.encode())
        channel = self._mcap.register_channel(
            topic.name, "cdr", self._schemas[topic.msgtype],
            {"offered_qos_profiles": _qos_yaml(topic.qos), "topic_type_hash": topic.type_hash})
        self._topics[topic.name] = (topic, channel)
        self._counts.messages[topic.name] = 0

    def write(self, topic: str, data: bytes, log_time: int, publish_time: int | None = None,
              sequence: int = 0) -> None:
        """Append one CDR message.

        Args:
            topic: a topic added with :meth:`add_topic`.
            data: serialized message.
            log_time: receive time (ns).
            publish_time: send time (ns); ``log_time`` if unknown.
            sequence: publisher's sequence number (0 if unknown).
        """
        self._mcap.add_message(self._topics[topic][1], log_time=log_time, data=bytes(data),
                               publish_time=log_time if publish_time is None else publish_time,
                               sequence=sequence % (1 << 32))
        counts = self._counts
        counts.messages[topic] += 1
        counts.start = min(counts.start, log_time)
        counts.end = max(counts.end, log_time)
        self.maybe_flush()

    def maybe_flush(self) -> None:
        """Flush if ``flush_period`` has passed since the last flush."""
        if time.monotonic() - self._last_flush >= self.flush_period:
            self.flush()

    def flush(self) -> None:
        """Close the chunk in progress and push everything to the disk (fsync)."""
        self._mcap.flush()
        os.fsync(self._stream.fileno())
        self._last_flush = time.monotonic()

    def metadata(self) -> dict[str, Any]:
        """The ``rosbag2_bagfile_information`` of what was written so far."""
        counts = self._counts
        total = sum(counts.messages.values())
        start = counts.start if total else 0
        duration = counts.end - start if total else 0
        return {
            "version": ROSBAG2_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": total,
            "topics_with_message_count": [
                {"topic_metadata": {"name": t.name, "type": t.msgtype,
                                    "serialization_format": "cdr",
                                    "offered_qos_profiles": dump_qos_v9(list(t.qos)),
                                    "type_description_hash": t.type_hash},
                 "message_count": counts.messages[t.name]} for t in self.topics],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.file_name],
            "files": [{"path": self.file_name, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": total}],
            "custom_data": {"writer": f"kideepc_ros {package_version()}"},
            "ros_distro": "jazzy",
        }

    def close(self) -> dict[str, int]:
        """Finish the MCAP file (summary, footer), write ``metadata.yaml``; counts per topic."""
        info = self.metadata()
        self._mcap.flush()
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": yaml.safe_dump(
            info, sort_keys=False)})
        self._mcap.finish()
        self._stream.flush()
        os.fsync(self._stream.fileno())
        self._stream.close()
        tmp = self.path / "metadata.yaml.tmp"
        tmp.write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False))
        tmp.replace(self.path / "metadata.yaml")
        self.closed = True
        return self.counts

    def abort(self) -> None:
        """Close the file without summary or ``metadata.yaml`` (what a crash leaves)."""
        self._stream.close()
        self.closed = True
