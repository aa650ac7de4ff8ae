"""A node of this process in a leased ROS domain, and the child nodes it runs there.

What ``kideepc demo``'s follower, the fault rig (:class:`~.fault_rig.Rig`) and the node
tests' ``RosSession`` share: :class:`DomainNode` joins a domain with an rclpy context of its
own (the caller's ROS setup and signal handlers are untouched); :class:`ProbeSession` adds
the children, started and ended the one way (:mod:`.processes`: own process groups, output
in ``log_dir/<name>.log``, Fast DDS shared memory cleaned at the end).
"""

from __future__ import annotations

import os
import subprocess
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from . import processes


class DomainNode:
    """Node ``name`` in ROS domain ``domain_id`` with its own context and executor."""

    def __init__(self, domain_id: int, name: str) -> None:
        self.domain_id = domain_id
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin(self, predicate: Callable[[], bool], timeout: float, period: float,
             give_up: Callable[[], bool]) -> bool:
        """Spin until ``predicate()`` (True), ``give_up()`` (False; it may raise instead) or
        ``timeout`` wall seconds (``predicate()`` then); each turn waits ``period`` s at most
        for work."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            if give_up():
                return False
            self.executor.spin_once(timeout_sec=period)
        return predicate()

    def leave(self) -> None:
        """Destroy the node, its executor and its context."""
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


class ProbeSession(DomainNode):
    """A probe node and the child nodes it starts in its domain, logs in ``log_dir``."""

    def __init__(self, domain_id: int, log_dir: Path, name: str = "probe") -> None:
        log_dir.mkdir(parents=True, exist_ok=True)
        self.log_dir = log_dir
        self.env = processes.isolated_env(domain_id)
        self.children: dict[str, subprocess.Popen] = {}
        super().__init__(domain_id, name)

    def start(self, name: str, *params: str, ros_args: tuple[str, ...] = ()) -> subprocess.Popen:
        """Start node ``name`` with ``-p`` overrides ``params`` (``"key:=value"``)."""
        args = list(ros_args)
        for param in params:
            args += ["-p", param]
        process = processes.start(processes.node_command(name, args), self.env,
                                  self.log_dir / f"{name}.log")
        self.children[name] = process
        return process

    def stop(self, name: str) -> int | None:
        """SIGINT (then harder) node ``name`` and its group; its exit code."""
        return processes.stop(self.children[name])

    def log(self, name: str) -> str:
        """The output of child ``name`` so far ('' before it wrote any)."""
        path = self.log_dir / f"{name}.log"
        return path.read_text(errors="replace") if path.exists() else ""

    def close(self) -> None:
        """End every child (process groups), leave the domain, clean the shared memory a
        killed child may have left."""
        for process in self.children.values():
            processes.stop(process)
        self.leave()
        processes.clean_shared_memory()


@contextmanager
def localhost_environment(domain_id: int | None = None) -> Iterator[None]:
    """``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (and ``ROS_DOMAIN_ID`` if given) in this
    process's environment for the block, as it was afterwards: what the probe's own
    rclpy context reads."""
    values = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    if domain_id is not None:
        values["ROS_DOMAIN_ID"] = str(domain_id)
    saved = {key: os.environ.get(key) for key in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
