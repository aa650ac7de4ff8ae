"""The wall clock's data pairs: the states on the controller's grid, the inputs as applied.

A pair ``(u_k, x_k)`` is on the schedule k Ts: :func:`grid_states` gives the states at the
grid times since the previous tick (skipped ticks included), :func:`applied_input` the mean
command the plant had over a period, from the commands' publication times.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np

from .model import N_INPUT
from .odometry import OdomSample, fitted

COMMAND_LOG = 8
"""Commands remembered for the inputs the plant actually had over a sample period."""


def grid_states(history: Sequence[OdomSample], commands: Iterable[tuple[float, np.ndarray]],
                previous: float, scheduled: float, period: float,
                widest: float) -> tuple[list[float], list[np.ndarray | None]]:
    """The grid times from the previous tick's scheduled time ``previous`` up to (not
    including) ``scheduled``, one per period (more than one when the timer skipped ticks),
    and the state at each (:func:`~kideepc_ros.core.odometry.fitted`, knowing when the
    commands changed; None where no two samples at most ``widest`` apart bracket it)."""
    # On the timer's schedule, not the start times: a late tick is no skipped one.
    skipped = max(0, round((scheduled - previous) / period) - 1)
    grid = [previous + i * period for i in range(skipped + 1)]
    switches = [t for t, _ in commands]
    states = []
    for when in grid:
        since = max((t for t in switches if t < when), default=-math.inf)
        switch = min((t for t in switches if t >= when), default=math.inf)
        states.append(fitted(history, when, widest, since, switch))
    return grid, states


def applied_input(commands: Iterable[tuple[float, np.ndarray]], start: float,
                  end: float) -> np.ndarray:
    """The mean command the plant had over ``[start, end]`` (s), from the publication
    times: a command acts from when it was published until the next one (before the
    first one remembered: zero)."""
    total = np.zeros(N_INPUT)
    in_force, since, pieces = np.zeros(N_INPUT), start, 0
    for published, command in commands:
        if published >= end:
            break
        if published > since:
            total += in_force * (published - since)
            pieces += 1
            since = published
        in_force = command
    if not pieces:
        return in_force.copy()  # one command over the whole period (no rounding)
    total += in_force * (end - since)
    return total / (end - start)
