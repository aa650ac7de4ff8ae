"""``replay``: republishes a recorded bag at the recorded pace, under ``/replay`` by default.

Messages are published as the recorded CDR bytes (never decoded), each at its receive time
relative to the first, divided by ``rate``, with the recorded reliability and durability, so
RViz, Foxglove or another controller can consume them. The node exits 0 at the end of the bag.

A replay never drives a live robot unasked: by default every topic is republished under
``prefix`` (``/odom`` -> ``/replay/odom``, ``/cmd_vel`` -> ``/replay/cmd_vel``), so a running
sim or robot next to it sees nothing on its own topics. ``prefix: ""`` republishes on the
original names, which has to be asked for; ``topics`` picks the recorded topics to replay.
The ``/clock`` of ``publish_clock`` is always ``/clock`` (it is the replay's time source for
``use_sim_time`` nodes); a *recorded* ``/clock`` is a topic like the others (``/replay/clock``).

Parameters (:class:`~kideepc_ros.core.config.ReplaySettings`, ``config/replay.yaml``):
    bag (string): bag directory (required).
    rate (double): playback speed factor (default 1.0, > 0).
    publish_clock (bool): publish ``/clock`` with the bag's time (receive times) while playing,
        instead of any recorded ``/clock`` (default false).
    wait_for_subscribers (int): before playing, wait up to 10 s until every topic has at least
        this many subscribers (default 0: start at once).
    prefix (string): namespace of the republished topics (default ``/replay``; ``""``: the
        original names). Must be ``""`` or an absolute topic name (exit 2 otherwise).
    topics (string[]): original names of the recorded topics to republish (default: all); a
        name the bag does not have is an error (exit 2).
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Any

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.validate_full_topic_name import validate_full_topic_name
from rosgraph_msgs.msg import Clock

from ..bag import BagError, check_bag, open_bag
from ..core.config import ConfigError, ReplaySettings
from .bag_ros import message_class, publisher_qos
from .common import declare_settings, run_node

CLOCK_PERIOD = 0.01
"""Wall seconds between ``/clock`` messages while waiting for the next message."""

WAIT_TIMEOUT = 10.0
"""Seconds ``wait_for_subscribers`` waits at most."""

ACK_TIMEOUT = 1.0
"""Seconds to wait at the end for reliable subscribers to acknowledge the last messages."""


def _absolute(name: str) -> str:
    return name if name.startswith("/") else f"/{name}"


def replay_name(prefix: str, topic: str) -> str:
    """Where recorded ``topic`` is republished: ``/replay`` + ``/odom`` -> ``/replay/odom``."""
    return _absolute(topic) if not prefix else prefix + _absolute(topic)


def _first_line(error: Exception) -> str:
    """rclpy's name errors are a line, the name and a caret; the line ends with a colon."""
    return str(error).splitlines()[0].rstrip(":")


def _check_prefix(prefix: str) -> str:
    if prefix:
        try:
            validate_full_topic_name(prefix)
        except Exception as error:  # rclpy's InvalidTopicNameException, a multi-line text
            raise ConfigError(f"parameter 'prefix' must be '' or an absolute topic name such "
                              f"as /replay (got {prefix!r}: {_first_line(error)})") from error
    return prefix


def _selected(wanted: list[str], recorded: list[str]) -> set[str]:
    """The recorded topics ``wanted`` names (all if empty); unknown names are an error."""
    if not wanted:
        return set(recorded)
    names = {_absolute(w.strip()) for w in wanted}
    missing = sorted(names - set(recorded))
    if missing:
        raise ConfigError(f"parameter 'topics': not in the bag: {', '.join(missing)} (the bag "
                          f"has {', '.join(sorted(recorded)) or 'no topics'})")
    return names


