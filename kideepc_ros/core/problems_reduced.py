"""The Hankel methods in the reduced form: decision z in the rank-r basis of the data.

:func:`build_kideepc_reduced` and :func:`build_deepc_reduced` build a
:class:`~kideepc_ros.core.problems.ReducedStructure` and its symbolic problem (the form is
explained in :mod:`~kideepc_ros.core.problems`).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .buffered_function import BufferedFunction
from .config import ControllerSettings
from .dimensions import kinematics_rule, reduced_rank
from .hankel_basis import HankelBasis
from .input_disturbance import InputDisturbance
from .model import N_DYN, N_INPUT, N_KIN, N_STATE, rollout_kinematics
from .pose_residual import PoseResidual
from .problems import (
    Problem,
    ReducedStructure,
    SlackWeight,
    StepData,
    cost_weights,
    hankel_bounds,
)


def _reduced_problem(name: str, settings: ControllerSettings, structure: ReducedStructure,
                     n_rows: int, lbg: np.ndarray, ubg: np.ndarray, n_p_nl: int,
                     plan_outputs) -> Problem:
    """The symbolic problem of a :class:`ReducedStructure` (for IPOPT, the plan, checks)."""
    rank = structure.rank
    z = ca.MX.sym("z", rank)
    p_b = ca.MX.sym("B", n_rows, rank)
    p_m = ca.MX.sym("M_inv", rank, rank)
    p_nl = ca.MX.sym("p_nl", n_p_nl)
    p_lin = ca.MX.sym("lin_offset", structure.lin_rows.size)
    p_con = ca.MX.sym("con_offset", structure.con_rows.size)
    p_w = ca.MX.sym("lin_weights", structure.lin_rows.size)
    p = ca.vertcat(ca.vec(p_b), ca.vec(p_m), p_nl, p_lin, p_con, p_w)
    g = ca.mtimes(p_b, z)
    parts = []
    if structure.nl is not None:
        parts.append(structure.nl.call([g[structure.nl_rows.tolist()], p_nl])[0])
    parts.append(p_w * (g[structure.lin_rows.tolist()] - p_lin))
    residual = ca.vertcat(*parts)
    constraints = g[structure.con_rows.tolist()] - p_con
    u_seq, x_dyn, poses, slack = plan_outputs(g, p_nl, p_lin)
    plan = ca.Function("plan", [z, p], [u_seq, x_dyn, poses, ca.norm_2(slack)],
                       ["w", "p"], ["u", "x_dyn", "poses", "slack_norm"])
    g_sym = ca.MX.sym("g", n_rows)
    plan_g = ca.Function("plan_g", [g_sym, p_nl, p_lin],
                         [ca.densify(e) for e in plan_outputs(g_sym, p_nl, p_lin)[:3]]
                         + [ca.norm_2(plan_outputs(g_sym, p_nl, p_lin)[3])])
    structure.g_plan = BufferedFunction(plan_g.expand())
    return Problem(name, z, p, residual, constraints, lbg, ubg, np.full(rank, -np.inf),
                   np.full(rank, np.inf), plan, structure.pack, np.zeros(rank),
                   hankel_depth=structure.basis.x_depth, lifted=structure,
                   quadratic=settings.lambda_alpha * p_m)


def build_kideepc_reduced(settings: ControllerSettings) -> Problem:
    """KiDeePC in the reduced form: decision ``z`` (r), prediction ``g = B z``.

    Rows of g: ``u`` (L samples x 2), ``x_dyn`` (L x 2), 1. Everything of (3a)-(3h) is
    written in g's rows as in :func:`build_kideepc`: ``u_k`` (k = 0..N-1) and ``x_dyn,k``
    (k = 1..N-1) are future rows, ``x_dyn,0`` is the measurement (3b), poses come from the
    unicycle model (3d), the slack sits on the initial-window state rows, (3e) pins the
    initial-window input rows, (3f) pins the last row to 1, (3g) bounds future rows.
    """
    n_ini, horizon, window = settings.t_ini, settings.horizon, settings.window
    rank = reduced_rank(settings)
    sqrt_q, sqrt_r = cost_weights(settings)
    n_rows = 4 * window + 1
    x0 = 2 * window
    u_ini = np.arange(0, N_INPUT * n_ini)
    u_future = np.arange(N_INPUT * n_ini, N_INPUT * window)
    x_ini = np.arange(x0, x0 + N_DYN * (n_ini + 1))
    x_future = np.arange(x0 + N_DYN * (n_ini + 1), x0 + N_DYN * window)
    one = np.array([n_rows - 1])

    x_now = x0 + N_DYN * n_ini + np.arange(N_DYN)  # rows of x_dyn at k = 0
    fitted = settings.initial_velocity == "fitted"
    nl_rows = np.concatenate([x_now, x_future])
    xf = ca.SX.sym("x_k", nl_rows.size)
    # p_nl: x_dyn,0, the pose at k = 0, the reference k = 1..N, and what the input-
    # disturbance estimate adds to x_dyn,1..N-1 (input_disturbance; zero without it).
    offset_at = N_DYN + N_KIN + N_KIN * horizon
    p_nl = ca.SX.sym("p_nl", offset_at + x_future.size)
    x_dyn0 = xf[:N_DYN] if fitted else p_nl[:N_DYN]
    pose0 = p_nl[N_DYN:N_DYN + N_KIN]
    ref = ca.reshape(p_nl[N_DYN + N_KIN:offset_at], N_KIN, horizon)
    x_dyn = ca.horzcat(x_dyn0, ca.reshape(xf[N_DYN:] + p_nl[offset_at:], N_DYN, horizon - 1))
    poses = rollout_kinematics(pose0, x_dyn, settings.sample_time, kinematics_rule(settings))
    r_nl = ca.vec(ca.diag(sqrt_q) @ (poses - ref))
    nl = ca.Function("pose_residual", [xf, p_nl], [r_nl])
    pose = PoseResidual(horizon, settings.sample_time, kinematics_rule(settings), sqrt_q,
                        fitted)

    lin_rows = np.concatenate([u_future, x_ini])
    lin_weights = np.concatenate([np.tile(sqrt_r, horizon),
                                  np.full(x_ini.size, np.sqrt(settings.lambda_sigma))])
    con_rows = np.concatenate([u_ini, one, u_future, x_future])
    lbg, ubg = hankel_bounds(settings)
    zeros_lin, zeros_con = np.zeros(u_future.size), np.zeros(u_future.size + x_future.size)

    no_offset = np.zeros(x_future.size)

    def fill(data: StepData):
        measured = data.past_states[-1]
        return (np.concatenate([measured[N_KIN:], measured[:N_KIN], data.reference.ravel(),
                                no_offset]),
                np.concatenate([zeros_lin, data.past_states[:, N_KIN:].ravel()]),
                np.concatenate([data.past_inputs.ravel(), [1.0], zeros_con]))

    # Regression basis: every row from the inputs, the state at k = 0 (the current
    # measurement's sample) and the affine 1: exactly m L + n + 1 regressors.
    regressors = (np.concatenate([np.arange(N_INPUT * window), x_ini, one])
                  if settings.basis_estimate != "pca" and rank == x_ini.size + 2 * window + 1
                  else None)
    causal = None
    if regressors is not None and settings.basis_estimate != "regression":
        # x_dyn at k = 1..N-1 is regressed on the inputs before k only.
        steps = np.arange(x_future.size) // N_DYN + 1
        causal = np.ones((x_future.size, regressors.size), dtype=bool)
        causal[:, : N_INPUT * window] = (
            np.arange(N_INPUT * window)[None, :] < N_INPUT * (n_ini + steps)[:, None])
    basis = HankelBasis(window, window, np.arange(N_KIN, N_STATE), rank,
                        settings.basis_refresh, settings.basis_gap,
                        settings.basis_tracking == "on", np.concatenate([u_ini, one]),
                        regressors, causal)
    basis.min_rank = min(rank, 2 * window + N_DYN + 1)  # the order is at least x_dyn's
    structure = ReducedStructure(basis, rank, settings.lambda_alpha, nl, nl_rows,
                                 lin_rows, lin_weights, con_rows, fill, pose)
    if regressors is not None and settings.lambda_sigma_max > settings.lambda_sigma:
        structure.slack = SlackWeight(u_future.size + np.arange(x_ini.size),
                                      settings.lambda_sigma, settings.lambda_sigma_max,
                                      settings.lambda_sigma_variance)
    if regressors is not None and settings.disturbance_gain > 0.0:
        # The regression predicts exactly the rows that are not regressors: x_future.
        assert np.array_equal(np.setdiff1d(np.arange(n_rows), regressors), x_future)
        structure.disturbance = InputDisturbance(
            settings.disturbance_gain, 0.5 * (np.array(settings.u_max) - settings.u_min),
            N_INPUT * window, revised=settings.clock_mode == "wall")

    def plan_outputs(g, p_nl_sym, p_lin):
        x_dyn_now = g[x_now.tolist()] if fitted else p_nl_sym[:N_DYN]
        x_dyn_plan = ca.horzcat(x_dyn_now, ca.reshape(g[x_future.tolist()]
                                                      + p_nl_sym[offset_at:],
                                                      N_DYN, horizon - 1))
        pose0_sym = p_nl_sym[N_DYN:N_DYN + N_KIN]
        poses_plan = rollout_kinematics(pose0_sym, x_dyn_plan, settings.sample_time,
                                        kinematics_rule(settings))
        slack = g[x_ini.tolist()] - p_lin[u_future.size:]
        return (ca.reshape(g[u_future.tolist()], N_INPUT, horizon), x_dyn_plan,
                ca.horzcat(pose0_sym, poses_plan), slack)

    return _reduced_problem("kideepc", settings, structure, n_rows, lbg, ubg,
                            int(p_nl.numel()), plan_outputs)


def build_deepc_reduced(settings: ControllerSettings) -> Problem:
    """Conventional DeePC in the reduced form: rows of g are ``u`` (L x 2), the full state
    (L + 1 samples x 5) and 1. The residual is affine in g, so the problem is a QP in z."""
    n_ini, horizon, window = settings.t_ini, settings.horizon, settings.window
    rank = reduced_rank(settings)
    sqrt_q, sqrt_r = cost_weights(settings)
    n_rows = 2 * window + N_STATE * (window + 1) + 1
    y0 = 2 * window
    u_ini = np.arange(0, N_INPUT * n_ini)
    u_future = np.arange(N_INPUT * n_ini, N_INPUT * window)
    y_ini = np.arange(y0, y0 + N_STATE * (n_ini + 1))
    future = y0 + N_STATE * (n_ini + 1) + N_STATE * np.arange(horizon)[:, None]  # k = 1..N
    pose_rows = (future + np.arange(N_KIN)).ravel()
    dyn_rows = (future[: horizon - 1] + np.arange(N_KIN, N_STATE)).ravel()
    one = np.array([n_rows - 1])
    lin_rows = np.concatenate([pose_rows, u_future, y_ini])
    lin_weights = np.concatenate([np.tile(sqrt_q, horizon), np.tile(sqrt_r, horizon),
                                  np.full(y_ini.size, np.sqrt(settings.lambda_sigma))])
    con_rows = np.concatenate([u_ini, one, u_future, dyn_rows])
    lbg, ubg = hankel_bounds(settings)
    zeros_u, zeros_con = np.zeros(u_future.size), np.zeros(u_future.size + dyn_rows.size)

    def fill(data: StepData):
        return (np.zeros(0),
                np.concatenate([data.reference.ravel(), zeros_u, data.past_states.ravel()]),
                np.concatenate([data.past_inputs.ravel(), [1.0], zeros_con]))

    if settings.basis_estimate in ("regression", "causal"):
        raise ValueError(f"basis_estimate: {settings.basis_estimate} needs an LTI behaviour "
                         "(KiDeePC); "
                         "DeePC's full state is nonlinear")
    basis = HankelBasis(window, window + 1, np.arange(N_STATE), rank, settings.basis_refresh,
                        settings.basis_gap, settings.basis_tracking != "off",
                        np.concatenate([u_ini, one]))
    structure = ReducedStructure(basis, rank, settings.lambda_alpha, None, np.zeros(0, int),
                                 lin_rows, lin_weights, con_rows, fill)
    n_pose = pose_rows.size + u_future.size
    y_future_rows = np.arange(future[0, 0], future[0, 0] + N_STATE * horizon)

    def plan_outputs(g, p_nl_sym, p_lin):
        y_ini_measured = p_lin[n_pose:]
        y_future = ca.reshape(g[y_future_rows.tolist()], N_STATE, horizon)
        x_dyn_plan = ca.horzcat(y_ini_measured[-N_DYN:], y_future[N_KIN:, : horizon - 1])
        poses_plan = ca.horzcat(y_ini_measured[-N_STATE:-N_DYN], y_future[:N_KIN, :])
        slack = g[y_ini.tolist()] - y_ini_measured
        return (ca.reshape(g[u_future.tolist()], N_INPUT, horizon), x_dyn_plan, poses_plan,
                slack)

    return _reduced_problem("deepc", settings, structure, n_rows, lbg, ubg, 0, plan_outputs)
