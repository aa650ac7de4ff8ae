"""Publishing the controller's per-tick ``diagnostic_msgs/DiagnosticArray`` as CDR bytes.

The tick's record is about 40 key/value strings; building 40 ``KeyValue`` objects and letting
rclpy convert them to C costs more than the solve. The array's CDR layout is simple (strings
are a uint32 length, the characters and a NUL, aligned to 4; sequences a uint32 count), so
:func:`serialize_diagnostics` writes the bytes directly and :class:`DiagnosticsPublisher`
publishes them raw. The bytes are checked once at construction by deserialising them; if the
message read back differs (another rmw), the ordinary message is published instead.
"""

from __future__ import annotations

import functools
import struct

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.publisher import Publisher
from rclpy.serialization import deserialize_message

from .messages import time_msg

_ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR, little endian
_PADDING = (b"", b"\x00\x00\x00", b"\x00\x00", b"\x00")


def _string(text: str) -> bytes:
    """A CDR string that starts 4-aligned: length (with the NUL), characters, NUL, padding
    to the next multiple of 4 (so the next string or count starts aligned too; the message's
    last string has none)."""
    data = text.encode()
    size = len(data) + 1
    return size.to_bytes(4, "little") + data + b"\x00" + _PADDING[size % 4]


@functools.lru_cache(maxsize=512)
def _key(text: str) -> bytes:
    """:func:`_string` of a key: the record's keys repeat every tick."""
    return _string(text)


def serialize_diagnostics(stamp_ns: int, level: int, name: str, message: str,
                          hardware_id: str, values: list[tuple[str, str]]) -> bytes:
    """CDR bytes of a DiagnosticArray (no frame id) with one status of these fields."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    parts = [_ENCAPSULATION, struct.pack("<iI", sec, nanosec), _string(""),
             b"\x01\x00\x00\x00", bytes((level, 0, 0, 0)), _string(name),
             _string(message), _string(hardware_id), len(values).to_bytes(4, "little")]
    for key, value in values:
        parts += (_key(key), _string(value))
    data = b"".join(parts)
    if not values:
        return data
    return data[:len(data) - len(_PADDING[(len(values[-1][1].encode()) + 1) % 4])]


def diagnostics_message(stamp_ns: int, level: int, name: str, message: str,
                        hardware_id: str, values: list[tuple[str, str]]) -> DiagnosticArray:
    """The same array as an rclpy message (the fallback, and the check's reference)."""
    status = DiagnosticStatus(level=bytes([level]), name=name, message=message,
                              hardware_id=hardware_id)
    status.values = [KeyValue(key=key, value=value) for key, value in values]
    array = DiagnosticArray(status=[status])
    array.header.stamp = time_msg(stamp_ns)
    return array


class DiagnosticsPublisher:
    """Publishes one-status DiagnosticArrays on ``publisher`` as CDR bytes where they match."""

    def __init__(self, publisher: Publisher) -> None:
        self.publisher = publisher
        probe = (1_234_567_890_123_456_789, 2, "controller: kideepc", "tracking — ok",
                 "kideepc_ros", [("a", "1.5"), ("key_b", ""), ("ünï", "x" * 7)])
        self.fast = deserialize_message(serialize_diagnostics(*probe),
                                        DiagnosticArray) == diagnostics_message(*probe)

    def publish(self, stamp_ns: int, level: int, name: str, message: str, hardware_id: str,
                values: list[tuple[str, str]]) -> None:
        """Publish the array stamped ``stamp_ns`` (ROS time, ns)."""
        args = (stamp_ns, level, name, message, hardware_id, values)
        if self.fast:
            self.publisher.publish(serialize_diagnostics(*args))
        else:
            self.publisher.publish(diagnostics_message(*args))
