"""What every node here shares: start-up, signal handling, parameters from the settings specs.

rclpy's own signal handlers race with SIGTERM on this platform (about one exit in five with
status 1), so nodes are initialised with ``SignalHandlerOptions.NO`` and :func:`run_node`
handles SIGINT/SIGTERM itself: the handler only records the request, and the spin loop, whose
waits are bounded, ends at the next return. (Raising ``KeyboardInterrupt`` from the handler
instead can land inside rclpy's C++ message conversion, where pybind11 turns it into a
``RuntimeError`` and the node dies with a traceback and status 1; it also interrupted
callbacks half-way.)
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import math
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import rclpy
import yaml
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy._rclpy_pybind11 import RCLError  # what rclpy.init raises on bad --ros-args
from rclpy.executors import Executor
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from ..core.config import ConfigError, constraints_text, field_specs, ros_type
from ..core.params import config_dir, read_params_file
from ..core.validation import from_mapping

FINAL_REPLY_WAIT = 0.5
"""Wall seconds a finalized lifecycle node keeps spinning to answer the request that ended it."""
SIGNAL_POLL_PERIOD = 0.1
"""Longest wall time (s) the executor waits before a SIGINT/SIGTERM is acted on."""

_ROS_TYPES = {"string": ParameterType.PARAMETER_STRING,
              "integer": ParameterType.PARAMETER_INTEGER,
              "double": ParameterType.PARAMETER_DOUBLE, "bool": ParameterType.PARAMETER_BOOL,
              "double[]": ParameterType.PARAMETER_DOUBLE_ARRAY,
              "string[]": ParameterType.PARAMETER_STRING_ARRAY}
_UNSET = {"string[]": Parameter.Type.STRING_ARRAY, "double[]": Parameter.Type.DOUBLE_ARRAY}
"""Declared type of an array whose default is empty (rclpy cannot infer it from ``[]``)."""

INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1


def parameter_descriptor(spec: dataclasses.Field) -> ParameterDescriptor:
    """The read-only, typed ROS descriptor of a settings field.

    A numeric range goes into ``integer_range`` / ``floating_point_range`` (a missing end is
    the type's limit). ROS ranges are closed, so for an open lower bound ("> 0") the range
    holds the closed hull and ``additional_constraints`` the exact rule, which
    :func:`~kideepc_ros.core.validation.validate` enforces. Ranges of arrays only go into the text
    (ROS applies ranges to scalars only).
    """
    meta = spec.metadata
    kind = ros_type(spec)
    descriptor = ParameterDescriptor(
        name=spec.name, type=_ROS_TYPES[kind], read_only=not meta.get("writable", False),
        description=f"{meta['description']} [{meta['unit']}]",
        additional_constraints=constraints_text(spec))
    if meta["low"] is not None or meta["high"] is not None:
        if kind == "integer":
            descriptor.integer_range = [IntegerRange(
                from_value=INT64_MIN if meta["low"] is None else int(meta["low"]),
                to_value=INT64_MAX if meta["high"] is None else int(meta["high"]), step=0)]
        elif kind == "double":
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=-math.inf if meta["low"] is None else float(meta["low"]),
                to_value=math.inf if meta["high"] is None else float(meta["high"]), step=0.0)]
    return descriptor


def declare_settings(node: Node, settings_type: type, yaml_name: str) -> Any:
    """Declare every field of ``settings_type`` as a typed, read-only ROS parameter and return
    the validated settings.

    Defaults come from the packaged ``config/<yaml_name>`` so a bare ``ros2 run`` runs the
    paper's configuration; ``--ros-args --params-file`` and ``-p`` override them. The values
    are checked by :func:`~kideepc_ros.core.validation.from_mapping` (whose error names the
    parameter and its allowed range) before the descriptors with their ranges are attached,
    so a value out of range gets that message, not rclpy's.

    Raises:
        ConfigError: a value is of the wrong type or outside its allowed range.
    """
    defaults = read_params_file(Path(config_dir()) / yaml_name, node.get_name())
    values: dict[str, Any] = {}
    ranged: dict[str, ParameterDescriptor] = {}
    for spec in field_specs(settings_type):
        kind = ros_type(spec)
        default = defaults.get(spec.name, getattr(settings_type(), spec.name))
        if kind == "double":
            default = float(default)
        elif kind == "double[]":
            default = [float(v) for v in default]
        if isinstance(default, list) and not default:
            default = _UNSET[kind]
        descriptor = parameter_descriptor(spec)
        if descriptor.integer_range or descriptor.floating_point_range:
            # Typed, no range yet, still writable: the values are validated first (below).
            ranged[spec.name] = descriptor
            descriptor = ParameterDescriptor(name=spec.name, type=descriptor.type)
        try:
            value = node.declare_parameter(spec.name, default, descriptor).value
        except Exception as error:  # rclpy raises several types for a mistyped override
            raise ConfigError(f"parameter '{spec.name}': {error}") from error
        values[spec.name] = list(value or []) if kind.endswith("[]") else value
    settings = from_mapping(settings_type, values, source=f"node {node.get_name()}")
    _refuse_unknown_overrides(node, values)
    for name, descriptor in ranged.items():
        try:
            node.set_descriptor(name, descriptor)
        except Exception as error:  # not for a value validate() accepted
            raise ConfigError(f"parameter '{name}': {error}") from error
    return settings


ROS_PARAMETERS = {"use_sim_time", "start_type_description_service"}
"""Parameters rclpy declares on every node itself."""


def _refuse_unknown_overrides(node: Node, declared: dict[str, Any]) -> None:
    """A ``-p name:=value`` or params-file entry that names no parameter is an error, not a
    silently ignored typo (``-p horizn:=10``), as the CLI refuses it."""
    # rclpy keeps the overrides of this node (command line and params files) only in this
    # attribute; there is no public accessor.
    overrides = getattr(node, "_parameter_overrides", {}) or {}
    unknown = sorted(name for name in overrides if name not in declared
                     and name not in ROS_PARAMETERS and not name.startswith("qos_overrides."))
    if unknown:
        raise ConfigError(f"unknown parameter(s) {', '.join(unknown)} for node "
                          f"'{node.get_name()}'; known: {', '.join(sorted(declared))}")


def accept_writable(node: Node, settings: Any, apply: Callable[[Any], None]) -> None:
    """Let the ``writable`` parameters of ``settings`` be set while ``node`` runs: a new value
    is validated like a start-up one (refused with the parameter's allowed range otherwise),
    then ``apply(new_settings)`` is called with the settings it makes."""
    writable = {spec.name for spec in field_specs(type(settings))
                if spec.metadata.get("writable")}

    def on_set(parameters: list[Parameter]) -> SetParametersResult:
        changes = {p.name: p.value for p in parameters if p.name in writable}
        if not changes:
            return SetParametersResult(successful=True)
        values = {**dataclasses.asdict(node.settings), **changes}
        try:
            new = from_mapping(type(settings), values, source=f"node {node.get_name()}")
        except ConfigError as error:
            return SetParametersResult(successful=False, reason=str(error))
        apply(new)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)


def keep_use_sim_time(node: Node) -> None:
    """Make ``use_sim_time`` read-only from now on: switching the clock of a running
    controller would silently stop its ticks (set it at start-up, with ``clock_mode``)."""
    def refuse(parameters: list[Parameter]) -> SetParametersResult:
        if any(p.name == "use_sim_time" for p in parameters):
            return SetParametersResult(successful=False, reason=(
                "use_sim_time is read-only while the node runs: restart it with "
                "-p use_sim_time:=... (and the matching clock_mode)"))
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(refuse)


def _ros_arguments(args: list[str]) -> list[str]:
    """The tokens inside ``--ros-args ... [--]`` sections."""
    out: list[str] = []
    inside = False
    for token in args:
        if token == "--ros-args":
            inside = True
        elif token == "--":
            inside = False
        elif inside:
            out.append(token)
    return out


def check_params_files(args: list[str], node_name: str) -> None:
    """Every ``--params-file`` exists, parses, and has a section for ``node_name`` (or a
    wildcard; not checked when ``node_name`` is empty); else a ConfigError naming the file
    (rcl would end in a traceback, or ignore a file whose node name is misspelt)."""
    tokens = _ros_arguments(args)
    files = [tokens[i + 1] for i, token in enumerate(tokens[:-1]) if token == "--params-file"]
    for name in files:
        path = Path(name)
        if not path.is_file():
            raise ConfigError(f"--params-file {path}: no such file")
        try:
            document = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError) as error:
            where = getattr(error, "problem_mark", None)
            line = f" (line {where.line + 1})" if where is not None else ""
            raise ConfigError(f"--params-file {path}: not a YAML parameter file{line}: "
                              f"{getattr(error, 'problem', None) or error}") from None
        sections = list(document) if isinstance(document, dict) else []
        if node_name and not any(key.strip("/").split("/")[-1] in (node_name, "**", "*")
                   for key in map(str, sections)):
            raise ConfigError(f"--params-file {path} has no section for node '{node_name}' "
                              f"(sections: {', '.join(map(str, sections)) or 'none'})")


def lifecycle_state(node: LifecycleNode) -> str:
    """The label of a lifecycle node's current state (``unconfigured``, ``inactive``,
    ``active``, ``finalized``, ...)."""
    # rclpy keeps it only in the state machine; there is no public accessor.
    return node._state_machine.current_state[1]


def info_callback(node: Node, callback: Callable[[Any, dict], None]) -> Callable:
    """``callback(msg, info)`` as a subscription callback for ``node``'s executor: as it is
    under a wait-set executor (or before the node is spun: :meth:`NodeHost.add` adapts it
    then), message-only with an empty ``info`` under the events executor, which passes none
    (a node configured again while spun there)."""
    if node.executor is None or isinstance(node.executor, Executor):
        return callback
    return lambda msg: callback(msg, {})


def _without_message_info(node: Node) -> None:
    """Give ``node``'s subscription callbacks that take ``(msg, info)`` an empty ``info``
    (its users fall back to what they do without it, e.g. the receipt time)."""
    for subscription in node.subscriptions:
        if subscription._callback_type == subscription.CallbackType.WithMessageInfo:
            callback = subscription.callback
            subscription.callback = lambda msg, callback=callback: callback(msg, {})


class AfterReady:
    """Runs ``callback`` after the messages already waiting for ``node`` (a timer's follow-up).

    rclpy's wait-set executors serve a ready timer before the node's ready subscriptions,
    and a guard condition after them, so the callback goes through a guard condition there.
    The events executor (``rclpy.experimental``) serves callbacks in arrival order and has
    no guard conditions: there it runs at once. The guard is made at the first
    :meth:`trigger`, when the node's executor is known.
    """

    def __init__(self, node: Node, callback: Callable[[], None]) -> None:
        self._node = node
        self._callback = callback
        self._guard = None

    def trigger(self) -> None:
        """Run the callback after the ready messages (from a callback of ``node``)."""
        if not isinstance(self._node.executor, Executor):
            self._callback()
            return
        if self._guard is None:
            self._guard = self._node.create_guard_condition(self._callback)
        self._guard.trigger()

    def destroy(self) -> None:
        """No more calls (its guard condition, if any, is destroyed)."""
        if self._guard is not None:
            self._node.destroy_guard_condition(self._guard)
            self._guard = None


def autostart(node: LifecycleNode) -> None:
    """Configure and activate ``node`` now (its ``autostart`` parameter), as a lifecycle
    manager would.

    Raises:
        ConfigError: configure failed on a configuration error (the node's
            ``configure_error``), so :func:`run_node` exits 2 with its message.
        RuntimeError: a transition failed otherwise.
    """
    if node.trigger_configure() != TransitionCallbackReturn.SUCCESS:
        error = getattr(node, "configure_error", None)
        if isinstance(error, ConfigError):
            raise error
        raise RuntimeError(f"{node.get_name()}: configure failed: {error}") from error
    if node.trigger_activate() != TransitionCallbackReturn.SUCCESS:
        raise RuntimeError(f"{node.get_name()}: activate failed")


def _shut_down(node: Node) -> None:
    """A lifecycle node goes through its shutdown transition (unless already finalized); a
    plain node's ``on_shutdown()`` runs if it has one."""
    if isinstance(node, LifecycleNode):
        if lifecycle_state(node) != "finalized":
            node.trigger_shutdown()
    elif hasattr(node, "on_shutdown"):
        node.on_shutdown()


def freeze_heap() -> None:
    """Move every object alive now out of the garbage collector's reach (``gc.freeze``).

    A full collection walks every tracked object, many times a tick's work for a built
    controller (docs/development.md, Design figures), at moments the collector picks. Start-up
    objects (the problem, the solver, rclpy's) live until exit, so they need not be scanned; the
    collector still runs for what the ticks allocate.
    """
    gc.collect()
    gc.freeze()


class NodeHost:
    """The nodes of one process: one rclpy context (the global one), one executor, one
    SIGINT/SIGTERM handler (see the module docstring).

    :func:`run_node` hosts one node in it, :mod:`.fleet` several (ROS composition's idea:
    one executor, the libraries loaded once). Nodes are shut down in the order they were
    added.
    """

    def __init__(self, executor: Executor | None = None) -> None:
        self.executor = executor or rclpy.get_global_executor()
        self.nodes: list[Node] = []
        self.stop: list[str] = []
        """The signals received (names); the spin ends at the first."""

    def request_stop(self, signum: int, _frame: Any) -> None:
        """Signal handler: record the request, the spin loop ends at its next return."""
        self.stop.append(signal.Signals(signum).name)

    def add(self, node: Node) -> Node:
        """Spin ``node`` from now on; its start-up objects are frozen out of the collector.

        Under the events executor, which passes no message info (Jazzy), subscription
        callbacks that take it get an empty one (:func:`_without_message_info`)."""
        freeze_heap()
        if not isinstance(self.executor, Executor):
            _without_message_info(node)
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Spin the nodes added so far until ``predicate()``, ``timeout`` wall seconds or a
        stop request; whether ``predicate()`` held."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if self.stop or not rclpy.ok() or time.monotonic() > deadline:
                return predicate()
            self.executor.spin_once(timeout_sec=SIGNAL_POLL_PERIOD)
        return True

    def spin(self) -> None:
        """Spin until a stop request, a context shutdown, or every lifecycle node finalized
        (by a lifecycle manager; then :data:`FINAL_REPLY_WAIT` longer)."""
        managed = [node for node in self.nodes if isinstance(node, LifecycleNode)]
        finalized_at: float | None = None
        while rclpy.ok() and not self.stop:
            # Bounded waits: the stop request is seen within SIGNAL_POLL_PERIOD even when
            # nothing else wakes the executor (e.g. a timer on a stopped /clock).
            self.executor.spin_once(timeout_sec=SIGNAL_POLL_PERIOD)
            if (finalized_at is None and managed
                    and all(lifecycle_state(node) == "finalized" for node in managed)):
                finalized_at = time.monotonic()
            # Finalized by a manager: a little longer, so that the reply to its shutdown
            # request is sent before the node goes away (it was lost now and then).
            if finalized_at is not None and time.monotonic() - finalized_at > FINAL_REPLY_WAIT:
                break

    def shut_down(self) -> None:
        """Every node through its shutdown (:func:`_shut_down`), then destroyed, in the order
        added; one that raises does not keep the others from shutting down (the error is
        raised after)."""
        nodes, self.nodes = self.nodes, []
        with contextlib.ExitStack() as stack:  # runs every callback, last pushed first
            for node in reversed(nodes):
                stack.callback(node.destroy_node)
                stack.callback(_shut_down, node)


def host_nodes(args: list[str], populate: Callable[[NodeHost], object],
               executor: Callable[[], Executor] | None = None) -> int:
    """Initialise rclpy with ``args``, let ``populate(host)`` create and :meth:`~NodeHost.add`
    the nodes, spin them until SIGINT/SIGTERM (or a context shutdown), shut them down
    cleanly; the exit code (2 on a :class:`ConfigError` or bad ``--ros-args``, one line).

    ``executor``: makes the executor once rclpy is initialised (default: rclpy's global
    single-threaded one)."""
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as error:
        print(f"[ERROR] invalid configuration: {str(error).split(', at ')[0]}", file=sys.stderr,
              flush=True)
        return 2
    host = NodeHost(executor() if executor is not None else None)
    previous = {s: signal.signal(s, host.request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    code = 0
    try:
        populate(host)
        host.spin()
    except KeyboardInterrupt:
        pass
    except (ConfigError, RCLError) as error:
        print(f"[ERROR] invalid configuration: {str(error).split(', at ')[0]}", file=sys.stderr,
              flush=True)
        code = 2
    finally:
        try:
            host.shut_down()
        finally:
            rclpy.try_shutdown()
            for s, handler in previous.items():
                signal.signal(s, handler)
    return code


def run_node(factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """Create the node, spin until SIGINT/SIGTERM (or a context shutdown), shut down cleanly;
    return the exit code.

    A plain node may define ``on_shutdown()`` (e.g. publish a zero command, close a bag); it
    runs before the node is destroyed. A lifecycle node is shut down through its lifecycle
    (its ``on_shutdown(state)`` callback); one that a lifecycle manager shut down (state
    ``finalized``) ends the spin with status 0. A :class:`ConfigError` while constructing ends
    with status 2 and the message on stderr, never a traceback.
    """
    args = list(args if args is not None else sys.argv)
    try:
        check_params_files(args, getattr(factory, "NAME", ""))
    except ConfigError as error:
        print(f"[ERROR] invalid configuration: {error}", file=sys.stderr, flush=True)
        return 2
    return host_nodes(args, lambda host: host.add(factory()))
