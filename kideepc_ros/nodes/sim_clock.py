"""Node ``sim_clock``: one ``/clock`` for a fleet of lock-stepped ``ugv_sim`` nodes.

Each sim of the fleet runs in sim clock mode with its ``/clock`` remapped into its namespace
(``--ros-args -r __ns:=/robot1 -r /clock:=/robot1/clock``), so it publishes its own time there:
step k is its odometry stamped k Ts, then k Ts on its clock topic, then the wait for its
command. This node publishes ``/clock`` = the earliest of those times
(:class:`~kideepc_ros.core.fleet_clock.EarliestClock`, from the sims' first step on) as soon
as it moves: ROS time reaches
step k once every sim has published its odometry of step k, each controller's tick k is then
served with its own sample, and a run is as deterministic as one robot's (``kideepc demo
--robots K``, sim clock). While the time stands still the last value is republished every
:data:`REPUBLISH_PERIOD` (a ``/clock`` subscriber may be best effort, as rclpy's is).

Parameters (declared here, no params file: ``kideepc demo`` sets both):
    clocks (string[]): the sims' clock topics, e.g. ``['/robot1/clock', '/robot2/clock']``;
        required.
    subscribers (int): ``/clock`` subscribers (the controllers, a recorder) to wait for before
        the first ``/clock``, :data:`START_WAIT` wall seconds at most; default 1.

Exit status 2 (one line) on a missing or repeated clock topic or ``subscribers`` < 1.
"""

from __future__ import annotations

import sys
import time

from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg

from ..core.config import ConfigError
from ..core.fleet_clock import EarliestClock
from . import messages
from .common import run_node

REPUBLISH_PERIOD = 0.1
"""Wall seconds between two publications of a /clock that stands still."""
START_WAIT = 10.0
"""Wall seconds the first /clock waits for ``subscribers`` matched subscribers."""


def _nanoseconds(msg: ClockMsg) -> int:
    return msg.clock.sec * 1_000_000_000 + msg.clock.nanosec


class SimClockNode(Node):
    """Subscribes to every sim's clock topic and publishes the earliest as ``/clock``."""

    NAME = "sim_clock"

    def __init__(self) -> None:
        super().__init__(self.NAME)
        try:
            clocks = self.declare_parameter("clocks", Parameter.Type.STRING_ARRAY).value or []
            subscribers = self.declare_parameter("subscribers", 1).value
        except InvalidParameterTypeException as error:
            raise ConfigError(f"{error} ('clocks' is a list of topic names, 'subscribers' an "
                              "integer)") from error
        if not isinstance(subscribers, int) or subscribers < 1:
            raise ConfigError(f"parameter 'subscribers' must be an integer >= 1; got "
                              f"{subscribers!r}")
        self.clock = EarliestClock([self.resolve_topic_name(c) for c in clocks])
        self._subscribers = subscribers
        self._started = time.monotonic()
        self._released = False  # the first /clock went out
        self.published = 0
        self.clock_pub = self.create_publisher(ClockMsg, "/clock", 10)
        self._subs = [self.create_subscription(
            ClockMsg, name, lambda msg, name=name: self._on_clock(name, msg), 10)
            for name in self.clock.waiting_for]
        self.create_timer(REPUBLISH_PERIOD, self._republish,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"merging {len(self._subs)} sim clocks into /clock: "
                               f"{', '.join(self.clock.waiting_for)}")

    def _ready(self) -> bool:
        """The first /clock may go out: its subscribers are matched (or waited for enough)."""
        if not self._released:
            matched = self.clock_pub.get_subscription_count() >= self._subscribers
            if not (matched or time.monotonic() - self._started > START_WAIT):
                return False
            self._released = True
            self.get_logger().info(f"every sim stepped, {self.clock_pub.get_subscription_count()}"
                                   " /clock subscribers: stepping")
        return True

    def _publish(self) -> None:
        if self.clock.current is not None and self._ready():
            self.clock_pub.publish(ClockMsg(clock=messages.time_msg(self.clock.current)))
            self.published += 1

    def _on_clock(self, name: str, msg: ClockMsg) -> None:
        if self.clock.report(name, _nanoseconds(msg)) is not None:
            self._publish()

    def _republish(self) -> None:
        self._publish()

    def on_shutdown(self) -> None:
        """Log where the fleet's time stopped."""
        at = self.clock.current
        self.get_logger().info(
            f"stopped at /clock = {at * 1e-9:.2f} s" if at is not None else
            f"stopped before every sim reported (waiting for {', '.join(self.clock.waiting_for)})")


def main(args: list[str] | None = None) -> None:
    """Entry point of ``sim_clock``."""
    sys.exit(run_node(SimClockNode, args))


if __name__ == "__main__":
    main()
