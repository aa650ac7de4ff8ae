"""Faults: NaN odometry, odometry stopping, a killed controller, bad parameters, SIGTERM."""

from __future__ import annotations

import math
import signal

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from ros_fixtures import RosSession, run_node_briefly

from kideepc_ros.core.params import load_controller_settings, load_sim_settings
from kideepc_ros.nodes import messages

pytestmark = [pytest.mark.slow]

SETTINGS = load_controller_settings()
ODOM_TIMEOUT_MS = 1e3 * SETTINGS.odom_timeout


def _is_zero(msg: Twist) -> bool:
    return msg.linear.x == 0.0 and msg.angular.z == 0.0


def test_nan_odometry_stops_then_resumes(ros: RosSession) -> None:
    """A test publisher feeds the controller (wall clock); a burst of NaN odometry."""
    records = ros.collect_records()
    commands = ros.collect(Twist, "cmd_vel")
    odom_pub = ros.node.create_publisher(Odometry, "odom", 10)
    state = {"nan": False}

    def publish_odom() -> None:
        value = np.full(5, np.nan) if state["nan"] else np.zeros(5)
        odom_pub.publish(messages.odometry(value, ros.node.get_clock().now().nanoseconds))

    ros.node.create_timer(SETTINGS.sample_time, publish_odom)
    ros.start("controller")
    ros.wait_matched(odom_pub, alive=("controller",))

    def phase_count(phase: str) -> int:
        return sum(r.phase == phase for _, r in records)

    assert ros.spin_until(lambda: phase_count("collecting") >= 10, 60.0, ("controller",))
    state["nan"] = True
    nan_from = len(records)
    assert ros.spin_until(lambda: sum(r.phase == "stopped" for _, r in records[nan_from:]) >= 10,
                          60.0, ("controller",))
    assert _is_zero(commands[-1]), "the command while the odometry is NaN"
    resumed_from = len(records)
    state["nan"] = False
    assert ros.spin_until(
        lambda: sum(r.phase == "collecting" for _, r in records[resumed_from:]) >= 10,
        60.0, ("controller",))
    assert ros.children["controller"].poll() is None

    stopped = [(level, r) for level, r in records if r.phase == "stopped"
               and not math.isnan(r.odom_stamp)]
    assert stopped
    for level, record in stopped:
        assert level == DiagnosticStatus.WARN
        assert record.u_v == 0.0 and record.u_omega == 0.0
        assert math.isnan(record.x)
    assert stopped[-1][1].stale_odom >= 10
    # No NaN sample entered the buffers: collection went on where it stopped.
    resumed = [r for _, r in records[resumed_from:] if r.phase == "collecting"]
    assert all(math.isfinite(r.x) for r in resumed)
    assert any(r.u_v != 0.0 for r in resumed), "the excitation resumed"
    assert resumed[-1].stale_odom == stopped[-1][1].stale_odom, "no new stopped ticks"
    for msg in commands:
        assert math.isfinite(msg.linear.x) and math.isfinite(msg.angular.z)
    assert ros.stop("controller") == 0
    assert "Traceback" not in ros.log("controller")


def test_odometry_stopping_gives_zero_within_timeout(ros: RosSession) -> None:
    """Wall clock: the sim stops; no command is computed from odometry older than
    odom_timeout, and the controller commands zero."""
    records = ros.collect_records()
    commands = ros.collect(Twist, "cmd_vel")
    ros.start("ugv_sim")
    ros.start("controller")
    both = ("ugv_sim", "controller")
    assert ros.spin_until(lambda: sum(r.phase == "collecting" for _, r in records) >= 20,
                          60.0, both)
    assert ros.stop("ugv_sim") == 0
    stopped_from = len(records)
    assert ros.spin_until(
        lambda: sum(r.phase == "stopped" for _, r in records[stopped_from:]) >= 5, 30.0,
        ("controller",))
    ticks = [r for _, r in records]
    for record in ticks:
        if record.odom_age_ms > ODOM_TIMEOUT_MS:
            assert record.phase == "stopped" and record.u_v == record.u_omega == 0.0
        elif not math.isnan(record.odom_age_ms):
            assert record.phase != "stopped"
    assert ticks[-1].phase == "stopped" and ticks[-1].stale_odom >= 5
    assert _is_zero(commands[-1])
    assert ros.stop("controller") == 0


def test_killed_controller_sim_stops_applying_commands(ros: RosSession) -> None:
    """SIGKILL the controller (no zero command on the way out): the sim's command time-out
    ends the last command and the velocity decays."""
    odoms = ros.collect(Odometry, "odom")
    ros.start("ugv_sim")
    ros.start("controller")
    both = ("ugv_sim", "controller")
    assert ros.spin_until(lambda: bool(odoms) and odoms[-1].twist.twist.linear.x > 0.2, 60.0,
                          both), "the collection's excitation drives the robot"
    ros.children["controller"].send_signal(signal.SIGKILL)
    ros.children["controller"].wait(10)
    killed_at = len(odoms)
    assert ros.spin_until(lambda: odoms[-1].twist.twist.linear.x < 1e-3, 30.0, ("ugv_sim",))
    after = [m.twist.twist.linear.x for m in odoms[killed_at:]]
    assert after[-1] < 1e-3 and abs(odoms[-1].twist.twist.angular.z) < 1e-2
    assert ros.stop("ugv_sim") == 0


