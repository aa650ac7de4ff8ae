"""Recovering a bag cut off by a crash: every intact MCAP chunk into a new, complete bag.

The new bag is written under a temporary sibling name and renamed when complete, so a failure
(a full disk, an unreadable input) leaves no output that would block the retry. Free space is
checked first against the size of the input.
"""

from __future__ import annotations

import os
import secrets
import shutil
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import yaml
from mcap.exceptions import EndOfFile, McapError
from mcap.records import Channel, Chunk, Footer, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from rosbags.rosbag2.metadata import parse_qos

from .topics import BagError, BagTopic
from .writer import BagWriter, describe_space, free_space

SPACE_MARGIN = 1 << 20
"""Bytes needed beyond the input's size (summary, indexes, ``metadata.yaml``)."""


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
        except (OSError, yaml.YAMLError, KeyError, TypeError):
            pass
    return sorted(source.glob("*.mcap"))


def _needed_bytes(files: list[Path]) -> int:
    """Bytes the recovered bag may take: about its input (uncompressed, as written here)."""
    total = 0
    for file in files:
        try:
            total += file.stat().st_size
        except OSError as error:
            raise BagError(f"cannot read {file}: {error.strerror or error}") from error
    return total + total // 10 + SPACE_MARGIN


def recover(source: str | os.PathLike, output: str | os.PathLike | None = None
            ) -> RecoveryReport:
    """Write a complete bag with every message readable from a truncated or damaged one.

    Args:
        source: bag directory (or ``.mcap`` file) left by a killed recorder.
        output: new bag directory (default ``<source>-recovered``); never overwritten.

    Raises:
        BagError: no intact message, ``output`` exists, an input file cannot be read, too
            little free space for the output, or writing it failed. Nothing is left at
            ``output`` then (it is written as a temporary sibling and renamed when complete).
    """
    source = Path(source)
    if not source.exists():
        raise BagError(f"{source}: no such bag")
    files = _mcap_files(source)
    if not files:
        raise BagError(f"{source}: no .mcap file to recover")
    output = Path(output) if output else source.with_name(source.stem + "-recovered")
    if output.exists() or output.is_symlink():
        raise BagError(f"{output} already exists: a bag is never overwritten; choose a new "
                       "output path (--out)")
    needed, free = _needed_bytes(files), free_space(output.parent)
    if free is not None and free < needed:
        raise BagError(f"cannot recover {source} into {output}: needs about "
                       f"{needed / 2**20:.1f} MiB, {describe_space(free)} there; free some "
                       "space or choose another --out")
    partial = output.with_name(f".{output.name}.partial-{os.getpid()}-{secrets.token_hex(3)}")
    try:
        report = _recover_into(source, files, partial, output.name)
        if output.exists() or output.is_symlink():
            raise BagError(f"{output} appeared while recovering: a bag is never overwritten")
        try:
            os.rename(partial, output)
        except OSError as error:
            raise BagError(f"cannot rename {partial} to {output}: "
                           f"{error.strerror or error}") from error
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    report.output = output
    return report


def _recover_into(source: Path, files: list[Path], output: Path, name: str) -> RecoveryReport:
    """:func:`recover` into directory ``output`` (bag name ``name``)."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    problems: list[str] = []
    complete = True
    last = 0
    with BagWriter(output, name=name) as writer:
        for file in files:
            scan = _Scan(file)
            try:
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
                            writer.write(topic, record.data, record.log_time,
                                         record.publish_time, record.sequence)
                            last = max(last, record.log_time)
            except OSError as error:  # not the bytes: the file (permissions, a failing disk)
                raise BagError(f"cannot read {file}: {error.strerror or error}") from error
            complete = complete and scan.complete
            if scan.problem:
                problems.append(scan.problem)
        counts = writer.counts
        if not sum(counts.values()):
            raise BagError(f"{source}: no intact message to recover"
                           + (f" ({'; '.join(problems)})" if problems else ""))
    return RecoveryReport(source, output, counts, complete, "; ".join(problems), last)
