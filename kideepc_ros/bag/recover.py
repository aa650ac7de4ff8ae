"""Recovering a bag cut off by a crash: every intact MCAP chunk into a new, complete bag."""

from __future__ import annotations

import os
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
from .writer import BagWriter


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
