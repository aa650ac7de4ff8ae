"""Fleet host: several ``controller`` and ``ugv_sim`` nodes in one process (ROS composition).

One rclpy context, one executor, the libraries (rclpy, CasADi, numpy, the plants) loaded once:
a robot costs its nodes' own objects, not two interpreters (``kideepc demo --composition
fleet``). The nodes are the same classes as when each runs alone, each given its own
``--ros-args`` (namespace, remappings, parameters) as rclpy ``cli_args``; the host is
:class:`~kideepc_ros.nodes.common.NodeHost`, as for one node: one SIGINT/SIGTERM handler,
every node shut down through its lifecycle in the order created (the controllers first, so
every robot gets its zero command while its sim still runs).

Command line (each node's section runs to the next ``--node``)::

    python -m kideepc_ros.nodes.fleet [--diagnostics-subscribers N] [--threads N] \\
        --node controller --ros-args -r __ns:=/robot1 -p method:=kideepc \\
        --node ugv_sim --ros-args -r __ns:=/robot1 ...

The controllers are created first (each builds its solver), then, once every controller's
``/diagnostics`` has ``--diagnostics-subscribers`` matched subscribers (a demo's follower and
recorder; :data:`SUBSCRIBER_WAIT` wall seconds at most), the sims: the run starts when the
observers see it, as ``kideepc demo`` orders the processes. What is per process rather than
per node, and how the host keeps it right for K nodes: the signal handlers (one, the host's);
``gc.freeze`` (once per node, after it is created: cheap, only the new objects are walked);
SCHED_FIFO (:mod:`.realtime`: every thread of the process, never lowered by a later node);
the loggers (named by each node's namespace, ``robot1.controller``, one log).

Exit status 2 (one line) on an unknown node, tokens outside a ``--ros-args`` section, or a
node's bad configuration, as for the node alone.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Callable

from rclpy.executors import Executor, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node

from ..core.config import ConfigError
from . import realtime
from .common import NodeHost, check_params_files, host_nodes
from .controller import ControllerNode
from .ugv_sim import UgvSimNode

EXECUTORS = ("waitset", "events")
"""``--executor``: rclpy's wait-set executors or its (experimental) events executor."""
NODES: dict[str, type[Node]] = {"controller": ControllerNode, "ugv_sim": UgvSimNode}
"""The nodes a fleet process hosts, by name."""
SUBSCRIBER_WAIT = 10.0
"""Wall seconds the sims wait for the controllers' ``/diagnostics`` subscribers."""


@dataclasses.dataclass(frozen=True)
class NodeSpec:
    """One hosted node: its name (a key of :data:`NODES`) and its ``--ros-args`` tokens."""

    name: str
    ros_args: tuple[str, ...]


@dataclasses.dataclass(frozen=True)
class FleetArgs:
    """A fleet command line: the host's options and the nodes in the order given."""

    diagnostics_subscribers: int
    threads: int
    nodes: tuple[NodeSpec, ...]
    executor: str = "waitset"


def command_args(nodes: list[tuple[str, list[str]]], diagnostics_subscribers: int = 0,
                 threads: int = 1, executor: str = "waitset") -> list[str]:
    """The arguments of a fleet process hosting ``nodes`` ((name, ros_args) pairs, the
    ``-r``/``-p``/``--params-file`` tokens a node's own process would get)."""
    out = ["--diagnostics-subscribers", str(diagnostics_subscribers), "--threads", str(threads),
           "--executor", executor]
    for name, ros_args in nodes:
        out += ["--node", name, "--ros-args", *ros_args]
    return out


