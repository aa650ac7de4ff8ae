"""Fault scenarios against the real ``controller`` node (``kideepc faults``).

Each scenario starts the controller as a child process in a leased, localhost-only domain
(:mod:`.domain`, :mod:`.processes`) and drives it from an in-process rclpy probe node, as a
robot driver would: the probe integrates a :class:`~kideepc_ros.core.plants.base.Plant`
with the ``cmd_vel`` it receives and publishes its odometry at :data:`ODOM_RATE` Hz, stamped
from its own (wall) clock; the fault is injected into that odometry (or on the reference
topic, the parameter service, the process). The probe records every ``cmd_vel`` Twist and
every controller status on ``/diagnostics`` with its arrival time, and the same measures are
taken for every scenario (:func:`measure`): time from the fault to the first zero command,
commands out of bounds, NaN published, messages lost, the longest gap between ticks while
the fault is applied.

A :class:`Scenario` is data: a name, the expected behaviour in words, a ``run`` function
returning an :class:`Observation` and a ``check`` that turns it into (passed, observed text).
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.srv import SetParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.serialization import serialize_message
from rclpy.signals import SignalHandlerOptions

from ..core.dimensions import min_data_length
from ..core.params import load_controller_settings, load_sim_settings
from ..core.plants import make_plant
from ..core.trace import STATUS_NAME, TickRecord
from ..nodes import messages
from . import processes
from .domain import lease_domain

ODOM_RATE = 50.0
"""Odometry messages a second from the probe (a common diff-drive base)."""
START_TIMEOUT = 120.0
"""Wall seconds for the controller to build its solver and tick."""
PHASE_TIMEOUT = 60.0
"""Wall seconds to reach a phase (e.g. tracking after the collection)."""
ZERO_WITHIN = 0.3
"""A fault that must stop the robot does so within this (s, fault to first zero Twist)."""
SATURATED = 0.999
"""|u| at or above this is a saturated command."""
MUST_BE_FINITE = ("stamp", "u_v", "u_omega", "solve_ms", "qp_ms", "work_ms", "jitter_ms",
                  "slack_norm")
"""Numbers of a tick record that are never NaN; the state must be finite too unless the
tick stopped (a stopped tick echoes the invalid odometry it refused)."""
STATE_FIELDS = ("x", "y", "theta", "v", "omega")


def fast_parameters() -> tuple[str, ...]:
    """``-p`` overrides that keep a scenario short: the smallest data window the config
    accepts (:func:`~kideepc_ros.core.dimensions.min_data_length`)."""
    return (f"data_length:={min_data_length(load_controller_settings())}",)


class ScenarioError(RuntimeError):
    """A scenario could not be carried out (the controller died, a phase never came)."""


@dataclass
class Tick:
    """One controller status on ``/diagnostics``: arrival (monotonic s), level, message."""

    received: float
    level: int
    message: str
    record: TickRecord


@dataclass
class Command:
    """One ``cmd_vel`` Twist: arrival (monotonic s) and ``(u_v, u_omega)``."""

    received: float
    u: tuple[float, float]

    @property
    def zero(self) -> bool:
        return self.u == (0.0, 0.0)


@dataclass
class Observation:
    """What a scenario saw: its events (monotonic s), facts, and the recorded messages.

    Attributes:
        fault: when the fault was applied (the first bad message sent, the signal, ...).
        zero_from: the instant the zero command is timed from (default: ``fault``).
        end: when the fault's effects stopped being watched.
        facts: scenario-specific findings (JSON-able).
        ticks, commands: everything the probe received.
    """

    fault: float = math.nan
    zero_from: float = math.nan
    end: float = math.nan
    facts: dict[str, Any] = field(default_factory=dict)
    ticks: list[Tick] = field(default_factory=list)
    commands: list[Command] = field(default_factory=list)


Check = Callable[[Observation, dict[str, Any]], tuple[bool, str]]


@dataclass(frozen=True)
class Scenario:
    """One row of the faults table."""

    name: str
    expected: str
    run: Callable[[Path], Observation]
    check: Check
    generic: bool = True
    """Also require no command out of bounds and no NaN published."""


# =============================================================================== the rig
class Rig:
    """One scenario's ROS world: a leased domain, child nodes, and the probe with its plant.

    Args:
        log_dir: where the children's logs go.
        plant: integrate the probe's plant and publish its odometry (False: e.g. ugv_sim
            publishes it).
    """

    def __init__(self, log_dir: Path, plant: bool = True) -> None:
        log_dir.mkdir(parents=True, exist_ok=True)
        self.log_dir = log_dir
        self.lease = lease_domain(os.getpid() + 7919 * int(time.monotonic()))
        self.env = processes.isolated_env(self.lease.domain_id)
        self.children: dict[str, subprocess.Popen] = {}
        self.expected_exit: set[str] = set()
        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.lease.domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node("faults_probe", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.ticks: list[Tick] = []
        self.commands: list[Command] = []
        self.odoms: list[Odometry] = []
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics,
                                      QoSProfile(depth=1000))
        self.node.create_subscription(Twist, "cmd_vel", self._on_cmd, QoSProfile(depth=1000))
        self.reference_pub = self.node.create_publisher(PathMsg, "/controller/reference", 10)
        # The plant and its odometry.
        self.sim = load_sim_settings()
        self.plant = make_plant(self.sim)
        self.held = np.zeros(2)
        self.held_at = -math.inf
        self._plant_time = time.monotonic()
        self.source = plant
        self.frame = (0.0, 0.0, 0.0)  # odometry frame: p' = R(phi) p + (dx, dy), theta + phi
        self.stamp_offset_ns = 0
        self.mutate: Callable[[Odometry], Odometry] | None = None
        self._inject: list[Callable[[Odometry], Odometry]] = []
        self.injected_at = math.nan
        self.odom_pub = self.node.create_publisher(Odometry, "odom", 10)
        if plant:
            self.node.create_timer(1.0 / ODOM_RATE, self._publish_odom)
        else:
            self.node.create_subscription(Odometry, "odom", self.odoms.append,
                                          QoSProfile(depth=1000))

    # ------------------------------------------------------------------------ inputs
    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        now = time.monotonic()
        for status in msg.status:
            if status.name == STATUS_NAME:
                record = TickRecord.from_values([(kv.key, kv.value) for kv in status.values])
                self.ticks.append(Tick(now, status.level[0] if isinstance(status.level, bytes)
                                       else int(status.level), status.message, record))

    def _on_cmd(self, msg: Twist) -> None:
        now = time.monotonic()
        self._advance(now)
        u = (msg.linear.x, msg.angular.z)
        self.commands.append(Command(now, u))
        self.held, self.held_at = np.array(u, dtype=float), now

    def _advance(self, now: float) -> None:
        fresh = now - self.held_at <= self.sim.cmd_timeout
        self.plant.advance(now - self._plant_time, self.held if fresh else np.zeros(2))
        self._plant_time = now

    def odometry_state(self) -> np.ndarray:
        """The plant's state in the odometry frame the probe currently publishes."""
        x, y, theta, v, omega = self.plant.state
        dx, dy, phi = self.frame
        c, s = math.cos(phi), math.sin(phi)
        return np.array([c * x - s * y + dx, s * x + c * y + dy, theta + phi, v, omega])

    def rebase_to_origin(self) -> None:
        """From the next sample on, the odometry starts again at (0, 0, 0) where the robot
        is (its driver restarted)."""
        x, y, theta = self.plant.state[:3]
        phi = -theta
        c, s = math.cos(phi), math.sin(phi)
        self.frame = (-(c * x - s * y), -(s * x + c * y), phi)

    def inject(self, *mutators: Callable[[Odometry], Odometry]) -> None:
        """Apply ``mutators`` to the next samples, one each, in order."""
        self._inject = list(mutators)
        self.injected_at = math.nan

    def _publish_odom(self) -> None:
        now = time.monotonic()
        self._advance(now)
        if not self.source:
            return
        stamp = self.node.get_clock().now().nanoseconds + self.stamp_offset_ns
        msg = messages.odometry(self.odometry_state(), stamp)
        if self._inject:
            msg = self._inject.pop(0)(msg)
            if math.isnan(self.injected_at):
                self.injected_at = now
        if self.mutate is not None:
            msg = self.mutate(msg)
        self.odom_pub.publish(msg)

    # ---------------------------------------------------------------------- children
    def start(self, name: str, *params: str, ros_args: tuple[str, ...] = ()) -> None:
        """Start node ``name`` with ``-p`` overrides."""
        args = list(ros_args)
        for param in params:
            args += ["-p", param]
        self.children[name] = processes.start(processes.node_command(name, args), self.env,
                                              self.log_dir / f"{name}.log")

    def start_controller(self, *params: str) -> None:
        """Start the controller (short data window) and wait for its first ticks."""
        self.start("controller", *fast_parameters(), *params)
        if not self.spin_until(lambda: len(self.ticks) >= 3, START_TIMEOUT):
            raise ScenarioError("the controller never ticked")

    def log(self, name: str) -> str:
        path = self.log_dir / f"{name}.log"
        return path.read_text(errors="replace") if path.exists() else ""

    def _check_alive(self) -> None:
        for name, process in self.children.items():
            if name not in self.expected_exit and process.poll() is not None:
                tail = " | ".join(self.log(name).strip().splitlines()[-3:])
                raise ScenarioError(f"{name} exited with {process.returncode}: {tail}")

    # ------------------------------------------------------------------------ spinning
    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Spin the probe until ``predicate()`` or ``timeout`` wall seconds (a child that
        exits unexpectedly raises :class:`ScenarioError`)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.005)
            self._check_alive()
        return predicate()

    def spin_for(self, seconds: float) -> float:
        """Spin ``seconds``; the monotonic time at the end."""
        self.spin_until(lambda: False, seconds)
        return time.monotonic()

    def wait_phase(self, phase: str, count: int = 1, timeout: float = PHASE_TIMEOUT) -> None:
        """Wait for ``count`` ticks of ``phase`` from now on."""
        start = len(self.ticks)
        if not self.spin_until(lambda: sum(t.record.phase == phase
                                           for t in self.ticks[start:]) >= count, timeout):
            raise ScenarioError(f"no {count} '{phase}' ticks within {timeout:g} s (last: "
                                f"{self.ticks[-1].message if self.ticks else 'none'})")

    def wait_injected(self, timeout: float = 2.0) -> float:
        """Wait until the injected samples are sent; when the first one was."""
        if not self.spin_until(lambda: not self._inject, timeout):
            raise ScenarioError("the injected odometry was not sent")
        return self.injected_at

    def publish_reference(self, msg: PathMsg | bytes) -> float:
        """Publish a reference (a message or its serialized bytes) once matched; when."""
        if not self.spin_until(lambda: self.reference_pub.get_subscription_count() > 0, 10.0):
            raise ScenarioError("the controller's ~/reference did not match")
        now = time.monotonic()
        self.reference_pub.publish(msg)
        return now

    def observation(self, fault: float, end: float, zero_from: float | None = None,
                    **facts: Any) -> Observation:
        return Observation(fault, fault if zero_from is None else zero_from, end, facts,
                           list(self.ticks), list(self.commands))

    def close(self) -> None:
        processes.end_probe_session(self.children, self.executor, self.node, self.context)
        self.lease.release()


