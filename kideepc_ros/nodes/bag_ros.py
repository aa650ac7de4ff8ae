"""What the recorder and replay nodes share: QoS and message types between rclpy and a bag."""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from typing import Any

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

QUEUE_DEPTH = 1000
"""History depth of the recorder's subscriptions and the replay's publishers: what a topic may
buffer while the recorder is starved. A topic of several publishers fills as many times as
fast (a fleet's ``/diagnostics``: K controllers); with 200, ``--robots 4`` on the sim clock
lost a third of it on 2 cores."""


def message_class(msgtype: str) -> Any:
    """The Python message class of ``pkg/msg/Name``.

    Raises:
        ImportError: the package's Python bindings are not installed.
    """
    package, kind, name = msgtype.split("/")
    try:
        return getattr(importlib.import_module(f"{package}.{kind}"), name)
    except AttributeError as error:
        raise ImportError(f"{package}.{kind} has no {name}") from error


def _time(duration: Duration) -> QosTime:
    sec, nsec = divmod(duration.nanoseconds, 10**9)
    return QosTime(sec, nsec)


def bag_qos(profile: QoSProfile) -> Qos:
    """A publisher's offered rclpy QoS as recorded in a bag (rmw enum values are shared)."""
    return Qos(QosHistory(int(profile.history)), int(profile.depth),
               QosReliability(int(profile.reliability)), QosDurability(int(profile.durability)),
               _time(profile.deadline), _time(profile.lifespan),
               QosLiveliness(int(profile.liveliness)), _time(profile.liveliness_lease_duration),
               bool(profile.avoid_ros_namespace_conventions))


def subscription_qos(offered: Sequence[QoSProfile]) -> QoSProfile:
    """QoS compatible with every offered profile (as ``ros2 bag record`` adapts it).

    Reliable only if every publisher is reliable, transient-local only if every publisher is.
    """
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
    latched = bool(offered) and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                    for p in offered)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=QUEUE_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE if reliable
                      else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)


def publisher_qos(recorded: Sequence[Qos]) -> QoSProfile:
    """QoS for republishing a topic: the recorded reliability and durability, keep-last."""
    first = recorded[0] if recorded else None
    reliable = first is None or first.reliability != QosReliability.BEST_EFFORT
    latched = first is not None and first.durability == QosDurability.TRANSIENT_LOCAL
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=QUEUE_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE if reliable
                      else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)
