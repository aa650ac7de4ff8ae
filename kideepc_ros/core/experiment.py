"""Offline closed loop: the receding-horizon controller against the simulated UGV, no ROS.

The same :class:`~kideepc_ros.core.controller.RecedingHorizonController` and
:class:`~kideepc_ros.core.plant.SimulatedUGV` that the ROS nodes wrap, stepped in one process.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .config import ControllerSettings, SimSettings
from .controller import RecedingHorizonController
from .excitation import excitation_report
from .metrics import summarize
from .plant import SimulatedUGV
from .reference import TimedPath


@dataclass
class ClosedLoopLog:
    """Per-step record of the tracking phase of a closed-loop run (n tracking steps).

    Attributes:
        time: time since tracking started (s), (n,).
        state: true plant state at each step, (n, 5).
        reference: reference pose at each step, (n, 3).
        inputs: command applied, (n, 2).
        success: solver success flags, (n,).
        solve_time: solver wall time (s), (n,).
        qp_time: of which inside the QP solver (s), (n,).
        work_time: whole controller step (s), (n,).
        collection_inputs: inputs of the collection phase, (T, 2).
        build_time: problem + solver build time (s).
        excitation: PE check of the collected inputs (order L + n, rank, required).
    """

    time: np.ndarray
    state: np.ndarray
    reference: np.ndarray
    inputs: np.ndarray
    success: np.ndarray
    solve_time: np.ndarray
    qp_time: np.ndarray
    work_time: np.ndarray
    collection_inputs: np.ndarray
    build_time: float
    excitation: dict
    window_excitation: dict | None = None

    def metrics(self, method: str) -> dict:
        """The ``metrics.json`` record of this run (plus the collection's PE check and, as
        ``window_excitation``, that of the data window at the end of the run)."""
        record = summarize(method, self.state[:, :2], self.reference[:, :2], self.inputs,
                           ~self.success, self.solve_time)
        record["excitation"] = self.excitation
        if self.window_excitation is not None:
            record["window_excitation"] = self.window_excitation
        return record


def run_closed_loop(settings: ControllerSettings, plant_settings: SimSettings, steps: int,
                    reference: TimedPath | None = None,
                    progress: Callable[[int], None] | None = None) -> ClosedLoopLog:
    """Collect T samples with the multi-sine, then track for ``steps`` steps.

    Args:
        settings: controller settings.
        plant_settings: simulated UGV settings (its Ts should equal the controller's).
        steps: number of tracking steps (the paper's Num = 5000).
        reference: optional reference path (default: the settings' built-in one).
        progress: called with 1 after every step (e.g. a tqdm bar's ``update``).
    """
    controller = RecedingHorizonController(settings, reference)
    plant = SimulatedUGV(plant_settings)
    rows: list[tuple] = []
    collection: list[np.ndarray] = []
    while len(rows) < steps:
        result = controller.step(plant.measure())
        if result.tracking_step >= 0:  # tracking or resync
            rows.append((result.tracking_step * settings.sample_time, plant.state.copy(),
                         result.reference_pose, result.u, result.success, result.solve_time,
                         result.qp_time, result.work_time))
        else:
            collection.append(result.u)
        plant.step(result.u)
        if progress is not None:
            progress(1)
    time, state, ref, u, success, solve, qp, work = (np.array(c) for c in
                                                     zip(*rows, strict=True))
    collection_inputs = np.array(collection)
    rank, required = controller.pe_rank()
    window = {"order": controller.pe_order, "rank": rank, "required": required,
              "persistently_exciting": rank >= required, "rest_skips": controller.rest_skips}
    return ClosedLoopLog(time, state, ref, u, success.astype(bool), solve, qp, work,
                         collection_inputs, controller.build_time,
                         excitation_report(collection_inputs, controller.pe_order), window)
