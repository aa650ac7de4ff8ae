"""``kideepc watch``: check a running controller from outside, as an independent subscriber.

Joins the ROS domain of the environment (``ROS_DOMAIN_ID``, localhost discovery), subscribes
the robot's odometry and the controllers' ``/diagnostics``, and once ``--duration`` seconds of
tracking have passed prints the tracking error measured on the odometry itself: at each
tracking tick, the odometry pose interpolated to the tick's stamp against the reference pose
the tick reports. The controller's own figure (from the state it used) is printed beside it.
Start the nodes by hand (``ros2 run kideepc_ros ugv_sim``, ``ros2 run kideepc_ros
controller``) and this in a third shell.
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

from .common import HelpFormatter, plain, positive_float

WAIT_TIMEOUT = 120.0
"""Wall seconds to wait for the first tracking tick."""
WINDOW = 10.0
"""Seconds of tracking per line of the error's course."""


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``watch``."""
    parser = subparsers.add_parser("watch", help="check a running controller's tracking from "
                                   "its odometry, as an independent subscriber",
                                   description=plain(__doc__), formatter_class=HelpFormatter)
    parser.add_argument("--duration", type=positive_float, default=60.0, metavar="S",
                        help="seconds of tracking (ROS time) to watch")
    parser.add_argument("--odom", default="/odom", help="odometry topic")
    parser.add_argument("--controller", default="/controller",
                        help="fully qualified name of the controller node to watch")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Watch; 0 when ``--duration`` s of tracking were seen, 1 otherwise."""
    from nav_msgs.msg import Odometry  # ROS only for this subcommand

    from ..launch.follow import TickFollower
    from ..nodes import messages

    follower = TickFollower(int(os.environ.get("ROS_DOMAIN_ID", "0")))
    odometry: list[tuple[float, float, float]] = []

    def on_odometry(msg: Odometry) -> None:
        odometry.append((messages.stamp_seconds(msg.header.stamp),
                         msg.pose.pose.position.x, msg.pose.pose.position.y))

    follower.node.create_subscription(Odometry, args.odom, on_odometry, 1000)

    def tracking() -> list:
        return [r for r in follower.by_node.get(args.controller, []) if r.phase == "tracking"]

    try:
        deadline = time.monotonic() + WAIT_TIMEOUT + args.duration * 2
        while time.monotonic() < deadline:
            follower.executor.spin_once(timeout_sec=0.05)
            ticks = tracking()
            if ticks and ticks[-1].stamp - ticks[0].stamp >= args.duration:
                break
    finally:
        follower.close()
    ticks = tracking()
    if not ticks or not odometry:
        print(f"kideepc watch: no tracking ticks of {args.controller} with odometry on "
              f"{args.odom} (is ROS_DOMAIN_ID the robot's?)")
        return 1
    stamps, xs, ys = (np.array(column) for column in zip(*odometry, strict=True))
    order = np.argsort(stamps)
    stamps, xs, ys = stamps[order], xs[order], ys[order]
    inside = [r for r in ticks if stamps[0] <= r.stamp <= stamps[-1]]
    errors = np.array([math.hypot(np.interp(r.stamp, stamps, xs) - r.ref_x,
                                  np.interp(r.stamp, stamps, ys) - r.ref_y) for r in inside])
    own = np.array([math.hypot(r.x - r.ref_x, r.y - r.ref_y) for r in inside])
    span = inside[-1].stamp - inside[0].stamp
    print(f"kideepc watch: {len(inside)} tracking ticks of {args.controller} over {span:.1f} s, "
          f"{len(odometry)} odometry messages")
    print(f"  error on the odometry   mean {errors.mean():.4f} m, max {errors.max():.4f} m")
    print(f"  the controller's own    mean {own.mean():.4f} m, max {own.max():.4f} m")
    times = np.array([r.stamp for r in inside]) - inside[0].stamp
    windows = [errors[(times >= t) & (times < t + WINDOW)] for t in np.arange(0, span, WINDOW)]
    print(f"  error on the odometry, mean per {WINDOW:g} s: "
          + " ".join(f"{w.mean():.4f}" for w in windows if w.size))
    print(f"  solver failures {inside[-1].failures}, deadline misses "
          f"{inside[-1].deadline_misses}, off the tick grid {inside[-1].off_grid}")
    return 0 if span >= args.duration - 0.1 else 1
