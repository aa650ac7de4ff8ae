"""Node ``controller``: the supervised receding-horizon controller of :mod:`kideepc_ros.core`.

A thin adapter: the method, its buffers, the odometry rules, counters and health live in
:class:`~kideepc_ros.core.supervisor.Supervisor`; when the node ticks is decided by a tick
source (:mod:`.ticks`). The node declares the parameters, converts messages to numbers and
back, and publishes.

A managed (lifecycle) node, as nav2's controllers: parameters are declared at construction;
``configure`` builds the supervisor (the problem and its solver: the expensive part) and the
publishers and subscriptions; ``activate`` starts a tick source (ticks run only while active)
and marks a gap, so a re-activated controller rebuilds its initial window (``resync``) before
it tracks again; ``deactivate`` stops the ticks and commands zero; ``cleanup`` releases what
configure built; ``shutdown`` commands zero. With ``autostart`` (default) the node configures
and activates itself at start-up, so a bare ``ros2 run`` just runs.

Topics:
    ``odom`` (in, ``nav_msgs/Odometry``), ``~/reference`` (in, ``nav_msgs/Path``: replaces the
    built-in reference; the poses' header stamps give the timing), ``cmd_vel`` (out,
    ``geometry_msgs/Twist``, or ``TwistStamped`` with ``stamped_commands``),
    ``~/predicted_path`` and ``~/reference_path`` (out, ``nav_msgs/Path``, poses k = 0..N, only
    built while subscribed), ``/diagnostics`` (out, global, one status a tick named
    :func:`~kideepc_ros.core.trace.status_name` of the node's fully qualified name, holding a
    :class:`~kideepc_ros.core.trace.TickRecord`).
"""

from __future__ import annotations

import math
import sys
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry, Path
from rclpy.duration import Duration
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message

from ..core.config import ControllerSettings
from ..core.controller import StepResult
from ..core.odometry import OdomSample
from ..core.supervisor import Supervisor, TickOutput
from ..core.trace import status_name
from . import messages, realtime
from .common import autostart, declare_settings, freeze_heap, keep_use_sim_time, run_node
from .diagnostics_cdr import DiagnosticsPublisher
from .odometry_cdr import OdometryReader
from .path_cdr import PathPublisher, path_length
from .ticks import LockstepTicks, WallTicks, tick_source

SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE


