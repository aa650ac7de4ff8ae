"""ROS messages to Foxglove messages and plot dicts: the one job of the live view's data side.

No rclpy: every function reads messages by their fields (``msg.header.stamp.sec``, ...), so
rclpy messages and rosbags' decoded ones convert alike (the tests use the latter). Output:
``foxglove.messages`` objects (sent as protobuf) and plain dicts of numbers (sent as JSON,
for the Plot panel; NaN becomes null, which JSON has and NaN is not).
"""

from __future__ import annotations

import math
import re
from collections import deque
from typing import Any

from foxglove.messages import (
    FrameTransform,
    FrameTransforms,
    Log,
    LogLevel,
    Pose,
    PosesInFrame,
    Quaternion,
    Timestamp,
    Vector3,
)

from ..core.trace import TickRecord, status_node

ODOM_FRAME = "odom"

LOG_LEVELS = {0: LogLevel.Info, 1: LogLevel.Warning, 2: LogLevel.Error, 3: LogLevel.Warning}
"""``DiagnosticStatus`` level (OK, WARN, ERROR, STALE) -> foxglove Log level."""

TICK_FIELDS: dict[str, str] = {
    "stamp": "number", "phase": "string", "level": "integer", "tracking_step": "integer",
    "x": "number", "y": "number", "theta": "number", "v": "number", "omega": "number",
    "ref_x": "number", "ref_y": "number", "ref_theta": "number",
    "u_v": "number", "u_omega": "number", "error_m": "number",
    "solve_ms": "number", "qp_ms": "number", "work_ms": "number",
    "work_cpu_ms": "number", "jitter_ms": "number",
    "odom_age_ms": "number", "iterations": "integer", "slack_norm": "number",
    "slack_weight": "number", "model_order": "integer",
    "pe_rank": "integer", "pe_required": "integer", "failures": "integer",
    "deadline_misses": "integer", "stamp_mismatches": "integer", "stale_odom": "integer",
    "off_grid": "integer", "skipped_ticks": "integer",
}
"""The fields of a tick dict (:func:`tick_dict`) and their JSON types."""


def tick_schema() -> dict[str, Any]:
    """JSON schema of :func:`tick_dict` (numbers may be null: NaN, e.g. no reference yet)."""
    return {"type": "object", "title": "kideepc_ros/Tick",
            "properties": {name: {"type": [kind, "null"] if kind != "string" else kind}
                           for name, kind in TICK_FIELDS.items()}}


def level(status: Any) -> int:
    """A ``DiagnosticStatus`` level as an int (rclpy gives a one-byte ``bytes``)."""
    value = status.level
    return value[0] if isinstance(value, bytes | bytearray) else int(value)


