"""Model-based NMPC problems: the nominal lags, the true plant's model, an identified one.

Single shooting over the inputs, with the same cost (3a) and bounds (3g) as the Hankel
methods; conventions in :mod:`~kideepc_ros.core.problems`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .config import ControllerSettings
from .dimensions import kinematics_rule
from .identification import MAX_DELAY, ArxModel
from .model import (
    N_DYN,
    N_INPUT,
    N_KIN,
    N_STATE,
    UnicycleModel,
    VelocityLagDynamics,
    f_kin,
    rollout_kinematics,
)
from .plants.analytic import Drive
from .problems import ModelSlot, Problem, StepData, bound_rows, cost_weights


def build_nmpc(settings: ControllerSettings) -> Problem:
    """Model-based NMPC with the true plant model: the bound no data-driven method beats.

    Decision ``w = u_0..u_{N-1}`` (2N, single shooting), same cost (3a) and bounds (3g).
    The model follows ``kinematics``: ``euler`` is the paper's Euler-stepped plant (the sim
    clock); ``trapezoidal`` (the wall clock, where the robot moves continuously) takes the
    velocity lags' exact solution over each sample and the poses by the trapezoidal rule.
    """
    horizon = settings.horizon
    sqrt_q, sqrt_r = cost_weights(settings)
    model = UnicycleModel(VelocityLagDynamics(settings.sample_time, settings.model_tau_v,
                                              settings.model_tau_omega))
    w = ca.MX.sym("u", N_INPUT * horizon)
    u_seq = ca.reshape(w, N_INPUT, horizon)
    p_x0 = ca.MX.sym("x0", N_STATE)
    p_ref = ca.MX.sym("ref", N_KIN, horizon)
    p = ca.vertcat(p_x0, ca.vec(p_ref))
    if kinematics_rule(settings) == "euler":  # the paper's Euler-stepped plant, exactly
        states = [p_x0]
        for k in range(horizon):
            states.append(model.step(states[-1], u_seq[:, k]))
        trajectory = ca.horzcat(*states)  # (5, N + 1), k = 0..N
    else:
        # A robot that moves continuously (the wall clock): the lags solved exactly over
        # each held command, the poses by the same second-order rule as KiDeePC's (3d).
        decay = ca.DM([np.exp(-settings.sample_time / settings.model_tau_v),
                       np.exp(-settings.sample_time / settings.model_tau_omega)])
        velocities = [p_x0[N_KIN:]]
        for k in range(horizon):
            velocities.append(u_seq[:, k] + decay * (velocities[-1] - u_seq[:, k]))
        x_dyn = ca.horzcat(*velocities)  # (2, N + 1)
        poses = rollout_kinematics(p_x0[:N_KIN], x_dyn, settings.sample_time,
                                   "trapezoidal")[:, :horizon]
        trajectory = ca.vertcat(ca.horzcat(p_x0[:N_KIN], poses), x_dyn)
    poses = trajectory[:N_KIN, 1:]
    residual = ca.vertcat(ca.vec(ca.diag(sqrt_q) @ (poses - p_ref)),
                          ca.vec(ca.diag(sqrt_r) @ u_seq))
    constraints = ca.vec(trajectory[N_KIN:, 1:horizon])
    lbg, ubg = bound_rows(settings.x_dyn_min, settings.x_dyn_max, horizon - 1)
    lbw, ubw = bound_rows(settings.u_min, settings.u_max, horizon)
    plan = ca.Function("plan", [w, p],
                       [u_seq, trajectory[N_KIN:, :horizon], trajectory[:N_KIN, :],
                        ca.MX(0.0)], ["w", "p"], ["u", "x_dyn", "poses", "slack_norm"])

    def pack(data: StepData) -> np.ndarray:
        return np.concatenate([data.past_states[-1], data.reference.ravel()])

    return Problem("nmpc", w, p, residual, constraints, lbg, ubg, lbw, ubw, plan, pack,
                   np.zeros(N_INPUT * horizon), shift_decision=True)


def build_model_nmpc(settings: ControllerSettings, drive: Drive | None = None,
                     delay: int = 0) -> Problem:
    """NMPC with a model other than the nominal lags: the true plant's or an identified one.

    ``drive`` given: the true model, the plant's :class:`~kideepc_ros.core.plants.Drive`
    behind ``delay`` samples, stepped exactly as the lock-stepped plant is (Euler of Ts); its
    internal state at k = 0 is reconstructed from the last two measured samples
    (:meth:`Drive.internal_state`). ``drive`` None: the identified ARX model
    (:mod:`~kideepc_ros.core.identification`) whose parameters sit in ``p`` and are set
    through :attr:`Problem.model` after the collection. Decision, cost and bounds are
    :func:`build_nmpc`'s; poses by ``kinematics`` as there.
    """
    horizon, ts, lag = settings.horizon, settings.sample_time, MAX_DELAY
    sqrt_q, sqrt_r = cost_weights(settings)
    identified = drive is None
    size = 2 if identified else drive.size
    if not identified and delay > settings.t_ini:
        raise ValueError(f"a {delay}-sample delay needs t_ini >= {delay}")
    past = lag if identified else delay
    w = ca.MX.sym("u", N_INPUT * horizon)
    u_seq = ca.reshape(w, N_INPUT, horizon)
    p_x0 = ca.MX.sym("x0", N_STATE)
    p_internal = ca.MX.sym("internal", size - N_DYN)
    p_past = ca.MX.sym("u_past", N_INPUT, past)  # u_{-past..-1}
    n_model = 6 + 2 * (lag + 1)
    p_model = ca.MX.sym("model", n_model if identified else 0)
    p_ref = ca.MX.sym("ref", N_KIN, horizon)
    p = ca.vertcat(p_x0, p_internal, ca.vec(p_past), p_model, ca.vec(p_ref))
    inputs = ca.horzcat(p_past, u_seq)  # column j is u_{j - past}
    internal = ca.vertcat(p_x0[N_KIN:], p_internal)
    velocities = [internal[:N_DYN]]
    for k in range(horizon):
        if identified:
            a, b, c = p_model[0:2], p_model[2:4], p_model[4:6]
            weights = ca.reshape(p_model[6:], N_INPUT, lag + 1)
            applied = sum(weights[:, j] * inputs[:, k + past - j] for j in range(lag + 1))
            internal = a * internal + b * applied + c
        else:
            internal = drive.discrete(internal, inputs[:, k + past - delay], ts)
        velocities.append(internal[:N_DYN])
    x_dyn = ca.horzcat(*velocities)  # (2, N + 1), k = 0..N
    rule = kinematics_rule(settings)
    if rule == "euler":
        poses = [p_x0[:N_KIN]]
        for k in range(horizon):
            poses.append(f_kin(poses[-1], x_dyn[:, k], ts))
        poses = ca.horzcat(*poses[1:])
    else:
        poses = rollout_kinematics(p_x0[:N_KIN], x_dyn, ts, rule)[:, :horizon]
    residual = ca.vertcat(ca.vec(ca.diag(sqrt_q) @ (poses - p_ref)),
                          ca.vec(ca.diag(sqrt_r) @ u_seq))
    constraints = ca.vec(x_dyn[:, 1:horizon])
    lbg, ubg = bound_rows(settings.x_dyn_min, settings.x_dyn_max, horizon - 1)
    lbw, ubw = bound_rows(settings.u_min, settings.u_max, horizon)
    plan = ca.Function("plan", [w, p],
                       [u_seq, x_dyn[:, :horizon], ca.horzcat(p_x0[:N_KIN], poses),
                        ca.MX(0.0)], ["w", "p"], ["u", "x_dyn", "poses", "slack_norm"])
    slot = ModelSlot(np.zeros(n_model if identified else 0))
    if identified:  # until identified: the nominal lags, no delay
        slot.values = nominal_arx(settings).parameters(lag)

    def pack(data: StepData) -> np.ndarray:
        measured = data.past_states[-1]
        extra = (np.zeros(0) if identified else
                 drive.internal_state(data.past_states[-2, N_KIN:], measured[N_KIN:],
                                      data.past_inputs[-1 - delay], ts))
        return np.concatenate([measured, extra,
                               data.past_inputs[data.past_inputs.shape[0] - past:].ravel(),
                               slot.values, data.reference.ravel()])

    problem = Problem("nmpc", w, p, residual, constraints, lbg, ubg, lbw, ubw, plan, pack,
                      np.zeros(N_INPUT * horizon), shift_decision=True)
    problem.model = slot if identified else None
    return problem


def nominal_arx(settings: ControllerSettings) -> ArxModel:
    """The nominal lags (``model_tau_*``) as an ARX model: the identified NMPC's start."""
    a = 1.0 - settings.sample_time / np.array([settings.model_tau_v, settings.model_tau_omega])
    return ArxModel(a, 1.0 - a, np.zeros(2), np.zeros(2, int), np.zeros(2))
