"""``kideepc demo``'s child processes: which nodes each robot runs, with which parameters,
remappings and params files, in processes of their own or in fleet processes."""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import sys
from pathlib import Path

from ..bag.robots import SIM_CLOCK_TOPIC, recorder_topics, robot_topic
from ..core.config import ConfigError, ControllerSettings, SimSettings
from ..core.dimensions import kinematics_rule, lockstep_kinematics
from ..core.params import load_sim_settings, read_params_file
from ..launch import processes

FLEET_STEP_TIMEOUT = 30.0
"""Sim clock, several robots: each sim's ``step_timeout`` (wall s). Its wait for the command
of a step includes the other robots' steps (ROS time waits for the slowest) and, at the
start, their start-up; a step that timed out would make the run depend on the machine."""


def _params_file(args: argparse.Namespace, node: str) -> list[str]:
    path = config_for(args, node)
    return ["--params-file", str(path.resolve())] if path else []


def namespaces(robots: int) -> list[str]:
    """The robots' namespaces: none for one robot, ``/robot1`` .. ``/robot<K>`` for K."""
    return [""] if robots == 1 else [f"/robot{i}" for i in range(1, robots + 1)]


def child_name(namespace: str, node: str) -> str:
    """A child's name: the node's, prefixed with its robot for several robots."""
    return f"{namespace.strip('/')}/{node}" if namespace else node


def _yaml_list(items: list[str]) -> str:
    """A string list as a ``-p name:=[...]`` value."""
    return "[" + ", ".join(f"'{item}'" for item in items) + "]"


def child_commands(args: argparse.Namespace, settings: ControllerSettings,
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
            [node for robot in hosted[index::len(fleets)] for node in robot], 1 + int(record),
            executor=fleet_executor(args))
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


def fleet_executor(args: argparse.Namespace) -> str | None:
    """The executor of the fleet processes (``--executor``, default ``events``); None
    without ``--composition fleet``."""
    if getattr(args, "composition", "processes") != "fleet":
        return None
    return getattr(args, "executor", None) or "events"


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
    if fleet_executor(args) == "events":
        # The events executor gives callbacks no message info (no publication time): the
        # commands carry it in their stamp instead.
        controller += ["-p", "stamped_commands:=true"]
        sim += ["-p", "stamped_commands:=true"]
    if getattr(args, "plant", None):
        sim += ["-p", f"plant:={args.plant}"]
    if args.clock == "sim":
        controller += ["-p", "use_sim_time:=true"]
        # auto means euler on the sim clock, made for the Euler-stepped analytic plants; the
        # MuJoCo robot moves continuously (and the offline run the verdict compares with
        # propagates it so).
        kinematics = lockstep_kinematics(settings, demo_sim_settings(args))
        if kinematics != kinematics_rule(dataclasses.replace(settings, clock_mode="sim")):
            controller += ["-p", f"kinematics:={kinematics}"]
        if namespace:  # its own time in its namespace; sim_clock publishes /clock
            sim += ["-r", f"/clock:={robot_topic(namespace, SIM_CLOCK_TOPIC)}",
                    "-p", f"step_timeout:={FLEET_STEP_TIMEOUT}"]
    if record:  # the sim's first step waits until the recorder sees odom and its clock too
        sim += ["-p", "subscribers:=2"]
    return {child_name(namespace, "controller"): ("controller", controller),
            child_name(namespace, "ugv_sim"): ("ugv_sim", sim)}


def config_for(args: argparse.Namespace, node: str) -> Path | None:
    """``--config`` if it has a section for ``node``, else None (the packaged file)."""
    if args.config is None:
        return None
    try:
        read_params_file(args.config, node)
    except ConfigError:
        return None
    return args.config


def sim_config(args: argparse.Namespace) -> Path | None:
    """``--config`` if it has an 'ugv_sim:' section, else None (the packaged one)."""
    return config_for(args, "ugv_sim")


def demo_sim_settings(args: argparse.Namespace) -> SimSettings:
    """The simulated robot's settings: ``--config``'s 'ugv_sim:' section (or the packaged
    file), with ``--plant``."""
    plant = getattr(args, "plant", None)
    return load_sim_settings(sim_config(args), {"plant": plant} if plant else None)