@contextmanager
def rig(log_dir: Path, plant: bool = True) -> Iterator[Rig]:
    """A :class:`Rig`, torn down on exit."""
    saved = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    session = None
    try:
        session = Rig(log_dir, plant)
        yield session
    finally:
        if session is not None:
            session.close()
        if saved is None:
            os.environ.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
        else:
            os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = saved


# ============================================================================ measures
def _finite_record(tick: Tick) -> bool:
    record = tick.record
    names = MUST_BE_FINITE + (STATE_FIELDS if record.phase != "stopped" else ())
    return all(math.isfinite(getattr(record, name)) for name in names)


def measure(obs: Observation, sample_time: float) -> dict[str, Any]:
    """The measures every row reports (see the module docstring); times in s."""
    commands, ticks = obs.commands, obs.ticks
    zero_s = math.nan
    if math.isfinite(obs.zero_from):
        zero = next((c for c in commands if c.received >= obs.zero_from and c.zero), None)
        if zero is not None:
            zero_s = zero.received - obs.zero_from
    out_of_bounds = sum(not all(math.isfinite(u) and abs(u) <= 1.0 for u in c.u)
                        for c in commands)
    nan = (sum(not all(math.isfinite(u) for u in c.u) for c in commands)
           + sum(not _finite_record(t) for t in ticks))
    stamps = sorted({round(t.record.stamp, 6) for t in ticks if math.isfinite(t.record.stamp)})
    expected = round((stamps[-1] - stamps[0]) / sample_time) + 1 if stamps else 0
    missing_ticks = max(0, expected - len(stamps))
    # Twists after the last status may be the shutdown's zero; count up to the last tick.
    last = ticks[-1].received if ticks else math.inf
    twists = sum(c.received <= last for c in commands)
    stall = math.nan
    if math.isfinite(obs.fault):
        # The ticks received while the fault is applied, and the first one after (a stall
        # that outlasts the window still counts).
        inside = [i for i, t in enumerate(ticks)
                  if obs.fault - sample_time <= t.received <= obs.end]
        if inside and inside[-1] + 1 < len(ticks):
            inside.append(inside[-1] + 1)
        window = [ticks[i].record.stamp for i in inside]
        if len(window) >= 2:
            stall = float(np.max(np.diff(window)))
    return {"zero_s": zero_s, "out_of_bounds": out_of_bounds, "nan": nan,
            "missing_ticks": missing_ticks, "twist_minus_status": twists - len(ticks),
            "stall_s": stall, "ticks": len(ticks), "commands": len(commands)}