class Replay(Node):
    """Plays the bag in a worker thread; shuts the context down when done."""

    def __init__(self) -> None:
        super().__init__("replay")
        settings: ReplaySettings = declare_settings(self, ReplaySettings, "replay.yaml")
        bag = settings.bag
        self._speed = settings.rate
        self._with_clock = settings.publish_clock
        self._min_subs = settings.wait_for_subscribers
        prefix = _check_prefix(settings.prefix)
        try:
            self._bag = check_bag(bag)
            with open_bag(self._bag) as reader:
                connections = list(reader.connections)
        except BagError as error:
            raise ConfigError(f"parameter 'bag': {error}") from error
        selected = _selected(settings.topics, [c.topic for c in connections])
        self._pubs: dict[str, Any] = {}  # recorded topic -> its publisher
        for connection in connections:
            if connection.topic not in selected or connection.topic in self._pubs:
                continue
            if self._with_clock and connection.topic == "/clock":
                continue
            name = replay_name(prefix, connection.topic)
            try:
                validate_full_topic_name(name)
            except Exception as error:
                raise ConfigError(f"parameter 'prefix': {name!r} is not a topic name "
                                  f"({_first_line(error)})") from error
            try:
                cls = message_class(connection.msgtype)
            except ImportError as error:
                self.get_logger().warning(f"not replaying {connection.topic}: {error}")
                continue
            qos = publisher_qos(getattr(connection.ext, "offered_qos_profiles", []))
            self._pubs[connection.topic] = self.create_publisher(cls, name, qos)
        where = (f"under {prefix} (e.g. {next(iter(self._pubs))} -> "
                 f"{replay_name(prefix, next(iter(self._pubs)))})" if prefix and self._pubs
                 else "on their original names (prefix '')")
        self.get_logger().info(f"republishing {len(self._pubs)} topic(s) {where}"
                               + ("; /clock from the bag's time" if self._with_clock else ""))
        self._clock_out = (self.create_publisher(Clock, "/clock", 10) if self._with_clock
                           else None)
        self.published = 0
        self.exit_code = 0
        self._stop = threading.Event()
        self._worker = threading.Thread(target=self._run, name="replay", daemon=True)
        self._worker.start()

    def _publish_clock(self, stamp_ns: int) -> None:
        if self._clock_out is not None:
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(stamp_ns, 10**9)
            self._clock_out.publish(msg)

    def _wait_until(self, due: float, bag_time: int, wall_start: float, first: int) -> None:
        while not self._stop.is_set():
            left = due - time.monotonic()
            if left <= 0:
                return
            if self._clock_out is not None:
                elapsed = (time.monotonic() - wall_start) * self._speed
                self._publish_clock(min(bag_time, first + int(elapsed * 1e9)))
            self._stop.wait(min(left, CLOCK_PERIOD) if self._clock_out else left)

    def _wait_for_subscribers(self) -> None:
        deadline = time.monotonic() + WAIT_TIMEOUT
        while self._min_subs > 0 and not self._stop.is_set():
            short = [p.topic_name for p in self._pubs.values()
                     if p.get_subscription_count() < self._min_subs]
            if not short:
                return
            if time.monotonic() > deadline:
                self.get_logger().warning(f"playing without subscribers on {', '.join(short)}")
                return
            self._stop.wait(0.05)

    def _play(self) -> None:
        self._wait_for_subscribers()
        with open_bag(self._bag) as reader:
            connections = [c for c in reader.connections if c.topic in self._pubs]
            wall_start = time.monotonic()
            self.get_logger().info(f"playing {self._bag} at rate {self._speed:g}")
            first: int | None = None
            for connection, stamp, raw in reader.messages(connections=connections):
                first = stamp if first is None else first
                self._wait_until(wall_start + (stamp - first) / 1e9 / self._speed, stamp,
                                 wall_start, first)
                if self._stop.is_set():
                    return
                self._publish_clock(stamp)
                self._pubs[connection.topic].publish(bytes(raw))
                self.published += 1
        # Reliable readers have usually acknowledged by now; Fast DDS confirms unbounded types
        # only with its next heartbeat (up to 3 s), so the wait is capped.
        deadline = time.monotonic() + ACK_TIMEOUT
        for publisher in self._pubs.values():
            left = max(0.0, deadline - time.monotonic())
            publisher.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))

    def _run(self) -> None:
        try:
            self._play()
            self.get_logger().info(f"replayed {self.published} messages from {self._bag}")
        except BagError as error:
            self.get_logger().error(str(error))
            self.exit_code = 1
        finally:
            self.context.try_shutdown()

    def on_shutdown(self) -> None:
        """Stop playing (SIGINT/SIGTERM or end of bag)."""
        self._stop.set()
        self._worker.join(timeout=5.0)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``replay``: 0 at the end of the bag, 1 if it became unreadable."""
    nodes: list[Replay] = []

    def factory() -> Replay:
        nodes.append(Replay())
        return nodes[-1]

    code = run_node(factory, args)
    return code or (nodes[0].exit_code if nodes else 0)


if __name__ == "__main__":
    sys.exit(main())
