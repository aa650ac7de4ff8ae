"""``kideepc view``: a live view of a running controller through the Foxglove WebSocket protocol.

:mod:`.convert` turns ROS messages into Foxglove messages and plot dicts (no rclpy),
:mod:`.activity` tells which expected topics are silent (no rclpy), :mod:`.node` is the thin
rclpy adapter that serves them (needs ``foxglove-sdk``: the ``view`` extra). ``layout.json``
is a Foxglove layout for the live view and for a recorded bag alike.

Channels: the topics a recorded bag holds, under the bag's names and forwarded as received
(CDR with ``ros2msg`` schemas, as ``foxglove_bridge`` does), so one layout serves both, and
live-only channels derived from them (:data:`LIVE_TOPICS`).
"""

from __future__ import annotations

from pathlib import Path

FORWARDED_TOPICS = {"/odom": "odom", "/cmd_vel": "cmd_vel",
                    "/controller/predicted_path": "controller/predicted_path",
                    "/controller/reference_path": "controller/reference_path",
                    "/diagnostics": "/diagnostics"}
"""Channel (the bag's topic name) -> the ROS topic it forwards, relative to the namespace."""

TICK_TOPIC = "/kideepc/tick"
"""JSON: one dict per controller tick (velocities, commands, error, times, PE rank)."""
TRAVELLED_PATH_TOPIC = "/kideepc/travelled_path"
"""foxglove.PosesInFrame: the robot's path so far, frame ``odom``."""
TF_TOPIC = "/tf"
"""foxglove.FrameTransforms: ``odom`` -> ``base_link`` from the odometry."""
LOG_TOPIC = "/kideepc/log"
"""foxglove.Log: the controller's diagnostics (on a change, and every few seconds) and the
view's own warnings."""

LIVE_TOPICS = (TICK_TOPIC, TRAVELLED_PATH_TOPIC, TF_TOPIC, LOG_TOPIC)
"""Channels only the live view has (a bag holds the raw topics they come from)."""


def layout_path() -> Path:
    """The shipped Foxglove layout (``kideepc_ros/view/layout.json``; a colcon install also
    has it under ``share/kideepc_ros/view/``)."""
    return Path(__file__).resolve().parent / "layout.json"
