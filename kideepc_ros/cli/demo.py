"""``kideepc demo``: the ROS system end to end in a ROS domain of its own.

Starts ``recorder`` (when installed), ``controller`` and ``ugv_sim`` as child processes in a
leased, localhost-only domain, follows the controller's per-tick diagnostics from this process,
stops the children when the run has lasted ``--duration`` seconds of ROS time (controller
first, so the robot gets the zero command, then recorder, then sim), and writes ``DIR/demo.json``
with the figures of :mod:`kideepc_ros.core.metrics` computed from the received tick records.
Logs go to ``DIR/logs``, the bag to ``DIR/bag``.

``--robots K`` runs K controller + sim pairs in ``/robot1`` .. ``/robot<K>``, one recorder
writing every robot's topics into the one bag (:mod:`kideepc_ros.bag.robots`), and on the sim
clock ``sim_clock``: each sim publishes its own time in its namespace and ``sim_clock`` the
earliest as ``/clock``, so ROS time steps when every robot's step is done and a fleet's run
is as deterministic as one robot's.

``--composition fleet`` hosts every controller and sim in one process instead
(:mod:`kideepc_ros.nodes.fleet`: one rclpy context, one executor, the libraries loaded once),
the recorder and ``sim_clock`` still their own. The report gives the node processes' resident
memory (in total and a robot) and the scheduling they ran under, sampled when the run has
lasted its duration.
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from ..bag.robots import robot_topic
from ..core.config import ConfigError, ControllerSettings, SimSettings, choices
from ..core.params import load_controller_settings, read_params_file
from ..launch import processes, resources
from ..launch.domain import lease_domain
from ..launch.follow import TickFollower
from ..launch.signals import StopRequest
from .common import (
    HelpFormatter,
    empty_directory,
    non_negative_int,
    plain,
    positive_float,
    positive_int,
    write_json,
)
from .demo_commands import child_commands, child_name, fleet_names, namespaces
from .demo_report import (
    add_process_facts,
    judge,
    process_facts_text,
    robots_report,
    robots_table,
    single_report,
    single_table,
)

START_TIMEOUT = 120.0
"""Wall seconds allowed for the controller to build its solver and appear."""
STALL_TIMEOUT = 60.0
"""Wall seconds without a new tick that uses odometry before the demo gives up."""
COMPOSITIONS = ("processes", "fleet")
"""``--composition``: one process per node, or every robot's nodes in one fleet process."""
FLEET_STOP_TIMEOUT = 1.0
"""Wall seconds a fleet process is given to stop per robot (each controller waits for its
zero command to be acknowledged), on top of a process's usual 10 s."""


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``demo``."""
    parser = subparsers.add_parser(
        "demo", help="run ugv_sim + controller (+ recorder) in an isolated ROS domain and "
        "report", description=plain(__doc__), formatter_class=HelpFormatter)
    parser.add_argument("--method", choices=choices(ControllerSettings, "method"),
                        help="override 'method' (default: the config's, kideepc)")
    parser.add_argument("--duration", type=positive_float, metavar="S",
                        help="ROS seconds from the first tick with odometry, collection "
                        "included (default: data_length Ts + reference_period, i.e. the "
                        "collection then one loop of the reference)")
    parser.add_argument("--clock", choices=choices(ControllerSettings, "clock_mode"),
                        default="sim", help="sim: lock-stepped, deterministic, faster than "
                        "real time (default); wall: both nodes in real time, as on a robot")
    parser.add_argument("--load", type=non_negative_int, default=0, metavar="N",
                        help="run N CPU-bound processes for the length of the run, to see "
                        "the controller with other work on the machine")
    parser.add_argument("--config", type=Path, metavar="FILE",
                        help="ROS params file with 'controller:' and/or 'ugv_sim:' sections "
                        "(default: the packaged config/*.yaml)")
    parser.add_argument("--out", type=Path, metavar="DIR",
                        help="output directory (default: runs/demo-<timestamp>)")
    parser.add_argument("--plant", choices=choices(SimSettings, "plant"),
                        help="the simulated robot (ugv_sim's 'plant'; mujoco: its "
                        "'mujoco_robot', jackal unless --config sets it)")
    parser.add_argument("--no-record", action="store_true", help="do not start the recorder")
    parser.add_argument("--robots", type=positive_int, default=1, metavar="K",
                        help="run K sim + controller pairs in one domain, robot i in namespace "
                        "/robot<i>, and report each; one bag with every robot's topics, and "
                        "on the sim clock one /clock that steps when every robot's step is "
                        "done (sim_clock)")
    parser.add_argument("--composition", choices=COMPOSITIONS, default="processes",
                        help="processes: every node its own process (default); fleet: every "
                        "robot's controller and sim in one process, one executor "
                        "(kideepc_ros.nodes.fleet), the recorder and sim_clock their own")
    parser.add_argument("--fleets", type=positive_int, default=1, metavar="N",
                        help="with --composition fleet: N fleet processes, robot i in fleet "
                        "1 + (i - 1) mod N (e.g. one a core); at most --robots")
    parser.add_argument("--executor", choices=("events", "waitset"),
                        help="with --composition fleet: the fleet processes' executor: rclpy's "
                        "events executor (rclpy.experimental: callbacks in arrival order, no "
                        "wait set rebuilt a callback; the default) or its single-threaded "
                        "wait-set one")
    parser.add_argument("--view", action="store_true",
                        help="serve a live Foxglove view of the run beside it (kideepc view; "
                        "robot 1 of --robots)")
    parser.add_argument("--view-port", type=non_negative_int, default=8765, metavar="P",
                        help="port of --view (0: a free one, in its log)")
    parser.set_defaults(func=run)


def _settings(args: argparse.Namespace) -> ControllerSettings:
    overrides: dict[str, Any] = {"clock_mode": args.clock}
    if args.method:
        overrides["method"] = args.method
    path = None
    if args.config is not None:
        if not args.config.is_file():
            raise ConfigError(f"--config {args.config}: no such file")
        try:
            read_params_file(args.config, "controller")
            path = args.config
        except ConfigError as error:
            try:
                read_params_file(args.config, "ugv_sim")
            except ConfigError:
                raise ConfigError(f"{error} (nor an 'ugv_sim:' one)") from error
    return load_controller_settings(path, overrides)


def run(args: argparse.Namespace) -> int:
    """Run the demo; 0 when the run completed and every child exited with 0 (a ConfigError:
    2, mapped by :func:`kideepc_ros.cli.main`)."""
    settings = _settings(args)
    robots = getattr(args, "robots", 1)
    collection = settings.data_length * settings.sample_time
    duration = args.duration or collection + settings.reference_period
    if duration <= collection + settings.sample_time:
        raise ConfigError(f"--duration {duration:g} s must be longer than the collection "
                          f"({collection:g} s = data_length x sample_time): nothing would be "
                          "tracked")
    if getattr(args, "composition", "processes") == "fleet":
        fleet_names(robots, args.fleets)  # checked before anything is created
    elif getattr(args, "fleets", 1) > 1:
        raise ConfigError("--fleets needs --composition fleet")
    elif getattr(args, "executor", None) is not None:
        raise ConfigError("--executor needs --composition fleet")
    out = empty_directory(args.out or Path(time.strftime("runs/demo-%Y%m%d-%H%M%S")))
    (out / "logs").mkdir(parents=True, exist_ok=True)
    commands = child_commands(args, settings, out)
    if "view" in commands:
        from ..view import layout_path

        where = (f"ws://127.0.0.1:{args.view_port}" if args.view_port
                 else f"the port in {out / 'logs' / 'view.log'}")
        print(f"view: Foxglove WebSocket on {where}; layout {layout_path()}", flush=True)
    stop = StopRequest()
    previous = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    load = processes.start_load(args.load)
    try:
        with lease_domain() as lease:
            outcome = _run_children(commands, lease.domain_id, settings, duration, out, stop,
                                    namespaces(robots))
    finally:
        for process in load:
            processes.stop(process)
        for s, handler in previous.items():
            signal.signal(s, handler)
    if robots > 1:
        report = robots_report(settings, args, duration, out, lease.domain_id, outcome)
        text = robots_table
    else:
        report = single_report(settings, args.clock, duration, out, lease.domain_id, outcome)
        report["load_processes"] = args.load
        judge(report, settings, args)
        text = single_table
    add_process_facts(report, args, outcome)
    write_json(out / "demo.json", report)
    print(text(report) + process_facts_text(report))
    if outcome["interrupted"]:
        return 130
    return 0 if report["completed"] and not any(report["exit_codes"].values()) else 1


def _run_children(commands: dict[str, list[str]], domain_id: int, settings: ControllerSettings,
                  duration: float, out: Path, stop: StopRequest,
                  robots: list[str] | None = None) -> dict[str, Any]:
    """Start the children, follow the ticks until ``duration``, stop them; what happened.

    ``robots``: the robots' namespaces (default: one robot, no namespace)."""
    robots = robots or [""]
    fleets = [name for name in commands if name.startswith("fleet")]
    fleet = bool(fleets)
    controllers = [child_name(ns, "controller") for ns in robots]
    sims = [child_name(ns, "ugv_sim") for ns in robots]
    robot_nodes = fleets or [*controllers, *sims]
    env = processes.isolated_env(domain_id)
    children: dict[str, subprocess.Popen] = {}
    follower = TickFollower(domain_id, stop)
    outcome: dict[str, Any] = {"interrupted": False, "completed": False, "error": "",
                               "exit_codes": {}, "records": follower.records,
                               "by_node": follower.by_node}
    start = time.monotonic()
    try:
        def launch(name: str) -> None:
            log = out / "logs" / f"{name.replace('/', '-')}.log"
            print(f"starting {name} (log {log})", flush=True)
            children[name] = processes.start(commands[name], env, log)

        if "view" in commands:
            launch("view")
        if "recorder" in commands:
            launch("recorder")
        if fleet:  # it starts its sims once this process and the recorder see its controllers
            if "sim_clock" in commands:
                launch("sim_clock")
            for name in fleets:
                launch(name)
        for name in controllers if not fleet else []:
            launch(name)
        # The controllers' endpoints appear once their solvers are built; this process and
        # the recorder subscribe to them before the sims (and so the run) start. A fleet
        # builds its controllers one after the other.
        if not follower.wait(lambda: follower.matched(len(controllers)),
                             START_TIMEOUT * (len(controllers) if fleet else 1), children):
            outcome["error"] = follower.error or "the controller did not come up"
            return outcome
        if not fleet and "recorder" in commands and not follower.wait(
                lambda: follower.node.count_subscribers("/diagnostics") >= 2
                and all(follower.node.count_subscribers(robot_topic(ns, "cmd_vel")) >= 1
                        for ns in robots), 10.0, children):
            print("warning: the recorder has not subscribed to the controller's topics",
                  file=sys.stderr)
        if "sim_clock" in commands and not fleet:
            launch("sim_clock")
        for name in sims if not fleet else []:
            launch(name)
        outcome["completed"] = follower.follow(
            duration, settings.sample_time, children, STALL_TIMEOUT,
            nodes=[f"{ns}/controller" for ns in robots] if robots != [""] else None)
        outcome["error"] = follower.error
        outcome["resources"] = resources.summary(  # near the end, everything still running
            resources.sample({name: child.pid for name, child in children.items()}),
            robot_nodes, len(robots))
    except KeyboardInterrupt:
        stop.signal = stop.signal or "SIGINT"
    finally:
        if stop:
            outcome["interrupted"] = True
            outcome["error"] = f"interrupted ({stop.signal})"
        for name in (*controllers, *fleets, "recorder", *sims, "sim_clock", "view"):
            if name in children:
                outcome["exit_codes"][name] = processes.stop(
                    children[name], 10.0 + FLEET_STOP_TIMEOUT * len(robots) if name in fleets
                    else 10.0)
        follower.close()
        processes.clean_shared_memory()
        outcome["wall_time_s"] = time.monotonic() - start
    return outcome