def messages_between(obs: Observation, start: float, end: float = math.inf,
                     level: int | None = None) -> list[str]:
    """Distinct diagnostic messages received in [start, end] (at ``level`` if given)."""
    seen: dict[str, None] = {}
    for tick in obs.ticks:
        if start <= tick.received <= end and (level is None or tick.level == level):
            seen.setdefault(tick.message, None)
    return list(seen)


def _has(messages_: list[str], text: str) -> str:
    """The first message containing ``text`` ('' if none)."""
    return next((m for m in messages_ if text in m), "")


def _between(obs: Observation, start: float, end: float = math.inf) -> list[Command]:
    return [c for c in obs.commands if start <= c.received <= end]


def _saturated_runs(commands: list[Command], index: int) -> int:
    """Longest run of consecutive commands with |u[index]| saturated."""
    longest = run = 0
    for command in commands:
        run = run + 1 if abs(command.u[index]) >= SATURATED else 0
        longest = max(longest, run)
    return longest


def _longest_saturated_run(commands: list[Command]) -> int:
    """Longest run of consecutive commands with either input saturated alone."""
    return max(_saturated_runs(commands, 0), _saturated_runs(commands, 1))


def _saturated_counts(obs: Observation) -> tuple[list[Command], list[Command]]:
    """Saturated commands after the fault, and in as long a span before it."""
    span = obs.end - obs.fault
    after = [c for c in _between(obs, obs.fault, obs.end)
             if max(abs(u) for u in c.u) >= SATURATED]
    before = [c for c in _between(obs, obs.fault - span, obs.fault)
              if max(abs(u) for u in c.u) >= SATURATED]
    return after, before


