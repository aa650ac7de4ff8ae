"""rosbag2 bags with MCAP storage: write crash-safely, open with clear errors, recover.

A bag is what ``ros2 bag record -s mcap`` writes: a directory with ``metadata.yaml``
(rosbag2 version 9) and ``<name>_0.mcap`` (profile ``ros2``, ``ros2msg`` schemas with the full
message definitions, CDR messages, channel metadata ``offered_qos_profiles`` and
``topic_type_hash``). The MCAP records come from the ``mcap`` library; reading goes through
rosbags' ``AnyReader``; nothing here imports rclpy.

Crash safety: :class:`BagWriter` closes its MCAP chunk and fsyncs the file at least every
``flush_period`` seconds, so a SIGKILL or power cut loses at most the messages of the chunk in
progress. Channel metadata carries everything ``metadata.yaml`` needs, so :func:`recover`
rebuilds a complete bag from the chunks that reached the disk.
"""

from __future__ import annotations

import os
import shutil
import struct
import sys
import time
import zlib
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import yaml
from mcap.exceptions import EndOfFile, McapError
from mcap.records import Channel, Chunk, Footer, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

ROSBAG2_VERSION = 9
"""``metadata.yaml`` version written (the newest rosbags reads; ROS 2 Jazzy's)."""

RECOVER_HINT = "run `kideepc recover {path}` to write a complete copy of what is readable"


class BagError(Exception):
    """A bag cannot be written, opened, read or recovered; the message names the file."""


@dataclass(frozen=True)
class BagTopic:
    """One topic of a bag.

    Attributes:
        name: fully qualified topic name.
        msgtype: ROS 2 type, e.g. ``nav_msgs/msg/Odometry``.
        msgdef: full ``ros2msg`` definition (dependencies after ``=====`` separators).
        type_hash: ``RIHS01_...`` type description hash.
        qos: QoS profiles offered by the publishers when the topic was first recorded.
    """

    name: str
    msgtype: str
    msgdef: str
    type_hash: str
    qos: tuple[Qos, ...] = ()


def _version() -> str:
    try:
        return version("kideepc_ros")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "0"


# --- message definitions -------------------------------------------------------------------

_STORE: Typestore | None = None


def jazzy_typestore() -> Typestore:
    """rosbags' typestore of ROS 2 Jazzy (shared, extended with any ``.msg`` found later)."""
    global _STORE
    if _STORE is None:
        _STORE = get_typestore(Stores.ROS2_JAZZY)
    return _STORE


def _share_dirs() -> list[Path]:
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    return [Path(p) / "share" for p in [*prefixes, sys.prefix]]


def _nested_names(desc: tuple) -> Iterator[str]:
    kind, arg = desc
    if kind.name == "NAME":
        yield arg
    elif kind.name in ("ARRAY", "SEQUENCE"):
        yield from _nested_names(arg[0])


def _register_from_share(store: Typestore, msgtype: str) -> None:
    """Register ``msgtype`` and its dependencies from ``share/<pkg>/msg/<Name>.msg`` files."""
    pending = [msgtype]
    while pending:
        name = pending.pop()
        if name in store.fielddefs:
            continue
        package, _, short = name.split("/")
        path = next((d / package / "msg" / f"{short}.msg" for d in _share_dirs()
                     if (d / package / "msg" / f"{short}.msg").exists()), None)
        if path is None:
            raise BagError(f"no message definition for {name}: not a ROS 2 Jazzy type and no "
                           f"{package}/msg/{short}.msg under {', '.join(map(str, _share_dirs()))}")
        types = get_types_from_msg(path.read_text(), name)
        store.register(types)
        for _, fields in types.values():
            pending += [n for _, desc in fields for n in _nested_names(desc)]


def message_definition(msgtype: str) -> tuple[str, str]:
    """Full ``ros2msg`` definition and ``RIHS01`` hash of ``msgtype`` (as rosbag2 stores them).

    Raises:
        BagError: the type is unknown to Jazzy and no ``.msg`` file is installed for it.
    """
    store = jazzy_typestore()
    if msgtype not in store.fielddefs:
        _register_from_share(store, msgtype)
    return store.generate_msgdef(msgtype, ros_version=2)[0], store.hash_rihs01(msgtype)


