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
import dataclasses
import importlib.util
import math
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from ..bag.robots import SIM_CLOCK_TOPIC, recorder_topics, robot_topic
from ..core import metrics
from ..core.config import ConfigError, ControllerSettings, SimSettings, choices
from ..core.experiment import run_closed_loop
from ..core.metrics import VERDICT_ERROR_RATIO, summarize, verdict
from ..core.params import load_controller_settings, load_sim_settings, read_params_file
from ..core.trace import TickRecord, Trace
from ..launch import processes, resources
from ..launch.domain import lease_domain
from ..launch.follow import TickFollower
from ..launch.signals import StopRequest
from ..report.markdown import table
from .common import (
    HelpFormatter,
    empty_directory,
    non_negative_int,
    plain,
    positive_float,
    positive_int,
    write_json,
)

START_TIMEOUT = 120.0
"""Wall seconds allowed for the controller to build its solver and appear."""
STALL_TIMEOUT = 60.0
"""Wall seconds without a new tick that uses odometry before the demo gives up."""
FLEET_STEP_TIMEOUT = 30.0
"""Sim clock, several robots: each sim's ``step_timeout`` (wall s). Its wait for the command
of a step includes the other robots' steps (ROS time waits for the slowest) and, at the
start, their start-up; a step that timed out would make the run depend on the machine."""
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


def _config_for(args: argparse.Namespace, node: str) -> Path | None:
    """``--config`` if it has a section for ``node``, else None (the packaged file)."""
    if args.config is None:
        return None
    try:
        read_params_file(args.config, node)
    except ConfigError:
        return None
    return args.config


def _sim_config(args: argparse.Namespace) -> Path | None:
    """``--config`` if it has an 'ugv_sim:' section, else None (the packaged one)."""
    return _config_for(args, "ugv_sim")


def _params_file(args: argparse.Namespace, node: str) -> list[str]:
    path = _config_for(args, node)
    return ["--params-file", str(path.resolve())] if path else []


def namespaces(robots: int) -> list[str]:
    """The robots' namespaces: none for one robot, ``/robot1`` .. ``/robot<K>`` for K."""
    return [""] if robots == 1 else [f"/robot{i}" for i in range(1, robots + 1)]


def _child(namespace: str, node: str) -> str:
    """A child's name: the node's, prefixed with its robot for several robots."""
    return f"{namespace.strip('/')}/{node}" if namespace else node


def _yaml_list(items: list[str]) -> str:
    """A string list as a ``-p name:=[...]`` value."""
    return "[" + ", ".join(f"'{item}'" for item in items) + "]"


def _commands(args: argparse.Namespace, settings: ControllerSettings,
              out: Path) -> dict[str, list[str]]:
    robots = namespaces(getattr(args, "robots", 1))
    fleet_clock = robots != [""] and args.clock == "sim"
    record = bool(not args.no_record and importlib.util.find_spec("kideepc_ros.nodes.recorder"))
    commands: dict[str, list[str]] = {}
    if getattr(args, "view", False):  # first: it watches the run from its start
        commands["view"] = [sys.executable, "-m", "kideepc_ros.cli", "view", "--port",
                            str(args.view_port), *(["--namespace", robots[0]] if robots[0]
                                                   else [])]
    hosted: list[list[tuple[str, list[str]]]] = []  # each robot's nodes, in a fleet
    for namespace in robots:
        nodes = _robot_nodes(args, settings, namespace, record)
        if getattr(args, "composition", "processes") == "fleet":
            hosted.append(list(nodes.values()))
        else:
            commands.update({child: processes.node_command(*node)
                             for child, node in nodes.items()})
    fleets = fleet_names(len(robots), getattr(args, "fleets", 1)) if hosted else []
    for index, name in enumerate(fleets):  # each starts its sims once observed
        commands[name] = processes.fleet_command(
            [node for robot in hosted[index::len(fleets)] for node in robot], 1 + int(record))
    if record:
        recorder = ["-p", f"output:={(out / 'bag').resolve()}"]
        if robots != [""]:  # every robot's topics (the run's own are /odom, ...: one robot's)
            topics = [t for ns in robots for t in recorder_topics(ns, sim_clock=fleet_clock)]
            recorder += ["-p", f"topics:={_yaml_list(topics)}"]
        commands["recorder"] = processes.node_command("recorder", recorder)
    if fleet_clock:  # /clock: the controllers and the recorder wait for it
        clocks = [robot_topic(ns, SIM_CLOCK_TOPIC) for ns in robots]
        commands["sim_clock"] = processes.node_command(
            "sim_clock", ["-p", f"clocks:={_yaml_list(clocks)}",
                          "-p", f"subscribers:={len(robots) + int(record)}"])
    return commands