def _saturation(obs: Observation) -> str:
    """Saturated commands after the fault against the same span before it, and the first
    saturated one after it (when it came, which phase preceded it)."""
    after, before = _saturated_counts(obs)
    text = f"saturated commands: {len(after)} after, {len(before)} in as long before"
    if after:
        first = after[0]
        previous = [t.record.phase for t in obs.ticks if t.received < first.received]
        text += (f"; first ({first.u[0]:.2f}, {first.u[1]:.2f}) at +"
                 f"{first.received - obs.fault:.2f} s after a "
                 f"'{previous[-1] if previous else '?'}' tick")
    return text


def _quote(text: str, limit: int = 90) -> str:
    return f"'{text[:limit]}{'...' if len(text) > limit else ''}'" if text else "none"


# =========================================================================== scenarios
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


def _path(xy: np.ndarray, times: np.ndarray | None = None, frame: str = "odom") -> PathMsg:
    msg = PathMsg()
    msg.header.frame_id = frame
    for k, (x, y) in enumerate(np.asarray(xy, dtype=float)):
        pose = PoseStamped()
        pose.header.frame_id = frame
        if times is not None:
            pose.header.stamp = messages.time_msg(round(1e9 * (100.0 + times[k])))
        pose.pose.position.x, pose.pose.position.y = float(x), float(y)
        pose.pose.orientation.w = 1.0
        msg.poses.append(pose)
    return msg


def _robot_xy(r: Rig) -> np.ndarray:
    return r.odometry_state()[:2]


# ---- 1, 2: the odometry source dies
def run_future_then_dies(log_dir: Path) -> Observation:
    with rig(log_dir) as r:
        r.start_controller()
        r.wait_phase("collecting", 10)
        r.stamp_offset_ns = 2_000_000_000
        future = time.monotonic()
        r.spin_for(1.0)
        r.source = False
        died = time.monotonic()
        end = r.spin_for(2.5)  # past the last sample's (future) stamp
        return r.observation(future, end, zero_from=died, future=future, died=died)


