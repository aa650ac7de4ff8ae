"""The replay node: a bag's messages come back unchanged under ``/replay`` (never on the live
topics unless asked for), with ``/clock``."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from bag_helpers import T0, stamp, synthetic_records, write_run_bag
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import ParameterType
from rclpy.node import Node
from rclpy.qos import QoSProfile
from ros_fixtures import RosSession, run_node_briefly
from rosgraph_msgs.msg import Clock

from kideepc_ros.core.config import ConfigError, ReplaySettings
from kideepc_ros.core.trace import STATUS_NAME, TickRecord
from kideepc_ros.nodes.common import declare_settings


def _diagnostics(session: RosSession, topic: str) -> list[TickRecord]:
    """Subscribe ``topic`` (DiagnosticArray); the list fills with the run's tick records."""
    records: list[TickRecord] = []

    def on_message(msg: DiagnosticArray) -> None:
        records.extend(TickRecord.from_values([(kv.key, kv.value) for kv in status.values])
                       for status in msg.status if status.name == STATUS_NAME)

    session.node.create_subscription(DiagnosticArray, topic, on_message,
                                     QoSProfile(depth=2000))
    return records


def test_replay_publishes_under_replay_and_never_on_the_live_topics(
        ros: RosSession, tmp_path: Path) -> None:
    records = synthetic_records(collect=5, track=40)  # 45 ticks at 20 Hz: 2.2 s of bag
    bag = tmp_path / "bag"
    counts = write_run_bag(bag, records)
    live = {name: ros.collect(kind, name) for name, kind in (
        ("/odom", Odometry), ("/cmd_vel", Twist), ("/controller/reference_path", PathMsg),
        ("/diagnostics", DiagnosticArray))}  # what a sim and controller next to it use
    odom = ros.collect(Odometry, "/replay/odom")
    cmd = ros.collect(Twist, "/replay/cmd_vel")
    paths = ros.collect(PathMsg, "/replay/controller/reference_path")
    ticks = _diagnostics(ros, "/replay/diagnostics")
    clock = ros.collect(Clock, "/clock")
    replay = ros.start("replay", f"bag:={bag}", "rate:=4.0", "publish_clock:=true",
                       "wait_for_subscribers:=1")
    done = ros.spin_until(lambda: replay.poll() is not None and len(odom) == counts["/odom"]
                          and len(ticks) == counts["/diagnostics"], timeout=60.0)
    assert done, (len(odom), len(ticks), ros.log("replay"))
    assert replay.returncode == 0, ros.log("replay")
    assert "republishing 4 topic(s) under /replay" in ros.log("replay")

    assert [m.pose.pose.position.x for m in odom] == [r.x for r in records]
    assert [(m.header.stamp.sec, m.header.stamp.nanosec) for m in odom] == [
        (stamp(r.stamp).sec, stamp(r.stamp).nanosec) for r in records]
    assert [(m.linear.x, m.angular.z) for m in cmd] == [(r.u_v, r.u_omega) for r in records]
    assert len(paths) == counts["/controller/reference_path"] == 40
    assert [t.to_values() for t in ticks] == [r.to_values() for r in records]
    stamps = [m.clock.sec * 10**9 + m.clock.nanosec for m in clock]  # /clock stays /clock
    assert stamps and stamps == sorted(stamps)
    assert T0 <= stamps[0] and stamps[-1] <= T0 + round(records[-1].stamp * 1e9) + 10**4
    assert {name: len(got) for name, got in live.items()} == dict.fromkeys(live, 0)


def test_replay_on_the_original_names_only_when_asked(ros: RosSession,
                                                      tmp_path: Path) -> None:
    records = synthetic_records(collect=5, track=10)
    bag = tmp_path / "bag"
    counts = write_run_bag(bag, records)
    cmd = ros.collect(Twist, "/cmd_vel")
    others = [ros.collect(Odometry, "/odom"), ros.collect(Twist, "/replay/cmd_vel")]
    replay = ros.start("replay", f"bag:={bag}", "rate:=4.0", "prefix:=''",
                       "topics:=['/cmd_vel']", "wait_for_subscribers:=1")
    done = ros.spin_until(lambda: replay.poll() is not None and len(cmd) == counts["/cmd_vel"],
                          timeout=60.0)
    assert done and replay.returncode == 0, (len(cmd), ros.log("replay"))
    assert "republishing 1 topic(s) on their original names" in ros.log("replay")
    assert [(m.linear.x, m.angular.z) for m in cmd] == [(r.u_v, r.u_omega) for r in records]
    assert [len(got) for got in others] == [0, 0]


def test_replay_refuses_a_truncated_bag(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    write_run_bag(bag, synthetic_records(collect=5, track=10))
    cut = tmp_path / "cut"
    shutil.copytree(bag, cut)
    data = (bag / "bag_0.mcap").read_bytes()
    (cut / "bag_0.mcap").write_bytes(data[: len(data) // 2])
    run = run_node_briefly("replay", f"bag:={cut}")
    assert run.returncode == 2, run
    assert "truncated" in run.stderr and "kideepc recover" in run.stderr
    assert "Traceback" not in run.stderr


def test_parameters_come_from_the_specs_with_typed_ranges(ros: RosSession) -> None:
    node = Node("replay", context=ros.context, cli_args=[
        "--ros-args", "-p", "bag:=b", "-p", "publish_clock:=true"])
    try:
        settings = declare_settings(node, ReplaySettings, "replay.yaml")
        assert settings == ReplaySettings(bag="b", rate=1.0, publish_clock=True,
                                          wait_for_subscribers=0, prefix="/replay", topics=[])
        wait = node.describe_parameter("wait_for_subscribers")
        assert (wait.type, wait.read_only) == (ParameterType.PARAMETER_INTEGER, True)
        assert [(r.from_value, r.to_value) for r in wait.integer_range] == [(0, 2**63 - 1)]
        assert wait.additional_constraints == ">= 0"
        assert node.describe_parameter("publish_clock").type == ParameterType.PARAMETER_BOOL
        assert node.describe_parameter("bag").additional_constraints == "required (not empty)"
    finally:
        node.destroy_node()
    out_of_range = Node("replay", context=ros.context,
                        cli_args=["--ros-args", "-p", "bag:=b", "-p", "rate:=-1.0"])
    try:  # our message (parameter, rule, unit), not rclpy's
        with pytest.raises(ConfigError, match=r"parameter 'rate' must be > 0.0 \(got -1.0"):
            declare_settings(out_of_range, ReplaySettings, "replay.yaml")
    finally:
        out_of_range.destroy_node()


def test_bad_values_exit_2_naming_the_parameter() -> None:
    for params, message in [((), "parameter 'bag' is required"),
                            (("bag:=b", "rate:=0.0"), "parameter 'rate' must be > 0.0"),
                            (("bag:=b", "rate:=2"), "parameter 'rate'"),
                            (("bag:=b", "prefix:=/replay/"), "parameter 'prefix' must be ''")]:
        run = run_node_briefly("replay", *params)
        assert run.returncode == 2 and message in run.stderr, run
        assert "Traceback" not in run.stderr


def test_unknown_topics_exit_2_naming_them(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    write_run_bag(bag, synthetic_records(collect=5, track=5))
    run = run_node_briefly("replay", f"bag:={bag}", "topics:=['/cmd_vel', '/scan']")
    assert run.returncode == 2, run
    assert "parameter 'topics': not in the bag: /scan (the bag has /cmd_vel," in run.stderr
    assert "Traceback" not in run.stderr
