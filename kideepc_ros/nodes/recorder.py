"""``recorder``: writes the run's topics to a rosbag2/MCAP bag, crash-safely.

Subscriptions are raw (CDR bytes are written as received, never decoded). The run's topics
and ``name:type`` topics are subscribed at start (reliable), so a publisher started later loses
nothing to discovery; a ``name`` topic is subscribed once its publishers (and so its type) are
discovered; a best-effort publisher makes the recorder resubscribe best-effort (a reliable
subscription would not match it), as ``ros2 bag record`` adapts its QoS. At a topic's first
message its publishers' offered QoS and type hash go into the bag. The receive time is the
MCAP log time, the publisher's source timestamp the publish time, header stamps stay inside
the messages.

Parameters (:class:`~kideepc_ros.core.config.RecorderSettings`, ``config/recorder.yaml``):
    output (string): bag directory to create; default ``runs/bag-<YYYYmmdd-HHMMSS>``. An
        existing path is an error (exit status 2), never overwritten.
    flush_period (double, s): the chunk in progress is written and fsynced at least this
        often (default 1.0): a SIGKILL loses at most that much; ``kideepc recover`` gets the rest.
    topics (string[]): extra topics, ``name`` (type discovered) or ``name:pkg/msg/Type``.

SIGINT/SIGTERM drain what has arrived, finish the bag (``metadata.yaml``) and exit 0.

A full or failing disk (any ``OSError`` writing, flushing or fsyncing the bag) logs one ERROR
line (the file, the error, the free space), stops writing at once and exits with status 1
(status 2 stays for a bad configuration, e.g. an existing ``output``). The bag is left without
``metadata.yaml``, with every chunk flushed before the failure intact: ``kideepc recover``
writes a complete bag from it.
"""

from __future__ import annotations

import signal
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy

from ..bag import BagError, BagWriteError, BagWriter, message_definition, topic_from_type
from ..core.config import ConfigError, RecorderSettings
from .bag_ros import bag_qos, message_class, subscription_qos
from .common import declare_settings, run_node

RUN_TOPICS = {"odom": "nav_msgs/msg/Odometry",
              "cmd_vel": None,  # Twist or TwistStamped (stamped_commands): as published
              "/controller/predicted_path": "nav_msgs/msg/Path",
              "/controller/reference_path": "nav_msgs/msg/Path",
              "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
              "/clock": "rosgraph_msgs/msg/Clock"}
"""Always recorded (``/clock`` exists only in sim clock mode); None: the type discovered."""

DISCOVERY_PERIOD = 0.2
"""Seconds between looks at the ROS graph (topics of unknown type, best-effort publishers)."""

_DEFERRED = {signal.SIGINT, signal.SIGTERM}


@contextmanager
def signals_deferred() -> Iterator[None]:
    """Hold SIGINT/SIGTERM until the block ends, so a write is never cut in half."""
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, _DEFERRED)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _parse_topics(entries: list[str]) -> dict[str, str | None]:
    wanted: dict[str, str | None] = {}
    for entry in entries:
        name, _, msgtype = entry.strip().partition(":")
        if not name or (msgtype and msgtype.count("/") != 2):
            raise ConfigError(f"parameter 'topics': {entry!r} is not 'name' or "
                              "'name:pkg/msg/Type'")
        wanted[name] = msgtype or None
    return wanted


