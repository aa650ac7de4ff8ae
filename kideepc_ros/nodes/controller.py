"""Node ``controller``: the supervised receding-horizon controller of :mod:`kideepc_ros.core`.

A thin adapter: the method, its buffers, the odometry rules, counters and health live in
:class:`~kideepc_ros.core.supervisor.Supervisor` (built once at start-up); when the node ticks
is decided by a tick source (:mod:`.ticks`). The node declares the parameters, converts
messages to numbers and back, and publishes.

Topics:
    ``odom`` (in, ``nav_msgs/Odometry``), ``~/reference`` (in, ``nav_msgs/Path``: replaces the
    built-in reference; the poses' header stamps give the timing), ``cmd_vel`` (out,
    ``geometry_msgs/Twist``), ``~/predicted_path`` and ``~/reference_path`` (out,
    ``nav_msgs/Path``, poses k = 0..N, only built while subscribed), ``/diagnostics`` (out, one
    :data:`~kideepc_ros.core.trace.STATUS_NAME` status a tick holding a
    :class:`~kideepc_ros.core.trace.TickRecord`).

Zero Twist on shutdown.
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry, Path
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..core.config import ControllerSettings
from ..core.controller import StepResult
from ..core.supervisor import OdomSample, Supervisor
from ..core.trace import STATUS_NAME
from . import messages
from .common import declare_settings, keep_use_sim_time, run_node
from .path_cdr import PathPublisher
from .ticks import tick_source


class ControllerNode(Node):
    """KiDeePC / DeePC / NMPC controller node; see the module docstring."""

    NAME = "controller"

    def __init__(self) -> None:
        super().__init__(self.NAME)
        self.settings: ControllerSettings = declare_settings(self, ControllerSettings,
                                                             "controller.yaml")
        s = self.settings
        self.lockstep = s.clock_mode == "sim"
        if self.lockstep and not self.get_parameter("use_sim_time").value:
            self.get_logger().info("clock_mode sim: switching use_sim_time on")
            self.set_parameters([Parameter("use_sim_time", value=True)])
        keep_use_sim_time(self)
        self.supervisor = Supervisor(s)
        self.get_logger().info(f"{s.method} ({s.solver}) built in "
                               f"{1e3 * self.supervisor.core.build_time:.0f} ms")
        self._step_ns = round(s.sample_time * 1e9)
        # Endpoints only now that the solver exists: a sim clock starts stepping when it
        # sees them, so the first step is served at once.
        self.cmd_pub = self.create_publisher(Twist, "cmd_vel", 10)
        self.predicted_pub = self.create_publisher(Path, "~/predicted_path", 10)
        self.reference_pub = self.create_publisher(Path, "~/reference_path", 10)
        self._predicted_paths = PathPublisher(self.predicted_pub)
        self._reference_paths = PathPublisher(self.reference_pub)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 100)
        self.create_subscription(Odometry, "odom", self._on_odom, 10)
        self.create_subscription(Path, "~/reference", self._on_reference, 10)
        self._odom_frame = messages.ODOM_FRAME
        self.ticks = tick_source(self, s, self._tick, self.supervisor.mark_gap)

    # -------------------------------------------------------------------------- inputs
    def _on_odom(self, msg: Odometry) -> None:
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        # In lock-step the receive time says nothing (ROS time only moves with the sim).
        received = math.nan if self.lockstep else self.get_clock().now().nanoseconds * 1e-9
        self._odom_frame = msg.header.frame_id or self._odom_frame
        self.supervisor.add_odometry(OdomSample(
            stamp_ns * 1e-9, messages.odometry_state(msg), received,
            messages.orientation_problem(msg.pose.pose.orientation)))
        self.ticks.on_odometry(stamp_ns)

    def _on_reference(self, msg: Path) -> None:
        if not self.supervisor.reference_size_ok(len(msg.poses)):
            return  # refused unread: converting it would stall the ticks
        times, xy = messages.path_waypoints(msg)
        followed = self.supervisor.offer_reference(times, xy, msg.header.frame_id,
                                                   self._odom_frame)
        if followed is None:
            self.get_logger().error("ignored the path on ~/reference (see /diagnostics)")
        else:
            self.get_logger().info(f"following a {len(times)}-pose reference of "
                                   f"{followed.duration:.1f} s")

    # ---------------------------------------------------------------------------- tick
    def _tick(self, tick_ns: int, jitter_ns: int) -> None:
        """One control step at ROS time ``tick_ns``: supervisor -> publish."""
        start = time.perf_counter()
        output = self.supervisor.tick(tick_ns * 1e-9, jitter_ns * 1e-9)
        self.cmd_pub.publish(messages.twist(output.command))
        if output.result is not None:
            self._publish_paths(tick_ns, output.result)
        self.supervisor.finish(output, time.perf_counter() - start)
        status = DiagnosticStatus(level=bytes([output.level]), name=STATUS_NAME,
                                  message=output.message, hardware_id="kideepc_ros")
        status.values = [KeyValue(key=key, value=value)
                         for key, value in output.record.to_values()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = messages.time_msg(tick_ns)
        self.diagnostics_pub.publish(array)

    def _publish_paths(self, tick_ns: int, result: StepResult) -> None:
        if result.predicted_poses is not None and self.predicted_pub.get_subscription_count():
            self._predicted_paths.publish(result.predicted_poses, tick_ns, self._step_ns)
        if result.reference_window is not None and self.reference_pub.get_subscription_count():
            poses = np.vstack([result.reference_pose, result.reference_window])
            self._reference_paths.publish(poses, tick_ns, self._step_ns)

    def on_shutdown(self) -> None:
        """Command zero before the node goes away and log the counters."""
        self.cmd_pub.publish(messages.twist(np.zeros(2)))
        self.cmd_pub.wait_for_all_acked(Duration(seconds=0.5))
        sup = self.supervisor
        self.get_logger().info(
            f"zero command sent; {sup.ticks} ticks, {sup.core.failures} solver failures, "
            f"{sup.deadline_misses} deadline misses, {sup.stamp_mismatches} stamp "
            f"mismatches, {sup.stale_odom} stopped ticks")


def main(args: list[str] | None = None) -> None:
    """Entry point of ``controller``."""
    sys.exit(run_node(ControllerNode, args))


if __name__ == "__main__":
    main()
