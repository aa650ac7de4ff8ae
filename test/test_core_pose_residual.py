"""The reduced form's pose residual in closed form agrees with CasADi's symbolic one."""

import casadi as ca
import numpy as np
import pytest

from kideepc_ros.core.builders import build_problem
from kideepc_ros.core.dimensions import kinematics_rule
from kideepc_ros.core.params import load_controller_settings
from kideepc_ros.core.pose_residual import PoseResidual


@pytest.mark.parametrize("rule", ["euler", "trapezoidal"])
@pytest.mark.parametrize("initial_velocity", ["measured", "fitted"])
def test_value_gradient_and_hessians_match_casadi(rule, initial_velocity):
    settings = load_controller_settings(overrides={"kinematics": rule,
                                                   "initial_velocity": initial_velocity})
    symbolic = build_problem(settings).lifted.nl  # (x, p_nl) -> r, as IPOPT sees it
    horizon, rank = settings.horizon, 73
    x = ca.SX.sym("x", 2 * horizon)
    p = ca.SX.sym("p", symbolic.size1_in(1))
    r = symbolic(x, p)
    reference = ca.Function("reference", [x, p], [r, ca.jacobian(r, x),
                                                 ca.hessian(0.5 * ca.dot(r, r), x)[0]])
    rng = np.random.default_rng(3)
    basis = 0.1 * rng.standard_normal((2 * horizon, rank))
    velocities = basis @ rng.standard_normal(rank)
    # The tail of p_nl: what the input-disturbance estimate adds to x_dyn,1..N-1; the
    # numpy residual gets it added to the velocities instead (as the RTI solver does).
    offset = 0.05 * rng.standard_normal(2 * (horizon - 1))
    parameters = np.concatenate([[0.3, 0.1], [1.0, 2.0, 0.7],
                                 rng.standard_normal(3 * horizon), offset])
    assert parameters.size == symbolic.size1_in(1)
    value, jacobian, hessian = (np.asarray(v) for v in reference(velocities, parameters))
    jacobian_z = jacobian @ basis

    pose = PoseResidual(horizon, settings.sample_time, kinematics_rule(settings),
                        np.sqrt(settings.q_weights), initial_velocity == "fitted")
    pose.use_basis(basis)
    shifted = velocities + np.concatenate([[0.0, 0.0], offset])
    residual, gradient = pose.evaluate(shifted, parameters)
    np.testing.assert_allclose(residual, value.ravel(), atol=1e-12)
    np.testing.assert_allclose(pose.value(shifted, parameters), value.ravel(), atol=1e-12)
    np.testing.assert_allclose(gradient, jacobian_z.T @ value.ravel(), atol=1e-11)
    np.testing.assert_allclose(pose.hessian(curvature=False), jacobian_z.T @ jacobian_z,
                               atol=1e-11)
    exact = basis.T @ hessian @ basis
    assert np.max(np.abs(exact - jacobian_z.T @ jacobian_z)) > 1e-3  # curvature matters
    np.testing.assert_allclose(pose.hessian(curvature=True), exact, atol=1e-11)
