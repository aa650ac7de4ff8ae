"""The reduced problems' structure (core/problems.py): the slack's weight sized by the data."""

import numpy as np
import pytest

from kideepc_ros.core.config import ConfigError
from kideepc_ros.core.controller import RecedingHorizonController
from kideepc_ros.core.experiment import run_closed_loop
from kideepc_ros.core.metrics import summarize
from kideepc_ros.core.params import load_controller_settings, load_sim_settings
from kideepc_ros.core.plants import make_plant
from kideepc_ros.core.problems import SlackWeight


def test_slack_weight_scales_as_one_over_the_noise_variance_within_its_bounds():
    weight = SlackWeight(np.arange(3), floor=30.0, ceiling=1000.0, variance=1.2e-4)
    assert weight.value(float("nan")) == 30.0  # no fit yet
    assert weight.value(1.2e-4) == pytest.approx(30.0)
    assert weight.value(2.4e-4) == 30.0  # noisier: never below the floor
    assert weight.value(1.2e-5) == pytest.approx(300.0)
    assert weight.value(1e-9) == 1000.0 and weight.value(0.0) == 1000.0


def _weight_after_collection(noise: float, **overrides) -> float | None:
    settings = load_controller_settings(overrides=overrides)
    controller = RecedingHorizonController(settings)
    plant = make_plant(load_sim_settings(overrides={"pose_noise_std": [noise] * 3,
                                                    "twist_noise_std": [noise] * 2}))
    for _ in range(settings.data_length + 2):
        result = controller.step(plant.measure())
        plant.step(result.u)
    lifted = controller.problem.lifted  # None for the full form
    return None if lifted is None else lifted.slack_weight


def test_the_data_sizes_the_slack_weight():
    """By default noise-free data get the ceiling ``lambda_sigma_max`` (100), 1 cm / 0.01
    odometry noise ``lambda_sigma``; ``lambda_sigma_max`` equal to ``lambda_sigma`` keeps
    it fixed, and the paper's full form has no such weight."""
    assert _weight_after_collection(0.0) == pytest.approx(100.0)
    assert _weight_after_collection(0.01) == pytest.approx(30.0)
    assert _weight_after_collection(0.0, lambda_sigma_max=30.0) is None
    assert _weight_after_collection(0.0, hankel_form="full") is None


def test_rti_and_ipopt_solve_the_same_problem_with_a_sized_weight():
    """The weight reaches the symbolic problem as a parameter: IPOPT's plan equals the
    RTI solver's at a weight the problem was not built with."""
    from solver_helpers import caught_step

    from kideepc_ros.core.reduced_rti_solver import ReducedRtiSolver
    from kideepc_ros.core.solvers import IpoptSolver

    settings = load_controller_settings(overrides={"lambda_sigma_max": 1000.0})
    controller, data, w0 = caught_step(settings, 20)
    problem = controller.problem
    assert problem.lifted.slack_weight == pytest.approx(1000.0)
    fast = ReducedRtiSolver(problem, "daqp", "exact").solve(w0, data, 8)
    exact = IpoptSolver(problem, max_iterations=200, max_wall_time=30.0).solve(w0, data)
    assert fast.success and exact.success, (fast.status, exact.status)
    parameters = problem.parameters(data)
    assert parameters[-problem.lifted.lin_weights.size:].max() == pytest.approx(1000 ** 0.5)
    np.testing.assert_allclose(np.asarray(problem.plan(fast.w, parameters)[0]),
                               np.asarray(problem.plan(exact.w, exact.parameters)[0]),
                               atol=2e-4)


def test_lambda_sigma_max_below_lambda_sigma_is_refused():
    with pytest.raises(ConfigError, match="'lambda_sigma_max' = 10.0 must be >= "
                                          "'lambda_sigma' = 30.0"):
        load_controller_settings(overrides={"lambda_sigma_max": 10.0})


def test_noise_free_data_are_fitted_exactly_on_the_second_order_drive():
    """The 20 s loop on the second-order drive: with the weight fixed at 30 the initial
    window's fit is loose and KiDeePC is over 1.25x the true-model NMPC; sized by the
    data's (zero) noise (the default) it comes within 1.1x."""
    sim = load_sim_settings(overrides={"plant": "second_order"})
    fast = {"reference_period": 20.0}

    def error(**overrides):
        return summarize(run_closed_loop(load_controller_settings(
            overrides={**fast, **overrides}), sim, 1500))

    bound = error(method="nmpc", nmpc_model="true")["mean_error_m"]
    sized, fixed = error(), error(lambda_sigma_max=30.0)
    assert sized["solver_failures"] == 0
    assert sized["mean_error_m"] < 1.1 * bound  # 1.051 measured
    assert fixed["mean_error_m"] > 1.25 * bound  # 1.256 measured


def test_a_gap_holds_the_slack_weight_at_its_floor_for_a_fresh_initial_window():
    """After a gap the first T_ini + 1 solves weight the slack at ``lambda_sigma``, then the
    data's weight returns; the RTI solver re-forms its weighted products each time."""
    settings = load_controller_settings(overrides={"lambda_sigma_max": 1000.0})
    controller = RecedingHorizonController(settings)
    plant = make_plant(load_sim_settings())
    lifted = controller.problem.lifted

    def tick():
        result = controller.step(plant.measure())
        plant.step(result.u)
        return result

    for _ in range(settings.data_length + 10):
        tick()
    assert lifted.slack_weight == pytest.approx(1000.0)
    controller.mark_gap()
    weights, products = [], []
    while len(weights) < settings.t_ini + 3:
        result = tick()
        if result.phase == "tracking":
            assert result.slack_weight == lifted.slack_weight  # what the step reports
            assert result.model_order == lifted.basis.active_rank > 0
            weights.append(result.slack_weight)
            products.append(controller.solver._h_lin.trace())
    assert weights == pytest.approx([30.0] * (settings.t_ini + 1) + [1000.0] * 2)
    assert products[settings.t_ini + 1] > 10.0 * products[settings.t_ini]
