"""UGV model: kinematics (1), dynamics (2), Euler step, numpy and CasADi agree."""

import casadi as ca
import numpy as np
import pytest

from kideepc_ros.core.config import SimSettings
from kideepc_ros.core.model import (
    UnicycleModel,
    VelocityLagDynamics,
    f_kin,
    rollout_kinematics,
)
from kideepc_ros.core.plants import make_plant


def test_kinematics_moves_along_heading():
    pose = f_kin(np.array([1.0, 2.0, np.pi / 2]), np.array([0.5, 0.2]), 0.1)
    np.testing.assert_allclose(pose, [1.0, 2.05, np.pi / 2 + 0.02], atol=1e-12)


def test_velocity_lag_converges_to_command_with_time_constant():
    dynamics = VelocityLagDynamics(0.05, 0.3, 0.2)
    x = np.zeros(2)
    for _ in range(6):  # 0.3 s = one tau_v
        x = dynamics(x, np.array([1.0, 1.0]))
    assert x[0] == pytest.approx(1 - (1 - 0.05 / 0.3) ** 6)
    assert x[1] > x[0]  # shorter time constant responds faster


def test_heading_is_not_wrapped():
    model = UnicycleModel()
    x = np.array([0.0, 0.0, 0.0, 0.0, 1.0])
    for _ in range(200):  # 10 s at 1 rad/s
        x = model.step(x, np.array([0.0, 1.0]))
    assert x[2] == pytest.approx(10.0)  # starts at omega = 1 and holds it
    assert x[2] > np.pi


def test_numpy_and_casadi_step_agree():
    model = UnicycleModel()
    x = np.array([0.3, -0.2, 1.1, 0.4, -0.3])
    u = np.array([0.7, -0.5])
    xs, us = ca.SX.sym("x", 5), ca.SX.sym("u", 2)
    step = ca.Function("step", [xs, us], [model.step(xs, us)])
    np.testing.assert_allclose(np.asarray(step(x, u)).ravel(), model.step(x, u), atol=1e-14)


def test_rollout_matches_repeated_kinematics():
    x_dyn = np.column_stack([np.linspace(0.1, 0.5, 8), np.linspace(-0.4, 0.4, 8)])
    poses = rollout_kinematics(np.array([0.0, 0.0, 0.3]), x_dyn, 0.05)
    pose = np.array([0.0, 0.0, 0.3])
    for k in range(8):
        pose = f_kin(pose, x_dyn[k], 0.05)
        np.testing.assert_allclose(poses[k], pose)


def test_trapezoidal_kinematics_follow_a_continuously_moving_robot():
    # The exact real-time plant, sampled every Ts, under a changing command: the rule that
    # uses the mean velocity over each step predicts its poses far better than Euler's.
    plant = make_plant(SimSettings())
    states = [plant.state.copy()]
    for k in range(40):
        plant.advance(0.05, np.array([1.0 if k < 20 else 0.2, 0.8 if k < 10 else -0.5]))
        states.append(plant.state.copy())
    states = np.array(states)
    errors = {}
    for rule in ("euler", "trapezoidal"):
        poses = rollout_kinematics(states[0, :3], states[:-1, 3:], 0.05, rule)
        errors[rule] = np.abs(poses[:-1, :2] - states[1:-1, :2]).max()
    assert errors["trapezoidal"] < 0.1 * errors["euler"], errors
    assert errors["trapezoidal"] < 2e-3
