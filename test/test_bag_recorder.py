"""The recorder node with publishers in this process: what was sent is what two independent
readers get back; SIGKILL loses at most about one flush period; an existing path is refused;
a full disk (``ulimit -f``: writes past the limit fail with EFBIG) ends it with one line."""

from __future__ import annotations

import math
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Twist
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import ParameterType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_fixtures import RosSession, run_node_briefly
from rosbags.highlevel import AnyReader
from std_msgs.msg import Int32, String

from kideepc_ros.bag import BagError, check_bag, jazzy_typestore, read_messages
from kideepc_ros.cli import main
from kideepc_ros.core.config import RecorderSettings
from kideepc_ros.core.params import config_dir
from kideepc_ros.core.trace import STATUS_NAME, TickRecord
from kideepc_ros.launch import processes
from kideepc_ros.nodes.common import declare_settings

COUNT = 40
FLUSH_PERIOD = 1.0
LOSS_MARGIN = 0.5
"""Seconds beyond the flush period a SIGKILL may cost (delivery, a late timer on 2 cores)."""


def _messages(i: int) -> dict[str, Any]:
    odom = Odometry()
    odom.header.stamp.sec, odom.header.stamp.nanosec = 1000 + i, 7 * i
    odom.header.frame_id = "odom"
    odom.pose.pose.position.x = float(i)
    cmd = Twist()
    cmd.linear.x, cmd.angular.z = 0.01 * i, -0.02 * i
    path = PathMsg()
    path.header.frame_id = "odom"
    for k in range(3):
        pose = PoseStamped()
        pose.pose.position.x = float(i + k)
        path.poses.append(pose)
    status = DiagnosticStatus(name=STATUS_NAME, values=[
        KeyValue(key=k, value=v) for k, v in TickRecord(stamp=0.05 * i, tracking_step=i,
                                                        x=float(i)).to_values()])
    return {"/odom": odom, "/cmd_vel": cmd, "/controller/reference_path": path,
            "/diagnostics": DiagnosticArray(status=[status]), "/chatter": String(data=f"hi {i}"),
            "/counter": Int32(data=i)}


def test_recorded_bag_matches_what_was_sent(ros: RosSession, tmp_path: Path) -> None:
    bag = tmp_path / "run" / "bag"
    recorder = ros.start("recorder", f"output:={bag}",
                         "topics:=['/chatter:std_msgs/msg/String', '/counter']")
    types = {"/odom": Odometry, "/cmd_vel": Twist, "/controller/reference_path": PathMsg,
             "/diagnostics": DiagnosticArray, "/chatter": String, "/counter": Int32}
    best_effort = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
    publishers = {name: ros.node.create_publisher(kind, name, best_effort if name == "/chatter"
                                                  else QoSProfile(depth=100))
                  for name, kind in types.items()}
    for publisher in publishers.values():
        ros.wait_matched(publisher, alive=("recorder",))
    sent = [_messages(i) for i in range(COUNT)]
    for messages in sent:
        for name, msg in messages.items():
            publishers[name].publish(msg)
        time.sleep(0.005)  # a steady stream, not one burst (paces the best-effort topic)
    for name, publisher in publishers.items():
        if name != "/chatter":
            assert publisher.wait_for_all_acked(Duration(seconds=5)), name
    os.killpg(recorder.pid, signal.SIGTERM)  # SIGTERM as from a supervisor; SIGINT in demos
    assert recorder.wait(timeout=30) == 0, ros.log("recorder")

    with AnyReader([bag]) as reader:  # rosbags: metadata.yaml + embedded definitions
        connections = {c.topic: c for c in reader.connections}
        got = {name: [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages([c])]
               for name, c in connections.items()}
    assert set(connections) == set(types)
    for name in ("/odom", "/cmd_vel", "/controller/reference_path", "/diagnostics", "/counter"):
        assert connections[name].msgcount == COUNT == len(got[name]), name
        assert connections[name].digest == jazzy_typestore().hash_rihs01(connections[name].msgtype)
    assert [(m.header.stamp.sec, m.header.stamp.nanosec, m.pose.pose.position.x)
            for m in got["/odom"]] == [(1000 + i, 7 * i, float(i)) for i in range(COUNT)]
    assert [m.angular.z for m in got["/cmd_vel"]] == [-0.02 * i for i in range(COUNT)]
    assert [m.data for m in got["/counter"]] == list(range(COUNT))  # type found by discovery
    assert [[p.pose.position.x for p in m.poses] for m in got["/controller/reference_path"]] == [
        [float(i + k) for k in range(3)] for i in range(COUNT)]
    records = [TickRecord.from_values([(kv.key, kv.value) for kv in m.status[0].values])
               for m in got["/diagnostics"]]
    assert [(r.tracking_step, r.x) for r in records] == [(i, float(i)) for i in range(COUNT)]
    chatter = [int(m.data.split()[1]) for m in got["/chatter"]]  # best effort: in order,
    assert chatter == sorted(set(chatter)) and len(chatter) >= COUNT - 2  # rare loss allowed
    qos = {n: c.ext.offered_qos_profiles[0].reliability.name for n, c in connections.items()}
    assert qos["/chatter"] == "BEST_EFFORT" and qos["/odom"] == "RELIABLE"

    with next(bag.glob("*.mcap")).open("rb") as stream:  # the mcap library + mcap_ros2
        decoded = list(make_reader(stream, decoder_factories=[DecoderFactory()])
                       .iter_decoded_messages(topics=["/odom"]))
    assert [d.pose.pose.position.x for _, _, _, d in decoded] == [float(i) for i in range(COUNT)]
    for _, channel, message, _ in decoded:
        assert channel.metadata["topic_type_hash"] == connections["/odom"].digest
        assert 0 < message.publish_time <= message.log_time + 10**8  # send <= receive (+skew)
        assert message.log_time - message.publish_time < 30 * 10**9


