"""Writing a bag: MCAP records through the mcap library, chunks flushed and fsynced.

A disk that fills up or fails (ENOSPC, EIO, EFBIG past ``ulimit -f``: any ``OSError`` while
writing, flushing or fsyncing) ends the bag: the writer raises :class:`BagWriteError` once,
with the file, the error and the free space, writes nothing more, and leaves the file as the
last successful write left it, so ``kideepc recover`` gets every chunk flushed before.
"""

from __future__ import annotations

import errno
import os
import shutil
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


class BagWriteError(BagError):
    """Writing a bag failed (disk full or failing); nothing more is written to it."""


def free_space(path: str | os.PathLike) -> int | None:
    """Bytes free for an unprivileged user on the file system of ``path`` (or of its nearest
    existing parent); None if unknown."""
    path = Path(path).absolute()
    for candidate in (path, *path.parents):
        if candidate.exists():
            try:
                return shutil.disk_usage(candidate).free
            except OSError:
                return None
    return None


def describe_space(free: int | None) -> str:
    """``12.3 MiB free`` (or ``free space unknown``)."""
    return "free space unknown" if free is None else f"{free / 2**20:.1f} MiB free"


class _Sink:
    """The MCAP file as an unbuffered stream: every write reaches the kernel at once, whole or
    as an ``OSError`` (short writes are continued), so after a failure nothing is left in a
    user-space buffer that a later flush or close could still push out."""

    def __init__(self, path: Path) -> None:
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0),
                          0o644)
        self.position = 0

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        while view:
            done = os.write(self.fd, view)
            if done == 0:  # pragma: no cover - a regular file does not do this
                raise OSError(errno.EIO, "write returned 0")
            self.position += done
            view = view[done:]
        return len(data)

    def tell(self) -> int:
        return self.position

    def flush(self) -> None:
        """Nothing is buffered here (the mcap writer holds the chunk in progress)."""

    def fileno(self) -> int:
        return self.fd

    def close(self) -> None:
        if self.fd >= 0:
            fd, self.fd = self.fd, -1
            os.close(fd)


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
        name: bag name for the file (``<name>_0.mcap``); default the directory's name (a bag
            written under a temporary name and renamed afterwards names it).

    Raises:
        BagError: ``path`` exists (a bag is never overwritten) or cannot be created (then
            nothing is left behind).

    Any ``OSError`` while writing afterwards raises :class:`BagWriteError` (see the module).
    """

    def __init__(self, path: str | os.PathLike, *, flush_period: float = 1.0,
                 chunk_size: int = 1 << 20, name: str | None = None) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"{self.path} already exists: a bag is never overwritten; choose a "
                           "new output path")
        self.file_name = f"{name or self.path.name}_0.mcap"
        self.flush_period = flush_period
        self.failure: BagWriteError | None = None
        self.closed = False
        self._topics: dict[str, tuple[BagTopic, int]] = {}
        self._schemas: dict[str, int] = {}
        self._counts = _Counts()
        created = False
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.path.mkdir()
            created = True
            self._stream = _Sink(self.path / self.file_name)
            self._mcap = McapWriter(self._stream, chunk_size=chunk_size,  # type: ignore[arg-type]
                                    compression=CompressionType.NONE)
            self._mcap.start(profile="ros2",
                             library=f"kideepc_ros {package_version()} (mcap-python)")
        except OSError as error:
            if created:  # holds at most an empty file: it would only block the retry
                if hasattr(self, "_stream"):
                    self._stream.close()
                shutil.rmtree(self.path, ignore_errors=True)
            raise BagError(f"cannot create bag {self.path}: {error.strerror or error} "
                           f"({describe_space(free_space(self.path))})") from error
        self._last_flush = time.monotonic()

    def _failed(self, what: str, error: OSError, file: Path | None = None) -> BagWriteError:
        """Record the first write failure, close the file as it is; the error to raise."""
        if self.failure is None:
            code = errno.errorcode.get(error.errno or 0, "")
            self.failure = BagWriteError(
                f"{what} {file or self.path / self.file_name} failed: "
                f"{error.strerror or error}{f' ({code})' if code else ''}, "
                f"{describe_space(free_space(self.path))} there; stopped writing: the bag keeps "
                f"what was flushed before, run `kideepc recover {self.path}`")
            self.failure.__cause__ = error
            self._stream.close()
        return self.failure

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
        if self.failure is not None:
            raise self.failure
        try:
            if topic.msgtype not in self._schemas:
                self._schemas[topic.msgtype] = self._mcap.register_schema(
                    topic.msgtype, "ros2msg", topic.msgdef.encode())
            channel = self._mcap.register_channel(
                topic.name, "cdr", self._schemas[topic.msgtype],
                {"offered_qos_profiles": _qos_yaml(topic.qos),
                 "topic_type_hash": topic.type_hash})
        except OSError as error:
            raise self._failed("writing", error) from error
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
        if self.failure is not None:
            raise self.failure
        try:
            self._mcap.add_message(self._topics[topic][1], log_time=log_time, data=bytes(data),
                                   publish_time=log_time if publish_time is None
                                   else publish_time, sequence=sequence % (1 << 32))
        except OSError as error:  # a full chunk is written out here
            raise self._failed("writing", error) from error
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
        if self.failure is not None:
            raise self.failure
        try:
            self._mcap.flush()
        except OSError as error:
            raise self._failed("writing", error) from error
        try:
            os.fsync(self._stream.fileno())
        except OSError as error:
            raise self._failed("fsyncing", error) from error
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
        """Finish the MCAP file (summary, footer), write ``metadata.yaml``; counts per topic.

        Raises:
            BagWriteError: writing failed, now or before (the file is closed all the same and
                ``metadata.yaml`` is not written: the bag is for ``kideepc recover``).
        """
        if self.closed:
            return self.counts
        self.closed = True
        if self.failure is not None:
            raise self.failure
        info = self.metadata()
        step = "writing"
        try:
            self._mcap.flush()
            self._mcap.add_metadata("rosbag2", {"serialized_metadata": yaml.safe_dump(
                info, sort_keys=False)})
            self._mcap.finish()
            step = "fsyncing"
            os.fsync(self._stream.fileno())
            step = "closing"
            self._stream.close()
        except OSError as error:
            raise self._failed(step, error) from error
        tmp = self.path / "metadata.yaml.tmp"
        try:
            tmp.write_text(yaml.safe_dump({"rosbag2_bagfile_information": info},
                                          sort_keys=False))
            tmp.replace(self.path / "metadata.yaml")
        except OSError as error:
            tmp.unlink(missing_ok=True)
            raise self._failed("writing", error, self.path / "metadata.yaml") from error
        return self.counts

    def abort(self) -> None:
        """Close the file without summary or ``metadata.yaml`` (what a crash leaves)."""
        self._stream.close()
        self.closed = True