class Recorder(Node):
    """Subscribes to the run's topics and writes every message as it arrives."""

    def __init__(self) -> None:
        super().__init__("recorder")
        settings: RecorderSettings = declare_settings(self, RecorderSettings, "recorder.yaml")
        output, flush_period = settings.output, settings.flush_period
        extra = settings.topics
        wanted = {**RUN_TOPICS, **_parse_topics(extra)}
        self._wanted = {self.resolve_topic_name(name): kind for name, kind in wanted.items()}
        self._skipped: set[str] = set()
        self._subs: dict[str, tuple[Any, str, bool]] = {}  # subscription, type, reliable
        self.received = 0
        self.exit_code = 0
        path = output or time.strftime("runs/bag-%Y%m%d-%H%M%S")
        try:
            self._writer = BagWriter(path, flush_period=flush_period)
        except BagError as error:
            raise ConfigError(f"parameter 'output': {error}") from error
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(DISCOVERY_PERIOD, self._discover, clock=steady)
        self.create_timer(flush_period, self._flush, clock=steady)
        self.get_logger().info(f"recording to {self._writer.path} (flush every "
                               f"{flush_period:g} s)")
        for name, msgtype in self._wanted.items():
            if msgtype:  # subscribed before the publisher exists: its first messages count
                self._subscribe(name, msgtype, [])
        self._discover()

    def _discover(self) -> None:
        for name, wanted_type in self._wanted.items():
            if name in self._skipped:
                continue
            current = self._subs.get(name)
            msgtype = wanted_type or (current[1] if current else None)
            infos = [i for i in self.get_publishers_info_by_topic(name)
                     if msgtype is None or i.topic_type == msgtype]
            if not infos:
                continue
            offered = [i.qos_profile for i in infos]
            if current is None:
                self._subscribe(name, sorted(i.topic_type for i in infos)[0], offered)
            elif current[2] and any(p.reliability == ReliabilityPolicy.BEST_EFFORT
                                    for p in offered):
                self.destroy_subscription(current[0])  # a reliable one would not match
                self._subscribe(name, current[1], offered)

    def _subscribe(self, name: str, msgtype: str, offered: list[Any]) -> None:
        try:
            cls = message_class(msgtype)
            message_definition(msgtype)
        except (ImportError, BagError) as error:
            self.get_logger().error(f"not recording {name} [{msgtype}]: {error}")
            self._skipped.add(name)
            return
        qos = subscription_qos(offered)
        subscription = self.create_subscription(
            cls, name, lambda data, info: self._on_message(name, msgtype, data, info), qos,
            raw=True)
        reliable = qos.reliability == ReliabilityPolicy.RELIABLE
        self._subs[name] = (subscription, msgtype, reliable)
        self.get_logger().info(f"subscribed to {name} [{msgtype}] ({qos.reliability.name.lower()}"
                               f", {qos.durability.name.lower()})")

    def _register(self, name: str, msgtype: str) -> None:
        """Add the topic to the bag with what its publishers offer (at its first message)."""
        infos = [i for i in self.get_publishers_info_by_topic(name) if i.topic_type == msgtype]
        topic = topic_from_type(name, msgtype, [bag_qos(i.qos_profile) for i in infos],
                                str(infos[0].topic_type_hash) if infos else "")
        with signals_deferred():
            self._writer.add_topic(topic)

    def _failed(self, error: BagWriteError) -> None:
        """Writing failed: say so once, record nothing more, end the node (status 1)."""
        if self.exit_code == 0:
            self.exit_code = 1
            self.get_logger().error(f"recording stopped: {error}")
        for subscription, _, _ in self._subs.values():
            self.destroy_subscription(subscription)
        self._subs.clear()
        self._skipped.update(self._wanted)  # no resubscription by _discover
        self.context.try_shutdown()

    def _on_message(self, name: str, msgtype: str, data: bytes, info: dict[str, Any]) -> None:
        if self._writer.failure is not None:
            return
        now = self.get_clock().now().nanoseconds
        try:
            if not self._writer.has_topic(name):
                self._register(name, msgtype)
            with signals_deferred():
                self._writer.write(name, data, now, info.get("source_timestamp") or None,
                                   info.get("publication_sequence_number") or 0)
        except BagWriteError as error:
            self._failed(error)
            return
        self.received += 1

    def _flush(self) -> None:
        if self._writer.failure is not None:
            return
        try:
            with signals_deferred():
                self._writer.flush()
        except BagWriteError as error:
            self._failed(error)

    def _close(self) -> dict[str, int] | None:
        """Finish the bag; None if writing failed (now, with its summary, or before)."""
        try:
            return self._writer.close()
        except BagWriteError as error:
            if self.exit_code == 0:
                self.exit_code = 1
                self.get_logger().error(f"recording stopped: {error}")
            return None

    def on_shutdown(self) -> None:
        """Write what has already arrived, then finish the bag (not after a write failure)."""
        deadline = time.monotonic() + 2.0
        try:
            while (time.monotonic() < deadline and self._writer.failure is None
                   and self.context.ok()):
                before = self.received
                rclpy.spin_once(self, timeout_sec=0.05)
                if self.received == before:
                    break
        finally:
            counts = self._close()
        if counts is None:
            return
        summary = ", ".join(f"{t}: {n}" for t, n in counts.items()) or "no topics"
        self.get_logger().info(f"bag closed: {self._writer.path} ({sum(counts.values())} "
                               f"messages; {summary})")


def main(args: list[str] | None = None) -> int:
    """Entry point of ``recorder``: 0 after SIGINT/SIGTERM, 1 if writing the bag failed, 2 on
    a bad configuration."""
    nodes: list[Recorder] = []

    def factory() -> Recorder:
        nodes.append(Recorder())
        return nodes[-1]

    code = run_node(factory, args)
    return code or (nodes[0].exit_code if nodes else 0)


if __name__ == "__main__":
    sys.exit(main())