def test_sigkill_loses_at_most_one_flush_period(ros: RosSession, tmp_path: Path) -> None:
    bag = tmp_path / "killed"
    recorder = ros.start("recorder", f"output:={bag}", f"flush_period:={FLUSH_PERIOD}")
    publisher = ros.node.create_publisher(Odometry, "/odom", QoSProfile(depth=100))
    ros.wait_matched(publisher, alive=("recorder",))
    sent: list[float] = []
    period, start = 0.02, time.monotonic()
    for i in range(int(3.3 / period)):  # 3.3 s at 50 Hz, then the recorder dies mid-stream
        msg = Odometry()
        msg.pose.pose.position.x = float(i)
        publisher.publish(msg)
        sent.append(time.monotonic())
        time.sleep(max(0.0, start + (i + 1) * period - time.monotonic()))
    os.killpg(recorder.pid, signal.SIGKILL)
    killed_at = time.monotonic()
    recorder.wait(timeout=10)

    try:
        check_bag(bag)
        raise AssertionError("a killed recorder left a closed bag")
    except BagError as error:
        assert "not closed" in str(error) and "kideepc recover" in str(error)
    new = tmp_path / "recovered"
    assert main(["recover", str(bag), "--out", str(new)]) == 0
    check_bag(new)
    got = [int(m.msg.pose.pose.position.x) for m in read_messages(new, ["/odom"])]
    assert got == list(range(len(got))), "recovered messages must be a gap-free prefix"
    with next(new.glob("*.mcap")).open("rb") as stream:
        assert make_reader(stream).get_summary().statistics.message_count == len(got)
    lost_seconds = killed_at - sent[len(got)] if len(got) < len(sent) else 0.0
    print(f"SIGKILL: sent {len(sent)}, recovered {len(got)}, lost {len(sent) - len(got)} "
          f"= the last {lost_seconds:.2f} s")
    assert len(got) > 0
    assert lost_seconds <= FLUSH_PERIOD + LOSS_MARGIN, (len(sent), len(got), lost_seconds)


FILE_LIMIT = 1 << 20
"""RLIMIT_FSIZE of the recorder in the full-disk test (bytes)."""

WITH_FILE_LIMIT = ("import os, resource, sys\n"
                   "limit = int(sys.argv[1])\n"
                   "resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))\n"
                   "os.execv(sys.argv[2], sys.argv[2:])\n")
