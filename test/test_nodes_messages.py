"""Message contents of a short sim-clock run: odometry, commands, paths, diagnostics, and a
reference received on ~/reference."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry, Path
from rclpy.serialization import deserialize_message, serialize_message
from ros_fixtures import RosSession, ros_session

from kideepc_ros.core.model import wrap_angle
from kideepc_ros.core.params import load_controller_settings
from kideepc_ros.core.trace import STATUS_NAME, TickRecord
from kideepc_ros.nodes.messages import path, quaternion_yaw, stamp_seconds
from kideepc_ros.nodes.path_cdr import PathSerializer

SETTINGS = load_controller_settings()
TS = SETTINGS.sample_time
TRACKING_TICKS = 30
MIN_ODOMETRY = 50
MIN_OVERLAP = 20
"""Odometry messages the probe must see inside the ticks it saw (see :func:`_overlap`)."""


def _step(msg: Odometry) -> int:
    return round(stamp_seconds(msg.header.stamp) / TS)


def _overlap(odoms: list[Odometry], records: list[tuple[bytes, TickRecord]]) -> int:
    """The odometry messages stamped within the ticks whose diagnostics the probe received
    (it may discover the controller's diagnostics and the sim's odometry at different
    times: the two streams overlap only from the later of the two)."""
    if not records:
        return 0
    first, last = round(records[0][1].stamp / TS), round(records[-1][1].stamp / TS)
    return sum(first <= _step(m) <= last for m in odoms)


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """ugv_sim + controller in sim clock until TRACKING_TICKS tracking ticks, all topics
    recorded by the probe; the session stays up for the tests that follow."""
    with ros_session(tmp_path_factory.mktemp("messages")) as ros:
        topics = {
            "odom": ros.collect(Odometry, "odom"),
            "cmd_vel": ros.collect(Twist, "cmd_vel"),
            "predicted": ros.collect(Path, "/controller/predicted_path"),
            "reference": ros.collect(Path, "/controller/reference_path"),
            "diagnostics": ros.collect(DiagnosticArray, "/diagnostics"),
        }
        records = ros.collect_records()
        # Controller first, and the probe matched with it, so the probe sees every tick
        # (the sim starts stepping as soon as it sees the controller).
        ros.start("controller", "clock_mode:=sim", "use_sim_time:=true")
        ros.wait_subscriptions_matched(alive=("controller",), skip=("/odom",))
        ros.start("ugv_sim", "clock_mode:=sim", "step_timeout:=30.0")
        # The probe may discover the sim (odometry) only after some steps: the loop goes on
        # until it has seen enough of both, at the same ticks.
        finished = ros.spin_until(
            lambda: bool(records) and records[-1][1].tracking_step >= TRACKING_TICKS
            and len(topics["odom"]) >= MIN_ODOMETRY
            and _overlap(topics["odom"], records) >= MIN_OVERLAP, timeout=300.0,
            alive=("ugv_sim", "controller"))
        assert finished, ros.logs()
        yield {"ros": ros, "records": records, **topics}


def test_odometry_frames_quaternion_and_twist(run: dict[str, Any]) -> None:
    odoms: list[Odometry] = run["odom"]
    records = {round(r.stamp / TS): r for _, r in run["records"]}
    assert len(odoms) >= MIN_ODOMETRY
    matched = 0
    for msg in odoms:
        assert msg.header.frame_id == "odom" and msg.child_frame_id == "base_link"
        q = msg.pose.pose.orientation
        assert math.isclose(q.x**2 + q.y**2 + q.z**2 + q.w**2, 1.0, rel_tol=1e-12)
        assert q.x == 0.0 and q.y == 0.0
        stamp = stamp_seconds(msg.header.stamp)
        step = round(stamp / TS)
        assert math.isclose(stamp, step * TS, abs_tol=1e-6), "sim-clock stamps are k Ts"
        record = records.get(step)
        if record is not None:  # the state the controller used at that tick
            matched += 1
            assert msg.pose.pose.position.x == record.x
            assert msg.twist.twist.linear.x == record.v
            assert msg.twist.twist.angular.z == record.omega
            assert abs(wrap_angle(quaternion_yaw(q) - record.theta)) < 1e-9
    # The probe may miss the first ticks' diagnostics (the controller's writer matches the
    # probe a little after the probe sees it): every odometry inside the ticks it did see
    # must match its tick's state. The run went on until there were MIN_OVERLAP of those.
    covered = [m for m in odoms if min(records) <= _step(m) <= max(records)]
    assert len(covered) >= MIN_OVERLAP, (
        f"the probe saw {len(covered)} odometry messages inside the ticks it saw (steps "
        f"{min(records)}..{max(records)}), fewer than the run waited for")
    assert matched >= len(covered) - 2, (matched, len(covered))
    assert max(m.twist.twist.linear.x for m in odoms) > 0.1, "the robot moved"


def test_commands_finite_bounded_and_as_recorded(run: dict[str, Any]) -> None:
    commands: list[Twist] = run["cmd_vel"]
    ticks = [r for _, r in run["records"]]
    assert len(commands) >= len(ticks) - 1
    for msg in commands:
        values = [msg.linear.x, msg.angular.z]
        assert all(math.isfinite(v) and -1.0 <= v <= 1.0 for v in values)
        assert msg.linear.y == msg.linear.z == msg.angular.x == msg.angular.y == 0.0
    # Command i answers tick i (nothing is lost on localhost with reliable QoS).
    for msg, record in zip(commands, ticks, strict=False):
        assert (msg.linear.x, msg.angular.z) == (record.u_v, record.u_omega)


def test_paths_frame_and_length(run: dict[str, Any]) -> None:
    ticks = {round(r.stamp / TS): r for _, r in run["records"] if r.phase == "tracking"}
    for key in ("predicted", "reference"):
        paths: list[Path] = run[key]
        assert len(paths) >= TRACKING_TICKS - 1, key
        for msg in paths:
            assert msg.header.frame_id == "odom"
            assert len(msg.poses) == SETTINGS.horizon + 1
            start = stamp_seconds(msg.header.stamp)
            for k, pose in enumerate(msg.poses):
                assert pose.header.frame_id == "odom"
                assert math.isclose(stamp_seconds(pose.header.stamp), start + k * TS,
                                    abs_tol=1e-6)
            record = ticks.get(round(start / TS))
            if record is None:
                continue
            first = msg.poses[0].pose.position
            if key == "predicted":  # k = 0 is the measured pose
                assert math.isclose(first.x, record.x, abs_tol=1e-6)
            else:  # k = 0 is the reference pose of the tick
                assert math.isclose(first.x, record.ref_x, abs_tol=1e-9)
                assert math.isclose(first.y, record.ref_y, abs_tol=1e-9)


def test_diagnostics_carry_the_tick_record(run: dict[str, Any]) -> None:
    arrays: list[DiagnosticArray] = run["diagnostics"]
    keys = [f.name for f in dataclasses.fields(TickRecord)]
    statuses = [s for a in arrays for s in a.status]
    assert statuses and all(s.name == STATUS_NAME for s in statuses)
    for array, status in zip(arrays, statuses, strict=True):
        assert [kv.key for kv in status.values] == keys
        record = TickRecord.from_values([(kv.key, kv.value) for kv in status.values])
        assert math.isclose(stamp_seconds(array.header.stamp), record.stamp, abs_tol=1e-9)
        assert status.level == DiagnosticStatus.OK or (
            status.level == DiagnosticStatus.WARN and "tick work" in status.message), (
            status.message)
        assert record.phase in ("collecting", "tracking")
        assert record.method == "kideepc"
    records = [TickRecord.from_values([(kv.key, kv.value) for kv in s.values])
               for s in statuses]
    first = next(r for r in records if r.phase == "tracking")
    assert first.pe_required == 2 * (SETTINGS.window + 2)
    assert first.pe_rank == first.pe_required, "the collected data are persistently exciting"
    last = records[-1]
    assert last.solved and last.success and last.iterations >= 1 and last.solve_ms > 0.0
    assert last.stamp_mismatches == 0


def test_reference_from_a_path_message(run: dict[str, Any]) -> None:
    ros: RosSession = run["ros"]
    publisher = ros.node.create_publisher(Path, "/controller/reference", 10)
    ros.wait_matched(publisher)
    path = Path()
    path.header.frame_id = "odom"
    start = np.array([5.0, -3.0])
    for i in range(41):  # a straight line along +y at 0.2 m/s, one pose a second
        pose = PoseStamped()
        pose.header.stamp = Time(sec=100 + i)
        pose.pose.position.x, pose.pose.position.y = float(start[0]), float(start[1] + 0.2 * i)
        path.poses.append(pose)
    seen = len(run["reference"])
    publisher.publish(path)
    references: list[Path] = run["reference"]

    def follows_new_reference() -> bool:
        return any(abs(p.poses[0].pose.position.x - start[0]) < 1e-9 for p in references[seen:])

    assert ros.spin_until(follows_new_reference, timeout=60.0, alive=("controller",))
    new = next(p for p in references[seen:] if abs(p.poses[0].pose.position.x - start[0]) < 1e-9)
    ys = [p.pose.position.y for p in new.poses]
    assert math.isclose(ys[0], start[1], abs_tol=1e-9)
    assert np.allclose(np.diff(ys), 0.2 * TS), "timing from the poses' stamps"
    yaw = quaternion_yaw(new.poses[5].pose.orientation)
    assert math.isclose(yaw, math.pi / 2, abs_tol=1e-9), "heading from the tangent"


def test_path_serializer_matches_rclpy() -> None:
    """The raw-published Path bytes decode to the message rclpy would have built."""
    rng = np.random.default_rng(3)
    for length in (1, 2, SETTINGS.horizon + 1, 200):
        serializer = PathSerializer(length)
        assert serializer.fast, length
        for _ in range(3):
            poses = rng.normal(scale=5.0, size=(length, 3))
            stamp = int(rng.integers(0, 2**31 - 1)) * 1_000_000_000 + int(rng.integers(0, 10**9))
            data = serializer.serialize(poses, stamp, 50_000_000)
            assert deserialize_message(data, Path) == path(poses, stamp, 50_000_000)
            assert len(data) == len(serialize_message(path(poses, stamp, 50_000_000)))
