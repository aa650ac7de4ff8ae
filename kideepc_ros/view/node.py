"""The live view's rclpy side: subscribe to a controller and its robot, serve Foxglove.

A thin adapter: :class:`ViewNode` subscribes raw (CDR bytes) to the topics a recorded bag
holds (:data:`~kideepc_ros.view.FORWARDED_TOPICS`, in the namespace given), forwards each
message unchanged on a channel of the bag's name with its ``ros2msg`` schema, and hands the
decoded ones to :mod:`~kideepc_ros.view.convert` for the live-only channels. ``cmd_vel`` is
subscribed once its publisher (and so its type, Twist or TwistStamped) is discovered.
:func:`run_view` serves until SIGINT/SIGTERM.
"""

from __future__ import annotations

import json
import os
import signal
import time
from typing import Any

import foxglove
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from foxglove.channels import FrameTransformsChannel, LogChannel, PosesInFrameChannel
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions

from ..bag import message_definition
from ..launch.signals import StopRequest
from ..nodes.bag_ros import message_class
from . import (
    FORWARDED_TOPICS,
    LOG_TOPIC,
    TF_TOPIC,
    TICK_TOPIC,
    TRAVELLED_PATH_TOPIC,
    convert,
    layout_path,
)
from .activity import TopicActivity

KNOWN_TYPES = {"odom": Odometry, "controller/predicted_path": Path,
               "controller/reference_path": Path, "/diagnostics": DiagnosticArray}
"""Relative topic -> message type (``cmd_vel``'s is discovered)."""
DISCOVERY_PERIOD = 0.5
"""Seconds between looks for the ``cmd_vel`` publisher."""
ACTIVITY_PERIOD = 1.0
"""Seconds between checks for silent topics (a line goes out at most every 5 s)."""


def _type_name(cls: type) -> str:
    module = cls.__module__.split(".")
    return f"{module[0]}/msg/{cls.__name__}"


class ViewNode(Node):
    """Subscribes to the robot in ``namespace`` and logs to the Foxglove ``context``."""

    def __init__(self, context: Context, fox: foxglove.Context, namespace: str = "") -> None:
        super().__init__("kideepc_view", namespace=namespace or "/", context=context)
        self._fox = fox
        self._controller = self.resolve_topic_name("controller").rstrip("/")
        self._channels: dict[str, foxglove.Channel] = {}
        self._failed: set[str] = set()
        self._travelled = convert.TravelledPath()
        self._diagnostic_log = convert.DiagnosticLog()
        self._tick = foxglove.Channel(TICK_TOPIC, message_encoding="json", context=fox,
                                      schema=foxglove.Schema(
                                          name="kideepc_ros/Tick", encoding="jsonschema",
                                          data=json.dumps(convert.tick_schema()).encode()))
        self._path = PosesInFrameChannel(TRAVELLED_PATH_TOPIC, context=fox)
        self._tf = FrameTransformsChannel(TF_TOPIC, context=fox)
        self._log = LogChannel(LOG_TOPIC, context=fox)
        self._qos = QoSProfile(depth=50)
        self._names = {self.resolve_topic_name(t): c for c, t in FORWARDED_TOPICS.items()}
        for relative, cls in KNOWN_TYPES.items():
            self._subscribe(self.resolve_topic_name(relative), cls)
        self._cmd_vel = self.resolve_topic_name("cmd_vel")
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._discovery = self.create_timer(DISCOVERY_PERIOD, self._discover, clock=steady)
        self.activity = TopicActivity(self._names, time.monotonic())
        self.create_timer(ACTIVITY_PERIOD, self._check_activity, clock=steady)

    # ------------------------------------------------------------------ subscriptions
    def _subscribe(self, topic: str, cls: type) -> None:
        msgtype = _type_name(cls)
        msgdef, _ = message_definition(msgtype)
        channel = foxglove.Channel(
            self._names[topic], message_encoding="cdr", context=self._fox,
            schema=foxglove.Schema(name=msgtype, encoding="ros2msg", data=msgdef.encode()))
        self._channels[topic] = channel
        self.create_subscription(cls, topic, lambda data: self._on_raw(topic, cls, data),
                                 self._qos, raw=True)

    def _discover(self) -> None:
        infos = self.get_publishers_info_by_topic(self._cmd_vel)
        if infos:
            self._subscribe(self._cmd_vel, message_class(infos[0].topic_type))
            self._discovery.cancel()

    # ----------------------------------------------------------------------- messages
    def _on_raw(self, topic: str, cls: type, data: bytes) -> None:
        if self.activity.seen(topic, time.monotonic()):
            self._say(f"receiving {topic} ({_type_name(cls)})")
        self._channels[topic].log(bytes(data))
        try:
            if cls is Odometry:
                self._on_odometry(deserialize_message(data, Odometry))
            elif cls is DiagnosticArray:
                self._on_diagnostics(deserialize_message(data, DiagnosticArray))
        except Exception as error:  # a viewer reports a message it cannot convert, once
            if topic not in self._failed:
                self._failed.add(topic)
                self._say(f"cannot convert a message on {topic}: {error!r}", level=2)

    def _on_odometry(self, msg: Any) -> None:
        self._tf.log(convert.frame_transforms(msg))
        if self._travelled.add(msg):
            self._path.log(self._travelled.message())

    def _on_diagnostics(self, msg: Any) -> None:
        for status in convert.statuses(msg, self._controller):
            self._tick.log(convert.tick_dict(status))
        for log in self._diagnostic_log.logs(msg):
            self._log.log(log)

    # ----------------------------------------------------------------------- activity
    def _check_activity(self) -> None:
        line = self.activity.report(time.monotonic())
        if line:
            self._say(line, level=1)

    def _say(self, text: str, level: int = 0) -> None:
        """A line on stdout and on the log channel (level: a DiagnosticStatus level)."""
        print(f"kideepc view: {text}", flush=True)
        self._log.log(convert.log_message(self.get_clock().now().nanoseconds, level,
                                          "kideepc view", text))


def run_view(host: str, port: int, namespace: str = "") -> int:
    """Serve the view until SIGINT/SIGTERM; 0."""
    fox = foxglove.Context()
    server = foxglove.start_server(name="kideepc view", host=host, port=port, context=fox)
    url = f"ws://{host}:{server.port}"
    print(f"kideepc view: Foxglove WebSocket on {url}", flush=True)
    print(f"  open it in the Foxglove app (Open connection -> Foxglove WebSocket -> {url}) or "
          f"at {server.app_url()}", flush=True)
    print(f"  layout: {layout_path()} (Foxglove: Layouts -> Import from file)", flush=True)
    stop = StopRequest()
    previous = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    context = Context()
    rclpy.init(context=context, domain_id=int(os.environ.get("ROS_DOMAIN_ID", "0")),
               signal_handler_options=SignalHandlerOptions.NO)
    node = ViewNode(context, fox, namespace)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    print(f"kideepc view: watching {', '.join(node.activity.topics)} (ROS_DOMAIN_ID "
          f"{os.environ.get('ROS_DOMAIN_ID', '0')})", flush=True)
    try:
        while not stop:
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        server.stop()
        for s, handler in previous.items():
            signal.signal(s, handler)
    print(f"kideepc view: stopped ({stop.signal or 'done'})", flush=True)
    return 0
