"""How ``ugv_sim``'s plant moves: the only place where its two clock modes differ.

- :class:`RealTimePlant` (``clock_mode: wall``): a robot in real time. The plant integrates
  exactly the time that passed on the node's clock (command held, velocity lags solved
  exactly) up to each odometry message (``odom_rate``, 50 Hz) and up to each new command, so
  a late timer never loses simulated time. A command acts from its publication time
  (``command_timing: published``, the default: a robot's base runs on its own hardware, so a
  stall of this computer does not delay it; a command that arrives after the plant already
  moved past that time acts from its arrival) or from its arrival (``received``: a base that
  shares the busy computer).
- :class:`LockstepPlant` (``clock_mode: sim``): the node owns ROS time and publishes
  ``/clock``. Step k: publish the odometry stamped k Ts, then ``/clock`` = k Ts; wait for the
  next ``cmd_vel`` (the command for step k), apply it for one Euler step of Ts (the paper's
  plant), repeat; without a command within ``step_timeout`` wall seconds the plant steps with
  the held one. A run is deterministic and as fast as the controller.

Both move only between :meth:`start` and :meth:`stop` (``ugv_sim``'s activate and deactivate):
stopped, the simulation is paused (no odometry; in sim clock no ``/clock`` either, so ROS time
stands still) and resumes where it stopped. Both start once ``subscribers`` nodes subscribe
``odom`` (sim clock: and ``/clock``, and a
controller publishes ``cmd_vel``), at most :data:`START_WAIT` later, so a recording starts with
the run's first sample.
"""

from __future__ import annotations

import time
from typing import Protocol

import numpy as np
from rclpy.clock import Clock, ClockType
from rosgraph_msgs.msg import Clock as ClockMsg

from ..core.config import SimSettings
from ..core.plants import HeldCommand, Plant
from . import messages
from .common import AfterReady

START_WAIT = 10.0
"""Wall seconds the first step waits for the expected subscribers."""
POLL_PERIOD = 0.01
"""Wall period (s) of the sim-clock supervisor (start-up matching, step time-out)."""
CLOCK_REPUBLISH = 0.1
"""Wall period (s) at which a waiting sim clock republishes ``/clock`` (it is best effort)."""


class SimNode(Protocol):
    """What a stepper needs of the ``ugv_sim`` node (an rclpy Node with these)."""

    settings: SimSettings
    plant: Plant
    command: HeldCommand
    odom_pub: object
    cmd_sub: object

    def publish_odom(self, stamp_ns: int) -> None: ...


class RealTimePlant:
    """Wall clock: integrate the time that actually passed, publish odometry at ``odom_rate``."""

    def __init__(self, node: SimNode) -> None:
        self.node = node
        self._plant_ns: int | None = None  # plant time, node clock (ns); None before the start
        self._wait_start = time.monotonic()
        self._timer = None
        self._ran = False

    def start(self) -> None:
        """Publish odometry from now on; after a pause the plant goes on from where it was."""
        if self._ran:
            self._plant_ns = self._now_ns()  # the paused time is not simulated
        self._wait_start = time.monotonic()
        self._guard = AfterReady(self.node, self._publish)
        self._timer = self.node.create_timer(1.0 / self.node.settings.odom_rate, self._on_timer)

    def stop(self) -> None:
        """Pause: integrate up to now, then no more steps nor odometry."""
        self._advance_to(self._now_ns())
        self._ran = self._plant_ns is not None
        if self._timer is not None:
            self.node.destroy_timer(self._timer)
            self._guard.destroy()
            self._timer = None

    def _now_ns(self) -> int:
        return self.node.get_clock().now().nanoseconds

    def sync(self) -> None:
        """Integrate up to now (e.g. before the plant's lags change)."""
        if self._timer is not None:
            self._advance_to(self._now_ns())

    def _advance_to(self, now_ns: int) -> None:
        """Integrate from the plant's time to ``now_ns`` with the commands held meanwhile."""
        if self._plant_ns is None or now_ns <= self._plant_ns:
            return
        self.node.plant.advance_held(self._plant_ns * 1e-9, now_ns * 1e-9, self.node.command)
        self._plant_ns = now_ns

    def on_command(self, value: np.ndarray, published_ns: int | None = None) -> None:
        """Integrate with the old command up to when the new one acts, then switch to it.

        It acts from ``published_ns`` (its publication time, ``command_timing: published``)
        or, when that is None or not within ``cmd_timeout`` before now, from now (its
        receipt); never before the plant's time, which cannot be rewound.
        """
        now_ns = self._now_ns()
        acts_ns = now_ns
        timeout_ns = self.node.settings.cmd_timeout * 1e9
        if published_ns is not None and 0 <= now_ns - published_ns <= timeout_ns:
            acts_ns = max(published_ns, self._plant_ns or published_ns)
        if self._timer is not None:  # paused: the plant does not move
            self._advance_to(acts_ns)
        self.node.command.set(value, acts_ns * 1e-9)

    def _on_timer(self) -> None:
        # Publish after the commands that arrived with this timer (rclpy's wait-set executors
        # serve timers first): after a stall they then act from their publication times, not
        # after the odometry integrated past them.
        self._guard.trigger()

    def _publish(self) -> None:
        if self._timer is None:
            return  # stopped since the timer ran
        node, now_ns = self.node, self._now_ns()
        if self._plant_ns is None:
            # The robot rests until every expected odom subscriber (e.g. a recorder) is
            # matched, so a recording starts with the run's first sample.
            waited = time.monotonic() - self._wait_start
            if (node.odom_pub.get_subscription_count() < node.settings.subscribers
                    and waited < START_WAIT):
                return
            self._plant_ns = now_ns
        self._advance_to(now_ns)
        node.publish_odom(now_ns)

    def summary(self) -> str:
        """What to log at shutdown."""
        return "real-time plant stopped"


