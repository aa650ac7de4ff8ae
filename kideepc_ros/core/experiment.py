"""Offline closed loop: the supervised controller against the simulated UGV, no ROS.

The same :class:`~kideepc_ros.core.supervisor.Supervisor` (and so the same
:class:`~kideepc_ros.core.controller.RecedingHorizonController`) and the same
:class:`~kideepc_ros.core.plants.base.Plant` that the ROS nodes wrap, stepped in one process
on a lock-stepped clock: each tick's odometry is stamped with the tick's time.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .config import ControllerSettings, SimSettings
from .controller import RecedingHorizonController
from .dimensions import lockstep_kinematics
from .excitation import excitation_report
from .odometry import OdomSample
from .plants import drive_for, input_delay, make_plant
from .problems import TrueModel
from .reference import TimedPath
from .supervisor import Supervisor
from .trace import Phase, TickRecord, Trace


@dataclass(frozen=True)
class PlantChange:
    """The plant's velocity lags change mid-run (a payload), unknown to the controller.

    Attributes:
        time: tracking time at which it happens (s).
        tau_v, tau_omega: the new lags (s).
    """

    time: float
    tau_v: float
    tau_omega: float


def run_closed_loop(settings: ControllerSettings, plant_settings: SimSettings, steps: int,
                    reference: TimedPath | None = None,
                    progress: Callable[[int], None] | None = None,
                    plant_change: PlantChange | None = None, pace: float = 0.0,
                    pace_wait: str = "sleep") -> Trace:
    """Collect T samples with the multi-sine, then track for ``steps`` steps.

    Args:
        settings: controller settings (``clock_mode`` is taken as ``sim``: the odometry is
            exact at each tick, nothing to revise).
        plant_settings: simulated UGV settings (its Ts should equal the controller's).
        steps: number of tracking steps (the paper's Num = 5000), resync steps included.
        reference: optional reference path (default: the settings' built-in one).
        progress: called with 1 after every tracking step (e.g. a tqdm bar's ``update``).
        plant_change: a change of the plant's lags during tracking.
        pace: wall seconds from one tick's start to the next (idle in between, as a node's
            timer is); 0: back to back. A tick after idle time runs slower than in a tight
            loop (its caches cold): this measures the tick at the node's cadence.
        pace_wait: how the time between paced ticks passes: ``sleep`` (the core may idle,
            as under a node's timer) or ``spin`` (a busy wait: the core never idles, which
            tells an idle-state wake-up apart from what the gap itself costs).

    Returns:
        The run's trace: every tick's record, with the true plant state as ``truth``.
    """
    if pace_wait not in ("sleep", "spin"):
        raise ValueError(f"pace_wait must be 'sleep' or 'spin', not {pace_wait!r}")
    settings = dataclasses.replace(settings, clock_mode="sim",
                                   kinematics=lockstep_kinematics(settings, plant_settings))
    supervisor = Supervisor(settings, RecedingHorizonController(settings, reference,
                                                                true_model(plant_settings)))
    plant = make_plant(plant_settings)
    records: list[TickRecord] = []
    truth: list[np.ndarray] = []
    collection: list[np.ndarray] = []
    tracked = 0
    started = time.perf_counter()
    while tracked < steps:
        if pace > 0.0:  # the timer's schedule: tick i at started + i pace
            due = started + len(records) * pace
            if pace_wait == "spin":
                while time.perf_counter() < due:
                    pass
            else:
                time.sleep(max(0.0, due - time.perf_counter()))
        now = len(records) * settings.sample_time
        supervisor.add_odometry(OdomSample(now, plant.measure(), now))
        output = supervisor.step(now)
        records.append(output.record)
        truth.append(plant.state.copy())
        if output.record.phase == Phase.COLLECTING:
            collection.append(output.command)
        elif output.record.tracking_step >= 0:
            tracked += 1
            if progress is not None:
                progress(1)
            if plant_change is not None and tracked == round(plant_change.time
                                                             / settings.sample_time):
                plant.set_lags(plant_change.tau_v, plant_change.tau_omega)
        plant.step(output.command)
    return run_trace(supervisor, records, truth, collection)


def true_model(plant_settings: SimSettings) -> TrueModel | None:
    """What the true-model NMPC knows of an analytic plant (None for the physics robot)."""
    if plant_settings.plant == "mujoco":
        return None
    return TrueModel(drive_for(plant_settings), input_delay(plant_settings))


def run_trace(supervisor: Supervisor, records: list[TickRecord], truth: list[np.ndarray],
              collection: list[np.ndarray]) -> Trace:
    """The trace of an offline run: its records, the true states ``truth`` (5,) at each tick,
    and the excitation of the collection inputs ``collection`` (2,) and of the final data
    window."""
    core = supervisor.core
    excitation = (excitation_report(np.array(collection), core.pe_order)
                  if len(collection) > core.pe_order else {})
    if excitation:
        excitation["mean_input"] = [round(float(x), 4) for x in core.excitation_offset]
    rank, required = core.pe_rank()
    window = {"order": core.pe_order, "rank": rank, "required": required,
              "persistently_exciting": rank >= required, "rest_skips": core.rest_skips}
    return Trace(records, np.array(truth).reshape(-1, 5), supervisor.settings.method,
                 core.build_time, excitation, window_excitation=window)
