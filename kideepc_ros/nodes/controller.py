"""Node ``controller``: the receding-horizon controller of :mod:`kideepc_ros.core` on ROS.

A thin adapter: the method, its buffers, fallback and clipping live in
:class:`~kideepc_ros.core.controller.RecedingHorizonController` (built once at start-up).

Topics:
    ``odom`` (in, ``nav_msgs/Odometry``), ``~/reference`` (in, ``nav_msgs/Path``: replaces the
    built-in reference; the poses' header stamps give the timing), ``cmd_vel`` (out,
    ``geometry_msgs/Twist``), ``~/predicted_path`` and ``~/reference_path`` (out,
    ``nav_msgs/Path``, poses k = 0..N, only built while subscribed), ``/diagnostics`` (out, one
    :data:`~kideepc_ros.core.trace.STATUS_NAME` status a tick holding a
    :class:`~kideepc_ros.core.trace.TickRecord`).

Ticks come from a timer of period Ts on the node's clock. ``clock_mode: wall``: each tick
uses the newest odometry and records its age; the timer is phase-locked to regular odometry
(:data:`WALL_PHASE`) so that commands reach the robot before its next step whatever the
start-up phase was. A tick that finds nothing newer than last time
first lets the executor take odometry that arrived meanwhile (it serves timers before
subscriptions, so a late tick would see stale odometry). A tick whose odometry is not the one
after the previous tick's (stamps Ts apart within Ts/2: repeated or skipped, e.g. late ticks)
counts a stamp mismatch. ``clock_mode: sim`` (ROS time from ``/clock``;
``use_sim_time`` is switched on if not given): a tick at time t uses the odometry stamped t
(within Ts/2); if that has not arrived yet the tick waits for it (at most
:data:`SIM_ODOM_WAIT` wall seconds) and a tick served with another stamp counts a mismatch.

Safety: odometry older than ``odom_timeout`` (ROS time) or not finite -> zero Twist, phase
``stopped``, a WARN diagnostic, no sample for the buffers (one ``mark_gap`` per gap); zero
Twist on shutdown.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.timer import Timer

from ..core.config import ControllerSettings
from ..core.controller import RESYNC, RecedingHorizonController, StepResult
from ..core.reference import TimedPath
from ..core.trace import STATUS_NAME, TickRecord
from . import messages
from .common import declare_settings, run_node
from .path_cdr import PathPublisher

SIM_ODOM_WAIT = 1.0
"""Sim clock: wall seconds a tick waits for the odometry of its step before it runs anyway."""
WALL_PHASE = 0.2
"""Wall clock: ticks aim at this fraction of Ts after the odometry's stamp, so a command
reaches the robot well before its next step."""
WALL_PHASE_TOLERANCE = 0.1
"""Wall clock: a tick phase this far (fraction of Ts) from :data:`WALL_PHASE` is corrected."""
PE_RANK_PERIOD = 1.0
"""Wall seconds between two PE-rank evaluations (an SVD of the input Hankel); it is also
evaluated whenever the phase changes (e.g. when tracking starts)."""
STOPPED = "stopped"


@dataclass
class OdomSample:
    """The newest odometry: header stamp (ns of ROS time) and ``[x, y, yaw, v, omega]``."""

    stamp_ns: int
    state: np.ndarray
    finite: bool


class ControllerNode(Node):
    """KiDeePC / DeePC / NMPC controller node; see the module docstring."""

    def __init__(self) -> None:
        super().__init__("controller")
        self.settings: ControllerSettings = declare_settings(self, ControllerSettings,
                                                             "controller.yaml")
        s = self.settings
        self.sim_clock = s.clock_mode == "sim"
        if self.sim_clock and not self.get_parameter("use_sim_time").value:
            self.get_logger().info("clock_mode sim: switching use_sim_time on")
            self.set_parameters([Parameter("use_sim_time", value=True)])
        self.core = RecedingHorizonController(s)
        self.get_logger().info(f"{s.method} ({s.solver}) built in "
                               f"{1e3 * self.core.build_time:.0f} ms")
        self._step_ns = round(s.sample_time * 1e9)
        self._odom: OdomSample | None = None
        self._had_odom = False
        self._in_gap = False
        self._used_odom_ns: int | None = None  # stamp of the odometry the last tick used
        self._last_tick_ns: int | None = None
        self._pending_ns: int | None = None
        self.ticks = 0
        self.stale_odom = 0
        self.stamp_mismatches = 0
        self.deadline_misses = 0
        self._pe = (0, self.core.pe_order * 2)
        self._pe_time = -math.inf
        self._pe_phase = ""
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
        self._timer = self.create_timer(s.sample_time, self._on_timer)
        self._expected_ns = self._now_ns() + self._step_ns
        if self.sim_clock:
            self._guard = self.create_timer(SIM_ODOM_WAIT, self._on_guard, autostart=False,
                                            clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            self._deferred_ns: int | None = None
            self._rephase: Timer | None = None
            self._defer = self.create_guard_condition(self._on_deferred)

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    # -------------------------------------------------------------------------- inputs
    def _on_odom(self, msg: Odometry) -> None:
        state = messages.odometry_state(msg)
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self._odom = OdomSample(stamp_ns, state, bool(np.all(np.isfinite(state))))
        if not self.sim_clock:
            return
        half = self._step_ns // 2
        if self._pending_ns is not None and abs(stamp_ns - self._pending_ns) <= half:
            self._serve_pending()  # the odometry the waiting tick needs
        elif self._pending_ns is not None and stamp_ns > self._pending_ns + half:
            # The sim stepped past the waiting tick (its odometry was never received): that
            # step is lost; serve the step this odometry belongs to.
            self._guard.cancel()
            self.get_logger().warn(f"no odometry for the tick at {self._pending_ns * 1e-9:.3f} s;"
                                   f" serving {stamp_ns * 1e-9:.3f} s instead")
            self._pending_ns = None
            self._tick(stamp_ns, self._now_ns() - stamp_ns)
        elif self._pending_ns is None and self._last_tick_ns is None:
            self._tick(stamp_ns, 0)  # first odometry: serve its step without waiting a period

    def _on_reference(self, msg: Path) -> None:
        times, xy = messages.path_waypoints(msg)
        if msg.header.frame_id not in ("", messages.ODOM_FRAME):
            self.get_logger().warn(f"reference in frame '{msg.header.frame_id}' used as if "
                                   f"in '{messages.ODOM_FRAME}' (no tf here)")
        try:
            reference = TimedPath.from_waypoints(times, xy)
        except ValueError as error:
            self.get_logger().error(f"ignored the path on ~/reference: {error} (the poses' "
                                    "header stamps must increase)")
            return
        self.core.set_reference(reference)
        self.get_logger().info(f"following a {len(times)}-pose reference of "
                               f"{reference.duration:.1f} s")

    # --------------------------------------------------------------------------- ticks
    def _on_timer(self) -> None:
        now_ns = self._now_ns()
        scheduled_ns = self._expected_ns
        until_next = self._timer.time_until_next_call()
        self._expected_ns = now_ns + (until_next if until_next is not None else self._step_ns)
        if not self.sim_clock:
            odom = self._odom
            if odom is not None and self._used_odom_ns is not None \
                    and odom.stamp_ns <= self._used_odom_ns:
                # Nothing new since the last tick: the executor serves timers before
                # subscriptions, so let odometry that arrived meanwhile in first.
                self._deferred_ns = scheduled_ns
                self._defer.trigger()
                return
            self._tick(now_ns, now_ns - scheduled_ns)
            return
        half = self._step_ns // 2
        if self._last_tick_ns is not None and now_ns < self._last_tick_ns - half:
            self.get_logger().warn("ROS time jumped back: restarting the tick sequence")
            self._last_tick_ns, self._pending_ns = None, None
            self.core.mark_gap()  # the samples before and after do not join up
        if self._last_tick_ns is not None and now_ns <= self._last_tick_ns + half:
            return  # this step was already served (first odometry or a late timer)
        odom = self._odom
        if odom is None or odom.stamp_ns < now_ns - half:
            self._pending_ns = now_ns  # its odometry is still on the way
            self._guard.reset()
            return
        self._tick(now_ns, 0)

    def _keep_phase(self, scheduled_ns: int, stamp_ns: int) -> None:
        """Wall clock: move the ticks to :data:`WALL_PHASE` Ts after the odometry's stamp when
        the regular odometry shows they are elsewhere (the two timers' phase is arbitrary at
        start-up; a tick just before the robot's step would reach it a step late)."""
        target = round(WALL_PHASE * self._step_ns)
        lag = scheduled_ns - stamp_ns
        if self._rephase is not None or abs(lag - target) <= WALL_PHASE_TOLERANCE * self._step_ns:
            return
        now_ns = self._now_ns()
        delay = stamp_ns + self._step_ns + target - now_ns
        while delay <= 0:
            delay += self._step_ns
        self._timer.cancel()
        self._rephase = self.create_timer(delay * 1e-9, self._on_rephase)
        self._expected_ns = now_ns + delay
        self.get_logger().info(f"wall clock: ticks moved from {lag * 1e-6:.1f} ms to "
                               f"{target * 1e-6:.1f} ms after the odometry")

    def _on_rephase(self) -> None:
        self.destroy_timer(self._rephase)
        self._rephase = None
        self._timer.reset()
        self._on_timer()

    def _on_deferred(self) -> None:
        """Wall clock: the tick put off by one executor turn (see :meth:`_on_timer`)."""
        if self._deferred_ns is not None:
            now_ns, scheduled_ns = self._now_ns(), self._deferred_ns
            self._deferred_ns = None
            self._tick(now_ns, now_ns - scheduled_ns)

    def _serve_pending(self) -> None:
        self._guard.cancel()
        tick_ns, self._pending_ns = self._pending_ns, None
        self._tick(tick_ns, self._now_ns() - tick_ns)

    def _on_guard(self) -> None:
        self._guard.cancel()
        if self._pending_ns is not None:
            self._serve_pending()

    def _odometry_problem(self, tick_ns: int, record: TickRecord) -> tuple[str, bool]:
        """Why the odometry cannot be used ('' if it can) and, if it can, whether it is not
        the odometry of this step (a stamp mismatch)."""
        odom = self._odom
        if odom is None:
            return "no odometry yet", False
        age = (tick_ns - odom.stamp_ns) * 1e-9
        record.odom_stamp = odom.stamp_ns * 1e-9
        record.odom_age_ms = 1e3 * age
        if not odom.finite:
            return "odometry is not finite", False
        if age > self.settings.odom_timeout:
            return (f"odometry is {age:.3f} s old (odom_timeout "
                    f"{self.settings.odom_timeout} s)", False)
        half = self._step_ns // 2
        if self.sim_clock:
            return "", abs(tick_ns - odom.stamp_ns) > half
        return "", (self._used_odom_ns is not None
                    and abs(odom.stamp_ns - self._used_odom_ns - self._step_ns) > half)

    def _tick(self, tick_ns: int, jitter_ns: int) -> None:
        """One control step at ROS time ``tick_ns``: odometry -> core step -> publish."""
        start = time.perf_counter()
        s = self.settings
        record = TickRecord(stamp=tick_ns * 1e-9, method=s.method, jitter_ms=1e-6 * jitter_ns)
        problem, mismatch = self._odometry_problem(tick_ns, record)
        self.stamp_mismatches += mismatch
        result: StepResult | None = None
        if problem:
            u = np.zeros(2)
            record.phase = STOPPED
            if self._odom is not None:
                record.x, record.y, record.theta, record.v, record.omega = (
                    float(v) for v in self._odom.state)
            if self._had_odom:
                self.stale_odom += 1
                if not self._in_gap:
                    self.core.mark_gap()
                    self._in_gap = True
            self._used_odom_ns = None
        else:
            if not self.sim_clock and self._used_odom_ns is not None and not mismatch:
                self._keep_phase(tick_ns - jitter_ns, self._odom.stamp_ns)
            self._had_odom, self._in_gap = True, False
            self._used_odom_ns = self._odom.stamp_ns
            state = self.core.unwrap(self._odom.state)
            result = self.core.step(state)
            u = result.u
            self._fill(record, state, result)
        record.tracking_step = self.core.tracking_step
        record.u_v, record.u_omega = float(u[0]), float(u[1])
        self.cmd_pub.publish(messages.twist(u))
        if result is not None:
            self._publish_paths(tick_ns, result)
        self._update_pe_rank(record)
        work = time.perf_counter() - start
        late = work > s.sample_time
        self.deadline_misses += late
        self.ticks += 1
        record.work_ms = 1e3 * work
        record.failures = self.core.failures
        record.consecutive_failures = self.core.consecutive_failures
        record.deadline_misses = self.deadline_misses
        record.stamp_mismatches = self.stamp_mismatches
        record.stale_odom = self.stale_odom
        level, message = self._assess(record, result, problem, mismatch, late)
        self._publish_diagnostics(tick_ns, record, level, message)
        self._last_tick_ns = tick_ns

    @staticmethod
    def _fill(record: TickRecord, state: np.ndarray, result: StepResult) -> None:
        record.phase = result.phase
        record.x, record.y, record.theta, record.v, record.omega = (float(v) for v in state)
        record.ref_x, record.ref_y, record.ref_theta = (float(v) for v in
                                                        result.reference_pose)
        record.solved, record.success = result.solved, result.success
        record.fallback, record.status = result.fallback, result.status
        record.iterations = int(result.iterations)
        record.solve_ms = 1e3 * result.solve_time
        record.slack_norm = float(result.slack_norm)

    def _update_pe_rank(self, record: TickRecord) -> None:
        """PE rank of the data window: when the phase changes, else at most once a period."""
        due = time.perf_counter() - self._pe_time >= PE_RANK_PERIOD
        if self.core.data.count and (due or record.phase != self._pe_phase):
            self._pe = self.core.pe_rank()
            self._pe_time = time.perf_counter()
            self._pe_phase = record.phase
        record.pe_rank, record.pe_required = self._pe

    def _assess(self, record: TickRecord, result: StepResult | None, problem: str,
                mismatch: bool, late: bool) -> tuple[bytes, str]:
        """Diagnostic level and message of a tick."""
        notes: list[tuple[bytes, str]] = []
        if problem:
            notes.append((DiagnosticStatus.WARN, f"stopped: {problem}"))
        elif record.phase == RESYNC:
            notes.append((DiagnosticStatus.WARN, "resync: rebuilding the initial window "
                          "after a gap in the odometry"))
        elif result is not None and result.solved and not result.success:
            if self.core.consecutive_failures > self.settings.max_consecutive_failures:
                notes.append((DiagnosticStatus.ERROR, f"{self.core.consecutive_failures} "
                              f"failed solves in a row ({result.status}): zero command"))
            else:
                notes.append((DiagnosticStatus.WARN, f"solve failed ({result.status}): "
                              "shifted previous plan"))
        if mismatch:
            expected = "the tick time" if self.sim_clock else "the previous one + Ts"
            notes.append((DiagnosticStatus.WARN, f"odometry stamp {record.odom_stamp:.3f} s "
                          f"is not {expected} (tick at {record.stamp:.3f} s)"))
        if late:
            notes.append((DiagnosticStatus.WARN, f"tick work {record.work_ms:.1f} ms > "
                          f"period {1e3 * self.settings.sample_time:.0f} ms"))
        if not notes:
            if record.phase == "collecting":
                return DiagnosticStatus.OK, (f"collecting data "
                                             f"{self.core.data.count}/{self.settings.data_length}")
            return DiagnosticStatus.OK, record.phase
        level = max(level for level, _ in notes)
        return level, "; ".join(text for _, text in notes)

    # ------------------------------------------------------------------------- outputs
    def _publish_paths(self, tick_ns: int, result: StepResult) -> None:
        if result.predicted_poses is not None and self.predicted_pub.get_subscription_count():
            self._predicted_paths.publish(result.predicted_poses, tick_ns, self._step_ns)
        if result.reference_window is not None and self.reference_pub.get_subscription_count():
            poses = np.vstack([result.reference_pose, result.reference_window])
            self._reference_paths.publish(poses, tick_ns, self._step_ns)

    def _publish_diagnostics(self, tick_ns: int, record: TickRecord, level: bytes,
                             message: str) -> None:
        status = DiagnosticStatus(level=level, name=STATUS_NAME, message=message,
                                  hardware_id="kideepc_ros")
        status.values = [KeyValue(key=key, value=value) for key, value in record.to_values()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = messages.time_msg(tick_ns)
        self.diagnostics_pub.publish(array)

    def on_shutdown(self) -> None:
        """Command zero before the node goes away and log the counters."""
        self.cmd_pub.publish(messages.twist(np.zeros(2)))
        self.cmd_pub.wait_for_all_acked(Duration(seconds=0.5))
        self.get_logger().info(
            f"zero command sent; {self.ticks} ticks, {self.core.failures} solver failures, "
            f"{self.deadline_misses} deadline misses, {self.stamp_mismatches} stamp "
            f"mismatches, {self.stale_odom} stopped ticks")


def main(args: list[str] | None = None) -> None:
    """Entry point of ``controller``."""
    sys.exit(run_node(ControllerNode, args))


if __name__ == "__main__":
    main()
