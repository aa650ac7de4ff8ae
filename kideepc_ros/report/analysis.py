"""A run's figures from a bag alone: ``/diagnostics`` -> :class:`~kideepc_ros.core.trace.Trace`.

Every number comes from :func:`kideepc_ros.core.metrics.summarize`, with the keys of
``metrics.json`` plus the message counts. The controller's tick records in ``/diagnostics``
are the trace; without them the tracking error is still computed from ``odom`` against the
first pose of ``/controller/reference_path`` and the inputs from ``cmd_vel`` (one record per
reference path, with the latest odometry and command before it); what needs the diagnostics
is reported as unavailable with a note.

A fleet's bag (``kideepc demo --robots K``) holds each robot's topics under its namespace and
every controller's statuses in the one ``/diagnostics``: :func:`bag_robots` names the robots,
``load_bag(path, namespace="/robot1")`` reads one of them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..bag import bag_topics, read_messages
from ..bag.robots import bag_namespaces, robot_topic
from ..core.metrics import summarize
from ..core.trace import (
    COUNTERS,
    Phase,
    TickRecord,
    Trace,
    records_from_statuses,
    status_name,
)

DIAGNOSTICS, ODOM, CMD_VEL = "/diagnostics", "/odom", "/cmd_vel"
REFERENCE_PATH = "/controller/reference_path"


# --- from a bag ----------------------------------------------------------------------------

def _stamp(header: Any) -> float:
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


def bag_robots(path: str | Path) -> list[str]:
    """The namespaces of the robots in a bag: ``[""]`` for one robot's bag (``/odom``, ...),
    ``["/robot1", "/robot2", ...]`` for a fleet's.

    Raises:
        BagError: the bag is truncated or damaged.
    """
    return bag_namespaces(bag_topics(Path(path)))


def _names(namespace: str) -> tuple[str, str, str]:
    """The odometry, command and reference path topics of the robot in ``namespace``."""
    if not namespace:
        return ODOM, CMD_VEL, REFERENCE_PATH
    return (robot_topic(namespace, "odom"), robot_topic(namespace, "cmd_vel"),
            robot_topic(namespace, "controller/reference_path"))


def _from_topics(path: Path, topics: dict[str, tuple[str, int]], namespace: str = "") -> Trace:
    """A trace without diagnostics: one record per reference path (the controller publishes
    one a tracking tick) with the latest odometry and command received before it."""
    odom_topic, cmd_topic, path_topic = _names(namespace)
    wanted = [t for t in (odom_topic, path_topic, cmd_topic) if t in topics]
    records: list[TickRecord] = []
    odom: Any = None
    command: Any = None
    step = 0
    for m in read_messages(path, wanted):
        if m.topic == odom_topic:
            odom = m.msg
        elif m.topic == cmd_topic:
            command = getattr(m.msg, "twist", m.msg)  # Twist or TwistStamped
        elif m.topic == path_topic and m.msg.poses and odom is not None:
            pose = m.msg.poses[0].pose.position
            position = odom.pose.pose.position
            records.append(TickRecord(
                stamp=_stamp(m.msg.header), phase=Phase.TRACKING.value, tracking_step=step,
                odom_stamp=_stamp(odom.header), x=position.x, y=position.y,
                ref_x=pose.x, ref_y=pose.y,
                u_v=command.linear.x if command is not None else float("nan"),
                u_omega=command.angular.z if command is not None else float("nan")))
            step += 1
    notes = [f"no {DIAGNOSTICS}: solver_failures, solve_ms, work_ms, jitter_ms and the "
             "counters are unavailable"]
    if not records:
        notes.append(f"no {path_topic} poses with odometry before them: no tracking error")
    if cmd_topic not in topics:
        notes.append(f"no {cmd_topic}: no inputs")
    return Trace(records, method="unknown", notes=notes)


def load_bag(path: str | Path, steps: int | None = None, namespace: str = ""
             ) -> tuple[Trace, dict[str, Any]]:
    """The trace and the metrics of one bag (of its first ``steps`` tracking steps if given);
    of the robot in ``namespace`` (one of :func:`bag_robots`) for a fleet's bag.

    Raises:
        BagError: the bag is truncated or damaged.
    """
    path = Path(path)
    topics = bag_topics(path)
    counts = {name: count for name, (_, count) in topics.items()}
    controller = f"{namespace}/controller"
    with_diagnostics = bool(topics.get(DIAGNOSTICS, ("", 0))[1])
    if with_diagnostics:
        trace = Trace(records_from_statuses((m.msg for m in read_messages(path, [DIAGNOSTICS])),
                                            controller))
        if not trace.records:
            trace.notes.append(f"{DIAGNOSTICS} has no status of {controller} ('"
                               f"{status_name(controller)}')")
    else:
        trace = _from_topics(path, topics, namespace)
    missing = [t for t in (*_names(namespace), DIAGNOSTICS) if not counts.get(t)]
    if missing:
        trace.notes.append(f"topics missing or empty: {', '.join(missing)}")
    result = summarize(trace, steps)
    if not with_diagnostics:
        result["solver_failures"] = None
        for key in (*COUNTERS, "ticks", "resync_ticks", "stopped_ticks", "fallbacks"):
            result.pop(key, None)
    if namespace:  # this robot's topics and the global ones, not the other robots'
        others = [f"{ns}/" for ns in bag_namespaces(counts) if ns and ns != namespace]
        counts = {name: count for name, count in counts.items()
                  if not any(name.startswith(other) for other in others)}
        result["robot"] = namespace
    result["messages"] = counts
    result["bag"] = str(path)
    return trace, result
