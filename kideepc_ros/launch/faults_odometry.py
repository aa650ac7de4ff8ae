"""Fault scenarios on the odometry: the source dies, jumps, glitches, is re-based, is NaN."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from nav_msgs.msg import Odometry

from ..core.params import load_controller_settings
from ..nodes import messages
from .fault_measures import (
    commands_between,
    find_message,
    longest_saturated_run,
    messages_between,
    moving_between,
    quote,
    saturated_counts,
    saturated_runs,
    saturation_text,
    stops,
)
from .fault_rig import rig, robot_xy
from .fault_types import WARN, ZERO_WITHIN, Observation


def _zero_quaternion(msg: Odometry) -> Odometry:
    msg.pose.pose.orientation.x = msg.pose.pose.orientation.y = 0.0
    msg.pose.pose.orientation.z = msg.pose.pose.orientation.w = 0.0
    return msg


def _nan_odometry(msg: Odometry) -> Odometry:
    msg.pose.pose.position.x = msg.pose.pose.position.y = math.nan
    msg.twist.twist.linear.x = math.nan
    return msg


def _moved(dx: float) -> Callable[[Odometry], Odometry]:
    def apply(msg: Odometry) -> Odometry:
        msg.pose.pose.position.x += dx
        return msg
    return apply


def _turned(dtheta: float) -> Callable[[Odometry], Odometry]:
    def apply(msg: Odometry) -> Odometry:
        yaw = messages.quaternion_yaw(msg.pose.pose.orientation) + dtheta
        msg.pose.pose.orientation = messages.yaw_quaternion(yaw)
        return msg
    return apply


# ---- 1, 2: the odometry source dies
def run_future_then_dies(log_dir: Path) -> Observation:
    with rig(log_dir) as r:
        r.start_until("collecting", 10)
        r.stamp_offset_ns = 2_000_000_000
        future = time.monotonic()
        r.spin_for(1.0)
        died = r.stop_source()
        end = r.spin_for(2.5)  # past the last sample's (future) stamp
        return r.observation(future, end, zero_from=died, future=future, died=died)


def check_future_then_dies(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    died = obs.facts["died"]
    ahead = find_message(messages_between(obs, obs.facts["future"], died), "ahead of the tick")
    refused = next((c for c in obs.commands if c.received >= obs.facts["future"] and c.zero),
                   None)
    refused_s = refused.received - obs.facts["future"] if refused else math.nan
    stopped, stop_text = stops(obs, m, died)
    passed = stopped and bool(ahead)
    return passed, (f"future stamps: zero after {refused_s:.3f} s, {quote(ahead)}; source "
                    f"dead: {stop_text}")


def run_source_dies(log_dir: Path) -> Observation:
    with rig(log_dir) as r:
        r.start_until("collecting", 20)
        died = r.stop_source()
        end = r.spin_for(1.5)
        return r.observation(died, end)


def check_source_dies(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    old = find_message(messages_between(obs, obs.fault), "old (odom_timeout")
    stopped, stop_text = stops(obs, m, obs.fault)
    before = moving_between(obs, obs.fault - 0.5, obs.fault)
    # Every tick obeys odom_timeout: stopped with zero on older odometry, not on fresher.
    timeout_ms = 1e3 * load_controller_settings().odom_timeout
    late = [t.record for t in obs.ticks if t.record.odom_age_ms > timeout_ms]
    fresh = [t.record for t in obs.ticks if t.record.odom_age_ms <= timeout_ms]
    broken = (sum(r.phase != "stopped" or (r.u_v, r.u_omega) != (0.0, 0.0) for r in late)
              + sum(r.phase == "stopped" for r in fresh))
    passed = stopped and bool(old) and bool(before) and bool(late) and not broken
    return passed, (f"{stop_text}, {quote(old)}; {len(late)} ticks on odometry older than "
                    f"odom_timeout, {broken} ticks against it")


# ---- 3: a pose jump; a zero quaternion
SETTLED = 40
"""Tracking ticks before an odometry glitch (2 s): the start-of-tracking transient, which
may saturate, is over, so the second before the glitch is a fair baseline."""


def run_pose_jump(log_dir: Path) -> Observation:
    with rig(log_dir) as r:
        r.start_until("tracking", SETTLED)
        r.inject(_moved(100.0))
        fault = r.wait_injected()
        end = r.spin_for(1.0)
        return r.observation(fault, end)


def check_pose_jump(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    after = commands_between(obs, obs.fault, obs.end)
    ignored = find_message(messages_between(obs, obs.fault), "odometry ignored")
    stopped = sum(t.record.phase == "stopped" for t in obs.ticks if t.received >= obs.fault)
    runs = longest_saturated_run(after)
    saturated, baseline = saturated_counts(obs)
    # Tracking may saturate by itself: only saturation beyond the second before counts.
    passed = bool(ignored) and len(saturated) <= len(baseline) and stopped == 0
    return passed, (f"{quote(ignored)}; {runs} saturated commands in a row, {stopped} "
                    f"stopped ticks after it; {saturation_text(obs)}")


def run_zero_quaternion(log_dir: Path) -> Observation:
    with rig(log_dir) as r:
        r.start_until("tracking", SETTLED)
        r.inject(*[_zero_quaternion] * 10)  # 0.2 s of it
        fault = r.wait_injected()
        r.spin_for(0.3)
        r.wait_phase("tracking", 5, timeout=10.0)
        return r.observation(fault, time.monotonic())


def check_zero_quaternion(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    invalid = find_message(messages_between(obs, obs.fault), "odometry is invalid")
    after = commands_between(obs, obs.fault)
    runs = longest_saturated_run(after)
    passed = bool(invalid) and m["zero_s"] <= ZERO_WITHIN and runs == 0
    return passed, (f"zero after {m['zero_s']:.3f} s, {quote(invalid)}; {runs} saturated "
                    f"commands in a row; tracking resumed; {saturation_text(obs)}")


# ---- 4: a heading glitch
def run_heading_glitch(log_dir: Path) -> Observation:
    with rig(log_dir) as r:
        r.start_until("tracking", SETTLED)
        r.inject(_turned(2.0), _turned(4.0))
        fault = r.wait_injected()
        end = r.spin_for(1.5)
        return r.observation(fault, end)


def check_heading_glitch(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    before = commands_between(obs, obs.fault - 0.3, obs.fault)
    after = commands_between(obs, obs.fault, obs.end)
    if not before or not after:
        return False, "no commands around the glitch"
    reference = before[-1].u[1]
    deviation = max(abs(c.u[1] - reference) for c in after[:20])  # the first second
    ignored = find_message(messages_between(obs, obs.fault), "odometry ignored")
    runs = saturated_runs(after, 1)
    passed = runs == 0 and deviation <= 0.3 and bool(ignored)
    return passed, (f"max |u_w - u_w before| {deviation:.3f} in 1 s, {runs} saturated u_w in a "
                    f"row, {quote(ignored)}; {saturation_text(obs)}")


# ---- 5: the odometry frame re-based
def run_rebased(log_dir: Path) -> Observation:
    with rig(log_dir) as r:
        r.frame = (5.0, 0.0, 0.0)  # the robot starts at (5, 0) in its odometry frame
        r.start_until("tracking", 20)
        before = robot_xy(r).tolist()
        r.rebase_to_origin()
        fault = time.monotonic()
        r.spin_until(lambda: any(t.received > fault and t.record.phase == "tracking"
                                 for t in r.ticks), 10.0)
        end = r.spin_for(3.0)
        return r.observation(fault, end, pose_before=before)


def check_rebased(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    said = messages_between(obs, obs.fault)
    rebased = find_message(said, "re-based")
    resync = any(t.record.phase == "resync" for t in obs.ticks if t.received >= obs.fault)
    # From the first resync on: the ticks before it still used the old frame (the first
    # samples of a re-based frame are ignored as glitches until they agree).
    resumed = next((i for i, t in enumerate(obs.ticks)
                    if t.received >= obs.fault and t.record.phase == "resync"), len(obs.ticks))
    tracking = [t.record for t in obs.ticks[resumed:] if t.record.phase == "tracking"]
    if not tracking:
        return False, f"{quote(rebased)}; no tracking after it"
    first = tracking[0]
    start_gap = math.hypot(first.ref_x - first.x, first.ref_y - first.y)
    error = max(math.hypot(t.ref_x - t.x, t.ref_y - t.y) for t in tracking)
    farthest = max(math.hypot(t.x, t.y) for t in tracking)
    passed = bool(rebased) and resync and start_gap < 0.5 and error < 1.0 and farthest < 4.0
    return passed, (f"{quote(rebased)}; resync {'yes' if resync else 'no'}; reference starts "
                    f"{start_gap:.2f} m from the robot, max error {error:.2f} m over "
                    f"{len(tracking)} ticks, robot within {farthest:.2f} m of the new origin")


# ---- 12: NaN odometry, SIGTERM, SIGKILL
def run_nan_odometry(log_dir: Path) -> Observation:
    with rig(log_dir) as r:
        r.start_until("collecting", 10)
        fault = r.corrupt(_nan_odometry)
        r.spin_for(0.5)
        cleared = r.corrupt(None)
        r.wait_phase("collecting", 10, timeout=10.0)
        return r.observation(fault, time.monotonic(), cleared=cleared)


def check_nan_odometry(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    cleared = obs.facts["cleared"]
    said = find_message(messages_between(obs, obs.fault, cleared + 0.1), "not finite")
    stopped, stop_text = stops(obs, m, obs.fault, cleared)
    resumed = [t.record for t in obs.ticks if t.received > cleared + 0.1]
    moving = any(r.phase == "collecting" and r.u_v != 0.0 for r in resumed)
    stops_ = [t for t in obs.ticks if t.record.phase == "stopped"]
    not_warn = sum(t.level != WARN for t in stops_)
    late = sum(t.received > cleared + 0.1 for t in stops_)
    passed = stopped and bool(said) and moving and bool(stops_) and not not_warn and not late
    return passed, (f"{stop_text} while NaN, {quote(said)}; {len(stops_)} stopped ticks, "
                    f"{not_warn} not WARN, {late} after the NaN ended; resumed collecting: "
                    f"{moving}")
