"""The robots of a bag: each robot's topics under its namespace, and the namespaces found.

One robot's run records ``/odom``, ``/cmd_vel``, ``/controller/predicted_path`` and
``/controller/reference_path``; a fleet (``kideepc demo --robots K``) records the same topics
of each robot under its namespace (``/robot1/odom``, ...) in one bag, plus, on the sim clock,
each sim's own clock (``/robot1/clock``). ``/diagnostics`` and ``/clock`` stay global: the
controllers' statuses name their nodes (``kideepc_ros: robot1/controller``).
"""

from __future__ import annotations

import re
from collections.abc import Iterable

ROBOT_TOPICS: dict[str, str | None] = {
    "odom": "nav_msgs/msg/Odometry",
    "cmd_vel": None,  # Twist or TwistStamped (stamped_commands): the recorder discovers it
    "controller/predicted_path": "nav_msgs/msg/Path",
    "controller/reference_path": "nav_msgs/msg/Path"}
"""A robot's topics relative to its namespace, with their types (None: as published)."""

SIM_CLOCK_TOPIC = "clock"
"""A fleet sim's own clock, relative to its namespace (``sim_clock`` merges them)."""

_MARKERS = ("/odom", "/controller/reference_path")
"""Topics whose names give a robot's namespace away (every run records them)."""


def robot_topic(namespace: str, name: str) -> str:
    """Topic ``name`` (relative) of the robot in ``namespace`` ("" or ``/robot1``)."""
    return f"{namespace.rstrip('/')}/{name}"


def recorder_topics(namespace: str, sim_clock: bool = False) -> list[str]:
    """The recorder's ``topics`` entries (``name`` or ``name:pkg/msg/Type``) of one robot;
    with ``sim_clock`` also its sim's own clock."""
    entries = [robot_topic(namespace, name) + (f":{kind}" if kind else "")
               for name, kind in ROBOT_TOPICS.items()]
    if sim_clock:
        entries.append(robot_topic(namespace, SIM_CLOCK_TOPIC) + ":rosgraph_msgs/msg/Clock")
    return entries


def _natural(name: str) -> list[object]:
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", name)]


def bag_namespaces(topics: Iterable[str]) -> list[str]:
    """The robots' namespaces among a bag's topic names, in natural order (``/robot2`` before
    ``/robot10``): ``[""]`` for one robot without a namespace (also when no robot topic is
    there: the bag is read as one robot's, as before), else e.g. ``["/robot1", "/robot2"]``.
    A bag with both is reported as both (``""`` first)."""
    found = {topic[:-len(marker)] for topic in topics for marker in _MARKERS
             if topic.endswith(marker)}
    return sorted(found, key=_natural) or [""]
