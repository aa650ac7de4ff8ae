"""Problems and solvers: the RTI QP and IPOPT agree, DeePC is solved by one QP, the
problems are built once."""

import copy
import functools

import casadi as ca
import numpy as np
import pytest
from solver_helpers import caught_step

from kideepc_ros.core.builders import build_problem
from kideepc_ros.core.controller import RecedingHorizonController
from kideepc_ros.core.params import load_controller_settings, load_sim_settings
from kideepc_ros.core.plants import make_plant
from kideepc_ros.core.reduced_rti_solver import ReducedRtiSolver
from kideepc_ros.core.solvers import IpoptSolver, RtiSolver


@functools.cache
def _caught(method: str, tracking_steps: int):
    """Run a short closed loop; (settings, controller, the StepData and warm start of the next
    step), caught on their way into the solver. Once a method: the loop is deterministic."""
    settings = load_controller_settings(overrides={"method": method})
    controller, data, w0 = caught_step(settings, tracking_steps)
    return settings, controller, data, w0


def _step_data(method: str, tracking_steps: int = 30):
    """:func:`_caught`, with a copy of the StepData and warm start for the caller to use."""
    settings, controller, data, w0 = _caught(method, tracking_steps)
    return settings, controller, copy.deepcopy(data), w0.copy()


@functools.cache
def _ipopt_solution(method: str):
    """IPOPT's solution of :func:`_step_data`'s step (the reference the RTI solvers meet)."""
    _, controller, data, w0 = _step_data(method)
    return IpoptSolver(controller.problem, max_iterations=200, max_wall_time=30.0).solve(w0,
                                                                                        data)


@pytest.mark.parametrize("method", ["kideepc", "deepc", "nmpc"])
def test_gauss_newton_converges_to_the_ipopt_solution(method):
    settings, controller, data, w0 = _step_data(method)
    problem = controller.problem
    rti = RtiSolver(problem, "daqp")
    exact = _ipopt_solution(method)
    assert exact.success, exact.status
    gauss_newton = rti.solve(w0, data, iterations=8)
    assert gauss_newton.success, gauss_newton.status
    plan = problem.plan
    u_exact = np.asarray(plan(exact.w, exact.parameters)[0])
    u_gn = np.asarray(plan(gauss_newton.w, gauss_newton.parameters)[0])
    np.testing.assert_allclose(u_gn, u_exact, atol=2e-4)
    # Constraints hold at the RTI solution.
    g = np.asarray(ca.Function("g", [problem.w, problem.p], [problem.constraints])(
        gauss_newton.w, gauss_newton.parameters)).ravel()
    assert np.all(g >= problem.lbg - 1e-6) and np.all(g <= problem.ubg + 1e-6)


@pytest.mark.parametrize("method", ["kideepc", "deepc"])
@pytest.mark.parametrize("hessian", ["exact", "gauss_newton"])
def test_reduced_solver_converges_to_the_ipopt_solution(method, hessian):
    # The reduced solver evaluates the residual and its derivatives in numpy, IPOPT the
    # symbolic problem: both must be the same problem (and both converge to its solution).
    settings, controller, data, w0 = _step_data(method)
    problem = controller.problem
    solver = ReducedRtiSolver(problem, "daqp", hessian)
    fast = solver.solve(w0, data, iterations=8)
    assert fast.success, fast.status
    exact = _ipopt_solution(method)
    assert exact.success, exact.status
    parameters = problem.parameters(data)
    np.testing.assert_allclose(np.asarray(problem.plan(fast.w, parameters)[0]),
                               np.asarray(problem.plan(exact.w, exact.parameters)[0]),
                               atol=2e-4)
    if method == "kideepc" and hessian == "exact":
        assert solver.exact_steps == 8


def test_one_qp_solves_deepc_exactly():
    settings, controller, data, w0 = _step_data("deepc")
    rti = RtiSolver(controller.problem, "daqp")
    one = rti.solve(w0, data, iterations=1)
    two = rti.solve(one.w, data, iterations=1)
    plan = controller.problem.plan
    # A second Gauss-Newton step from the solution barely moves: the residual is affine.
    # (Not to 1e-9: the Hessian's condition number is about 1e14 with the paper's weights.)
    np.testing.assert_allclose(np.asarray(plan(one.w, one.parameters)[0]),
                               np.asarray(plan(two.w, two.parameters)[0]), atol=2e-4)


@pytest.mark.parametrize("qp_solver", ["qpoases", "osqp"])
def test_other_qp_solvers_agree_with_daqp(qp_solver):
    settings, controller, data, w0 = _step_data("kideepc")
    reference = RtiSolver(controller.problem, "daqp").solve(w0, data, 1)
    other = RtiSolver(controller.problem, qp_solver).solve(w0, data, 1)
    assert other.success, other.status
    plan = controller.problem.plan
    np.testing.assert_allclose(np.asarray(plan(other.w, other.parameters)[0]),
                               np.asarray(plan(reference.w, reference.parameters)[0]),
                               atol=1e-3)


def test_kideepc_hankel_only_on_velocities_and_inputs():
    settings = load_controller_settings(overrides={"hankel_form": "full"})
    problem = build_problem(settings)
    columns = settings.data_length - settings.window + 1
    assert problem.n_w == columns
    # Parameters: H_u, H_xdyn (2L x M each), u_ini, x_dyn_ini, pose, reference.
    expected = (2 * 2 * settings.window * columns + 2 * settings.t_ini
                + 2 * (settings.t_ini + 1) + 3 + 3 * settings.horizon)
    assert int(problem.p.numel()) == expected


@pytest.mark.parametrize("method", ["kideepc", "deepc"])
def test_reduced_problem_size_does_not_depend_on_the_data_length(method):
    sizes = set()
    for data_length in (150, 600, 2000):
        settings = load_controller_settings(overrides={"method": method,
                                                       "data_length": data_length})
        problem = build_problem(settings)
        rows = 4 * settings.window + 1 if method == "kideepc" else 7 * settings.window + 6
        rank = 2 * settings.window + 2 * (settings.t_ini + 1) + 1 if method == "kideepc" else 99
        assert problem.n_w == rank
        # p holds the basis (rows x r) and the metric factor (r x r), never the Hankel.
        assert int(problem.p.numel()) >= rows * rank + rank * rank
        sizes.add((problem.n_w, int(problem.p.numel()), int(problem.constraints.numel()),
                   int(problem.residual.numel())))
    assert len(sizes) == 1


def test_problems_are_not_rebuilt_in_the_loop(monkeypatch):
    settings = load_controller_settings()
    controller = RecedingHorizonController(settings)
    plant = make_plant(load_sim_settings())
    built = []
    for name in ("Function", "conic", "nlpsol"):
        real = getattr(ca, name)
        monkeypatch.setattr(ca, name, lambda *a, _real=real, _name=name, **k:
                            built.append(_name) or _real(*a, **k))
    results = []
    for _ in range(settings.data_length + 20):
        results.append(controller.step(plant.measure()))
        plant.step(results[-1].u)
    assert sum(result.solved for result in results) == 20
    assert built == []


def test_osqp_on_the_full_form_warns_and_qpoases_is_quiet(capfd):
    settings = load_controller_settings(overrides={"hankel_form": "full", "qp_solver": "osqp"})
    with pytest.warns(RuntimeWarning, match="'qp_solver' = osqp"):
        RecedingHorizonController(settings)
    capfd.readouterr()
    _, controller, data, w0 = _step_data("kideepc")
    RtiSolver(controller.problem, "qpoases").solve(w0, data, 1)
    assert "qpOASES" not in capfd.readouterr().out