def test_killed_controller_sim_clock_command_timeout_in_sim_time(ros: RosSession) -> None:
    """Sim clock, SIGKILL: the sim steps on after step_timeout with the held command until it
    is cmd_timeout old in sim time, then with zero. The applied commands are read back from
    the (noise-free) odometry: u = v_k + (v_k+1 - v_k) tau / Ts."""
    sim = load_sim_settings()
    records = ros.collect_records()
    odoms = ros.collect(Odometry, "odom")
    ros.start("controller", "clock_mode:=sim", "use_sim_time:=true")
    ros.wait_subscriptions_matched(alive=("controller",), skip=("/odom",))
    ros.start("ugv_sim", "clock_mode:=sim", "step_timeout:=0.05")
    both = ("ugv_sim", "controller")
    assert ros.spin_until(lambda: sum(r.phase == "collecting" for _, r in records) >= 40
                          and len(odoms) >= 10, 60.0, both)  # the probe sees the odometry
    ros.children["controller"].send_signal(signal.SIGKILL)
    ros.children["controller"].wait(10)
    # The diagnostics the controller sent before it died may still be on their way (the sim
    # clock runs many times faster than real time): take them in before reading the last.
    ros.spin_for(1.0)
    last_tick = records[-1][1].stamp
    horizon = last_tick + sim.cmd_timeout + 1.0

    def sim_time(msg: Odometry) -> float:
        return messages.stamp_seconds(msg.header.stamp)

    assert ros.spin_until(lambda: sim_time(odoms[-1]) >= horizon, 60.0, ("ugv_sim",))
    ts = sim.sample_time
    states = [(sim_time(m), m.twist.twist.linear.x, m.twist.twist.angular.z) for m in odoms
              if sim_time(m) >= last_tick - 1e-9]
    applied = [(t0, v0 + (v1 - v0) * sim.tau_v / ts, w0 + (w1 - w0) * sim.tau_omega / ts)
               for (t0, v0, w0), (_, v1, w1) in zip(states, states[1:], strict=False)]
    held = [t for t, u_v, u_w in applied if abs(u_v) > 1e-9 or abs(u_w) > 1e-9]
    zero_from = max(held) + ts
    assert all(abs(u_v) < 1e-9 and abs(u_w) < 1e-9 for t, u_v, u_w in applied if t >= zero_from)
    # The last command arrived at the last tick seen (or the next one, if the kill fell
    # between that tick's command and its diagnostics) and was held while at most
    # cmd_timeout old in sim time (the sim stepped every 0.05 s of wall time here).
    before = [(t, u_v, u_w) for t, u_v, u_w in applied if t < zero_from]
    same = [t for t, *u in before if np.allclose(u, before[-1][1:], atol=1e-9, rtol=0.0)]
    received = min(same)
    assert abs(received - last_tick) < 1.5 * ts, (received, last_tick)
    held_steps = round((zero_from - received) / ts)
    assert held_steps in (round(sim.cmd_timeout / ts), round(sim.cmd_timeout / ts) + 1), (
        received, zero_from, last_tick)
    assert same == [t for t, *_ in before if t >= received], "one command, held"
    assert ros.stop("ugv_sim") == 0


def test_invalid_parameter_is_refused_by_name() -> None:
    for node, param, name in (("controller", "horizon:=0", "horizon"),
                              ("controller", "method:=lqr", "method"),
                              ("ugv_sim", "tau_v:=-1.0", "tau_v")):
        result = run_node_briefly(node, param)
        output = result.stdout + result.stderr
        assert result.returncode != 0, output
        assert f"'{name}'" in output, output
        assert "Traceback" not in output, output


def test_sigterm_exits_zero_with_a_final_zero_command(ros: RosSession) -> None:
    records = ros.collect_records()
    commands = ros.collect(Twist, "cmd_vel")
    ros.start("ugv_sim")
    ros.start("controller")
    assert ros.spin_until(lambda: sum(r.u_v != 0.0 for _, r in records) >= 5, 60.0,
                          ("ugv_sim", "controller"))
    for name in ("controller", "ugv_sim"):
        process = ros.children[name]
        process.send_signal(signal.SIGTERM)
        assert process.wait(30) == 0, ros.log(name)
        assert "Traceback" not in ros.log(name)
    ros.spin_for(0.2)
    assert _is_zero(commands[-1]), "zero Twist on shutdown"


def test_sim_clock_controller_exits_while_the_clock_is_stopped(ros: RosSession) -> None:
    """No /clock at all (the sim is gone): the controller waits on ROS time, yet a signal
    still ends it promptly with exit code 0."""
    commands = ros.node.create_subscription(Twist, "cmd_vel", lambda _msg: None, 10)
    ros.start("controller", "clock_mode:=sim", "use_sim_time:=true")
    ros.wait_matched(commands, alive=("controller",))
    for sig in (signal.SIGINT,):
        ros.children["controller"].send_signal(sig)
    assert ros.children["controller"].wait(30) == 0, ros.log("controller")
    assert "Traceback" not in ros.log("controller")


def test_signal_during_construction_still_shuts_down_cleanly(ros: RosSession) -> None:
    """SIGTERM while the solver is being built: the node is completed, then shut down the
    normal way (zero command sent), exit code 0."""
    process = ros.start("controller", "clock_mode:=sim")  # logs before building the solver
    assert ros.spin_until(lambda: "switching use_sim_time on" in ros.log("controller"), 60.0,
                          ("controller",)), ros.log("controller")
    process.send_signal(signal.SIGTERM)
    assert process.wait(30) == 0, ros.log("controller")
    log = ros.log("controller")
    assert "zero command sent" in log and "Traceback" not in log, log
