"""Odometry read from its CDR bytes by offsets: the same fields as rclpy's message."""

import math

import numpy as np
import pytest
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message

from kideepc_ros.nodes.odometry_cdr import OdometryReader, fields_of, parse_odometry


def message(rng: np.random.Generator, frame: str, child: str, q=None) -> Odometry:
    msg = Odometry()
    msg.header.stamp.sec = int(rng.integers(0, 2**31 - 1))
    msg.header.stamp.nanosec = int(rng.integers(0, 10**9))
    msg.header.frame_id, msg.child_frame_id = frame, child
    pose, twist = msg.pose.pose, msg.twist.twist
    pose.position.x, pose.position.y, pose.position.z = rng.normal(size=3) * 10
    yaw = rng.uniform(-math.pi, math.pi)
    pose.orientation.z, pose.orientation.w = (q if q is not None
                                              else (math.sin(yaw / 2), math.cos(yaw / 2)))
    msg.pose.covariance = rng.normal(size=36)
    twist.linear.x, twist.linear.y, twist.angular.z = rng.normal(size=3)
    msg.twist.covariance = rng.normal(size=36)
    return msg


@pytest.mark.parametrize("frame, child", [("odom", "base_link"), ("", ""), ("o", "b"),
                                          ("robot3/odom", "robot3/base_footprint"),
                                          ("ódom", "bäse")])
def test_fields_equal_the_deserialised_message(frame, child):
    rng = np.random.default_rng(len(frame) + 7 * len(child))
    for _ in range(20):
        msg = message(rng, frame, child)
        fast, slow = parse_odometry(serialize_message(msg)), fields_of(msg)
        assert (fast.stamp_ns, fast.frame_id, fast.orientation_problem) == (
            slow.stamp_ns, slow.frame_id, slow.orientation_problem)
        np.testing.assert_array_equal(fast.state, slow.state)


def test_a_bad_quaternion_and_nan_are_read_as_they_are():
    rng = np.random.default_rng(1)
    bad = parse_odometry(serialize_message(message(rng, "odom", "base_link", q=(0.0, 0.5))))
    assert "norm 0.500" in bad.orientation_problem
    msg = message(rng, "odom", "base_link")
    msg.twist.twist.linear.x = math.nan
    assert math.isnan(parse_odometry(serialize_message(msg)).state[3])


def test_the_reader_refuses_what_is_not_odometry():
    reader = OdometryReader()
    assert reader.fast
    data = serialize_message(message(np.random.default_rng(2), "odom", "base_link"))
    with pytest.raises(ValueError):
        reader.read(data[:40])
    with pytest.raises(ValueError):
        reader.read(b"")
