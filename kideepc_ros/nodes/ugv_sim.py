"""Node ``ugv_sim``: the paper's UGV (:class:`~kideepc_ros.core.plant.SimulatedUGV`) on ROS.

Publishes ``nav_msgs/Odometry`` on ``odom`` (frame ``odom``, child ``base_link``) and applies
the ``geometry_msgs/Twist`` received on ``cmd_vel`` (``linear.x`` = u_v, ``angular.z`` =
u_omega, clipped; NaN -> 0). A command older than ``cmd_timeout`` is no longer applied.

Clock modes (parameter ``clock_mode``):

``wall``
    A timer at 1/Ts in real time steps the plant and publishes the odometry stamped with the
    node's clock, from the moment ``subscribers`` nodes subscribe ``odom`` (at most
    :data:`START_WAIT` later).
``sim``
    The node owns ROS time and publishes ``/clock``. Step k: publish the odometry stamped
    k Ts, then ``/clock`` = k Ts; wait for the next ``cmd_vel`` (the command for step k),
    apply it, step, repeat. If no command arrives within ``step_timeout`` wall seconds the
    plant steps with the held command (zero once older than ``cmd_timeout`` in sim time).
    Stepping starts once ``subscribers`` nodes subscribe ``odom`` and ``/clock`` and one
    publishes ``cmd_vel`` (without a controller: after ``step_timeout``), so a run is
    deterministic, recorded from its first step, and as fast as the controller.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg

from ..core.config import SimSettings
from ..core.plant import SimulatedUGV
from . import messages
from .common import declare_settings, run_node

START_WAIT = 10.0
"""Sim clock: wall seconds the first step waits for the expected subscribers once the
controller is there."""
POLL_PERIOD = 0.01
"""Wall period (s) of the sim-clock supervisor (start-up matching, step time-out)."""
CLOCK_REPUBLISH = 0.1
"""Wall period (s) at which a waiting sim clock republishes ``/clock`` (it is best effort)."""


class UgvSimNode(Node):
    """The simulated UGV; see the module docstring for the topics and clock modes."""

    def __init__(self) -> None:
        super().__init__("ugv_sim")
        self.settings: SimSettings = declare_settings(self, SimSettings, "ugv_sim.yaml")
        s = self.settings
        self.plant = SimulatedUGV(s)
        self._step_ns = round(s.sample_time * 1e9)
        self._pose_std = np.asarray(s.pose_noise_std)
        self._twist_std = np.asarray(s.twist_noise_std)
        self._command = np.zeros(2)
        self._command_time: float | None = None  # ROS (wall mode) or sim (sim mode) time, s
        self.odom_pub = self.create_publisher(Odometry, "odom", 10)
        self.cmd_sub = self.create_subscription(Twist, "cmd_vel", self._on_cmd, 10)
        self.sim_clock = s.clock_mode == "sim"
        if self.sim_clock:
            self.clock_pub = self.create_publisher(ClockMsg, "/clock", 10)
            self._k = 0
            self._started = False
            self._waiting = False
            self._wait_start = time.monotonic()
            self._last_clock = 0.0
            self.timeout_steps = 0
            self._publish_clock()
            self.create_timer(POLL_PERIOD, self._supervise,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            self._wall_started = False
            self._wall_wait_start = time.monotonic()
            self.create_timer(s.sample_time, self._wall_step)
        self.get_logger().info(
            f"UGV sim: Ts={s.sample_time} s, tau_v={s.tau_v} s, tau_omega={s.tau_omega} s, "
            f"clock {s.clock_mode}, cmd_timeout {s.cmd_timeout} s")

    # ------------------------------------------------------------------------ commands
    def _sim_time(self) -> float:
        return self._k * self._step_ns * 1e-9

    def _on_cmd(self, msg: Twist) -> None:
        self._command = self.plant.clip(messages.twist_command(msg))
        if self.sim_clock:
            self._command_time = self._sim_time()
            if self._waiting:
                self._advance()
        else:
            self._command_time = self.get_clock().now().nanoseconds * 1e-9

    def _applied_command(self, now: float) -> np.ndarray:
        """The held command, or zero once it is older than ``cmd_timeout`` (s)."""
        if self._command_time is None or now - self._command_time > self.settings.cmd_timeout:
            return np.zeros(2)
        return self._command

    def _publish_odom(self, stamp_ns: int) -> None:
        self.odom_pub.publish(messages.odometry(self.plant.measure(), stamp_ns,
                                                self._pose_std, self._twist_std))

    # ---------------------------------------------------------------------- wall clock
    def _wall_step(self) -> None:
        if not self._wall_started:
            # The robot rests until every expected odom subscriber (e.g. a recorder) is
            # matched, so a recording starts with the run's first sample.
            waited = time.monotonic() - self._wall_wait_start
            if (self.odom_pub.get_subscription_count() < self.settings.subscribers
                    and waited < START_WAIT):
                return
            self._wall_started = True
        now_ns = self.get_clock().now().nanoseconds
        self.plant.step(self._applied_command(now_ns * 1e-9))
        self._publish_odom(now_ns)

    # ----------------------------------------------------------------------- sim clock
    def _publish_clock(self) -> None:
        self.clock_pub.publish(ClockMsg(clock=messages.time_msg(self._k * self._step_ns)))
        self._last_clock = time.monotonic()

    def _publish_step(self) -> None:
        """Odometry of step k, then ``/clock`` = k Ts; then wait for the command."""
        self._publish_odom(self._k * self._step_ns)
        self._publish_clock()
        self._waiting = True
        self._wait_start = time.monotonic()

    def _advance(self) -> None:
        """Apply the command for step k, step the plant, publish step k + 1."""
        self._waiting = False
        self.plant.step(self._applied_command(self._sim_time()))
        self._k += 1
        self._publish_step()

    def _controller_matched(self) -> bool:
        return (self.odom_pub.get_subscription_count() > 0
                and self.cmd_sub.get_publisher_count() > 0)

    def _all_matched(self) -> bool:
        """The controller and every expected subscriber (e.g. a recorder) see odom and /clock:
        the first step then reaches all of them."""
        wanted = self.settings.subscribers
        return (self._controller_matched() and self.odom_pub.get_subscription_count() >= wanted
                and self.clock_pub.get_subscription_count() >= wanted)

    def _supervise(self) -> None:
        waited = time.monotonic() - self._wait_start
        if not self._started:
            matched = self._all_matched()
            # Without a controller, step after step_timeout; with one, give the other
            # subscribers time to be discovered (up to START_WAIT) before starting without them.
            if (matched or (waited > self.settings.step_timeout
                            and (not self._controller_matched() or waited > START_WAIT))):
                self.get_logger().info(
                    f"controller matched after {waited:.2f} s: stepping" if matched else
                    f"no controller after step_timeout ({waited:.2f} s): stepping anyway")
                self._started = True
                self._publish_step()
            elif time.monotonic() - self._last_clock > CLOCK_REPUBLISH:
                self._publish_clock()
            return
        if self._waiting and waited > self.settings.step_timeout:
            self.timeout_steps += 1
            self._advance()
        elif self._waiting and time.monotonic() - self._last_clock > CLOCK_REPUBLISH:
            self._publish_clock()

    def on_shutdown(self) -> None:
        """Log how far the simulation got."""
        if self.sim_clock:
            self.get_logger().info(f"stopped at step {self._k} (t = {self._sim_time():.2f} s); "
                                   f"{self.timeout_steps} steps without a fresh command")


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ugv_sim``."""
    sys.exit(run_node(UgvSimNode, args))


if __name__ == "__main__":
    main()
