"""The measures every fault scenario reports, and the helpers the checks read them with."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..core.metrics import expected_ticks
from .fault_types import (
    MUST_BE_FINITE,
    SATURATED,
    STATE_FIELDS,
    ZERO_WITHIN,
    Command,
    Observation,
    Tick,
)


def _finite_record(tick: Tick) -> bool:
    record = tick.record
    names = MUST_BE_FINITE + (STATE_FIELDS if record.phase != "stopped" else ())
    return all(math.isfinite(getattr(record, name)) for name in names)


def measure(obs: Observation, sample_time: float) -> dict[str, Any]:
    """The measures every row reports (see the module docstring); times in s."""
    commands, ticks = obs.commands, obs.ticks
    zero_s = math.nan
    if math.isfinite(obs.zero_from):
        zero = next((c for c in commands if c.received >= obs.zero_from and c.zero), None)
        if zero is not None:
            zero_s = zero.received - obs.zero_from
    out_of_bounds = sum(not all(math.isfinite(u) and abs(u) <= 1.0 for u in c.u)
                        for c in commands)
    nan = (sum(not all(math.isfinite(u) for u in c.u) for c in commands)
           + sum(not _finite_record(t) for t in ticks))
    stamps = sorted({round(t.record.stamp, 6) for t in ticks if math.isfinite(t.record.stamp)})
    missing_ticks = max(0, expected_ticks(stamps, sample_time) - len(stamps))
    # Twists after the last status may be the shutdown's zero; count up to the last tick.
    last = ticks[-1].received if ticks else math.inf
    twists = sum(c.received <= last for c in commands)
    stall = math.nan
    if math.isfinite(obs.fault):
        # The ticks received while the fault is applied, and the first one after (a stall
        # that outlasts the window still counts).
        inside = [i for i, t in enumerate(ticks)
                  if obs.fault - sample_time <= t.received <= obs.end]
        if inside and inside[-1] + 1 < len(ticks):
            inside.append(inside[-1] + 1)
        window = [ticks[i].record.stamp for i in inside]
        if len(window) >= 2:
            stall = float(np.max(np.diff(window)))
    return {"zero_s": zero_s, "out_of_bounds": out_of_bounds, "nan": nan,
            "missing_ticks": missing_ticks, "twist_minus_status": twists - len(ticks),
            "stall_s": stall, "ticks": len(ticks), "commands": len(commands)}


def messages_between(obs: Observation, start: float, end: float = math.inf,
                     level: int | None = None) -> list[str]:
    """Distinct diagnostic messages received in [start, end] (at ``level`` if given)."""
    seen: dict[str, None] = {}
    for tick in obs.ticks:
        if start <= tick.received <= end and (level is None or tick.level == level):
            seen.setdefault(tick.message, None)
    return list(seen)


def find_message(messages_: list[str], text: str) -> str:
    """The first message containing ``text`` ('' if none)."""
    return next((m for m in messages_ if text in m), "")


def commands_between(obs: Observation, start: float, end: float = math.inf) -> list[Command]:
    """The commands received in [start, end] (monotonic s)."""
    return [c for c in obs.commands if start <= c.received <= end]


def moving_between(obs: Observation, start: float, end: float = math.inf) -> list[Command]:
    """The non-zero commands received in [start, end] (monotonic s)."""
    return [c for c in commands_between(obs, start, end) if not c.zero]


def stops(obs: Observation, m: dict[str, Any], since: float,
          end: float = math.inf) -> tuple[bool, str]:
    """Whether the robot stopped for the fault at ``since`` (monotonic s): the first zero
    Twist within :data:`~.fault_types.ZERO_WITHIN` (``m["zero_s"]``, timed from
    ``obs.zero_from``) and no non-zero one from ``ZERO_WITHIN`` after ``since`` to ``end``;
    and that in words."""
    moving = moving_between(obs, since + ZERO_WITHIN, end)
    return (m["zero_s"] <= ZERO_WITHIN and not moving,
            f"zero after {m['zero_s']:.3f} s, {len(moving)} non-zero commands later than "
            f"{ZERO_WITHIN} s")


def saturated_runs(commands: list[Command], index: int) -> int:
    """Longest run of consecutive commands with |u[index]| saturated."""
    longest = run = 0
    for command in commands:
        run = run + 1 if abs(command.u[index]) >= SATURATED else 0
        longest = max(longest, run)
    return longest


def longest_saturated_run(commands: list[Command]) -> int:
    """Longest run of consecutive commands with either input saturated alone."""
    return max(saturated_runs(commands, 0), saturated_runs(commands, 1))


def saturated_counts(obs: Observation) -> tuple[list[Command], list[Command]]:
    """Saturated commands after the fault, and in as long a span before it."""
    span = obs.end - obs.fault
    after = [c for c in commands_between(obs, obs.fault, obs.end)
             if max(abs(u) for u in c.u) >= SATURATED]
    before = [c for c in commands_between(obs, obs.fault - span, obs.fault)
              if max(abs(u) for u in c.u) >= SATURATED]
    return after, before


def saturation_text(obs: Observation) -> str:
    """Saturated commands after the fault against the same span before it, and the first
    saturated one after it (when it came, which phase preceded it)."""
    after, before = saturated_counts(obs)
    text = f"saturated commands: {len(after)} after, {len(before)} in as long before"
    if after:
        first = after[0]
        previous = [t.record.phase for t in obs.ticks if t.received < first.received]
        text += (f"; first ({first.u[0]:.2f}, {first.u[1]:.2f}) at +"
                 f"{first.received - obs.fault:.2f} s after a "
                 f"'{previous[-1] if previous else '?'}' tick")
    return text


def quote(text: str, limit: int = 90) -> str:
    return f"'{text[:limit]}{'...' if len(text) > limit else ''}'" if text else "none"