def stamp_ns(stamp: Any) -> int:
    """Nanoseconds of a ``builtin_interfaces/Time``."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def timestamp(nanoseconds: int) -> Timestamp:
    """A foxglove Timestamp of ROS time in nanoseconds."""
    sec, nsec = divmod(int(nanoseconds), 1_000_000_000)
    return Timestamp(sec, nsec)


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def frame_transforms(odometry: Any) -> FrameTransforms:
    """``odom`` -> ``base_link`` (the odometry's frames) from a ``nav_msgs/Odometry``."""
    pose = odometry.pose.pose
    p, q = pose.position, pose.orientation
    return FrameTransforms(transforms=[FrameTransform(
        timestamp=timestamp(stamp_ns(odometry.header.stamp)),
        parent_frame_id=odometry.header.frame_id or ODOM_FRAME,
        child_frame_id=odometry.child_frame_id or "base_link",
        translation=Vector3(x=p.x, y=p.y, z=p.z),
        rotation=Quaternion(x=q.x, y=q.y, z=q.z, w=q.w))])


def _pose(pose: Any) -> Pose:
    p, q = pose.position, pose.orientation
    return Pose(position=Vector3(x=p.x, y=p.y, z=p.z),
                orientation=Quaternion(x=q.x, y=q.y, z=q.z, w=q.w))


class TravelledPath:
    """The robot's path so far from its odometry, thinned to one pose per ``spacing`` m and
    at most ``limit`` poses (the oldest go first).

    A jump of more than ``reset_distance`` (a re-based odometry frame) starts a new path.
    """

    def __init__(self, spacing: float = 0.01, limit: int = 20_000,
                 reset_distance: float = 1.0) -> None:
        self.spacing = spacing
        self.reset_distance = reset_distance
        self._poses: deque[Any] = deque(maxlen=limit)
        self._last: tuple[float, float] | None = None
        self._frame = ODOM_FRAME
        self._stamp = 0

    def __len__(self) -> int:
        return len(self._poses)

    def add(self, odometry: Any) -> bool:
        """Take an odometry message; True when its pose was appended (the path changed)."""
        position = odometry.pose.pose.position
        x, y = float(position.x), float(position.y)
        if not (math.isfinite(x) and math.isfinite(y)):
            return False
        self._stamp = stamp_ns(odometry.header.stamp)
        self._frame = odometry.header.frame_id or ODOM_FRAME
        if self._last is not None:
            distance = math.hypot(x - self._last[0], y - self._last[1])
            if distance > self.reset_distance:
                self._poses.clear()
            elif distance < self.spacing:
                return False
        self._last = (x, y)
        self._poses.append(_pose(odometry.pose.pose))
        return True

    def message(self) -> PosesInFrame:
        """The path as a foxglove PosesInFrame (stamped with the newest pose's odometry)."""
        return PosesInFrame(timestamp=timestamp(self._stamp), frame_id=self._frame,
                            poses=list(self._poses))


def statuses(diagnostics: Any, controller: str) -> list[Any]:
    """The statuses of controller ``controller`` (fully qualified node name) in a
    ``diagnostic_msgs/DiagnosticArray``."""
    return [s for s in diagnostics.status if status_node(s.name) == controller]


def tick_record(status: Any) -> TickRecord:
    """The :class:`TickRecord` a controller's ``DiagnosticStatus`` carries."""
    return TickRecord.from_values([(kv.key, kv.value) for kv in status.values])


def tick_dict(status: Any) -> dict[str, Any]:
    """A controller tick for the Plot panel: the fields of :data:`TICK_FIELDS` (numbers; NaN
    as None) with ``error_m`` the distance robot - reference (None while not tracking)."""
    record = tick_record(status)
    error = math.hypot(record.x - record.ref_x, record.y - record.ref_y)
    values: dict[str, Any] = {"level": level(status), "error_m": error}
    out: dict[str, Any] = {}
    for name, kind in TICK_FIELDS.items():
        value = values[name] if name in values else getattr(record, name)
        if kind == "number":
            out[name] = _finite(float(value))
        elif kind == "integer":
            out[name] = int(value)
        else:
            out[name] = str(value)
    return out


def log_message(stamp: int, severity: int, name: str, message: str) -> Log:
    """A foxglove Log at ROS time ``stamp`` (ns), ``severity`` a ``DiagnosticStatus`` level."""
    return Log(timestamp=timestamp(stamp), level=LOG_LEVELS.get(severity, LogLevel.Unknown),
               message=message, name=name)


_NUMBER = re.compile(r"\d+(\.\d*)?")


class DiagnosticLog:
    """Which diagnostics become log lines: a status whose level or message changed (numbers
    aside: ``collecting data 12/200`` and ``13/200`` are one message), and each status again
    every ``heartbeat`` seconds of ROS time (the controller reports every tick, 20 a second:
    all of them would bury the log)."""

    def __init__(self, heartbeat: float = 5.0) -> None:
        self.heartbeat = heartbeat
        self._last: dict[str, tuple[int, str, float]] = {}

    def logs(self, diagnostics: Any) -> list[Log]:
        """The Log messages for a ``DiagnosticArray`` (maybe none)."""
        out = []
        now = stamp_ns(diagnostics.header.stamp)
        for status in diagnostics.status:
            severity, text = level(status), str(status.message)
            kind = _NUMBER.sub("#", text)
            previous = self._last.get(status.name)
            if (previous is None or previous[:2] != (severity, kind)
                    or (now - previous[2]) * 1e-9 >= self.heartbeat):
                self._last[status.name] = (severity, kind, now)
                detail = _summary(status)
                out.append(log_message(now, severity, status.name,
                                       f"{text}{' | ' + detail if detail else ''}"))
        return out


def _summary(status: Any) -> str:
    """The figures worth a log line of a controller's status ('' for another node's)."""
    if status_node(status.name) is None:
        return ""
    r = tick_record(status)
    return (f"phase {r.phase}, solve {r.solve_ms:.2f} ms, work {r.work_ms:.2f} ms, PE rank "
            f"{r.pe_rank}/{r.pe_required}, failures {r.failures}, deadline misses "
            f"{r.deadline_misses}")