class ControllerNode(LifecycleNode):
    """KiDeePC / DeePC / NMPC controller node; see the module docstring."""

    NAME = "controller"

    def __init__(self, **options: Any) -> None:
        """``options``: rclpy ``Node`` keyword arguments, e.g. ``cli_args`` (this node's own
        ``--ros-args``, as :mod:`.fleet` gives each of the nodes it hosts)."""
        super().__init__(self.NAME, **options)
        self.settings: ControllerSettings = declare_settings(self, ControllerSettings,
                                                             "controller.yaml")
        s = self.settings
        self.lockstep = s.clock_mode == "sim"
        if self.lockstep and not self.get_parameter("use_sim_time").value:
            self.get_logger().info("clock_mode sim: switching use_sim_time on")
            self.set_parameters([Parameter("use_sim_time", value=True)])
        keep_use_sim_time(self)
        self._step_ns = round(s.sample_time * 1e9)
        self._status_name = status_name(self.get_fully_qualified_name())
        self._stamped = s.stamped_commands
        self.supervisor: Supervisor | None = None
        self.ticks: WallTicks | LockstepTicks | None = None
        self._endpoints: list = []
        self._odom_frame = messages.ODOM_FRAME
        self._latest_odom_ns: int | None = None
        if s.autostart:
            autostart(self)

    # ---------------------------------------------------------------------- lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Build the supervisor (problem and solver), then the publishers and subscriptions."""
        s = self.settings
        try:
            self.supervisor = Supervisor(s)
        except Exception as error:  # rclpy would swallow it without a word
            self.configure_error = error
            self.get_logger().error(f"configure failed: {error}")
            return FAILURE
        self.get_logger().info(f"{s.method} ({s.solver}) built in "
                               f"{1e3 * self.supervisor.core.build_time:.0f} ms")
        # Endpoints only now that the solver exists: a sim clock starts stepping when it
        # sees them, so the first step is served at once.
        self.cmd_pub = self.create_publisher(messages.command_type(self._stamped), "cmd_vel", 10)
        self.predicted_pub = self.create_publisher(Path, "~/predicted_path", 10)
        self.reference_pub = self.create_publisher(Path, "~/reference_path", 10)
        self._predicted_paths = PathPublisher(self.predicted_pub)
        self._reference_paths = PathPublisher(self.reference_pub)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 100)
        self._diagnostics = DiagnosticsPublisher(self.diagnostics_pub)
        self._odometry = OdometryReader()
        self._endpoints = [self.cmd_pub, self.predicted_pub, self.reference_pub,
                           self.diagnostics_pub,
                           # Raw: read by offsets, no message objects (odometry_cdr).
                           self.create_subscription(Odometry, "odom", self._on_odom, 10,
                                                    raw=True),
                           # Raw: a huge path is refused by its size, never converted.
                           self.create_subscription(Path, "~/reference", self._on_reference,
                                                    10, raw=True)]
        freeze_heap()  # the built problem lives until cleanup: keep the collector off it
        if not self.lockstep or realtime.lockstep_priority():
            realtime.apply(self, s.realtime_priority)
        return SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start ticking; the samples before now do not join the next ones (resync)."""
        self.supervisor.mark_gap()
        self.ticks = tick_source(self, self.settings, self._tick, self.supervisor.mark_gap)
        if self.lockstep and self._latest_odom_ns is not None:
            # A lock-stepped sim waits for the command of the step it published last: serve
            # that step now rather than after its step_timeout.
            self.ticks.on_odometry(self._latest_odom_ns)
        self.get_logger().info("active: ticking")
        return SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop ticking and command zero."""
        self._stop_ticks()
        self._command_zero()
        self.get_logger().info("inactive: ticks stopped, zero command sent")
        return SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release what configure built: endpoints and the supervisor (its solver)."""
        self._release()
        return SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Command zero (from any state with a publisher), log the counters, release."""
        self._stop_ticks()
        if self.supervisor is not None:
            self._command_zero()
            sup = self.supervisor
            self.get_logger().info(
                f"zero command sent; {sup.ticks} ticks, {sup.core.failures} solver failures, "
                f"{sup.deadline_misses} deadline misses, {sup.stamp_mismatches} stamp "
                f"mismatches, {sup.stale_odom} stopped ticks")
        self._release()
        return SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """A transition raised: stop, command zero if possible, back to unconfigured."""
        self.get_logger().error(f"error in transition from '{state.label}': releasing")
        self._stop_ticks()
        if self.supervisor is not None:
            self._command_zero()
        self._release()
        return SUCCESS

    def _stop_ticks(self) -> None:
        if self.ticks is not None:
            self.ticks.close()
            self.ticks = None

    def _command_zero(self) -> None:
        self.cmd_pub.publish(self._command(np.zeros(2), self.get_clock().now().nanoseconds))
        self.cmd_pub.wait_for_all_acked(Duration(seconds=0.5))

    def _release(self) -> None:
        for endpoint in self._endpoints:
            if hasattr(endpoint, "publish"):
                self.destroy_publisher(endpoint)
            else:
                self.destroy_subscription(endpoint)
        self._endpoints = []
        self.supervisor = None
        self._latest_odom_ns = None

    def _command(self, u: np.ndarray, stamp_ns: int):
        return (messages.twist_stamped(u, stamp_ns) if self._stamped else messages.twist(u))

    # -------------------------------------------------------------------------- inputs
    def _on_odom(self, data: bytes) -> None:
        # In lock-step the receive time says nothing (ROS time only moves with the sim).
        received = math.nan if self.lockstep else self.get_clock().now().nanoseconds * 1e-9
        try:
            odom = self._odometry.read(data)
        except ValueError as error:
            self.get_logger().error(f"odometry dropped: {error}", throttle_duration_sec=5.0)
            return
        stamp_ns = odom.stamp_ns
        self._odom_frame = odom.frame_id or self._odom_frame
        self.supervisor.add_odometry(OdomSample(
            stamp_ns * 1e-9, odom.state, received, odom.orientation_problem))
        self._latest_odom_ns = stamp_ns
        if self.ticks is not None:  # inactive: the supervisor still sees the newest sample
            self.ticks.on_odometry(stamp_ns)

    def _on_reference(self, data: bytes) -> None:
        length = path_length(data)
        if length is None or not self.supervisor.reference_size_ok(length):
            return  # refused unread: converting it would stall the ticks
        msg = deserialize_message(data, Path)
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
        output = self.supervisor.step(tick_ns * 1e-9, jitter_ns * 1e-9,
                                      lambda out: self._publish(out, tick_ns))
        self._diagnostics.publish(tick_ns, output.level, self._status_name, output.message,
                                  "kideepc_ros", output.record.to_values())

    def _publish(self, output: TickOutput, tick_ns: int) -> float | None:
        """The tick's command, then its plans; when the command went out (s, ROS time; None
        in lock-step, where it goes out at the tick's time). A stamped command carries that
        time (the tick's in lock-step)."""
        sent_ns = tick_ns if self.lockstep else self.get_clock().now().nanoseconds
        self.cmd_pub.publish(self._command(output.command, sent_ns))
        if output.result is not None:
            self._publish_paths(tick_ns, output.result)
        return None if self.lockstep else sent_ns * 1e-9

    def _publish_paths(self, tick_ns: int, result: StepResult) -> None:
        if result.predicted_poses is not None and self.predicted_pub.get_subscription_count():
            self._predicted_paths.publish(result.predicted_poses, tick_ns, self._step_ns)
        if result.reference_window is not None and self.reference_pub.get_subscription_count():
            poses = np.vstack([result.reference_pose, result.reference_window])
            self._reference_paths.publish(poses, tick_ns, self._step_ns)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``controller``."""
    sys.exit(run_node(ControllerNode, args))


if __name__ == "__main__":
    main()
