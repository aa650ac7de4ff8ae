"""The wall-clock loop without ROS: a robot in real time and a controller on a busy computer.

:func:`run_closed_loop` (:mod:`.experiment`) steps plant and controller in lock-step, as the
paper does. On a robot the two run apart: the base integrates physical time and publishes
odometry at its own rate, the controller ticks on a timer that a loaded computer wakes late,
and a command acts from the moment it arrives. :func:`run_wall_clock` replays exactly that,
deterministically, from a :class:`TimingModel` (seeded): the same
:class:`~kideepc_ros.core.supervisor.Supervisor` and the same
:class:`~kideepc_ros.core.plants.base.Plant` (moved with its ``advance_held``)
as the ``controller`` and ``ugv_sim`` nodes on the wall clock, so a timing effect seen there
can be reproduced, studied and tested here in seconds.

The timings follow what the nodes do: odometry is stamped when the sim's timer runs (a timer
that missed a period skips it, as rcl's do); a tick starts when its timer runs, never before
the previous tick ended, and a tick whose time has passed before the previous one ended is
skipped; the command is published when the tick's work is done and applied by the plant when
it arrives.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
from dataclasses import dataclass

import numpy as np

from .config import ControllerSettings, SimSettings
from .controller import RecedingHorizonController
from .experiment import run_trace
from .odometry import OdomSample
from .plants import HeldCommand, make_plant
from .reference import TimedPath
from .supervisor import Supervisor
from .trace import Phase, TickRecord, Trace


@dataclass(frozen=True)
class TimingModel:
    """How a busy computer delays the loop (all times in s).

    Attributes:
        stalls_per_second: rate of stalls (a Poisson process) during which neither node runs,
            as when the machine's CPUs are taken away (other work, a virtual machine's host).
        stall_max: a stall lasts a uniform time in [0, stall_max].
        wake_mean: mean of the exponential lateness of every callback outside stalls.
        work: the controller tick's work, from its start to the command's publication.
        latency: delivery time of a message (odometry or command).
        odom_rate: odometry messages per second (Hz).
        odom_phase: time of the first odometry message after the first tick's (s): the two
            timers run in no particular phase to each other.
        stalls: further stalls (start, length) (s), e.g. one longer than ``odom_timeout``.
        seed: seed of the random timings.
    """

    stalls_per_second: float = 0.0
    stall_max: float = 0.06
    wake_mean: float = 0.0
    work: float = 0.0
    latency: float = 0.0
    odom_rate: float = 50.0
    odom_phase: float = 0.0
    stalls: tuple[tuple[float, float], ...] = ()
    seed: int = 0


LOADED = TimingModel(stalls_per_second=0.8, stall_max=0.08, wake_mean=0.0003, work=0.0013,
                     latency=0.0003)
"""A loaded 2-core machine: stalls, wake-up delay and tick work fitted to ``kideepc demo
--clock wall --load 2`` (the fit's figures: docs/development.md, Design figures)."""


class _Delays:
    """The random timings of one run."""

    def __init__(self, timing: TimingModel, duration: float) -> None:
        rng = np.random.default_rng(timing.seed)
        self.timing = timing
        self._rng = rng
        stalls: list[tuple[float, float]] = []
        t = 0.0
        while timing.stalls_per_second > 0.0:
            t += rng.exponential(1.0 / timing.stalls_per_second)
            if t > duration:
                break
            stalls.append((t, t + rng.uniform(0.0, timing.stall_max)))
        stalls += [(start, start + length) for start, length in timing.stalls]
        self._stalls = sorted(stalls)

    def released(self, t: float) -> float:
        """When something due at ``t`` can run: the end of the stall ``t`` falls in, if any."""
        for start, end in self._stalls:
            if start <= t < end:
                return end
            if start > t:
                break
        return t

    def wake(self, due: float) -> float:
        """When a callback due at ``due`` starts."""
        late = self._rng.exponential(self.timing.wake_mean) if self.timing.wake_mean else 0.0
        return self.released(due + late)


def _schedule(period: float, duration: float, delays: _Delays, work: float
              ) -> list[tuple[float, float, float]]:
    """(due, started, done) of each call of a periodic timer over ``duration`` whose callback
    works ``work`` seconds. A call starts when its timer wakes, not before the previous call
    is done; a call that starts after its successor's due time makes the timer skip the
    periods it missed (rcl's timers do)."""
    calls: list[tuple[float, float, float]] = []
    k, previous_done = 0, -math.inf
    while k * period <= duration:
        due = k * period
        started = max(delays.wake(due), previous_done)
        done = delays.released(started + work)
        calls.append((due, started, done))
        previous_done = done
        k = max(k + 1, math.floor(started / period + 1e-9) + 1)
    return calls


def run_wall_clock(settings: ControllerSettings, plant_settings: SimSettings, steps: int,
                   timing: TimingModel, reference: TimedPath | None = None) -> Trace:
    """Collect T samples, then track for ``steps`` ticks, on a wall clock timed by ``timing``.

    Args:
        settings: controller settings (``clock_mode`` is taken as ``wall``).
        plant_settings: simulated UGV settings.
        steps: tracking ticks.
        timing: the delays of the computer the loop runs on.
        reference: optional reference path (default: the settings' built-in one).

    Returns:
        Every tick's record, with the true plant state at each tick's scheduled time as
        ``truth`` (the reference of a tracking step is for that time).
    """
    settings = dataclasses.replace(settings, clock_mode="wall")
    period = settings.sample_time
    duration = (settings.data_length + 2 * settings.t_ini + steps + 40) * period
    delays = _Delays(timing, duration)
    supervisor = Supervisor(settings, RecedingHorizonController(settings, reference))
    plant = make_plant(plant_settings)
    command = HeldCommand(plant_settings.cmd_timeout)

    # Events (time, order, kind, payload); at equal times odometry arrives before a tick runs.
    events: list[tuple[float, int, int, str, object]] = []
    sequence = 0

    def push(when: float, order: int, kind: str, payload: object = None) -> None:
        nonlocal sequence
        sequence += 1
        heapq.heappush(events, (when, order, sequence, kind, payload))

    for _, started, _ in _schedule(1.0 / timing.odom_rate, duration, delays, 0.0):
        push(started + timing.odom_phase, 0, "odom")
    published_at: dict[float, float] = {}
    for due, started, done in _schedule(period, duration, delays, timing.work):
        published_at[due] = done
        push(due, 1, "truth", due)
        push(started, 2, "tick", due)

    records: list[TickRecord] = []
    collection: list[np.ndarray] = []
    truth_at: dict[float, np.ndarray] = {}
    truth: list[np.ndarray] = []
    plant_time = 0.0
    tracked = 0

    def advance(to: float) -> None:
        nonlocal plant_time
        if to > plant_time:
            plant.advance_held(plant_time, to, command)
            plant_time = to

    while events and tracked < steps:
        when, _, _, kind, payload = heapq.heappop(events)
        advance(when)
        if kind == "odom":
            sample = OdomSample(when, plant.measure(), math.nan)
            push(delays.released(when + timing.latency), 1, "odom_in", sample)
        elif kind == "odom_in":
            sample = payload
            supervisor.add_odometry(OdomSample(sample.stamp, sample.state, when))
        elif kind == "truth":
            truth_at[payload] = plant.state.copy()
        elif kind == "cmd":
            command.set(payload, when)
        elif kind == "tick":
            due = payload
            published = published_at[due]
            output = supervisor.step(when, when - due, lambda _, at=published: at,
                                     published - when)
            records.append(output.record)
            truth.append(truth_at.pop(due))
            if output.record.phase == Phase.COLLECTING:
                collection.append(output.command.copy())
            push(delays.released(published + timing.latency), 0, "cmd", output.command.copy())
            if output.record.phase != Phase.COLLECTING and output.record.tracking_step >= 0:
                tracked += 1
    return run_trace(supervisor, records, truth, collection)