def fleet_names(robots: int, fleets: int) -> list[str]:
    """The fleet processes' child names: ``fleet`` for one, ``fleet1`` .. ``fleet<N>``.

    Raises:
        ConfigError: more fleet processes than robots.
    """
    if fleets > robots:
        raise ConfigError(f"--fleets {fleets}: more fleet processes than --robots {robots}")
    return ["fleet"] if fleets == 1 else [f"fleet{i}" for i in range(1, fleets + 1)]


def _robot_nodes(args: argparse.Namespace, settings: ControllerSettings, namespace: str,
                 record: bool) -> dict[str, tuple[str, list[str]]]:
    """A robot's controller and sim: child name -> (node, its ``--ros-args`` tokens)."""
    remap = ["-r", f"__ns:={namespace}"] if namespace else []
    controller = [*remap, *_params_file(args, "controller"), "-p", f"method:={settings.method}",
                  "-p", f"clock_mode:={args.clock}"]
    sim = [*remap, *_params_file(args, "ugv_sim"), "-p", f"clock_mode:={args.clock}"]
    if getattr(args, "plant", None):
        sim += ["-p", f"plant:={args.plant}"]
    if args.clock == "sim":
        controller += ["-p", "use_sim_time:=true"]
        if namespace:  # its own time in its namespace; sim_clock publishes /clock
            sim += ["-r", f"/clock:={robot_topic(namespace, SIM_CLOCK_TOPIC)}",
                    "-p", f"step_timeout:={FLEET_STEP_TIMEOUT}"]
    if record:  # the sim's first step waits until the recorder sees odom and its clock too
        sim += ["-p", "subscribers:=2"]
    return {_child(namespace, "controller"): ("controller", controller),
            _child(namespace, "ugv_sim"): ("ugv_sim", sim)}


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
    out = empty_directory(args.out or Path(time.strftime("runs/demo-%Y%m%d-%H%M%S")))
    (out / "logs").mkdir(parents=True, exist_ok=True)
    commands = _commands(args, settings, out)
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
        report = _robots_report(settings, args, duration, out, lease.domain_id, outcome)
        _add_process_facts(report, args, outcome)
        write_json(out / "demo.json", report)
        print(_robots_table(report) + _process_facts_text(report))
        if outcome["interrupted"]:
            return 130
        return 0 if report["completed"] and not any(report["exit_codes"].values()) else 1
    report = _report(settings, args.clock, duration, out, lease.domain_id, outcome)
    report["load_processes"] = args.load
    _judge(report, settings, args)
    _add_process_facts(report, args, outcome)
    write_json(out / "demo.json", report)
    print(_table(report) + _process_facts_text(report))
    if outcome["interrupted"]:
        return 130
    return 0 if report["completed"] and not any(report["exit_codes"].values()) else 1


def _add_process_facts(report: dict[str, Any], args: argparse.Namespace,
                       outcome: dict[str, Any]) -> None:
    """How the nodes ran: ``composition`` and ``resources`` (memory, scheduling)."""
    report["composition"] = getattr(args, "composition", "processes")
    report["fleet_processes"] = (getattr(args, "fleets", 1)
                                 if report["composition"] == "fleet" else 0)
    report["resources"] = outcome.get("resources")
    if report["resources"]:
        report["scheduling"] = report["resources"]["scheduling"]


def _process_facts_text(report: dict[str, Any]) -> str:
    """The report's line on the processes (after the table)."""
    facts = report.get("resources")
    count = report.get("fleet_processes", 0)
    where = ("one process per node" if report["composition"] == "processes" else
             "one fleet process" if count == 1 else f"{count} fleet processes")
    return f"\n{where}: {resources.text(facts)}" if facts else f"\n{where}"


def _run_children(commands: dict[str, list[str]], domain_id: int, settings: ControllerSettings,
                  duration: float, out: Path, stop: StopRequest,
                  robots: list[str] | None = None) -> dict[str, Any]:
    """Start the children, follow the ticks until ``duration``, stop them; what happened.

    ``robots``: the robots' namespaces (default: one robot, no namespace)."""
    robots = robots or [""]
    fleets = [name for name in commands if name.startswith("fleet")]
    fleet = bool(fleets)
    controllers = [_child(ns, "controller") for ns in robots]
    sims = [_child(ns, "ugv_sim") for ns in robots]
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


