"""``kideepc view`` without ROS: the conversions to Foxglove messages and plot dicts, the
silent-topic line, the shipped layout and the command's ``--layout``."""

from __future__ import annotations

import json
import math

import pytest
from bag_helpers import diagnostics, odometry
from foxglove.messages import FrameTransforms, Log, PosesInFrame

from kideepc_ros.cli import main
from kideepc_ros.core.trace import TickRecord
from kideepc_ros.view import LIVE_TOPICS, layout_path
from kideepc_ros.view.activity import TopicActivity
from kideepc_ros.view.convert import (
    TICK_FIELDS,
    DiagnosticLog,
    TravelledPath,
    frame_transforms,
    statuses,
    tick_dict,
    tick_schema,
)


def _record(**fields: object) -> TickRecord:
    base = dict(stamp=12.5, phase="tracking", method="kideepc", tracking_step=3, x=1.0, y=2.0,
                theta=0.1, v=0.3, omega=-0.2, ref_x=1.3, ref_y=2.4, ref_theta=0.1, u_v=0.31,
                u_omega=-0.19, solved=True, solve_ms=0.07, work_ms=0.18, jitter_ms=0.5,
                pe_rank=70, pe_required=70, failures=1)
    return TickRecord(**{**base, **fields})  # type: ignore[arg-type]


def test_tick_dict_has_every_field_as_json_numbers() -> None:
    status = diagnostics(12.5, _record()).status[0]
    tick = tick_dict(status)
    assert set(tick) == set(TICK_FIELDS) == set(tick_schema()["properties"])
    assert tick["error_m"] == pytest.approx(0.5)
    assert (tick["v"], tick["u_v"], tick["solve_ms"], tick["work_ms"]) == (0.3, 0.31, 0.07, 0.18)
    assert (tick["pe_rank"], tick["pe_required"], tick["failures"]) == (70, 70, 1)
    assert tick["phase"] == "tracking" and tick["level"] == 0
    json.dumps(tick, allow_nan=False)  # strict JSON


def test_tick_dict_reads_rclpy_byte_levels() -> None:
    status = diagnostics(1.0, _record()).status[0]
    status.level = b"\x01"  # rclpy's DiagnosticStatus.level is a one-byte bytes
    assert tick_dict(status)["level"] == 1
    assert DiagnosticLog().logs(diagnostics(1.0, _record()))[0] is not None


def test_tick_dict_before_tracking_has_null_error() -> None:
    tick = tick_dict(diagnostics(1.0, TickRecord(stamp=1.0, x=0.0, y=0.0)).status[0])
    assert tick["error_m"] is None and tick["ref_x"] is None
    json.dumps(tick, allow_nan=False)


def test_statuses_pick_the_namespaced_controller() -> None:
    array = diagnostics(1.0, _record())
    assert len(statuses(array, "/controller")) == 1
    assert statuses(array, "/robot1/controller") == []


def test_frame_transforms_follow_the_odometry() -> None:
    message = frame_transforms(odometry(3.25, 1.5, -0.5))
    assert isinstance(message, FrameTransforms)
    encoded = message.encode()  # protobuf, as it goes out
    assert b"odom" in encoded and b"base_link" in encoded


def test_travelled_path_thins_and_restarts_on_a_jump() -> None:
    path = TravelledPath(spacing=0.01, reset_distance=1.0)
    assert path.add(odometry(0.0, 0.0, 0.0))
    assert not path.add(odometry(0.05, 0.005, 0.0))  # closer than the spacing
    assert path.add(odometry(0.10, 0.02, 0.0))
    assert not path.add(odometry(0.15, math.nan, 0.0))
    assert len(path) == 2
    assert isinstance(path.message(), PosesInFrame)
    assert path.add(odometry(0.2, 5.0, 0.0)) and len(path) == 1  # a re-based frame


def test_diagnostic_log_on_change_and_heartbeat() -> None:
    log = DiagnosticLog(heartbeat=5.0)
    first = log.logs(diagnostics(0.0, _record()))
    assert len(first) == 1 and isinstance(first[0], Log)
    assert log.logs(diagnostics(1.0, _record())) == []  # same level and message
    assert len(log.logs(diagnostics(2.0, _record(phase="stopped")))) == 1  # message changed
    assert log.logs(diagnostics(3.0, _record(phase="stopped"))) == []
    counting = diagnostics(3.5, _record(phase="stopped"))
    counting.status[0].message = "collecting data 12/200"
    assert len(log.logs(counting)) == 1
    counting.status[0].message = "collecting data 13/200"  # the same message, counting on
    assert log.logs(counting) == []
    assert len(log.logs(diagnostics(9.0, _record(phase="stopped")))) == 1  # changed back
    assert log.logs(diagnostics(10.0, _record(phase="stopped"))) == []
    assert len(log.logs(diagnostics(14.5, _record(phase="stopped")))) == 1  # heartbeat


def test_activity_says_when_nothing_publishes_at_a_modest_rate() -> None:
    activity = TopicActivity(["/odom", "/diagnostics"], start=0.0, silence=5.0)
    assert activity.report(1.0) is None
    line = activity.report(5.0)
    assert line is not None and "nothing is publishing" in line and "/odom" in line
    assert activity.report(6.0) is None  # not again so soon
    assert activity.seen("/odom", 6.5) and not activity.seen("/odom", 7.0)
    line = activity.report(10.5)
    assert line is not None and "/diagnostics" in line and "/odom" not in line
    activity.seen("/odom", 15.0)
    activity.seen("/diagnostics", 15.0)
    assert activity.report(16.0) is None


def test_layout_is_a_foxglove_layout_with_the_panels() -> None:
    layout = json.loads(layout_path().read_text())
    kinds = {key.split("!")[0] for key in layout["configById"]}
    assert {"3D", "Plot", "RosOut"} <= kinds
    three = layout["configById"]["3D!kideepc"]
    assert three["followTf"] == "odom"
    assert {"/odom", "/controller/predicted_path", "/controller/reference_path"} <= set(
        three["topics"])
    assert layout["configById"]["RosOut!log"]["topicToRender"] in LIVE_TOPICS


def test_view_layout_prints_the_path(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["view", "--layout"]) == 0
    assert capsys.readouterr().out.strip() == str(layout_path())
