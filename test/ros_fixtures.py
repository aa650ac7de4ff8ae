"""Helpers for the node tests: an isolated ROS domain per test, child nodes, a probe node.

The ``ros`` fixture (one session a test) is in ``conftest.py``; a test module that imports
from here starts nodes, and ``conftest.py`` puts its tests in the ``ros`` tier.

No launch_testing: nodes run as subprocesses (``python -m kideepc_ros.nodes.<name>``) in
their own process groups, in a domain leased for the test (:mod:`kideepc_ros.launch.domain`) with
discovery on localhost only. The test process joins the domain with its own rclpy context
and probe node, waits for publisher/subscriber matching instead of sleeping, and at the end
ends every child, shuts its context down and cleans Fast DDS shared memory (the
:class:`~kideepc_ros.launch.probe.ProbeSession` the fault rig uses too).
"""

from __future__ import annotations

import itertools
import os
import subprocess
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile

from kideepc_ros.core import metrics
from kideepc_ros.core.experiment import run_closed_loop
from kideepc_ros.core.params import load_controller_settings, load_sim_settings
from kideepc_ros.core.trace import STATUS_NAME, TickRecord, Trace
from kideepc_ros.launch import processes
from kideepc_ros.launch.domain import lease_domain
from kideepc_ros.launch.probe import ProbeSession, localhost_environment

MATCH_TIMEOUT = 10.0
"""Wall seconds to wait for publisher/subscriber matching."""
_seeds = itertools.count()


class RosSession(ProbeSession):
    """One test's ROS domain: child nodes, a probe node in this process, and clean-up
    (:class:`~kideepc_ros.launch.probe.ProbeSession`; a child that exits fails the test).

    Args:
        domain_id: the leased domain.
        log_dir: where the children's logs go (``<name>.log``).
    """

    def logs(self) -> str:
        """All children's output, for assertion messages."""
        return "\n".join(f"--- {name} ---\n{self.log(name)}" for name in self.children)

    def check_alive(self) -> None:
        """Fail with the logs if a child has exited."""
        for name, process in self.children.items():
            if process.poll() is not None:
                pytest.fail(f"{name} exited with {process.returncode}\n{self.logs()}")

    # ------------------------------------------------------------------------- probe
    def spin_until(self, predicate: Callable[[], bool], timeout: float,
                   alive: tuple[str, ...] = ()) -> bool:
        """Spin the probe until ``predicate()`` or ``timeout`` wall seconds; the outcome.

        Children named in ``alive`` must keep running (checked while waiting).
        """
        def exited() -> bool:
            for name in alive:
                if self.children[name].poll() is not None:
                    pytest.fail(f"{name} exited with {self.children[name].returncode}\n"
                                f"{self.logs()}")
            return False

        return self.spin(predicate, timeout, 0.02, exited)

    def spin_for(self, seconds: float) -> None:
        """Spin the probe for ``seconds`` wall seconds (only where time itself is tested)."""
        self.spin_until(lambda: False, seconds)

    def collect(self, msg_type: Any, topic: str, depth: int = 1000) -> list[Any]:
        """Subscribe ``topic``; the returned list fills with the messages as they arrive."""
        received: list[Any] = []
        self.node.create_subscription(msg_type, topic, received.append, QoSProfile(depth=depth))
        return received

    def collect_records(self, depth: int = 2000) -> list[tuple[bytes, TickRecord]]:
        """Subscribe ``/diagnostics``; the list fills with (level, TickRecord) per tick."""
        records: list[tuple[bytes, TickRecord]] = []

        def on_diagnostics(msg: DiagnosticArray) -> None:
            for status in msg.status:
                if status.name == STATUS_NAME:
                    values = [(kv.key, kv.value) for kv in status.values]
                    records.append((status.level, TickRecord.from_values(values)))

        self.node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics,
                                      QoSProfile(depth=depth))
        return records

    def wait_matched(self, endpoint: Any, count: int = 1, timeout: float = MATCH_TIMEOUT,
                     alive: tuple[str, ...] = ()) -> None:
        """Wait until a probe publisher/subscription has ``count`` matched peers."""
        counter = (endpoint.get_subscription_count if hasattr(endpoint, "get_subscription_count")
                   else endpoint.get_publisher_count)
        if not self.spin_until(lambda: counter() >= count, timeout, alive):
            pytest.fail(f"{endpoint.topic_name}: not matched within {timeout} s\n{self.logs()}")

    def wait_subscriptions_matched(self, alive: tuple[str, ...] = (),
                                   skip: tuple[str, ...] = ()) -> None:
        """Wait until every probe subscription (topics in ``skip`` aside) has a publisher:
        start the publishing node, call this, then start what sets the run going."""
        for subscription in self.node.subscriptions:
            if subscription.topic_name not in skip:
                self.wait_matched(subscription, alive=alive)


@contextmanager
def ros_session(log_dir: Path) -> Iterator[RosSession]:
    """A :class:`RosSession` in a freshly leased domain, torn down on exit."""
    with lease_domain(os.getpid() + 17 * next(_seeds)) as lease, \
            localhost_environment(lease.domain_id):
        session = RosSession(lease.domain_id, log_dir)
        try:
            yield session
        finally:
            session.close()


def run_node_briefly(name: str, *params: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    """Run a node that is expected to exit by itself (e.g. on a bad parameter)."""
    args: list[str] = []
    for param in params:
        args += ["-p", param]
    return processes.run_to_exit(name, args, timeout, seed=os.getpid() + 17 * next(_seeds))


def tracking_summary(records: list[TickRecord], method: str, steps: int) -> dict[str, Any]:
    """core.metrics summary of the first ``steps`` tracking ticks of diagnostics records."""
    return metrics.summarize(Trace(records, method=method), steps)


def offline_closed_loop(steps: int, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """The core controller and plant in a loop, no ROS: metrics of the first ``steps`` tracking
    steps (run in a spawned process next to the ROS run)."""
    settings = load_controller_settings(overrides=overrides)
    return metrics.summarize(run_closed_loop(settings, load_sim_settings(), steps))
