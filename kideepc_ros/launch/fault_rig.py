"""A fault scenario's ROS world: the leased domain, the controller, the probe with its plant.

:class:`Rig` (use it through :func:`rig`) starts the child nodes, integrates the plant with
the commands it receives, publishes (and corrupts) the odometry and records what comes back.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.qos import QoSProfile

from ..core.params import load_sim_settings
from ..core.plants import make_plant
from ..core.trace import STATUS_NAME, TickRecord
from ..nodes import messages
from .domain import lease_domain
from .fault_types import (
    ODOM_RATE,
    PHASE_TIMEOUT,
    START_TIMEOUT,
    Command,
    Observation,
    ScenarioError,
    Tick,
    fast_parameters,
)
from .probe import ProbeSession, localhost_environment


class Rig(ProbeSession):
    """One scenario's ROS world: child nodes, and the probe with its plant, in domain
    ``domain_id`` (:class:`~.probe.ProbeSession`: children, logs, the end).

    Args:
        domain_id: the leased domain.
        log_dir: where the children's logs go.
        plant: integrate the probe's plant and publish its odometry (False: e.g. ugv_sim
            publishes it, or no one does).
    """

    def __init__(self, domain_id: int, log_dir: Path, plant: bool = True) -> None:
        super().__init__(domain_id, log_dir, "faults_probe")
        self.expected_exit: set[str] = set()
        """Children that may exit without failing the scenario (it signals them)."""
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

    def corrupt(self, mutate: Callable[[Odometry], Odometry] | None) -> float:
        """Pass every odometry sample from now on through ``mutate`` (None: no longer);
        now (monotonic s)."""
        self.mutate = mutate
        return time.monotonic()

    def stop_source(self) -> float:
        """The odometry source dies: no sample from now on; now (monotonic s)."""
        self.source = False
        return time.monotonic()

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
    def start_controller(self, *params: str) -> None:
        """Start the controller (short data window) and wait for its first ticks."""
        self.start("controller", *fast_parameters(), *params)
        if not self.spin_until(lambda: len(self.ticks) >= 3, START_TIMEOUT):
            raise ScenarioError("the controller never ticked")

    def start_until(self, phase: str, count: int) -> None:
        """Start the controller (:meth:`start_controller`), then wait for ``count`` ticks of
        ``phase``: where most scenarios inject their fault."""
        self.start_controller()
        self.wait_phase(phase, count)

    def wait_configured(self, timeout: float = START_TIMEOUT) -> None:
        """Wait until every probe subscription but odom has a publisher: the controller
        has built its solver and created its endpoints (on a sim clock it ticks only once
        a sim steps)."""
        subscriptions = [s for s in self.node.subscriptions if s.topic_name != "/odom"]
        if not self.spin_until(lambda: all(s.get_publisher_count() > 0
                                           for s in subscriptions), timeout):
            raise ScenarioError("the controller's endpoints never appeared")

    def _check_alive(self) -> bool:
        for name, process in self.children.items():
            if name not in self.expected_exit and process.poll() is not None:
                tail = " | ".join(self.log(name).strip().splitlines()[-3:])
                raise ScenarioError(f"{name} exited with {process.returncode}: {tail}")
        return False

    # ------------------------------------------------------------------------ spinning
    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Spin the probe until ``predicate()`` or ``timeout`` wall seconds (a child that
        exits unexpectedly raises :class:`ScenarioError`)."""
        return self.spin(predicate, timeout, 0.005, self._check_alive)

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



@contextmanager
def rig(log_dir: Path, plant: bool = True) -> Iterator[Rig]:
    """A :class:`Rig` in a freshly leased domain, torn down on exit."""
    with lease_domain(os.getpid() + 7919 * int(time.monotonic())) as lease, \
            localhost_environment():
        session = Rig(lease.domain_id, log_dir, plant)
        try:
            yield session
        finally:
            session.close()


def path_message(xy: np.ndarray, times: np.ndarray | None = None, frame: str = "odom") -> PathMsg:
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


def robot_xy(r: Rig) -> np.ndarray:
    return r.odometry_state()[:2]
