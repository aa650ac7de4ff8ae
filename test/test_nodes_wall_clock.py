"""Closed loop on the wall clock, as a robot runs: ugv_sim + controller with their defaults.

The timing is whatever this machine gives (other tests may run beside it), so the bound is
loose against the lock-stepped figure (3 mm): what it catches is the wall-clock loop losing
the figure-eight (it tracked at 0.3-0.5 m before the plant integrated real time and the data
window kept off-grid samples out) or its data going inconsistent again (0.014-0.03 m under
load before the pairs took the inputs as applied). The timing effects themselves are tested
deterministically without ROS in test_core_wall_clock.py.
"""

from __future__ import annotations

import math
import subprocess
import sys

import pytest
from geometry_msgs.msg import Twist
from ros_fixtures import RosSession, tracking_summary

from kideepc_ros.core.params import load_controller_settings

pytestmark = [pytest.mark.slow]

SETTINGS = load_controller_settings()
TRACKING_TICKS = 400
"""20 s of tracking after the 7.5 s collection."""
MEAN_ERROR_BOUND = 0.02
"""m: about 6x the lock-stepped figure. The wall-clock loop measured 0.003-0.005 m, but this
VM's host freezes it for 0.1-0.4 s now and then (a 0.4 s freeze is a stop and a resync), and
in a bad minute more often; the tight bounds are in test_core_wall_clock.py, replayed."""


def test_wall_clock_closed_loop_tracks(ros: RosSession) -> None:
    records = ros.collect_records()
    commands = ros.collect(Twist, "cmd_vel")
    ros.start("controller")
    ros.wait_subscriptions_matched(alive=("controller",))
    ros.start("ugv_sim")
    both = ("ugv_sim", "controller")
    assert ros.spin_until(
        lambda: bool(records) and records[-1][1].tracking_step >= TRACKING_TICKS, 120.0, both), (
        f"{len(records)} ticks\n{ros.logs()}")
    assert ros.stop("controller") == 0
    ros.spin_until(lambda: commands[-1].linear.x == commands[-1].angular.z == 0.0, 5.0)
    assert ros.stop("ugv_sim") == 0
    ticks = [record for _, record in records]
    summary = tracking_summary(ticks, "kideepc", TRACKING_TICKS)
    assert summary["steps"] >= 0.95 * TRACKING_TICKS, summary
    assert summary["solver_failures"] == 0, summary
    assert summary["mean_error_m"] < MEAN_ERROR_BOUND, summary
    for msg in commands:
        assert math.isfinite(msg.linear.x) and math.isfinite(msg.angular.z)
        assert abs(msg.linear.x) <= 1.0 and abs(msg.angular.z) <= 1.0
    assert commands[-1].linear.x == commands[-1].angular.z == 0.0  # zero on shutdown


def test_watch_checks_a_running_controller_from_its_odometry(ros: RosSession) -> None:
    ros.start("controller")
    ros.start("ugv_sim")
    watch = subprocess.run([sys.executable, "-m", "kideepc_ros.cli", "watch", "--duration", "5"],
                           env=ros.env, capture_output=True, text=True, timeout=180)
    assert watch.returncode == 0, watch.stdout + watch.stderr + ros.logs()
    mean = float(watch.stdout.split("error on the odometry   mean ")[1].split(" m")[0])
    assert mean < MEAN_ERROR_BOUND, watch.stdout
    assert "solver failures 0" in watch.stdout
