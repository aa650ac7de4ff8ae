"""The Hankel methods in the paper's full form (3c): decision alpha over the data columns.

:func:`build_kideepc` (Hankel on (u, x_dyn), kinematics (3d)) and :func:`build_deepc` (Hankel
on u and the full state); conventions in :mod:`~kideepc_ros.core.problems`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .config import ControllerSettings
from .data import hankel
from .dimensions import kinematics_rule
from .model import N_DYN, N_INPUT, N_KIN, N_STATE, rollout_kinematics
from .problems import Problem, StepData, cost_weights, hankel_bounds


def build_kideepc(settings: ControllerSettings) -> Problem:
    """KiDeePC (3a)-(3h): Hankel on (u, x_dyn), kinematics (3d) from the measured pose.

    Decision ``w = alpha`` (T - L + 1). Predicted ``u = H_u,f alpha``, ``x_dyn,k =
    H_x,k alpha`` for k = 1..N-1, ``x_dyn,0`` = measurement (3b); poses by the unicycle model.
    """
    n_ini, horizon, window = settings.t_ini, settings.horizon, settings.window
    columns = settings.data_length - window + 1
    sqrt_q, sqrt_r = cost_weights(settings)
    alpha = ca.MX.sym("alpha", columns)
    p_hu = ca.MX.sym("H_u", N_INPUT * window, columns)
    p_hx = ca.MX.sym("H_xdyn", N_DYN * window, columns)
    p_u_ini = ca.MX.sym("u_ini", N_INPUT * n_ini)
    p_x_ini = ca.MX.sym("xdyn_ini", N_DYN * (n_ini + 1))
    p_pose = ca.MX.sym("pose0", N_KIN)
    p_ref = ca.MX.sym("ref", N_KIN, horizon)
    p = ca.vertcat(ca.vec(p_hu), ca.vec(p_hx), p_u_ini, p_x_ini, p_pose, ca.vec(p_ref))

    u_rows = ca.mtimes(p_hu, alpha)
    x_rows = ca.mtimes(p_hx, alpha)
    u_ini_pred, u_future = u_rows[: N_INPUT * n_ini], u_rows[N_INPUT * n_ini:]
    n_x_ini = N_DYN * (n_ini + 1)
    x_ini_pred, x_future = x_rows[:n_x_ini], x_rows[n_x_ini:]
    x_dyn0 = p_x_ini[-N_DYN:]
    x_dyn = ca.horzcat(x_dyn0, ca.reshape(x_future, N_DYN, horizon - 1))
    poses = rollout_kinematics(p_pose, x_dyn, settings.sample_time, kinematics_rule(settings))
    u_seq = ca.reshape(u_future, N_INPUT, horizon)
    slack = x_ini_pred - p_x_ini

    residual = ca.vertcat(
        ca.vec(ca.diag(sqrt_q) @ (poses - p_ref)),
        ca.vec(ca.diag(sqrt_r) @ u_seq),
        np.sqrt(settings.lambda_alpha) * alpha,
        np.sqrt(settings.lambda_sigma) * slack,
    )
    constraints = ca.vertcat(u_ini_pred - p_u_ini, ca.sum1(alpha) - 1.0, u_future, x_future)
    lbg, ubg = hankel_bounds(settings)
    plan = ca.Function("plan", [alpha, p],
                       [u_seq, x_dyn, ca.horzcat(p_pose, poses), ca.norm_2(slack)],
                       ["w", "p"], ["u", "x_dyn", "poses", "slack_norm"])

    def pack(data: StepData) -> np.ndarray:
        if data.columns is None:
            hu = hankel(data.hankel_inputs, window)
            hx = hankel(data.hankel_states[:, N_KIN:], window)
        else:
            hu, hx = data.columns.inputs, data.columns.state_rows(slice(N_KIN, N_STATE))
        return np.concatenate([
            hu.ravel(order="F"), hx.ravel(order="F"), data.past_inputs.ravel(),
            data.past_states[:, N_KIN:].ravel(), data.past_states[-1, :N_KIN],
            data.reference.ravel(),
        ])

    return Problem("kideepc", alpha, p, residual, constraints, lbg, ubg,
                   np.full(columns, -np.inf), np.full(columns, np.inf), plan, pack,
                   np.full(columns, 1.0 / columns), hankel_depth=window)


def build_deepc(settings: ControllerSettings) -> Problem:
    """Conventional DeePC: Hankel on u and the full state [p_x, p_y, theta, v, omega].

    Same cost, slack, affine constraint (3f) and bounds as KiDeePC, no kinematic propagation:
    the predicted poses are Hankel rows too, so the problem is a QP. The state needs the pose
    at k = N for the cost, so its Hankel is one sample deeper (L + 1) and both use T - L
    columns.
    """
    n_ini, horizon, window = settings.t_ini, settings.horizon, settings.window
    columns = settings.data_length - window
    sqrt_q, sqrt_r = cost_weights(settings)
    alpha = ca.MX.sym("alpha", columns)
    p_hu = ca.MX.sym("H_u", N_INPUT * window, columns)
    p_hy = ca.MX.sym("H_x", N_STATE * (window + 1), columns)
    p_u_ini = ca.MX.sym("u_ini", N_INPUT * n_ini)
    p_y_ini = ca.MX.sym("x_ini", N_STATE * (n_ini + 1))
    p_ref = ca.MX.sym("ref", N_KIN, horizon)
    p = ca.vertcat(ca.vec(p_hu), ca.vec(p_hy), p_u_ini, p_y_ini, ca.vec(p_ref))

    u_rows = ca.mtimes(p_hu, alpha)
    y_rows = ca.mtimes(p_hy, alpha)
    u_ini_pred, u_future = u_rows[: N_INPUT * n_ini], u_rows[N_INPUT * n_ini:]
    n_y_ini = N_STATE * (n_ini + 1)
    slack = y_rows[:n_y_ini] - p_y_ini
    y_future = ca.reshape(y_rows[n_y_ini:], N_STATE, horizon)
    poses = y_future[:N_KIN, :]
    x_dyn_future = y_future[N_KIN:, :]
    u_seq = ca.reshape(u_future, N_INPUT, horizon)

    residual = ca.vertcat(
        ca.vec(ca.diag(sqrt_q) @ (poses - p_ref)),
        ca.vec(ca.diag(sqrt_r) @ u_seq),
        np.sqrt(settings.lambda_alpha) * alpha,
        np.sqrt(settings.lambda_sigma) * slack,
    )
    constraints = ca.vertcat(u_ini_pred - p_u_ini, ca.sum1(alpha) - 1.0, u_future,
                             ca.vec(x_dyn_future[:, : horizon - 1]))
    lbg, ubg = hankel_bounds(settings)
    pose0 = p_y_ini[-N_STATE:-N_DYN]
    x_dyn0 = p_y_ini[-N_DYN:]
    plan = ca.Function("plan", [alpha, p],
                       [u_seq, ca.horzcat(x_dyn0, x_dyn_future[:, : horizon - 1]),
                        ca.horzcat(pose0, poses), ca.norm_2(slack)],
                       ["w", "p"], ["u", "x_dyn", "poses", "slack_norm"])

    def pack(data: StepData) -> np.ndarray:
        if data.columns is None:
            hu = hankel(data.hankel_inputs[:-1], window)
            hy = hankel(data.hankel_states, window + 1)
        else:
            hu, hy = data.columns.inputs, data.columns.states
        return np.concatenate([
            hu.ravel(order="F"), hy.ravel(order="F"), data.past_inputs.ravel(),
            data.past_states.ravel(), data.reference.ravel(),
        ])

    return Problem("deepc", alpha, p, residual, constraints, lbg, ubg,
                   np.full(columns, -np.inf), np.full(columns, np.inf), plan, pack,
                   np.full(columns, 1.0 / columns), hankel_depth=window + 1)
