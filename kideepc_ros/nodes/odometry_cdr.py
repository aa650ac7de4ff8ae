"""Reading ``nav_msgs/Odometry`` from its CDR bytes without building the Python message.

Odometry arrives at 50 Hz; rclpy's conversion builds a dozen message objects and two
36-element covariance arrays for each, which the controller never reads. The layout is
fixed apart from the two frame-id strings (header stamp, frame id, child frame id, then
pose, its covariance, twist, its covariance as doubles aligned to 8), so
:class:`OdometryReader` reads the stamp, the frame id, the pose and the twist with
``struct`` at offsets computed from the two string lengths. It checks itself once against
``rclpy.serialization`` at construction and deserialises the ordinary way if the bytes ever
do not look like that (another rmw, big-endian data).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message

from .messages import odometry_state, orientation_problem, quaternion_problem

_HEADER = 4  # CDR encapsulation; alignment counts from here
_COVARIANCE = 36 * 8
_POSE = struct.Struct("<7d")
_TWIST = struct.Struct("<6d")


@dataclass(frozen=True)
class OdometryFields:
    """What the controller reads of an odometry message.

    Attributes:
        stamp_ns: header stamp (ROS time, ns).
        frame_id: header frame id.
        state: ``[p_x, p_y, yaw, v, omega]`` (5,) (m, m, rad, m/s, rad/s).
        orientation_problem: why the orientation is no rotation ('' if it is one).
    """

    stamp_ns: int
    frame_id: str
    state: np.ndarray
    orientation_problem: str


def _string_end(data: bytes, offset: int) -> tuple[str, int]:
    (size,) = struct.unpack_from("<I", data, offset)
    start = offset + 4
    if size == 0 or start + size > len(data):
        raise ValueError("not a CDR string")
    return data[start:start + size - 1].decode(), start + size


def _align(offset: int, size: int) -> int:
    return offset + (-(offset - _HEADER)) % size


def parse_odometry(data: bytes) -> OdometryFields:
    """The fields of little-endian CDR Odometry bytes; ValueError if they are not that."""
    if len(data) < _HEADER + 8 or data[1] != 1:
        raise ValueError("not little-endian CDR")
    sec, nanosec = struct.unpack_from("<iI", data, _HEADER)
    frame_id, offset = _string_end(data, _HEADER + 8)
    _, offset = _string_end(data, _align(offset, 4))
    offset = _align(offset, 8)
    if offset + _POSE.size + _COVARIANCE + _TWIST.size > len(data):
        raise ValueError("Odometry bytes too short")
    px, py, _, qx, qy, qz, qw = _POSE.unpack_from(data, offset)
    vx, _, _, _, _, wz = _TWIST.unpack_from(data, offset + _POSE.size + _COVARIANCE)
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return OdometryFields(sec * 1_000_000_000 + nanosec, frame_id,
                          np.array([px, py, yaw, vx, wz]),
                          quaternion_problem(qx, qy, qz, qw))


def fields_of(msg: Odometry) -> OdometryFields:
    """The same fields from a deserialised message (the fallback, and the check's reference)."""
    stamp = msg.header.stamp
    return OdometryFields(stamp.sec * 1_000_000_000 + stamp.nanosec, msg.header.frame_id,
                          odometry_state(msg), orientation_problem(msg.pose.pose.orientation))


class OdometryReader:
    """Odometry CDR bytes -> :class:`OdometryFields`, by offsets where the layout is known."""

    def __init__(self) -> None:
        probe = Odometry()
        probe.header.stamp.sec, probe.header.stamp.nanosec = 1_234_567, 890
        probe.header.frame_id, probe.child_frame_id = "odom", "base_footprint"
        probe.pose.pose.position.x, probe.pose.pose.position.y = 1.25, -3.5
        probe.pose.pose.orientation.z, probe.pose.pose.orientation.w = 0.6, 0.8
        probe.twist.twist.linear.x, probe.twist.twist.angular.z = 0.4, -0.7
        try:
            fast, slow = parse_odometry(serialize_message(probe)), fields_of(probe)
            self.fast = (fast.stamp_ns, fast.frame_id, fast.orientation_problem) == (
                slow.stamp_ns, slow.frame_id, slow.orientation_problem) and np.array_equal(
                    fast.state, slow.state)
        except ValueError:
            self.fast = False

    def read(self, data: bytes) -> OdometryFields:
        """The fields of one message's bytes (ValueError if they are no Odometry)."""
        if self.fast:
            try:
                return parse_odometry(data)
            except (ValueError, struct.error, UnicodeDecodeError):
                pass  # not the layout this reader knows: let rclpy decide
        try:
            return fields_of(deserialize_message(data, Odometry))
        except Exception as error:  # rclpy raises its own types for undecodable bytes
            raise ValueError(f"undecodable Odometry bytes: {error}") from error