def _non_negative(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0; got {value}")
    return value


def parse(argv: list[str]) -> FleetArgs:
    """Split a fleet command line (without the program name) into the host's options and
    the node sections.

    Raises:
        ConfigError: an unknown node, no node at all, a bad option, or tokens of a node
            section outside its ``--ros-args``.
    """
    first = argv.index("--node") if "--node" in argv else len(argv)
    parser = argparse.ArgumentParser(prog="fleet", add_help=False, exit_on_error=False)
    parser.add_argument("--diagnostics-subscribers", type=_non_negative, default=0)
    parser.add_argument("--threads", type=_non_negative, default=1)
    parser.add_argument("--executor", choices=EXECUTORS, default="waitset")
    try:
        options, unknown = parser.parse_known_args(argv[:first])
    except argparse.ArgumentError as error:
        raise ConfigError(f"fleet: {error}") from None
    if unknown:
        raise ConfigError(f"fleet: unrecognised arguments {' '.join(unknown)} (options: "
                          "--diagnostics-subscribers N, --threads N, then --node NAME "
                          "--ros-args ... per node)")
    if options.threads < 1:
        raise ConfigError("fleet: --threads must be >= 1")
    nodes: list[NodeSpec] = []
    section: list[str] = []
    for token in [*argv[first:], "--node"]:
        if token != "--node":
            section.append(token)
            continue
        if section:
            nodes.append(_node_spec(section))
        section = []
    if not nodes:
        raise ConfigError("fleet: no node given (--node controller|ugv_sim --ros-args ...)")
    if options.executor == "events" and options.threads != 1:
        raise ConfigError("fleet: --executor events runs one thread (--threads 1)")
    return FleetArgs(options.diagnostics_subscribers, options.threads, tuple(nodes),
                     options.executor)


def _node_spec(section: list[str]) -> NodeSpec:
    name, rest = section[0], section[1:]
    if name not in NODES:
        raise ConfigError(f"fleet: unknown node '{name}' (hosted: {', '.join(NODES)})")
    if rest and rest[0] != "--ros-args":
        raise ConfigError(f"fleet: node '{name}': expected --ros-args, got '{rest[0]}'")
    ros_args = tuple(rest[1:])
    if "--ros-args" in ros_args or "--" in ros_args:
        raise ConfigError(f"fleet: node '{name}': one --ros-args section per node")
    return NodeSpec(name, ros_args)


def _cli_args(spec: NodeSpec) -> list[str]:
    return ["--ros-args", *spec.ros_args] if spec.ros_args else []


def _diagnostics_ready(controllers: list[ControllerNode], count: int) -> bool:
    return all(node.diagnostics_pub.get_subscription_count() >= count
               for node in controllers if getattr(node, "diagnostics_pub", None) is not None)


def populate(fleet: FleetArgs) -> Callable[[NodeHost], None]:
    """What :func:`~kideepc_ros.nodes.common.host_nodes` calls: create the nodes in the host,
    controllers (and any other non-sim node) first, the sims once observed."""
    def create(host: NodeHost) -> None:
        first = [spec for spec in fleet.nodes if spec.name != "ugv_sim"]
        sims = [spec for spec in fleet.nodes if spec.name == "ugv_sim"]
        for spec in first:
            host.add(NODES[spec.name](cli_args=_cli_args(spec)))
        controllers = [node for node in host.nodes if isinstance(node, ControllerNode)]
        wanted = fleet.diagnostics_subscribers
        if wanted and controllers and not host.spin_until(
                lambda: _diagnostics_ready(controllers, wanted), SUBSCRIBER_WAIT):
            if host.stop:
                return
            controllers[0].get_logger().warn(
                f"fleet: /diagnostics has fewer than {wanted} subscribers after "
                f"{SUBSCRIBER_WAIT:g} s: starting the sims anyway")
        for spec in sims:
            if host.stop:
                return
            host.add(NODES[spec.name](cli_args=_cli_args(spec)))

    return create


def _executor(threads: int, kind: str = "waitset") -> Callable[[], Executor]:
    """``events``: rclpy's events executor (one thread, callbacks in arrival order, no
    wait set rebuilt per callback); one thread: rclpy's single-threaded executor; more: a
    multi-threaded one (each node's callbacks stay mutually exclusive: its default callback
    group)."""
    if kind == "events":
        return EventsExecutor
    if threads == 1:
        return SingleThreadedExecutor
    return lambda: MultiThreadedExecutor(num_threads=threads)


def run(argv: list[str]) -> int:
    """Host the fleet of ``argv`` (the full command line, program name first); the exit
    code."""
    try:
        fleet = parse(argv[1:])
        for spec in fleet.nodes:
            check_params_files(list(_cli_args(spec)), spec.name)
    except ConfigError as error:
        print(f"[ERROR] invalid configuration: {error}", file=sys.stderr, flush=True)
        return 2
    realtime.lockstep_priority(False)  # a lock-stepped fleet is busy: the normal policy
    return host_nodes([argv[0]], populate(fleet), _executor(fleet.threads, fleet.executor))


def main(args: list[str] | None = None) -> None:
    """Entry point of ``fleet``."""
    sys.exit(run(list(args if args is not None else sys.argv)))


if __name__ == "__main__":
    main()
