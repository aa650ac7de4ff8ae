"""Tick sources: when the controller runs. The only place where the two clock modes differ.

Both call ``on_tick(tick_ns, jitter_ns)`` once per control period with the tick's ROS time and
how late it started against its schedule (ns), and take ``on_odometry(stamp_ns)`` from the
node for every odometry message.

- :class:`WallTicks` (``clock_mode: wall``): a timer of period Ts on the node's clock. The
  supervisor carries the newest odometry forward to the tick time, so the ticks need no phase
  relation to the odometry.
- :class:`LockstepTicks` (``clock_mode: sim``, ROS time from ``/clock``): a tick at time t waits
  for the odometry stamped t (at most :data:`SIM_ODOM_WAIT` wall seconds), so every step is
  served with its own sample and a run is deterministic.
"""

from __future__ import annotations

from collections.abc import Callable

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from ..core.config import ControllerSettings
from .common import AfterReady

SIM_ODOM_WAIT = 1.0
"""Sim clock: wall seconds a tick waits for the odometry of its step before it runs anyway."""

OnTick = Callable[[int, int], None]


class WallTicks:
    """A timer of period ``period_ns`` on ``node``'s clock; each tick runs after the messages
    that arrived with it.

    rclpy's wait-set executors serve a ready timer before the node's ready subscriptions.
    After the machine stalled (the timer and odometry both due), the tick would use the
    odometry from before the stall, already older than ``odom_timeout``, and the robot would
    stop for a resync. So the timer only notes the tick and runs it after the messages that
    were ready with it (:class:`~.common.AfterReady`), so the tick sees the newest odometry.
    The tick's time is when it runs.
    """

    def __init__(self, node: Node, period_ns: int, on_tick: OnTick) -> None:
        self._node = node
        self._period_ns = period_ns
        self._on_tick = on_tick
        self._due_ns: int | None = None
        self._guard = AfterReady(node, self._run_due)
        self._timer = node.create_timer(period_ns * 1e-9, self._on_timer)
        self._expected_ns = self._now_ns() + period_ns

    def close(self) -> None:
        """Stop ticking for good (the node deactivates): timer and guard are destroyed."""
        self._due_ns = None
        self._node.destroy_timer(self._timer)
        self._guard.destroy()

    def _now_ns(self) -> int:
        return self._node.get_clock().now().nanoseconds

    def on_odometry(self, stamp_ns: int) -> None:
        """Nothing to do: wall ticks do not wait for odometry."""

    def _on_timer(self) -> None:
        now_ns, scheduled_ns = self._now_ns(), self._expected_ns
        until_next = self._timer.time_until_next_call()
        self._expected_ns = now_ns + (until_next if until_next is not None else self._period_ns)
        self._due_ns = scheduled_ns
        self._guard.trigger()

    def _run_due(self) -> None:
        if self._due_ns is None:
            return
        scheduled_ns, self._due_ns = self._due_ns, None
        now_ns = self._now_ns()
        self._on_tick(now_ns, now_ns - scheduled_ns)


class LockstepTicks:
    """Ticks on simulated ROS time, each served with the odometry of its own step.

    Args:
        node: the node (``use_sim_time`` on).
        period_ns: Ts (ns).
        on_tick: the tick callback.
        on_time_jump: called when ROS time jumps back (the data before and after do not join).
    """

    def __init__(self, node: Node, period_ns: int, on_tick: OnTick,
                 on_time_jump: Callable[[], None]) -> None:
        self._node = node
        self._period_ns = period_ns
        self._on_tick = on_tick
        self._on_time_jump = on_time_jump
        self._latest_stamp_ns: int | None = None
        self._last_tick_ns: int | None = None
        self._pending_ns: int | None = None
        self._timer = node.create_timer(period_ns * 1e-9, self._on_timer)
        self._guard = node.create_timer(SIM_ODOM_WAIT, self._on_guard, autostart=False,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def close(self) -> None:
        """Stop ticking for good (the node deactivates): both timers are destroyed, a tick
        waiting for its odometry is dropped."""
        self._pending_ns = None
        self._node.destroy_timer(self._guard)
        self._node.destroy_timer(self._timer)

    def _now_ns(self) -> int:
        return self._node.get_clock().now().nanoseconds

    def _serve(self, tick_ns: int, jitter_ns: int) -> None:
        self._last_tick_ns = tick_ns
        self._on_tick(tick_ns, jitter_ns)

    def on_odometry(self, stamp_ns: int) -> None:
        """Serve the tick waiting for this sample, or the sample's own step."""
        self._latest_stamp_ns = stamp_ns
        half = self._period_ns // 2
        pending = self._pending_ns
        if pending is not None and abs(stamp_ns - pending) <= half:
            self._serve_pending()  # the odometry the waiting tick needs
        elif pending is not None and stamp_ns > pending + half:
            # The sim stepped past the waiting tick (its odometry was never received): that
            # step is lost; serve the step this odometry belongs to.
            self._guard.cancel()
            self._node.get_logger().warn(f"no odometry for the tick at {pending * 1e-9:.3f} s;"
                                         f" serving {stamp_ns * 1e-9:.3f} s instead")
            self._pending_ns = None
            self._serve(stamp_ns, self._now_ns() - stamp_ns)
        elif pending is None and self._last_tick_ns is None:
            self._serve(stamp_ns, 0)  # first odometry: serve its step without waiting a period

    def _on_timer(self) -> None:
        now_ns, half = self._now_ns(), self._period_ns // 2
        if self._last_tick_ns is not None and now_ns < self._last_tick_ns - half:
            self._node.get_logger().warn("ROS time jumped back: restarting the tick sequence")
            self._last_tick_ns, self._pending_ns = None, None
            self._on_time_jump()
        if self._last_tick_ns is not None and now_ns <= self._last_tick_ns + half:
            return  # this step was already served (first odometry or a late timer)
        if self._latest_stamp_ns is None or self._latest_stamp_ns < now_ns - half:
            self._pending_ns = now_ns  # its odometry is still on the way
            self._guard.reset()
            return
        self._serve(now_ns, 0)

    def _serve_pending(self) -> None:
        self._guard.cancel()
        tick_ns, self._pending_ns = self._pending_ns, None
        self._serve(tick_ns, self._now_ns() - tick_ns)

    def _on_guard(self) -> None:
        self._guard.cancel()
        if self._pending_ns is not None:
            self._serve_pending()


def tick_source(node: Node, settings: ControllerSettings, on_tick: OnTick,
                on_time_jump: Callable[[], None]) -> WallTicks | LockstepTicks:
    """The tick source of ``settings.clock_mode``."""
    period_ns = round(settings.sample_time * 1e9)
    if settings.clock_mode == "sim":
        return LockstepTicks(node, period_ns, on_tick, on_time_jump)
    return WallTicks(node, period_ns, on_tick)
