"""Bag topics and their message definitions (rosbags' Jazzy typestore, then ``.msg`` files)."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from rosbags.interfaces import Qos
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore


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


def package_version() -> str:
    """Installed version of kideepc_ros (written into the bag as its writer)."""
    try:
        return version("kideepc_ros")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "0"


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
