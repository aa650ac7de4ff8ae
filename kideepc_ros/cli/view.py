"""``kideepc view``: a live view of a running controller in Foxglove (WebSocket protocol).

Joins the ROS domain of the environment (``ROS_DOMAIN_ID``), subscribes to the controller and
the robot in ``--namespace`` (odometry, cmd_vel, the predicted and reference paths, the
controller's diagnostics) and serves them on a Foxglove WebSocket at ws://HOST:PORT: the
bag's topics under the bag's names (``/odom``, ``/cmd_vel``, ``/controller/predicted_path``,
``/controller/reference_path``, ``/diagnostics``), and live only ``/kideepc/tick`` (one JSON
dict a tick: velocities, commands, tracking error, solve and tick times, PE rank, counters),
``/kideepc/travelled_path``, ``/tf`` and ``/kideepc/log`` (the diagnostics as log lines).
Open the URL in the Foxglove app and import the shipped layout (``--layout`` prints its path;
it also opens a recorded bag). Needs ``foxglove-sdk`` (``pip install 'kideepc_ros[view]'``).
"""

from __future__ import annotations

import argparse

from ..core.config import ConfigError
from .common import HelpFormatter, non_negative_int, plain


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``view``."""
    parser = subparsers.add_parser("view", help="live view of a running controller in "
                                   "Foxglove (WebSocket protocol)",
                                   description=plain(__doc__), formatter_class=HelpFormatter)
    parser.add_argument("--namespace", default="", metavar="NS",
                        help="the robot's namespace, e.g. /robot1 (default: none)")
    parser.add_argument("--host", default="127.0.0.1", help="address to serve on")
    parser.add_argument("--port", type=non_negative_int, default=8765,
                        help="port to serve on (0: a free one, printed)")
    parser.add_argument("--layout", action="store_true",
                        help="print the path of the shipped Foxglove layout and exit")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Serve until Ctrl-C (0); ``--layout``: print the layout's path (0)."""
    from ..view import layout_path

    if args.layout:
        print(layout_path())
        return 0
    if args.port > 65535:
        raise ConfigError(f"--port {args.port}: must be <= 65535")
    try:
        from ..view.node import run_view  # rclpy and foxglove only for this subcommand
    except ImportError as error:
        if "foxglove" not in str(error):
            raise
        raise ConfigError("kideepc view needs the foxglove-sdk package: pip install "
                          "'kideepc_ros[view]' (or pip install foxglove-sdk)") from error
    namespace = args.namespace.strip()
    if namespace and not namespace.startswith("/"):
        namespace = "/" + namespace
    return run_view(args.host, args.port, namespace.rstrip("/"))