class LockstepPlant:
    """Sim clock: owns ROS time; one Euler step of Ts per command (see the module docstring)."""

    def __init__(self, node: SimNode) -> None:
        self.node = node
        self._step_ns = round(node.settings.sample_time * 1e9)
        self.clock_pub = node.create_publisher(ClockMsg, "/clock", 10)
        self.k = 0
        self._started = False
        self._waiting = False
        self._wait_start = time.monotonic()
        self._last_clock = 0.0
        self.timeout_steps = 0
        self._timer = None
        self._command_waiting = False

    def start(self) -> None:
        """Step from now on: the first step waits for the subscribers; after a pause, the step
        that waited goes on (at once if its command came meanwhile)."""
        self._wait_start = time.monotonic()
        self._publish_clock()
        self._timer = self.node.create_timer(POLL_PERIOD, self._supervise,
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))
        if self._waiting and self._command_waiting:
            self._advance()

    def stop(self) -> None:
        """Pause: no more steps, ROS time stands still."""
        if self._timer is not None:
            self.node.destroy_timer(self._timer)
            self._timer = None

    def sync(self) -> None:
        """Nothing to integrate: the plant moves in whole Euler steps only."""

    def _sim_time(self) -> float:
        return self.k * self._step_ns * 1e-9

    def on_command(self, value: np.ndarray, published_ns: int | None = None) -> None:
        """The command for step k: apply it and step at once if the step waits for it (its
        publication time does not matter: ROS time waits for it)."""
        self.node.command.set(value, self._sim_time())
        self._command_waiting = True
        if self._waiting and self._timer is not None:
            self._advance()

    def _publish_clock(self) -> None:
        self.clock_pub.publish(ClockMsg(clock=messages.time_msg(self.k * self._step_ns)))
        self._last_clock = time.monotonic()

    def _publish_step(self) -> None:
        """Odometry of step k, then ``/clock`` = k Ts; then wait for the command."""
        self.node.publish_odom(self.k * self._step_ns)
        self._publish_clock()
        self._waiting = True
        self._wait_start = time.monotonic()

    def _advance(self) -> None:
        """Apply the command for step k, step the plant, publish step k + 1."""
        self._waiting = self._command_waiting = False
        self.node.plant.step(self.node.command.at(self._sim_time()))
        self.k += 1
        self._publish_step()

    def _controller_matched(self) -> bool:
        node = self.node
        return (node.odom_pub.get_subscription_count() > 0
                and node.cmd_sub.get_publisher_count() > 0)

    def _all_matched(self) -> bool:
        """The controller and every expected subscriber (e.g. a recorder) see odom and /clock:
        the first step then reaches all of them."""
        wanted = self.node.settings.subscribers
        return (self._controller_matched()
                and self.node.odom_pub.get_subscription_count() >= wanted
                and self.clock_pub.get_subscription_count() >= wanted)

    def _supervise(self) -> None:
        waited = time.monotonic() - self._wait_start
        step_timeout = self.node.settings.step_timeout
        if not self._started:
            matched = self._all_matched()
            # Without a controller, step after step_timeout; with one, give the other
            # subscribers time to be discovered (up to START_WAIT) before starting without them.
            if (matched or (waited > step_timeout
                            and (not self._controller_matched() or waited > START_WAIT))):
                self.node.get_logger().info(
                    f"controller matched after {waited:.2f} s: stepping" if matched else
                    f"no controller after step_timeout ({waited:.2f} s): stepping anyway")
                self._started = True
                self._publish_step()
            elif time.monotonic() - self._last_clock > CLOCK_REPUBLISH:
                self._publish_clock()
            return
        if self._waiting and waited > step_timeout:
            self.timeout_steps += 1
            self._advance()
        elif self._waiting and time.monotonic() - self._last_clock > CLOCK_REPUBLISH:
            self._publish_clock()

    def summary(self) -> str:
        """What to log at shutdown."""
        return (f"stopped at step {self.k} (t = {self._sim_time():.2f} s); "
                f"{self.timeout_steps} steps without a fresh command")


def plant_stepper(node: SimNode) -> RealTimePlant | LockstepPlant:
    """The stepper of ``node.settings.clock_mode``."""
    return LockstepPlant(node) if node.settings.clock_mode == "sim" else RealTimePlant(node)