def _robots_report(settings: ControllerSettings, args: argparse.Namespace, duration: float,
                   out: Path, domain_id: int, outcome: dict[str, Any]) -> dict[str, Any]:
    """``demo.json`` of several robots: each robot's figures (as one robot's demo) and the
    totals; the verdict of each against the one offline run of the configuration."""
    robots: dict[str, Any] = {}
    for namespace in namespaces(args.robots):
        node = f"{namespace}/controller"
        codes = {name: code for name, code in outcome["exit_codes"].items()
                 if name.startswith(namespace.strip("/") + "/")}
        report = _report(settings, args.clock, duration, out, domain_id,
                         {**outcome, "records": outcome["by_node"].get(node, []),
                          "exit_codes": codes})
        _judge(report, settings, args)
        robots[namespace] = report
    rows = list(robots.values())
    work_p99 = [r["work_ms"]["p99"] for r in rows]
    errors = [r["mean_error_m"] for r in rows]
    return {
        "method": settings.method, "solver": settings.solver, "clock": args.clock,
        "duration_s": duration, "robots": robots, "robot_count": len(robots),
        "completed": outcome["completed"], "error": outcome["error"], "domain_id": domain_id,
        "wall_time_s": outcome.get("wall_time_s", math.nan),
        "exit_codes": outcome["exit_codes"], "load_processes": args.load,
        "bag": str(out / "bag") if (out / "bag").exists() else None,
        "totals": {
            "mean_error_m": sum(errors) / len(errors) if errors else math.nan,
            "max_mean_error_m": max(errors, default=math.nan),
            "failures": sum(r["failures"] for r in rows),
            "deadline_misses": sum(r["deadline_misses"] for r in rows),
            "stamp_mismatches": sum(r["stamp_mismatches"] for r in rows),
            "stale_odom": sum(r["stale_odom"] for r in rows),
            "work_ms_p99_max": max(work_p99, default=math.nan),
            "ticks": sum(r["ticks"] for r in rows),
            "ticks_expected": sum(r["ticks_expected"] for r in rows),
            "verdicts": [r["verdict"] for r in rows]},
        "logs": str(out / "logs"),
    }


def _robots_table(report: dict[str, Any]) -> str:
    head = (f"kideepc demo: {report['robot_count']} robots, {report['method']} "
            f"({report['solver']}), {report['clock']} clock, {report['duration_s']:g} s of ROS "
            f"time in {report['wall_time_s']:.1f} s wall (domain {report['domain_id']})")
    rows = []
    for namespace, r in report["robots"].items():
        w = r["work_ms"]
        rows.append([namespace, f"{r['mean_error_m']:.4f}", str(r["failures"]),
                     str(r["deadline_misses"]), str(r["stamp_mismatches"]),
                     f"{w['median']:.2f} / {w['p99']:.2f} / {w['max']:.2f}",
                     f"{r['ticks']}/{r['ticks_expected']}", r["verdict"]])
    t = report["totals"]
    rows.append(["total", f"{t['mean_error_m']:.4f} (mean; worst {t['max_mean_error_m']:.4f})",
                 str(t["failures"]), str(t["deadline_misses"]), str(t["stamp_mismatches"]),
                 f"p99 worst {t['work_ms_p99_max']:.2f}", f"{t['ticks']}/{t['ticks_expected']}",
                 ""])
    lines = [head, *table(["robot", "mean error [m]", "failures", "deadline misses",
                           "stamp mismatches", "tick work median / p99 / max [ms]", "ticks",
                           "verdict"], rows, "lrrrrlll")]
    codes = ", ".join(f"{k} {v}" for k, v in report["exit_codes"].items())
    lines.append(f"exit codes: {codes}")
    if report["error"]:
        lines.append(f"NOT COMPLETED: {report['error']}")
    lines.append(f"report {Path(report['logs']).parent / 'demo.json'}"
                 + (f"; bag {report['bag']}" if report.get("bag") else ""))
    return "\n".join(lines)