"""Runs a command with ``ulimit -f`` in bytes (Python ignores SIGXFSZ: writes get EFBIG)."""


def test_full_disk_stops_with_one_line_and_a_recoverable_bag(ros: RosSession,
                                                             tmp_path: Path) -> None:
    bag = tmp_path / "full"
    command = [sys.executable, "-c", WITH_FILE_LIMIT, str(FILE_LIMIT), *processes.node_command(
        "recorder", ["-p", f"output:={bag}", "-p", "flush_period:=0.2",
                     "-p", "topics:=['/chatter:std_msgs/msg/String']"])]
    recorder = ros.children["recorder"] = processes.start(command, ros.env,
                                                          tmp_path / "recorder.log")
    publisher = ros.node.create_publisher(String, "/chatter", QoSProfile(depth=100))
    ros.wait_matched(publisher, alive=("recorder",))
    sent = 0
    deadline = time.monotonic() + 60.0
    while recorder.poll() is None and time.monotonic() < deadline:  # ~1 MB/s: full in ~1 s
        publisher.publish(String(data=f"{sent:08d} " + "x" * 10_000))
        sent += 1
        ros.executor.spin_once(timeout_sec=0.01)
    assert recorder.wait(timeout=30) == 1, ros.log("recorder")

    log = ros.log("recorder")
    errors = [line for line in log.splitlines() if "ERROR" in line]
    assert len(errors) == 1 and "Traceback" not in log, log
    assert f"writing {bag / 'full_0.mcap'} failed: File too large (EFBIG)" in errors[0], log
    assert "MiB free" in errors[0] and f"kideepc recover {bag}" in errors[0]
    assert (bag / "full_0.mcap").stat().st_size <= FILE_LIMIT
    assert not (bag / "metadata.yaml").exists()
    new = tmp_path / "recovered"
    assert main(["recover", str(bag), "--out", str(new)]) == 0
    got = [int(m.msg.data.split()[0]) for m in read_messages(new, ["/chatter"])]
    assert 0 < len(got) < sent and got == list(range(len(got))), (sent, got)


def test_existing_output_is_refused(tmp_path: Path) -> None:
    existing = tmp_path / "bag"
    existing.mkdir()
    (existing / "keep.txt").write_text("precious")
    run = run_node_briefly("recorder", f"output:={existing}")
    assert run.returncode == 2, run
    assert "never overwritten" in run.stderr and str(existing) in run.stderr
    assert "Traceback" not in run.stderr
    assert [p.name for p in existing.iterdir()] == ["keep.txt"]


def test_parameters_come_from_the_specs_with_typed_ranges(ros: RosSession) -> None:
    """The packaged recorder.yaml is a params file rcl reads; ranges are typed, read-only."""
    node = Node("recorder", context=ros.context, cli_args=[
        "--ros-args", "--params-file", str(config_dir() / "recorder.yaml"),
        "-p", "flush_period:=0.5", "-p", "topics:=['/chatter']"])
    try:
        settings = declare_settings(node, RecorderSettings, "recorder.yaml")
        assert settings == RecorderSettings(output="", flush_period=0.5, topics=["/chatter"])
        flush = node.describe_parameter("flush_period")
        assert (flush.type, flush.read_only) == (ParameterType.PARAMETER_DOUBLE, True)
        assert [(r.from_value, r.to_value) for r in flush.floating_point_range] == [
            (0.0, math.inf)]  # ROS ranges are closed: "> 0" is in the text and our check
        assert flush.additional_constraints == "> 0.0" and "[s]" in flush.description
        topics = node.describe_parameter("topics")
        assert topics.type == ParameterType.PARAMETER_STRING_ARRAY
        assert not topics.floating_point_range and not topics.integer_range
        result = node.set_parameters([Parameter("flush_period", value=2.0)])[0]
        assert not result.successful and "read-only" in result.reason
    finally:
        node.destroy_node()
    unset = Node("recorder", context=ros.context, cli_args=[
        "--ros-args", "--params-file", str(config_dir() / "recorder.yaml")])
    try:  # "topics: []" in a params file is an unset array for rcl: the default, []
        assert declare_settings(unset, RecorderSettings, "recorder.yaml").topics == []
    finally:
        unset.destroy_node()
