"""What every node here shares: start-up, signal handling, parameters from the settings specs.

rclpy's own signal handlers race with SIGTERM on this platform (about one exit in five with
status 1), so nodes are initialised with ``SignalHandlerOptions.NO`` and SIGINT/SIGTERM are
turned into ``KeyboardInterrupt``, handled once in :func:`run_node`.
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
"""Longest wall time (s) the executor waits before a pending SIGINT/SIGTERM is handled."""

_ROS_TYPES = {"str": ParameterType.PARAMETER_STRING, "int": ParameterType.PARAMETER_INTEGER,
              "float": ParameterType.PARAMETER_DOUBLE,
              "list": ParameterType.PARAMETER_DOUBLE_ARRAY}


def _raise_interrupt(signum: int, _frame: Any) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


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
    """Create the node, spin until SIGINT/SIGTERM, shut down cleanly; return the exit code.

    The node may define ``on_shutdown()`` (e.g. publish a zero command, close a bag); it runs
    before the node is destroyed. A :class:`ConfigError` while constructing ends with
    status 2 and the message on stderr, never a traceback.
    """
    handled = {signal.SIGINT, signal.SIGTERM}
    # Signals wait until the node exists: one landing mid-construction would leave a
    # half-built node that is never destroyed (and a process that may not exit).
    signal.pthread_sigmask(signal.SIG_BLOCK, handled)
    rclpy.init(args=args if args is not None else sys.argv,
               signal_handler_options=SignalHandlerOptions.NO)
    previous = {s: signal.signal(s, _raise_interrupt) for s in handled}
    node: Node | None = None
    code = 0
    try:
        try:
            node = factory()
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, handled)
        # Bounded waits: a Python signal handler only runs when the wait returns, and a node
        # whose only timer runs on a stopped /clock would otherwise never see the signal.
        executor = rclpy.get_global_executor()
        executor.add_node(node)
        while rclpy.ok():
            executor.spin_once(timeout_sec=SIGNAL_POLL_PERIOD)
    except KeyboardInterrupt:
        pass
    except ConfigError as error:
        print(f"[ERROR] invalid configuration: {error}", file=sys.stderr, flush=True)
        code = 2
    finally:
        # A second signal during shutdown must not interrupt the clean-up.
        for s in previous:
            signal.signal(s, signal.SIG_IGN)
        if node is not None:
            try:
                if hasattr(node, "on_shutdown"):
                    node.on_shutdown()
            finally:
                node.destroy_node()
        rclpy.try_shutdown()
    return code
