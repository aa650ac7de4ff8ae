"""One ROS time for several lock-stepped sims: the earliest of their clocks (no ROS imports).

Each ``ugv_sim`` of a fleet in sim clock mode publishes its own time (step k: its odometry of
step k, then k Ts) on its robot's ``clock`` topic; :class:`EarliestClock` merges them into the
fleet's ``/clock``: the earliest time every sim has reached. ROS time so reaches step k once
every sim has published its odometry of step k, so every controller's tick k is served with
its own sample and no sim steps before its controller's command for the step came (the node
is :mod:`kideepc_ros.nodes.sim_clock`).

A member counts from the first time its clock moves: a sim republishes its first time while it
waits for its subscribers, before its odometry of that step is out, and a ``/clock`` released
then would start the controllers' ticks before their odometry (a tick that waited too long
runs without it, and the sim then waits for the next command in vain). The fleet's ``/clock``
so starts at Ts, once every sim has done its first step; a controller's first tick needs no
``/clock`` (it is served on its first odometry).
"""

from __future__ import annotations

from collections.abc import Sequence

from .config import ConfigError


class EarliestClock:
    """The earliest of the members' times, once every member's clock has moved.

    Args:
        members: the members' names (e.g. their clock topics); at least one, no repeats.

    Raises:
        ConfigError: no member, or a member named twice.
    """

    def __init__(self, members: Sequence[str]) -> None:
        members = list(members)
        if not members or any(not m for m in members):
            raise ConfigError("parameter 'clocks': name every sim's clock topic (e.g. "
                              "['/robot1/clock', '/robot2/clock']); got "
                              f"{members!r}")
        if len(set(members)) != len(members):
            raise ConfigError(f"parameter 'clocks': a clock topic is named twice in {members!r}")
        self._times: dict[str, int | None] = dict.fromkeys(members)
        self._first: dict[str, int] = {}  # a member's time until its clock moves
        self.current: int | None = None
        """The merged time (ns): None until every member has reported."""

    @property
    def waiting_for(self) -> list[str]:
        """The members whose clocks have not moved yet."""
        return [m for m, t in self._times.items() if t is None]

    def report(self, member: str, time_ns: int) -> int | None:
        """Member ``member`` is at ``time_ns`` (ns); the new merged time if it moved, else None.

        Raises:
            KeyError: ``member`` is not one of the members.
        """
        if member not in self._times:
            raise KeyError(f"{member!r} is not a member of this clock")
        if self._times[member] is None:
            first = self._first.setdefault(member, time_ns)
            if time_ns == first:
                return None  # it has not stepped yet
        self._times[member] = time_ns
        if any(t is None for t in self._times.values()):
            return None
        earliest = min(t for t in self._times.values() if t is not None)
        if earliest == self.current:
            return None
        self.current = earliest
        return earliest
