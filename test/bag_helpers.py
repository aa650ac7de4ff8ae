"""Synthetic runs and bags for the bag tests (no ROS: messages serialised with rosbags)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability
from rosbags.interfaces import QosTime as T

from kideepc_ros.bag import BagWriter, jazzy_typestore, topic_from_type
from kideepc_ros.core import metrics
from kideepc_ros.core.trace import STATUS_NAME, TickRecord

INFINITE = T(9223372036, 854775807)
RELIABLE = Qos(QosHistory.UNKNOWN, 0, QosReliability.RELIABLE, QosDurability.VOLATILE, INFINITE,
               INFINITE, QosLiveliness.AUTOMATIC, INFINITE, False)
BEST_EFFORT = RELIABLE._replace(reliability=QosReliability.BEST_EFFORT)

TYPES = {"/odom": "nav_msgs/msg/Odometry", "/cmd_vel": "geometry_msgs/msg/Twist",
         "/controller/reference_path": "nav_msgs/msg/Path",
         "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"}
T0 = 1_700_000_000 * 10**9
"""Receive time of the first synthetic message (ns)."""


def _t(name: str) -> Any:
    return jazzy_typestore().types[name]


def stamp(seconds: float) -> Any:
    sec = math.floor(seconds)
    return _t("builtin_interfaces/msg/Time")(sec=sec, nanosec=round((seconds - sec) * 1e9))


def header(seconds: float, frame: str = "odom") -> Any:
    return _t("std_msgs/msg/Header")(stamp=stamp(seconds), frame_id=frame)


def serialize(msg: Any) -> bytes:
    return bytes(jazzy_typestore().serialize_cdr(msg, msg.__msgtype__))


def odometry(seconds: float, x: float, y: float) -> Any:
    point = _t("geometry_msgs/msg/Point")(x=x, y=y, z=0.0)
    quat = _t("geometry_msgs/msg/Quaternion")(x=0.0, y=0.0, z=0.0, w=1.0)
    pose = _t("geometry_msgs/msg/Pose")(position=point, orientation=quat)
    vec = _t("geometry_msgs/msg/Vector3")
    twist = _t("geometry_msgs/msg/Twist")(linear=vec(x=0.0, y=0.0, z=0.0),
                                          angular=vec(x=0.0, y=0.0, z=0.0))
    return _t("nav_msgs/msg/Odometry")(
        header=header(seconds), child_frame_id="base_link",
        pose=_t("geometry_msgs/msg/PoseWithCovariance")(pose=pose, covariance=np.zeros(36)),
        twist=_t("geometry_msgs/msg/TwistWithCovariance")(twist=twist, covariance=np.zeros(36)))


def twist(v: float, omega: float) -> Any:
    vec = _t("geometry_msgs/msg/Vector3")
    return _t("geometry_msgs/msg/Twist")(linear=vec(x=v, y=0.0, z=0.0),
                                         angular=vec(x=0.0, y=0.0, z=omega))


def path(seconds: float, points: Sequence[tuple[float, float]]) -> Any:
    quat = _t("geometry_msgs/msg/Quaternion")(x=0.0, y=0.0, z=0.0, w=1.0)
    poses = [_t("geometry_msgs/msg/PoseStamped")(header=header(seconds), pose=_t(
        "geometry_msgs/msg/Pose")(position=_t("geometry_msgs/msg/Point")(x=x, y=y, z=0.0),
                                  orientation=quat)) for x, y in points]
    return _t("nav_msgs/msg/Path")(header=header(seconds), poses=poses)


def diagnostics(seconds: float, record: TickRecord) -> Any:
    kv = _t("diagnostic_msgs/msg/KeyValue")
    status = _t("diagnostic_msgs/msg/DiagnosticStatus")(
        level=0, name=STATUS_NAME, message=record.phase, hardware_id="kideepc",
        values=[kv(key=k, value=v) for k, v in record.to_values()])
    return _t("diagnostic_msgs/msg/DiagnosticArray")(header=header(seconds, ""),
                                                     status=[status])


def synthetic_records(method: str = "kideepc", collect: int = 20, track: int = 200,
                      noise: float = 0.03, fail_every: int = 0, seed: int = 0
                      ) -> list[TickRecord]:
    """A run at 20 Hz: ``collect`` collecting ticks, then ``track`` tracking ticks on a circle
    with a position error of about ``noise`` m and a failed solve every ``fail_every`` ticks."""
    rng = np.random.default_rng(seed)
    records, deadline_misses = [], 0
    for k in range(collect + track):
        t = 0.05 * k
        if k < collect:
            records.append(TickRecord(stamp=t, phase="collecting", method=method, x=0.1 * t,
                                      y=0.0, u_v=0.4, u_omega=0.1 * math.sin(t)))
            continue
        step = k - collect
        angle = 0.05 * step
        ref = (math.cos(angle), math.sin(angle))
        fail = fail_every > 0 and step % fail_every == fail_every - 1
        deadline_misses += step % 50 == 49
        records.append(TickRecord(
            stamp=t, phase="tracking", method=method, tracking_step=step,
            x=ref[0] + noise * rng.standard_normal(), y=ref[1] + noise * rng.standard_normal(),
            ref_x=ref[0], ref_y=ref[1], u_v=0.5 + 0.05 * rng.standard_normal(),
            u_omega=0.5 + 0.05 * rng.standard_normal(), solved=True, success=not fail,
            solve_ms=float(rng.uniform(2.0, 9.0)), work_ms=float(rng.uniform(3.0, 12.0)),
            jitter_ms=float(rng.uniform(0.0, 1.5)), failures=0, deadline_misses=deadline_misses,
            stamp_mismatches=1 if step > 100 else 0))
    return records


def expected_metrics(records: Sequence[TickRecord], method: str) -> dict[str, Any]:
    """core.metrics.summarize over the tracking ticks, computed without the report package."""
    ticks = [r for r in records if r.phase == "tracking"]
    return metrics.error_metrics(
        method, np.array([[r.x, r.y] for r in ticks]),
        np.array([[r.ref_x, r.ref_y] for r in ticks]),
        np.array([[r.u_v, r.u_omega] for r in ticks]),
        np.array([r.solved and not r.success for r in ticks]),
        np.array([r.solve_ms / 1e3 for r in ticks]))


def write_run_bag(bag: Path, records: Sequence[TickRecord], topics: Sequence[str] = tuple(TYPES),
                  chunk_size: int = 1 << 20) -> dict[str, int]:
    """A bag as a run leaves it: per tick odom, cmd_vel, reference path and diagnostics."""
    with BagWriter(bag, chunk_size=chunk_size) as writer:
        for name in topics:
            writer.add_topic(topic_from_type(name, TYPES[name], [RELIABLE]))
        for r in records:
            t = T0 + round(r.stamp * 1e9)
            messages = {"/odom": odometry(r.stamp, r.x, r.y),
                        "/cmd_vel": twist(r.u_v, r.u_omega),
                        "/diagnostics": diagnostics(r.stamp, r)}
            if r.phase == "tracking":  # as the controller: only while solving
                ref = (r.ref_x, r.ref_y)
                messages["/controller/reference_path"] = path(r.stamp, [ref, ref])
            for offset, name in enumerate(topics):
                if name in messages:
                    writer.write(name, serialize(messages[name]), t + offset * 1000)
        return writer.counts