def topic_from_type(name: str, msgtype: str, qos: Sequence[Qos] = (),
                    type_hash: str = "") -> BagTopic:
    """A :class:`BagTopic` with the definition looked up (``type_hash`` wins if given)."""
    msgdef, rihs01 = message_definition(msgtype)
    return BagTopic(name, msgtype, msgdef, type_hash or rihs01, tuple(qos))


# --- writing -------------------------------------------------------------------------------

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
        self._mcap.start(profile="ros2", library=f"kideepc_ros {_version()} (mcap-python)")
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
            "custom_data": {"writer": f"kideepc_ros {_version()}"},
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


# --- reading -------------------------------------------------------------------------------

def _fail(path: Path, what: str) -> BagError:
    return BagError(f"{path}: {what}; {RECOVER_HINT.format(path=path)}")


def check_bag(path: str | os.PathLike) -> Path:
    """Check that ``path`` is a complete bag (directory or ``.mcap`` file); return it.

    Raises:
        BagError: missing, not closed (no ``metadata.yaml``), truncated or corrupt; the message
            names the file and what is wrong and suggests ``kideepc recover``.
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    if path.is_dir() and not (path / "metadata.yaml").exists():
        if list(path.glob("*.mcap")):
            raise _fail(path, "no metadata.yaml: the bag was not closed (recorder killed or "
                        "crashed?)")
        raise BagError(f"{path}: not a rosbag2 bag (no metadata.yaml, no .mcap file)")
    files = sorted(path.glob("*.mcap")) if path.is_dir() else [path]
    for file in files:
        with file.open("rb") as stream:
            head = stream.read(8)
            stream.seek(max(0, file.stat().st_size - 8))
            tail = stream.read(8)
        if head != b"\x89MCAP0\r\n":
            raise BagError(f"{file}: not an MCAP file (bad magic)")
        if tail != b"\x89MCAP0\r\n":
            raise _fail(path, f"{file.name} is truncated (no MCAP footer)")
    return path


@contextmanager
def open_bag(path: str | os.PathLike) -> Iterator[AnyReader]:
    """rosbags ``AnyReader`` (Jazzy typestore as default) of a checked bag; errors as BagError."""
    path = check_bag(path)
    reader = AnyReader([path], default_typestore=jazzy_typestore())
    try:
        reader.open()
    except Exception as error:  # rosbags raises many types for a damaged bag
        raise _fail(path, f"cannot open ({type(error).__name__}: {error})") from error
    try:
        yield reader
    finally:
        reader.close()


@dataclass
class BagMessage:
    """A message read back: topic, type, receive time (ns), CDR bytes and decoded message."""

    topic: str
    msgtype: str
    log_time: int
    data: bytes
    msg: Any = None


def read_messages(path: str | os.PathLike, topics: Sequence[str] | None = None,
                  decode: bool = True) -> Iterator[BagMessage]:
    """Messages of ``topics`` (all if None) in receive-time order.

    Raises:
        BagError: the bag is damaged (also when found while iterating).
    """
    path = Path(path)
    with open_bag(path) as reader:
        connections = [c for c in reader.connections if topics is None or c.topic in topics]
        if not connections:
            return
        try:
            for connection, stamp, raw in reader.messages(connections=connections):
                msg = reader.deserialize(raw, connection.msgtype) if decode else None
                yield BagMessage(connection.topic, connection.msgtype, stamp, bytes(raw), msg)
        except BagError:
            raise
        except Exception as error:  # a damaged chunk in the middle of the file
            raise _fail(path, f"unreadable message ({type(error).__name__}: {error})") from error


def bag_topics(path: str | os.PathLike) -> dict[str, tuple[str, int]]:
    """``{topic: (msgtype, message count)}`` of a bag."""
    with open_bag(path) as reader:
        return {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}


# --- recovery ------------------------------------------------------------------------------

@dataclass
class RecoveryReport:
    """What :func:`recover` got back.

    Attributes:
        source: the damaged bag.
        output: the new, complete bag.
        counts: messages recovered per topic.
        complete: the source had its MCAP footer (nothing was cut off).
        problem: where and why reading stopped ("" if complete).
        last_log_time: receive time of the last recovered message (ns, 0 if none).
    """

    source: Path
    output: Path
    counts: dict[str, int]
    complete: bool
    problem: str
    last_log_time: int


class _Scan:
    """Records of an MCAP file read sequentially up to the first damaged byte."""

    def __init__(self, file: Path) -> None:
        self.file = file
        self.complete = False
        self.problem = ""

    def records(self) -> Iterator[Schema | Channel | Message]:
        with self.file.open("rb") as stream:
            reader = StreamReader(stream, emit_chunks=True, record_size_limit=1 << 30)
            intact = 0
            try:
                for record in reader.records:
                    if isinstance(record, Chunk):  # verified whole before any of it is used
                        yield from breakup_chunk(record, validate_crc=True)  # type: ignore
                    elif isinstance(record, (Schema, Channel, Message)):
                        yield record
                    elif isinstance(record, Footer):
                        self.complete = True
                    intact = stream.tell()
            except (McapError, struct.error, ValueError, zlib.error, UnicodeDecodeError) as error:
                what = ("the file is cut off there (no MCAP footer)" if isinstance(error, EndOfFile)
                        else f"then {type(error).__name__}: {error}")
                self.problem = (f"{self.file.name}: intact up to byte {intact} of "
                                f"{self.file.stat().st_size}; {what}")


def _topic_of(channel: Channel, schema: Schema) -> BagTopic:
    return BagTopic(channel.topic, schema.name, schema.data.decode(),
                    channel.metadata.get("topic_type_hash", ""),
                    tuple(parse_qos(channel.metadata.get("offered_qos_profiles", ""))))


def _mcap_files(source: Path) -> list[Path]:
    if source.is_file():
        return [source]
    meta = source / "metadata.yaml"
    if meta.exists():
        try:
            info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
            return [source / Path(p).name for p in info["relative_file_paths"]]
        except (yaml.YAMLError, KeyError, TypeError):
            pass
    return sorted(source.glob("*.mcap"))


def recover(source: str | os.PathLike, output: str | os.PathLike | None = None
            ) -> RecoveryReport:
    """Write a complete bag with every message readable from a truncated or damaged one.

    Args:
        source: bag directory (or ``.mcap`` file) left by a killed recorder.
        output: new bag directory (default ``<source>-recovered``); never overwritten.

    Raises:
        BagError: no intact message (nothing is left at ``output`` then), or ``output``
            exists.
    """
    source = Path(source)
    if not source.exists():
        raise BagError(f"{source}: no such bag")
    files = _mcap_files(source)
    if not files:
        raise BagError(f"{source}: no .mcap file to recover")
    output = Path(output) if output else source.with_name(source.stem + "-recovered")
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    problems: list[str] = []
    complete = True
    last = 0
    with BagWriter(output) as writer:
        for file in files:
            scan = _Scan(file)
            for record in scan.records():
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                    schema = schemas.get(record.schema_id)
                    if schema is not None and not writer.has_topic(record.topic):
                        writer.add_topic(_topic_of(record, schema))
                elif record.channel_id in channels:
                    topic = channels[record.channel_id].topic
                    if writer.has_topic(topic):
                        writer.write(topic, record.data, record.log_time, record.publish_time,
                                     record.sequence)
                        last = max(last, record.log_time)
            complete = complete and scan.complete
            if scan.problem:
                problems.append(scan.problem)
        counts = writer.counts
    if not sum(counts.values()):
        shutil.rmtree(output)  # created above, holds nothing
        raise BagError(f"{source}: no intact message to recover"
                       + (f" ({'; '.join(problems)})" if problems else ""))
    return RecoveryReport(source, output, counts, complete, "; ".join(problems), last)
