"""Reading a bag through rosbags' AnyReader, with every damage reported as a BagError."""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader

from .topics import BagError, jazzy_typestore

RECOVER_HINT = "run `kideepc recover {path}` to write a complete copy of what is readable"


def _fail(path: Path, what: str) -> BagError:
    return BagError(f"{path}: {what}; {RECOVER_HINT.format(path=path)}")


def check_bag(path: str | os.PathLike) -> Path:
    """Check that ``path`` is a complete bag (directory or ``.mcap`` file); return it.

    Raises:
        BagError: missing, unreadable, not closed (no ``metadata.yaml``), truncated or corrupt;
            the message names the file and what is wrong and, where it can help, suggests
            ``kideepc recover``.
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
    if path.is_dir():
        files = [path / "metadata.yaml", *files]
    for file in files:
        try:
            with file.open("rb") as stream:
                head = stream.read(8)
                stream.seek(max(0, file.stat().st_size - 8))
                tail = stream.read(8)
        except OSError as error:  # permissions, a failing disk: recover cannot read it either
            raise BagError(f"{file}: cannot read: {error.strerror or error}") from error
        if file.name == "metadata.yaml":
            continue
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