def _report(settings: ControllerSettings, clock: str, duration: float, out: Path,
            domain_id: int, outcome: dict[str, Any]) -> dict[str, Any]:
    """The figures of ``demo.json``, all from core.metrics over the received tick records."""
    records: list[TickRecord] = outcome["records"]
    active = [r for r in records if r.phase != "stopped"]
    end = active[0].stamp + duration - 0.5 * settings.sample_time if active else math.inf
    trace = Trace([r for r in records if r.stamp < end], method=settings.method)
    summary = metrics.summarize(trace)
    run = trace.records
    last = run[-1] if run else TickRecord()
    expected = metrics.expected_ticks([r.stamp for r in run], settings.sample_time)
    bag = out / "bag"
    return {
        "method": settings.method, "solver": settings.solver, "clock": clock,
        "duration_s": duration, "completed": outcome["completed"], "error": outcome["error"],
        "domain_id": domain_id, "wall_time_s": outcome.get("wall_time_s", math.nan),
        "ticks": len(run), "ticks_expected": expected, "tracking_ticks": summary["steps"],
        "mean_error_m": summary["mean_error_m"], "metrics": summary,
        "failures": last.failures, "solve_ms": summary["solve_ms"],
        "work_ms": summary["work_ms"], "jitter_ms": summary["jitter_ms"],
        "work_ms_all_ticks": metrics.timing_ms(trace.work_time),
        "deadline_misses": last.deadline_misses, "stamp_mismatches": last.stamp_mismatches,
        "stale_odom": last.stale_odom, "pe_rank": [last.pe_rank, last.pe_required],
        "exit_codes": outcome["exit_codes"],
        "bag": str(bag) if bag.exists() else None, "logs": str(out / "logs"),
    }


def _judge(report: dict[str, Any], settings: ControllerSettings,
           args: argparse.Namespace) -> None:
    """The run's verdict: against the offline (lock-stepped) run of the same configuration
    and tracking steps, computed now that the ROS run is over (it equals the sim-clock ROS
    run, tested), and on the run's health counters."""
    baseline = None
    steps = report["tracking_ticks"]
    if steps:
        plant = load_sim_settings(_sim_config(args), {"plant": args.plant}
                                  if getattr(args, "plant", None) else None)
        offline = run_closed_loop(settings, plant, steps)
        # On the odometry, as the ROS run's error is: with odometry noise the true-position
        # error offline is the smaller figure, and the ratio would blame the noise.
        baseline = summarize(dataclasses.replace(offline, truth=None))["mean_error_m"]
    report["baseline_mean_error_m"] = baseline
    report["verdict"], report["verdict_reasons"] = verdict(report["metrics"], baseline)


def _table(report: dict[str, Any]) -> str:
    def ms(timing: dict[str, float]) -> str:
        return f"median {timing['median']:.2f} ms, p99 {timing['p99']:.2f} ms, " \
               f"max {timing['max']:.2f} ms"

    m = report["metrics"]
    codes = ", ".join(f"{k} {v}" for k, v in report["exit_codes"].items())
    lines = [
        f"kideepc demo: {report['method']} ({report['solver']}), {report['clock']} clock, "
        f"{report['duration_s']:g} s of ROS time in {report['wall_time_s']:.1f} s wall "
        f"(domain {report['domain_id']})",
        f"  mean error        {m['mean_error_m']:.4f} m (rms {m['rms_error_m']:.4f}, max "
        f"{m['max_error_m']:.4f}) over {report['tracking_ticks']} tracking ticks",
        f"  solver failures   {report['failures']}",
        f"  solve time        {ms(report['solve_ms'])}",
        f"  tick work         {ms(report['work_ms'])} (tracking ticks)",
        f"  deadline misses   {report['deadline_misses']}",
        f"  stamp mismatches  {report['stamp_mismatches']}",
        f"  off the tick grid {report['metrics']['off_grid']} (kept out of the data window)",
        f"  ticks             {report['ticks']} received of {report['ticks_expected']}, "
        f"{report['stale_odom']} stopped on stale odometry",
        f"  exit codes        {codes}",
    ]
    if report["error"]:
        lines.append(f"  NOT COMPLETED     {report['error']}")
    baseline = report.get("baseline_mean_error_m")
    reasons = "; ".join(report.get("verdict_reasons", [])) or (
        f"within {VERDICT_ERROR_RATIO:g}x the lock-stepped {baseline:.4f} m, few gaps"
        if baseline is not None else "")
    lines.append(f"  verdict           {report.get('verdict', '?')}: {reasons}")
    lines.append(f"  report            {Path(report['logs']).parent / 'demo.json'}"
                 + (f"; bag {report['bag']}" if report["bag"] else ""))
    return "\n".join(lines)

