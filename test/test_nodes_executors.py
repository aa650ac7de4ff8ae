"""The node host under rclpy's two kinds of executor (:mod:`kideepc_ros.nodes.common`): a
timer's follow-up (:class:`AfterReady`) runs after the message that was waiting with it, and
subscriptions that take message info still get their messages under the events executor."""

from __future__ import annotations

import time

import pytest
from geometry_msgs.msg import Twist
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node

from kideepc_ros.nodes.common import AfterReady, NodeHost, info_callback

KINDS = ("waitset", "events")


def _host(ros, kind: str) -> NodeHost:
    executor = (SingleThreadedExecutor(context=ros.context) if kind == "waitset"
                else EventsExecutor(context=ros.context))
    return NodeHost(executor)


def _spin(host: NodeHost, until, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while not until() and time.monotonic() < deadline:
        host.executor.spin_once(timeout_sec=0.05)
    return until()


@pytest.mark.parametrize("kind", KINDS)
def test_after_ready_runs_after_the_message_waiting_with_the_timer(ros, kind: str) -> None:
    host = _host(ros, kind)
    node = host.add(Node(f"after_ready_{kind}", context=ros.context))
    events: list[str] = []
    publisher = node.create_publisher(Twist, "after_ready", 10)
    node.create_subscription(Twist, "after_ready", lambda msg: events.append("message"), 10)
    assert _spin(host, lambda: publisher.get_subscription_count() >= 1)
    deferred = AfterReady(node, lambda: events.append("deferred"))

    def on_timer() -> None:
        events.append("timer")
        deferred.trigger()
        timer.cancel()

    publisher.publish(Twist())
    timer = node.create_timer(0.05, on_timer)
    time.sleep(0.2)  # the message and the timer are both ready when the spin starts
    assert _spin(host, lambda: "deferred" in events), events
    assert events.index("message") < events.index("deferred"), events
    assert len(list(node.guards)) == (0 if kind == "events" else 1)
    deferred.destroy()
    assert not list(node.guards)


def test_info_callbacks_get_their_messages_under_the_events_executor(ros) -> None:
    host = _host(ros, "events")
    node = Node("info_callback", context=ros.context)
    received: list[tuple[Twist, dict]] = []
    node.create_subscription(Twist, "info", lambda msg, info: received.append((msg, info)), 10)
    publisher = node.create_publisher(Twist, "info", 10)
    host.add(node)
    assert _spin(host, lambda: publisher.get_subscription_count() >= 1)
    message = Twist()
    message.linear.x = 0.25
    publisher.publish(message)
    assert _spin(host, lambda: bool(received))
    assert received[0][0].linear.x == 0.25 and received[0][1] == {}


def test_a_subscription_made_while_spun_by_the_events_executor_gets_its_messages(ros) -> None:
    host = _host(ros, "events")
    node = host.add(Node("info_later", context=ros.context))
    received: list[dict] = []
    node.create_subscription(Twist, "later", info_callback(node, lambda msg, info:
                                                            received.append(info)), 10)
    publisher = node.create_publisher(Twist, "later", 10)
    assert _spin(host, lambda: publisher.get_subscription_count() >= 1)
    publisher.publish(Twist())
    assert _spin(host, lambda: bool(received)) and received[0] == {}
