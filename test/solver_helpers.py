"""What a controller hands its solver: for tests that solve one step with other solvers."""

from __future__ import annotations

import copy

from kideepc_ros.core.config import ControllerSettings
from kideepc_ros.core.controller import RecedingHorizonController
from kideepc_ros.core.params import load_sim_settings
from kideepc_ros.core.plants import make_plant


def caught_step(settings: ControllerSettings, tracking_steps: int):
    """Run the collection and ``tracking_steps`` steps on the paper's plant, then catch the
    next step's warm start and StepData on their way into the solver.

    Returns ``(controller, data, w0)``; the loop is deterministic.
    """
    controller = RecedingHorizonController(settings)
    plant = make_plant(load_sim_settings())
    for _ in range(settings.data_length + tracking_steps):
        plant.step(controller.step(plant.measure()).u)
    caught = {}
    solve = controller.solver.solve

    def spy(w0, data, iterations=1):
        caught.update(w0=w0.copy(), data=copy.deepcopy(data))
        return solve(w0, data, iterations)

    controller.solver.solve = spy
    controller.step(plant.measure())
    controller.solver.solve = solve
    return controller, caught["data"], caught["w0"]
