"""Following a run from outside: the controllers' per-tick records from ``/diagnostics``.

Used by ``kideepc demo``: joins the run's domain with a context of its own, so the caller's
ROS setup (if any) is untouched. ``/diagnostics`` is global; each controller's status name
carries its fully qualified node name (:func:`kideepc_ros.nodes.messages.status_name`), so
several robots (``/robot1/controller``, ...) are told apart.
"""

from __future__ import annotations

import os
import subprocess
import time
from collections.abc import Callable

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile

from ..core.metrics import euclidean_errors
from ..core.trace import TickRecord, status_node
from .probe import DomainNode

PROGRESS_PERIOD = 5.0
"""Wall seconds between two progress lines."""


class TickFollower(DomainNode):
    """A node in domain ``domain_id`` (localhost discovery) collecting :class:`TickRecord`.

    ``stop`` is anything whose truth means "give up now" (the demo's signal request); the
    wait loops check it every iteration.
    """

    def __init__(self, domain_id: int, stop: object = False) -> None:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        super().__init__(domain_id, "kideepc_demo")
        self.records: list[TickRecord] = []
        """Every controller's records, in arrival order."""
        self.by_node: dict[str, list[TickRecord]] = {}
        """The records of each controller, by its fully qualified node name."""
        self.error = ""
        self._stop = stop
        self.subscription = self.node.create_subscription(
            DiagnosticArray, "/diagnostics", self._on_diagnostics, QoSProfile(depth=1000))

    def matched(self, count: int = 1) -> bool:
        """This follower receives the diagnostics of ``count`` publishers (controllers)."""
        return self.subscription.get_publisher_count() >= count

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            node = status_node(status.name)
            if node is not None:
                record = TickRecord.from_values([(kv.key, kv.value) for kv in status.values])
                self.records.append(record)
                self.by_node.setdefault(node, []).append(record)

    def _problem(self, children: dict[str, subprocess.Popen]) -> str:
        if self._stop:
            return "interrupted"
        for name, process in children.items():
            if process.poll() is not None:
                return f"{name} exited with {process.returncode} (see its log)"
        return ""

    def wait(self, predicate: Callable[[], bool], timeout: float,
             children: dict[str, subprocess.Popen]) -> bool:
        """Spin until ``predicate()`` (True), ``timeout`` wall seconds or a child exits."""
        def problem() -> bool:
            self.error = self._problem(children)
            return bool(self.error)

        return self.spin(predicate, timeout, 0.05, problem)

    def follow(self, duration: float, sample_time: float,
               children: dict[str, subprocess.Popen], stall_timeout: float,
               nodes: list[str] | None = None) -> bool:
        """Spin until the ticks of every controller in ``nodes`` (fully qualified names;
        default: any one) cover ``duration`` s of ROS time from its first tick that used
        odometry; False (and :attr:`error`) on a child exit or no progress for
        ``stall_timeout`` wall seconds."""
        seen: dict[str, int] = {}
        begin: dict[str, float] = {}
        last_progress = last_print = time.monotonic()
        while True:
            self.executor.spin_once(timeout_sec=0.05)
            now = time.monotonic()
            for node, records in self.by_node.items():
                for record in records[seen.get(node, 0):]:
                    if record.phase != "stopped":
                        last_progress = now
                        begin.setdefault(node, record.stamp)
                seen[node] = len(records)

            def done(node: str) -> bool:
                records = self.by_node.get(node)
                return bool(records) and node in begin and records[-1].stamp >= (
                    begin[node] + duration - 1.5 * sample_time)

            if all(map(done, nodes)) if nodes else any(map(done, self.by_node)):
                return True
            self.error = self._problem(children)
            if not self.error and now - last_progress > stall_timeout:
                self.error = f"no tick with odometry for {stall_timeout:g} s"
            if self.error:
                return False
            if now - last_print >= PROGRESS_PERIOD and self.records:
                last_print = now
                for node, records in sorted(self.by_node.items()):
                    label = f"{node:<20}" if len(self.by_node) > 1 else ""
                    print(label + _progress(records[-1], begin.get(node)), flush=True)

    def close(self) -> None:
        """Leave the domain."""
        self.leave()


def _progress(record: TickRecord, begin: float | None) -> str:
    elapsed = record.stamp - begin if begin is not None else 0.0
    line = f"  t = {elapsed:7.2f} s  {record.phase:<10}"
    if record.phase == "tracking":
        error = float(euclidean_errors(np.array([[record.x, record.y]]),
                                       np.array([[record.ref_x, record.ref_y]]))[0])
        line += (f" step {record.tracking_step:5d}  error {error:.4f} m  solve "
                 f"{record.solve_ms:.1f} ms  failures {record.failures}")
    line += f"  deadline misses {record.deadline_misses}"
    return line
