"""Fault scenarios on the reference topic: huge, too fast, far, in another frame, NaN."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from nav_msgs.msg import Path as PathMsg
from rclpy.serialization import serialize_message

from ..core.params import load_controller_settings
from .fault_measures import find_message, messages_between, quote
from .fault_rig import Rig, path_message, rig, robot_xy
from .fault_types import ERROR, WARN, Observation

# ---- 6: a huge reference
HUGE_POSES = 100_000


def run_huge_reference(log_dir: Path) -> Observation:
    with rig(log_dir) as r:
        xy = np.column_stack([np.linspace(0.0, 10.0, HUGE_POSES), np.zeros(HUGE_POSES)])
        data = serialize_message(path_message(xy))  # before the run: building it takes a while
        r.start_until("tracking", 10)
        fault = r.publish_reference(data)
        published = time.monotonic() - fault
        # Until the refusal is seen and ticks flow again (a stall ends), 30 s at most.
        r.spin_until(lambda: sum(t.received > fault and "max_reference_poses" in t.message
                                 for t in r.ticks) >= 10, 30.0)
        end = r.spin_for(0.5)
        return r.observation(fault, end, zero_from=math.nan, bytes=len(data),
                             publish_s=published)


def check_huge_reference(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    error = find_message(messages_between(obs, obs.fault, level=ERROR), "max_reference_poses")
    tracking = sum(t.record.phase == "tracking" for t in obs.ticks if t.received >= obs.fault)
    stall_ok = m["stall_s"] < 2 * load_controller_settings().sample_time
    passed = bool(error) and stall_ok and tracking > 0
    return passed, (f"ERROR {quote(error)}; largest tick gap {1e3 * m['stall_s']:.0f} ms "
                    f"({obs.facts['bytes'] / 1e6:.1f} MB message, published in "
                    f"{obs.facts['publish_s']:.2f} s); {tracking} tracking ticks after it")


# ---- 7, 8, 9: references
def _offer(log_dir: Path, make: Callable[[Rig], PathMsg], watch: float = 1.5) -> Observation:
    with rig(log_dir) as r:
        r.start_until("collecting", 10)
        fault = r.publish_reference(make(r))
        end = r.spin_for(watch)
        return r.observation(fault, end, zero_from=math.nan)


def run_fast_reference(log_dir: Path) -> Observation:
    def make(r: Rig) -> PathMsg:
        times = np.linspace(0.0, 10.0, 101)  # 30 m in 10 s: 3 m/s
        xy = robot_xy(r) + np.column_stack([3.0 * times, np.zeros_like(times)])
        return path_message(xy, times)
    return _offer(log_dir, make)


def check_fast_reference(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    said = messages_between(obs, obs.fault)
    fast, following = find_message(said, "too fast"), find_message(said, "following a")
    return bool(fast and following), f"{quote(fast)}; {quote(following)}"


def run_far_reference(log_dir: Path) -> Observation:
    def make(r: Rig) -> PathMsg:
        times = np.linspace(0.0, 20.0, 41)
        xy = robot_xy(r) + np.column_stack([50.0 + 0.2 * times, np.zeros_like(times)])
        return path_message(xy, times)
    return _offer(log_dir, make)


def check_far_reference(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    far = find_message(messages_between(obs, obs.fault, level=WARN), "m from the robot")
    return bool(far), f"WARN {quote(far)}"


def run_map_reference(log_dir: Path) -> Observation:
    def make(r: Rig) -> PathMsg:
        return path_message(robot_xy(r) + np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]),
                     frame="map")
    return _offer(log_dir, make)


def check_map_reference(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    error = find_message(messages_between(obs, obs.fault, level=ERROR), "'map'")
    followed = find_message(messages_between(obs, obs.fault), "following a")
    return bool(error) and not followed, f"ERROR {quote(error)}; followed: {bool(followed)}"


def run_nan_reference(log_dir: Path) -> Observation:
    def make(r: Rig) -> PathMsg:
        return path_message(np.array([[0.0, 0.0], [math.nan, 1.0], [2.0, 0.0]]))
    return _offer(log_dir, make)


def check_nan_reference(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    error = find_message(messages_between(obs, obs.fault, level=ERROR), "finite positions")
    return bool(error), f"ERROR {quote(error)}"
