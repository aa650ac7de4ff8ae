"""Publishing the controller's ``nav_msgs/Path`` of poses (n, 3) without rclpy's conversion.

Converting a 31-pose Path from Python to its C struct costs a large share of a tick's
non-solver work (docs/development.md, Design figures). Every such Path (frame ``odom``, pose k
stamped ``t + k step``) has the same CDR layout, so :class:`PathSerializer` takes the bytes rmw
produces for one, once, and afterwards only overwrites the stamps, positions and orientations
through a numpy view, and :class:`PathPublisher` publishes them raw. The layout is checked at
construction against ``rclpy.serialization.serialize_message``; if it ever differs (another
rmw, big-endian host), the ordinary message is published instead.
"""

from __future__ import annotations

import struct

import numpy as np
from nav_msgs.msg import Path
from rclpy.publisher import Publisher
from rclpy.serialization import deserialize_message, serialize_message

from .messages import PathBuffer, path

_HEADER = 4  # CDR encapsulation
_FIRST_POSE = _HEADER + 24  # Path header (stamp, "odom") and the sequence length
_POSE = np.dtype({"names": ["sec", "nanosec", "position", "orientation"],
                  "formats": ["<i4", "<u4", ("<f8", 3), ("<f8", 4)],
                  "offsets": [0, 4, 24, 48], "itemsize": 80})
"""One PoseStamped in frame ``odom``: stamp, frame id (at 8..16), padding, pose."""


class PathSerializer:
    """CDR bytes of Paths of ``length`` poses in frame ``odom``, refilled in place."""

    def __init__(self, length: int) -> None:
        self.length = length
        self._buffer = bytearray(serialize_message(path(np.zeros((length, 3)), 0, 0)))
        self.fast = len(self._buffer) == _FIRST_POSE + length * _POSE.itemsize
        if self.fast:
            # rmw leaves alignment padding uninitialised: zero it (after each "odom\0").
            self._buffer[_HEADER + 17:_HEADER + 20] = bytes(3)
            for k in range(length):
                start = _FIRST_POSE + k * _POSE.itemsize + 17
                self._buffer[start:start + 7] = bytes(7)
            self._poses = np.frombuffer(self._buffer, _POSE, count=length, offset=_FIRST_POSE)
            probe = np.random.default_rng(0).normal(size=(length, 3))
            stamp, step = 1_234_567_890_123_456_789, 50_000_000
            self.fast = deserialize_message(self.serialize(probe, stamp, step), Path) == path(
                probe, stamp, step)

    def serialize(self, poses: np.ndarray, stamp_ns: int, step_ns: int) -> bytes:
        """The CDR bytes of ``messages.path(poses, stamp_ns, step_ns)`` (needs :attr:`fast`)."""
        poses = np.asarray(poses, dtype=float)
        struct.pack_into("<iI", self._buffer, _HEADER, *divmod(int(stamp_ns), 1_000_000_000))
        stamps = int(stamp_ns) + int(step_ns) * np.arange(self.length, dtype=np.int64)
        self._poses["sec"], self._poses["nanosec"] = np.divmod(stamps, 1_000_000_000)
        self._poses["position"][:, :2] = poses[:, :2]
        self._poses["orientation"][:, 2] = np.sin(0.5 * poses[:, 2])
        self._poses["orientation"][:, 3] = np.cos(0.5 * poses[:, 2])
        return bytes(self._buffer)


class PathPublisher:
    """Publishes poses (n, 3) as a ``nav_msgs/Path`` in frame ``odom`` on ``publisher``."""

    def __init__(self, publisher: Publisher) -> None:
        self.publisher = publisher
        self._serializers: dict[int, PathSerializer] = {}
        self._fallback = PathBuffer()

    def publish(self, poses: np.ndarray, stamp_ns: int, step_ns: int) -> None:
        """Publish the path; pose k stamped ``stamp_ns + k step_ns``."""
        serializer = self._serializers.get(len(poses))
        if serializer is None:
            serializer = self._serializers[len(poses)] = PathSerializer(len(poses))
        if serializer.fast:
            self.publisher.publish(serializer.serialize(poses, stamp_ns, step_ns))
        else:
            self.publisher.publish(self._fallback.fill(poses, stamp_ns, step_ns))


def path_length(data: bytes) -> int | None:
    """The number of poses of a serialised ``nav_msgs/Path`` (CDR, little endian), read from
    its bytes without deserialising them; None if they do not look like one.

    Layout: 4 bytes encapsulation, the header's stamp (8 bytes) and frame id (a uint32
    length with its characters and NUL), padding to 4, then the pose sequence's uint32 length.
    """
    if len(data) < _HEADER + 16 or data[1] != 1:  # CDR_LE
        return None
    (frame_length,) = struct.unpack_from("<I", data, _HEADER + 8)
    offset = _HEADER + 12 + frame_length
    offset += (-(offset - _HEADER)) % 4
    if offset + 4 > len(data):
        return None
    return struct.unpack_from("<I", data, offset)[0]
