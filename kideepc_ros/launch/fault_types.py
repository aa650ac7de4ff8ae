"""The records of a fault scenario: what the probe received, what a scenario is, its limits."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..core.dimensions import min_data_length
from ..core.params import load_controller_settings
from ..core.trace import TickRecord

ODOM_RATE = 50.0
"""Odometry messages a second from the probe (a common diff-drive base)."""
START_TIMEOUT = 120.0
"""Wall seconds for the controller to build its solver and tick."""
PHASE_TIMEOUT = 60.0
"""Wall seconds to reach a phase (e.g. tracking after the collection)."""
ZERO_WITHIN = 0.3
"""A fault that must stop the robot does so within this (s, fault to first zero Twist)."""
WARN, ERROR = 1, 2
"""``diagnostic_msgs/DiagnosticStatus`` levels (a :class:`Tick`'s ``level``)."""
SATURATED = 0.999
"""|u| at or above this is a saturated command."""
MUST_BE_FINITE = ("stamp", "u_v", "u_omega", "solve_ms", "qp_ms", "work_ms", "jitter_ms",
                  "slack_norm")
"""Numbers of a tick record that are never NaN; the state must be finite too unless the
tick stopped (a stopped tick echoes the invalid odometry it refused)."""
STATE_FIELDS = ("x", "y", "theta", "v", "omega")


def fast_parameters() -> tuple[str, ...]:
    """``-p`` overrides that keep a scenario short: the smallest data window the config
    accepts (:func:`~kideepc_ros.core.dimensions.min_data_length`)."""
    return (f"data_length:={min_data_length(load_controller_settings())}",)


class ScenarioError(RuntimeError):
    """A scenario could not be carried out (the controller died, a phase never came)."""


@dataclass
class Tick:
    """One controller status on ``/diagnostics``: arrival (monotonic s), level, message."""

    received: float
    level: int
    message: str
    record: TickRecord


@dataclass
class Command:
    """One ``cmd_vel`` Twist: arrival (monotonic s) and ``(u_v, u_omega)``."""

    received: float
    u: tuple[float, float]

    @property
    def zero(self) -> bool:
        return self.u == (0.0, 0.0)


@dataclass
class Observation:
    """What a scenario saw: its events (monotonic s), facts, and the recorded messages.

    Attributes:
        fault: when the fault was applied (the first bad message sent, the signal, ...).
        zero_from: the instant the zero command is timed from (default: ``fault``).
        end: when the fault's effects stopped being watched.
        facts: scenario-specific findings (JSON-able).
        ticks, commands: everything the probe received.
    """

    fault: float = math.nan
    zero_from: float = math.nan
    end: float = math.nan
    facts: dict[str, Any] = field(default_factory=dict)
    ticks: list[Tick] = field(default_factory=list)
    commands: list[Command] = field(default_factory=list)


Check = Callable[[Observation, dict[str, Any]], tuple[bool, str]]


@dataclass(frozen=True)
class Scenario:
    """One row of the faults table."""

    name: str
    expected: str
    run: Callable[[Path], Observation]
    check: Check
    generic: bool = True
    """Also require no command out of bounds and no NaN published."""
