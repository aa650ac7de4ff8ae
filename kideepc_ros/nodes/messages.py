"""Conversions between ROS messages and the numpy arrays of :mod:`kideepc_ros.core`.

States are ``[p_x, p_y, theta, v, omega]`` (m, m, rad, m/s, rad/s), commands ``[u_v, u_omega]``,
poses ``[p_x, p_y, theta]``. Times are seconds (float) or nanoseconds (int) of ROS time.
"""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import PoseStamped, Quaternion, Twist, TwistStamped
from nav_msgs.msg import Odometry, Path

ODOM_FRAME = "odom"
BASE_FRAME = "base_link"




def time_msg(nanoseconds: int) -> TimeMsg:
    """``builtin_interfaces/Time`` of a ROS time in nanoseconds."""
    sec, nanosec = divmod(int(nanoseconds), 1_000_000_000)
    return TimeMsg(sec=sec, nanosec=nanosec)


def stamp_seconds(stamp: TimeMsg) -> float:
    """Seconds of a ``builtin_interfaces/Time``."""
    return stamp.sec + 1e-9 * stamp.nanosec


def yaw_quaternion(yaw: float) -> Quaternion:
    """Rotation about z by ``yaw`` (rad) as a unit quaternion."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw))


def quaternion_yaw(q: Quaternion) -> float:
    """Yaw (rad, in (-pi, pi]) of a quaternion (ZYX convention); NaN stays NaN."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


QUATERNION_TOLERANCE = 0.01
"""How far from 1 the norm of an orientation quaternion may be."""


def quaternion_problem(x: float, y: float, z: float, w: float) -> str:
    """Why ``(x, y, z, w)`` is no rotation ('' if it is one): its norm is not 1."""
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(norm):
        return ""  # non-finite values are reported as such
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        return f"orientation quaternion of norm {norm:.3f}"
    return ""


def orientation_problem(q: Quaternion) -> str:
    """Why ``q`` is no rotation ('' if it is one): see :func:`quaternion_problem`."""
    return quaternion_problem(q.x, q.y, q.z, q.w)


def odometry(state: np.ndarray, stamp_ns: int, pose_std: np.ndarray | None = None,
             twist_std: np.ndarray | None = None) -> Odometry:
    """``nav_msgs/Odometry`` of a state (5,) in frame ``odom``, child ``base_link``.

    The covariances carry the measurement-noise variances (x, y, yaw; v, omega) when given.
    """
    msg = Odometry()
    msg.header.stamp = time_msg(stamp_ns)
    msg.header.frame_id = ODOM_FRAME
    msg.child_frame_id = BASE_FRAME
    x, y, theta, v, omega = (float(value) for value in state)
    msg.pose.pose.position.x = x
    msg.pose.pose.position.y = y
    msg.pose.pose.orientation = yaw_quaternion(theta)
    msg.twist.twist.linear.x = v
    msg.twist.twist.angular.z = omega
    if pose_std is not None:
        covariance = np.zeros(36)
        covariance[[0, 7, 35]] = np.square(pose_std)
        msg.pose.covariance = covariance.tolist()
    if twist_std is not None:
        covariance = np.zeros(36)
        covariance[[0, 35]] = np.square(twist_std)
        msg.twist.covariance = covariance.tolist()
    return msg


def odometry_state(msg: Odometry) -> np.ndarray:
    """``[p_x, p_y, yaw, v, omega]`` (5,) of an odometry message (yaw wrapped)."""
    pose, twist = msg.pose.pose, msg.twist.twist
    return np.array([pose.position.x, pose.position.y, quaternion_yaw(pose.orientation),
                     twist.linear.x, twist.angular.z], dtype=float)


def twist(u: np.ndarray) -> Twist:
    """``geometry_msgs/Twist`` of a command ``[u_v, u_omega]``."""
    msg = Twist()
    msg.linear.x = float(u[0])
    msg.angular.z = float(u[1])
    return msg


def twist_stamped(u: np.ndarray, stamp_ns: int, frame_id: str = BASE_FRAME) -> TwistStamped:
    """``geometry_msgs/TwistStamped`` of a command (what nav2 and ros2_control's diff drive
    use on Jazzy), stamped ``stamp_ns``, in the robot's frame."""
    msg = TwistStamped()
    msg.header.stamp = time_msg(stamp_ns)
    msg.header.frame_id = frame_id
    msg.twist = twist(u)
    return msg


def command_type(stamped: bool) -> type:
    """The ``cmd_vel`` message type: TwistStamped when ``stamped``, else Twist."""
    return TwistStamped if stamped else Twist


def twist_command(msg: Twist | TwistStamped) -> np.ndarray:
    """``[u_v, u_omega]`` of a Twist or TwistStamped (``linear.x``, ``angular.z``)."""
    twist_msg = msg.twist if isinstance(msg, TwistStamped) else msg
    return np.array([twist_msg.linear.x, twist_msg.angular.z], dtype=float)


def path(poses: np.ndarray, stamp_ns: int, step_ns: int) -> Path:
    """``nav_msgs/Path`` in frame ``odom`` of poses (n, 3); pose k stamped ``stamp + k step``."""
    return PathBuffer().fill(poses, stamp_ns, step_ns)


class PathBuffer:
    """A reusable ``nav_msgs/Path`` in frame ``odom``, refilled in place every tick: rclpy's
    message construction costs more than the refill (docs/development.md, Design figures)."""

    def __init__(self) -> None:
        self.msg = Path()
        self.msg.header.frame_id = ODOM_FRAME

    def fill(self, poses: np.ndarray, stamp_ns: int, step_ns: int) -> Path:
        """The path of poses (n, 3), pose k stamped ``stamp + k step``; valid until the next
        call (publish it before refilling)."""
        poses = np.asarray(poses, dtype=float)
        while len(self.msg.poses) < len(poses):
            pose = PoseStamped()
            pose.header.frame_id = ODOM_FRAME
            self.msg.poses.append(pose)
        del self.msg.poses[len(poses):]
        self.msg.header.stamp = time_msg(stamp_ns)
        xs, ys = poses[:, 0].tolist(), poses[:, 1].tolist()
        zs, ws = np.sin(0.5 * poses[:, 2]).tolist(), np.cos(0.5 * poses[:, 2]).tolist()
        for k, pose in enumerate(self.msg.poses):
            stamp = pose.header.stamp
            stamp.sec, stamp.nanosec = divmod(stamp_ns + k * step_ns, 1_000_000_000)
            position, orientation = pose.pose.position, pose.pose.orientation
            position.x, position.y = xs[k], ys[k]
            orientation.z, orientation.w = zs[k], ws[k]
        return self.msg


def path_waypoints(msg: Path) -> tuple[np.ndarray, np.ndarray]:
    """Times (s, relative to the first pose) (n,) and positions (n, 2) of a Path's poses."""
    stamps = np.array([stamp_seconds(p.header.stamp) for p in msg.poses], dtype=float)
    xy = np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses], dtype=float)
    return stamps - (stamps[0] if stamps.size else 0.0), xy.reshape(-1, 2)