def check_future_then_dies(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    died = obs.facts["died"]
    ahead = _has(messages_between(obs, obs.facts["future"], died), "ahead of the tick")
    refused = next((c for c in obs.commands if c.received >= obs.facts["future"] and c.zero),
                   None)
    refused_s = refused.received - obs.facts["future"] if refused else math.nan
    moving = [c for c in _between(obs, died + ZERO_WITHIN) if not c.zero]
    passed = m["zero_s"] <= ZERO_WITHIN and not moving and bool(ahead)
    return passed, (f"future stamps: zero after {refused_s:.3f} s, {_quote(ahead)}; source "
                    f"dead: zero after {m['zero_s']:.3f} s, {len(moving)} non-zero commands "
                    f"later than {ZERO_WITHIN} s")


def run_source_dies(log_dir: Path) -> Observation:
    with rig(log_dir) as r:
        r.start_controller()
        r.wait_phase("collecting", 20)
        r.source = False
        died = time.monotonic()
        end = r.spin_for(1.5)
        return r.observation(died, end)


def check_source_dies(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    old = _has(messages_between(obs, obs.fault), "old (odom_timeout")
    moving = [c for c in _between(obs, obs.fault + ZERO_WITHIN) if not c.zero]
    before = [c for c in _between(obs, obs.fault - 0.5, obs.fault) if not c.zero]
    passed = m["zero_s"] <= ZERO_WITHIN and not moving and bool(old) and bool(before)
    return passed, (f"zero after {m['zero_s']:.3f} s, {len(moving)} non-zero commands later "
                    f"than {ZERO_WITHIN} s, {_quote(old)}")


# ---- 3: a pose jump; a zero quaternion
SETTLED = 40
"""Tracking ticks before an odometry glitch (2 s): the start-of-tracking transient, which
may saturate, is over, so the second before the glitch is a fair baseline."""


def run_pose_jump(log_dir: Path) -> Observation:
    with rig(log_dir) as r:
        r.start_controller()
        r.wait_phase("tracking", SETTLED)
        r.inject(_moved(100.0))
        fault = r.wait_injected()
        end = r.spin_for(1.0)
        return r.observation(fault, end)


def check_pose_jump(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    after = _between(obs, obs.fault, obs.end)
    ignored = _has(messages_between(obs, obs.fault), "odometry ignored")
    stopped = sum(t.record.phase == "stopped" for t in obs.ticks if t.received >= obs.fault)
    runs = _longest_saturated_run(after)
    saturated, baseline = _saturated_counts(obs)
    # Tracking may saturate by itself: only saturation beyond the second before counts.
    passed = bool(ignored) and len(saturated) <= len(baseline) and stopped == 0
    return passed, (f"{_quote(ignored)}; {runs} saturated commands in a row, {stopped} "
                    f"stopped ticks after it; {_saturation(obs)}")


def run_zero_quaternion(log_dir: Path) -> Observation:
    with rig(log_dir) as r:
        r.start_controller()
        r.wait_phase("tracking", SETTLED)
        r.inject(*[_zero_quaternion] * 10)  # 0.2 s of it
        fault = r.wait_injected()
        r.spin_for(0.3)
        r.wait_phase("tracking", 5, timeout=10.0)
        return r.observation(fault, time.monotonic())


def check_zero_quaternion(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    invalid = _has(messages_between(obs, obs.fault), "odometry is invalid")
    after = _between(obs, obs.fault)
    runs = _longest_saturated_run(after)
    passed = bool(invalid) and m["zero_s"] <= ZERO_WITHIN and runs == 0
    return passed, (f"zero after {m['zero_s']:.3f} s, {_quote(invalid)}; {runs} saturated "
                    f"commands in a row; tracking resumed; {_saturation(obs)}")


# ---- 4: a heading glitch
def run_heading_glitch(log_dir: Path) -> Observation:
    with rig(log_dir) as r:
        r.start_controller()
        r.wait_phase("tracking", SETTLED)
        r.inject(_turned(2.0), _turned(4.0))
        fault = r.wait_injected()
        end = r.spin_for(1.5)
        return r.observation(fault, end)


def check_heading_glitch(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    before = _between(obs, obs.fault - 0.3, obs.fault)
    after = _between(obs, obs.fault, obs.end)
    if not before or not after:
        return False, "no commands around the glitch"
    reference = before[-1].u[1]
    deviation = max(abs(c.u[1] - reference) for c in after[:20])  # the first second
    ignored = _has(messages_between(obs, obs.fault), "odometry ignored")
    runs = _saturated_runs(after, 1)
    passed = runs == 0 and deviation <= 0.3 and bool(ignored)
    return passed, (f"max |u_w - u_w before| {deviation:.3f} in 1 s, {runs} saturated u_w in a "
                    f"row, {_quote(ignored)}; {_saturation(obs)}")


# ---- 5: the odometry frame re-based
def run_rebased(log_dir: Path) -> Observation:
    with rig(log_dir) as r:
        r.frame = (5.0, 0.0, 0.0)  # the robot starts at (5, 0) in its odometry frame
        r.start_controller()
        r.wait_phase("tracking", 20)
        before = _robot_xy(r).tolist()
        r.rebase_to_origin()
        fault = time.monotonic()
        r.spin_until(lambda: any(t.received > fault and t.record.phase == "tracking"
                                 for t in r.ticks), 10.0)
        end = r.spin_for(3.0)
        return r.observation(fault, end, pose_before=before)


def check_rebased(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    said = messages_between(obs, obs.fault)
    rebased = _has(said, "re-based")
    resync = any(t.record.phase == "resync" for t in obs.ticks if t.received >= obs.fault)
    # From the first resync on: the ticks before it still used the old frame (the first
    # samples of a re-based frame are ignored as glitches until they agree).
    resumed = next((i for i, t in enumerate(obs.ticks)
                    if t.received >= obs.fault and t.record.phase == "resync"), len(obs.ticks))
    tracking = [t.record for t in obs.ticks[resumed:] if t.record.phase == "tracking"]
    if not tracking:
        return False, f"{_quote(rebased)}; no tracking after it"
    first = tracking[0]
    start_gap = math.hypot(first.ref_x - first.x, first.ref_y - first.y)
    error = max(math.hypot(t.ref_x - t.x, t.ref_y - t.y) for t in tracking)
    farthest = max(math.hypot(t.x, t.y) for t in tracking)
    passed = bool(rebased) and resync and start_gap < 0.5 and error < 1.0 and farthest < 4.0
    return passed, (f"{_quote(rebased)}; resync {'yes' if resync else 'no'}; reference starts "
                    f"{start_gap:.2f} m from the robot, max error {error:.2f} m over "
                    f"{len(tracking)} ticks, robot within {farthest:.2f} m of the new origin")


# ---- 6: a huge reference
HUGE_POSES = 100_000


def run_huge_reference(log_dir: Path) -> Observation:
    with rig(log_dir) as r:
        xy = np.column_stack([np.linspace(0.0, 10.0, HUGE_POSES), np.zeros(HUGE_POSES)])
        data = serialize_message(_path(xy))  # before the run: building it takes a while
        r.start_controller()
        r.wait_phase("tracking", 10)
        fault = r.publish_reference(data)
        published = time.monotonic() - fault
        # Until the refusal is seen and ticks flow again (a stall ends), 30 s at most.
        r.spin_until(lambda: sum(t.received > fault and "max_reference_poses" in t.message
                                 for t in r.ticks) >= 10, 30.0)
        end = r.spin_for(0.5)
        return r.observation(fault, end, zero_from=math.nan, bytes=len(data),
                             publish_s=published)


def check_huge_reference(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    error = _has(messages_between(obs, obs.fault, level=2), "max_reference_poses")
    tracking = sum(t.record.phase == "tracking" for t in obs.ticks if t.received >= obs.fault)
    stall_ok = m["stall_s"] < 2 * load_controller_settings().sample_time
    passed = bool(error) and stall_ok and tracking > 0
    return passed, (f"ERROR {_quote(error)}; largest tick gap {1e3 * m['stall_s']:.0f} ms "
                    f"({obs.facts['bytes'] / 1e6:.1f} MB message, published in "
                    f"{obs.facts['publish_s']:.2f} s); {tracking} tracking ticks after it")


# ---- 7, 8, 9: references
def _offer(log_dir: Path, make: Callable[[Rig], PathMsg], watch: float = 1.5) -> Observation:
    with rig(log_dir) as r:
        r.start_controller()
        r.wait_phase("collecting", 10)
        fault = r.publish_reference(make(r))
        end = r.spin_for(watch)
        return r.observation(fault, end, zero_from=math.nan)


def run_fast_reference(log_dir: Path) -> Observation:
    def make(r: Rig) -> PathMsg:
        times = np.linspace(0.0, 10.0, 101)  # 30 m in 10 s: 3 m/s
        xy = _robot_xy(r) + np.column_stack([3.0 * times, np.zeros_like(times)])
        return _path(xy, times)
    return _offer(log_dir, make)


def check_fast_reference(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    said = messages_between(obs, obs.fault)
    fast, following = _has(said, "too fast"), _has(said, "following a")
    return bool(fast and following), f"{_quote(fast)}; {_quote(following)}"


def run_far_reference(log_dir: Path) -> Observation:
    def make(r: Rig) -> PathMsg:
        times = np.linspace(0.0, 20.0, 41)
        xy = _robot_xy(r) + np.column_stack([50.0 + 0.2 * times, np.zeros_like(times)])
        return _path(xy, times)
    return _offer(log_dir, make)


def check_far_reference(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    far = _has(messages_between(obs, obs.fault, level=1), "m from the robot")
    return bool(far), f"WARN {_quote(far)}"


def run_map_reference(log_dir: Path) -> Observation:
    def make(r: Rig) -> PathMsg:
        return _path(_robot_xy(r) + np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]),
                     frame="map")
    return _offer(log_dir, make)


def check_map_reference(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    error = _has(messages_between(obs, obs.fault, level=2), "'map'")
    followed = _has(messages_between(obs, obs.fault), "following a")
    return bool(error) and not followed, f"ERROR {_quote(error)}; followed: {bool(followed)}"


def run_nan_reference(log_dir: Path) -> Observation:
    def make(r: Rig) -> PathMsg:
        return _path(np.array([[0.0, 0.0], [math.nan, 1.0], [2.0, 0.0]]))
    return _offer(log_dir, make)


def check_nan_reference(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    error = _has(messages_between(obs, obs.fault, level=2), "finite positions")
    return bool(error), f"ERROR {_quote(error)}"


# ---- 10: use_sim_time at run time
def run_use_sim_time(log_dir: Path) -> Observation:
    with rig(log_dir) as r:
        r.start_controller()
        r.wait_phase("collecting", 5)
        client = r.node.create_client(SetParameters, "/controller/set_parameters")
        if not r.spin_until(client.service_is_ready, 10.0):
            raise ScenarioError("/controller/set_parameters is not available")
        results = []
        fault = time.monotonic()
        for parameter in (Parameter("use_sim_time", value=True), Parameter("horizon", value=10)):
            future = client.call_async(SetParameters.Request(
                parameters=[parameter.to_parameter_msg()]))
            if not r.spin_until(future.done, 10.0):
                raise ScenarioError("set_parameters did not answer")
            result = future.result().results[0]
            results.append({"name": parameter.name, "successful": result.successful,
                            "reason": result.reason})
        ticks_at = len(r.ticks)
        end = r.spin_for(1.0)
        return r.observation(fault, end, zero_from=math.nan, results=results,
                             ticks_after=len(r.ticks) - ticks_at)


def check_use_sim_time(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    results = obs.facts["results"]
    refused = all(not result["successful"] for result in results)
    ticks = obs.facts["ticks_after"]
    text = "; ".join(f"{r['name']}: {'accepted' if r['successful'] else 'refused'} "
                     f"{_quote(r['reason'], 60)}" for r in results)
    return refused and ticks >= 15, f"{text}; {ticks} ticks in the next 1 s"


# ---- 11: bad parameters
BAD_PARAMETERS: dict[str, tuple[str, str | None]] = {
    "param_typo": ("-p horizn:=10", None),
    "params_file_typo": ("params file with the key 'horizn'",
                         "controller:\n  ros__parameters:\n    horizn: 10\n"),
    "params_file_wrong_node": ("params file for node 'contoller'",
                               "contoller:\n  ros__parameters:\n    horizon: 10\n"),
    "params_file_unparsable": ("params file that does not parse",
                               "controller:\n  ros__parameters: [horizon: 10\n"),
    "params_file_missing": ("params file that does not exist", None),
}


def _run_bad_parameters(name: str, log_dir: Path) -> Observation:
    log_dir.mkdir(parents=True, exist_ok=True)
    text = BAD_PARAMETERS[name][1]
    if name == "param_typo":
        ros_args = ["-p", "horizn:=10"]
    else:
        path = log_dir / f"{name}.yaml"
        if text is not None:
            path.write_text(text)
        ros_args = ["--params-file", str(path)]
    start = time.monotonic()
    with lease_domain(os.getpid() + 31) as lease:
        try:
            result = subprocess.run(processes.node_command("controller", ros_args),
                                    env=processes.isolated_env(lease.domain_id),
                                    capture_output=True, text=True, timeout=90, check=False)
            code, output = result.returncode, result.stdout + result.stderr
        except subprocess.TimeoutExpired as error:
            code, output = None, f"still running after {error.timeout} s"
    (log_dir / "controller.log").write_text(output)
    return Observation(facts={"exit": code, "output": output.strip(),
                              "seconds": time.monotonic() - start})


def _check_bad_parameters(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    lines = [line for line in obs.facts["output"].splitlines() if line.strip()]
    first = lines[0] if lines else ""
    passed = (obs.facts["exit"] == 2 and len(lines) == 1 and "Traceback" not in
              obs.facts["output"])
    return passed, f"exit {obs.facts['exit']}, {len(lines)} line(s): {_quote(first, 120)}"


# ---- 12: NaN odometry, SIGTERM, SIGKILL
def run_nan_odometry(log_dir: Path) -> Observation:
    with rig(log_dir) as r:
        r.start_controller()
        r.wait_phase("collecting", 10)
        r.mutate = _nan_odometry
        fault = time.monotonic()
        r.spin_for(0.5)
        r.mutate = None
        cleared = time.monotonic()
        r.wait_phase("collecting", 10, timeout=10.0)
        return r.observation(fault, time.monotonic(), cleared=cleared)


def check_nan_odometry(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    cleared = obs.facts["cleared"]
    said = _has(messages_between(obs, obs.fault, cleared + 0.1), "not finite")
    held = [c for c in _between(obs, obs.fault + ZERO_WITHIN, cleared) if not c.zero]
    resumed = [t.record for t in obs.ticks if t.received > cleared + 0.1]
    moving = any(r.phase == "collecting" and r.u_v != 0.0 for r in resumed)
    passed = m["zero_s"] <= ZERO_WITHIN and not held and bool(said) and moving
    return passed, (f"zero after {m['zero_s']:.3f} s, {_quote(said)}, {len(held)} non-zero "
                    f"commands while NaN; resumed collecting: {moving}")


def run_sigterm(log_dir: Path) -> Observation:
    with rig(log_dir) as r:
        r.start_controller()
        r.wait_phase("collecting", 10)
        r.expected_exit.add("controller")
        process = r.children["controller"]
        fault = time.monotonic()
        process.send_signal(signal.SIGTERM)
        # Spin meanwhile: the commands are timed as they arrive.
        r.spin_until(lambda: process.poll() is not None, 30.0)
        code = process.poll()
        end = r.spin_for(0.3)
        log = r.log("controller")
        return r.observation(fault, end, exit=code, traceback="Traceback" in log,
                             last_zero=bool(r.commands) and r.commands[-1].zero)


def check_sigterm(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    f = obs.facts
    moving = [c for c in _between(obs, obs.fault + ZERO_WITHIN) if not c.zero]
    passed = f["exit"] == 0 and f["last_zero"] and not f["traceback"] and not moving
    return passed, (f"exit {f['exit']}, zero after {m['zero_s']:.3f} s, last Twist zero: "
                    f"{f['last_zero']}, {len(moving)} non-zero later than {ZERO_WITHIN} s, "
                    f"traceback: {f['traceback']}")


def run_sigkill(log_dir: Path) -> Observation:
    with rig(log_dir, plant=False) as r:
        r.start("ugv_sim")
        r.start_controller()
        if not r.spin_until(lambda: bool(r.odoms) and r.odoms[-1].twist.twist.linear.x > 0.2,
                            30.0):
            raise ScenarioError("the robot never moved")
        r.expected_exit.add("controller")
        fault = time.monotonic()
        r.children["controller"].send_signal(signal.SIGKILL)
        r.children["controller"].wait(10)
        at = len(r.odoms)
        cmd_timeout = load_sim_settings().cmd_timeout
        end = r.spin_for(cmd_timeout + 2.5)
        speeds = [m.twist.twist.linear.x for m in r.odoms[at:]]
        times = [messages.stamp_seconds(m.header.stamp) for m in r.odoms[at:]]
        # The sim's applied command drops to zero when v starts to decay from its hold.
        falling = next((i for i in range(1, len(speeds)) if speeds[i] < speeds[i - 1] - 1e-6
                        and all(s <= speeds[i - 1] + 1e-9 for s in speeds[i:])), None)
        drop = times[falling] - times[0] if falling is not None else math.nan
        return r.observation(fault, end, zero_from=math.nan, cmd_timeout=cmd_timeout,
                             final_v=speeds[-1] if speeds else math.nan, decay_from=drop)


def check_sigkill(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    f = obs.facts
    passed = f["final_v"] < 1e-2 and f["decay_from"] <= f["cmd_timeout"] + 0.15
    return passed, (f"sim's v decays from {f['decay_from']:.2f} s after the kill "
                    f"(cmd_timeout {f['cmd_timeout']:g} s), v {f['final_v']:.4f} m/s at "
                    f"{f['cmd_timeout'] + 2.5:g} s")


def _bad(name: str, what: str) -> Scenario:
    return Scenario(name, f"{what}: exit 2, one line, no traceback",
                    lambda log_dir: _run_bad_parameters(name, log_dir),
                    _check_bad_parameters, generic=False)


SCENARIOS: tuple[Scenario, ...] = (
    Scenario("future_stamp_then_dies", "odometry stamped 2 s ahead refused (stopped); "
             f"source dies: zero within {ZERO_WITHIN} s, no command after",
             run_future_then_dies, check_future_then_dies),
    Scenario("odometry_dies", f"zero within {ZERO_WITHIN} s (odom_timeout), no command after",
             run_source_dies, check_source_dies),
    Scenario("pose_jump_100m", "ignored as a glitch (WARN 'odometry ignored'), no saturated "
             "command, no stop", run_pose_jump, check_pose_jump),
    Scenario("zero_quaternion", f"stopped 'odometry is invalid', zero within {ZERO_WITHIN} s, "
             "no saturated command, resumes", run_zero_quaternion, check_zero_quaternion),
    Scenario("heading_glitch", "+2 then +4 rad on two samples: ignored, u_w stays within 0.3 "
             "of before, no saturated u_w run", run_heading_glitch, check_heading_glitch),
    Scenario("rebased_odometry", "5 m jump that stays: WARN 're-based', resync, reference "
             "restarts at the robot (< 0.5 m), no drive back", run_rebased, check_rebased),
    Scenario("huge_reference", f"{HUGE_POSES} poses: ERROR 'max_reference_poses', no tick gap "
             ">= 2 Ts", run_huge_reference, check_huge_reference),
    Scenario("fast_reference", "needs 3 m/s: WARN 'too fast', followed slower",
             run_fast_reference, check_fast_reference),
    Scenario("far_reference", "starts 50 m away: WARN 'm from the robot'", run_far_reference,
             check_far_reference),
    Scenario("map_frame_reference", "frame 'map': ERROR naming the frame, not followed",
             run_map_reference, check_map_reference),
    Scenario("nan_reference", "a NaN position: ERROR with its reason in /diagnostics",
             run_nan_reference, check_nan_reference),
    Scenario("use_sim_time_at_run_time", "set_parameters use_sim_time (and horizon) refused "
             "(read-only), ticks go on", run_use_sim_time, check_use_sim_time),
    *(_bad(name, what) for name, (what, _) in BAD_PARAMETERS.items()),
    Scenario("nan_odometry", f"stopped 'not finite', zero within {ZERO_WITHIN} s, resumes",
             run_nan_odometry, check_nan_odometry),
    Scenario("sigterm", "exit 0, last Twist zero, no traceback", run_sigterm, check_sigterm),
    Scenario("sigkill_sim_cmd_timeout", "ugv_sim stops applying the last command after its "
             "cmd_timeout, v decays to 0", run_sigkill, check_sigkill),
)
"""Every scenario, in the order of the table."""


def run_scenario(scenario: Scenario, log_dir: Path) -> dict[str, Any]:
    """Run one scenario; its row (measures, pass/fail, observed text)."""
    sample_time = load_controller_settings().sample_time
    start = time.monotonic()
    try:
        obs = scenario.run(log_dir)
    except ScenarioError as error:
        obs, problem = Observation(), str(error)
    else:
        problem = ""
    m = measure(obs, sample_time)
    if problem:
        passed, observed = False, f"could not run: {problem}"
    else:
        passed, observed = scenario.check(obs, m)
        if scenario.generic and (m["out_of_bounds"] or m["nan"]):
            passed = False
            observed += (f"; {m['out_of_bounds']} commands out of bounds, {m['nan']} NaN "
                         "published")
    return {"scenario": scenario.name, "expected": scenario.expected, "observed": observed,
            "passed": passed, **m, "seconds": time.monotonic() - start, "facts": obs.facts}
