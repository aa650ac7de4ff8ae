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

import signal
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from ..core.config import ConfigError, config_dir, field_specs, from_mapping, read_params_file

SIGNAL_POLL_PERIOD = 0.1
"""Longest wall time (s) the executor waits before a SIGINT/SIGTERM is acted on."""

_ROS_TYPES = {"str": ParameterType.PARAMETER_STRING, "int": ParameterType.PARAMETER_INTEGER,
              "float": ParameterType.PARAMETER_DOUBLE,
              "list": ParameterType.PARAMETER_DOUBLE_ARRAY}


def _constraints(meta: dict[str, Any]) -> str:
    if meta["choices"]:
        return "one of " + ", ".join(meta["choices"])
    parts = []
    if meta["low"] is not None:
        parts.append(f"{'>' if meta['low_open'] else '>='} {meta['low']}")
    if meta["high"] is not None:
        parts.append(f"<= {meta['high']}")
    return " and ".join(parts)


def declare_settings(node: Node, settings_type: type, yaml_name: str) -> Any:
    """Declare every field of ``settings_type`` as a typed ROS parameter and read them back.

    Defaults come from the packaged ``config/<yaml_name>`` so a bare ``ros2 run`` runs the
    paper's configuration; ``--ros-args --params-file`` and ``-p`` override them.

    Raises:
        ConfigError: a value is of the wrong type or outside its allowed range.
    """
    defaults = read_params_file(Path(config_dir()) / yaml_name, node.get_name())
    values: dict[str, Any] = {}
    for spec in field_specs(settings_type):
        meta = spec.metadata
        descriptor = ParameterDescriptor(
            name=spec.name, type=_ROS_TYPES[spec.type],
            description=f"{meta['description']} [{meta['unit']}]",
            additional_constraints=_constraints(meta), read_only=True)
        default = defaults.get(spec.name, getattr(settings_type(), spec.name))
        if spec.type == "float":
            default = float(default)
        elif spec.type == "list":
            default = [float(v) for v in default]
        try:
            value = node.declare_parameter(spec.name, default, descriptor).value
        except Exception as error:  # rclpy raises several types for a mistyped override
            raise ConfigError(f"parameter '{spec.name}': {error}") from error
        values[spec.name] = list(value) if spec.type == "list" else value
    return from_mapping(settings_type, values, source=f"node {node.get_name()}")


def run_node(factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """Create the node, spin until SIGINT/SIGTERM (or a context shutdown), shut down cleanly;
    return the exit code.

    The node may define ``on_shutdown()`` (e.g. publish a zero command, close a bag); it runs
    before the node is destroyed. A :class:`ConfigError` while constructing ends with
    status 2 and the message on stderr, never a traceback.
    """
    stop: list[str] = []

    def request_stop(signum: int, _frame: Any) -> None:
        stop.append(signal.Signals(signum).name)

    previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    rclpy.init(args=args if args is not None else sys.argv,
               signal_handler_options=SignalHandlerOptions.NO)
    node: Node | None = None
    code = 0
    try:
        node = factory()
        # Bounded waits: the stop request is seen within SIGNAL_POLL_PERIOD even when nothing
        # else wakes the executor (e.g. a timer on a stopped /clock).
        executor = rclpy.get_global_executor()
        executor.add_node(node)
        while rclpy.ok() and not stop:
            executor.spin_once(timeout_sec=SIGNAL_POLL_PERIOD)
    except KeyboardInterrupt:
        pass
    except ConfigError as error:
        print(f"[ERROR] invalid configuration: {error}", file=sys.stderr, flush=True)
        code = 2
    finally:
        if node is not None:
            try:
                if hasattr(node, "on_shutdown"):
                    node.on_shutdown()
            finally:
                node.destroy_node()
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return code
