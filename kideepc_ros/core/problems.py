"""The finite-horizon problems, each built once as a CasADi least-squares program.

Every problem has the form::

    min_w  ||r(w, p)||^2   s.t.  lbg <= g(w, p) <= ubg,   lbw <= w <= ubw

with the cost (3a) written as a residual ``r`` (so the same definition serves the full IPOPT
solve and the Gauss-Newton real-time iteration) and everything that changes from step to step
(Hankel data, initial window, measured state, reference) in the parameter vector ``p``.

Conventions (horizon N, past window T_ini, L = T_ini + N, data window T):

- A data sample is ``(u_k, x_k)``: the input applied at step k and the state it met.
- At step t the initial window is ``u_{t-T_ini..t-1}`` and ``x_{t-T_ini..t}``: the last T_ini
  pairs plus the current measurement, which (3b) pins at k = 0.
- Predicted inputs are ``u_0..u_{N-1}``; the cost weighs poses ``k = 1..N`` and inputs
  ``k = 0..N-1`` (3a); the state box (3g) is imposed on ``k = 1..N-1`` (the pinned k = 0
  measurement may lie outside it, and bounding it would make the problem infeasible).
- Headings are never wrapped.

The slack sigma of (3c) is kept on the initial-window state rows (T_ini + 1 samples) as
``sqrt(lambda_sigma) (H_ini alpha - x_ini)`` in the residual, i.e. eliminated in closed form.
On the future rows it is dropped: with lambda_sigma = 1e6 against Q = 50 its optimum there is
of order 1e-5 of the prediction and it would only loosen (3c).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .config import ControllerSettings
from .data import ColumnWindow, hankel
from .model import (
    N_DYN,
    N_INPUT,
    N_KIN,
    N_STATE,
    UnicycleModel,
    VelocityLagDynamics,
    rollout_kinematics,
)


@dataclass
class StepData:
    """Everything a problem needs at one step, as numpy arrays.

    Attributes:
        hankel_inputs: u samples for the Hankel matrices, shape (T, 2).
        hankel_states: x samples (full state) for the Hankel matrices, shape (T, 5).
        past_inputs: u_{t-T_ini..t-1}, shape (T_ini, 2).
        past_states: x_{t-T_ini..t}, shape (T_ini + 1, 5); the last row is the measurement.
        reference: x_kin^ref for k = 1..N, shape (N, 3).
        columns: the Hankel columns kept by the controller (trajectories of consecutive
            on-grid samples); None: the Hankel of ``hankel_inputs``/``hankel_states``.
    """

    hankel_inputs: np.ndarray
    hankel_states: np.ndarray
    past_inputs: np.ndarray
    past_states: np.ndarray
    reference: np.ndarray
    columns: ColumnWindow | None = None


@dataclass
class Problem:
    """A built least-squares problem (symbols, bounds, and how to fill ``p``).

    Attributes:
        name: method name.
        w: decision variables (CasADi MX column).
        p: parameters (CasADi MX column).
        residual: ``r(w, p)``; the cost is ``r' r``.
        constraints: ``g(w, p)``.
        lbg, ubg: bounds on ``g``, numpy (n_g,).
        lbw, ubw: bounds on ``w``, numpy (n_w,).
        plan: CasADi Function ``(w, p) -> (u (2, N), x_dyn (2, N), poses (3, N + 1),
            slack_norm)`` giving the predicted inputs, velocities and poses for k = 0..N.
        shift_decision: True when the warm start must be shifted one step in time (NMPC);
            False for the Hankel methods, where the sliding window shifts by itself
            (H_{t+1} alpha = rows 1.. of H_t alpha).
        hankel_depth: samples per Hankel column (0: no Hankel, NMPC).
    """

    name: str
    w: ca.MX
    p: ca.MX
    residual: ca.MX
    constraints: ca.MX
    lbg: np.ndarray
    ubg: np.ndarray
    lbw: np.ndarray
    ubw: np.ndarray
    plan: ca.Function
    pack: object
    initial_guess: np.ndarray
    shift_decision: bool = False
    hankel_depth: int = 0

    @property
    def n_w(self) -> int:
        """Number of decision variables."""
        return int(self.w.numel())

    def parameters(self, data: StepData) -> np.ndarray:
        """The parameter vector ``p`` for one step."""
        return self.pack(data)


def _weights(settings: ControllerSettings) -> tuple[np.ndarray, np.ndarray]:
    return np.sqrt(np.asarray(settings.q_weights)), np.sqrt(np.asarray(settings.r_weights))


def _bound_rows(low: list[float], high: list[float], count: int) -> tuple[np.ndarray, ...]:
    return np.tile(low, count), np.tile(high, count)


def _stack_bounds(*pairs: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    return (np.concatenate([p[0] for p in pairs]), np.concatenate([p[1] for p in pairs]))


def build_kideepc(settings: ControllerSettings) -> Problem:
    """KiDeePC (3a)-(3h): Hankel on (u, x_dyn), kinematics (3d) from the measured pose.

    Decision ``w = alpha`` (T - L + 1). Predicted ``u = H_u,f alpha``, ``x_dyn,k =
    H_x,k alpha`` for k = 1..N-1, ``x_dyn,0`` = measurement (3b); poses by the unicycle model.
    """
    n_ini, horizon, window = settings.t_ini, settings.horizon, settings.window
    columns = settings.data_length - window + 1
    sqrt_q, sqrt_r = _weights(settings)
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
    poses = rollout_kinematics(p_pose, x_dyn, settings.sample_time)
    u_seq = ca.reshape(u_future, N_INPUT, horizon)
    slack = x_ini_pred - p_x_ini

    residual = ca.vertcat(
        ca.vec(ca.diag(sqrt_q) @ (poses - p_ref)),
        ca.vec(ca.diag(sqrt_r) @ u_seq),
        np.sqrt(settings.lambda_alpha) * alpha,
        np.sqrt(settings.lambda_sigma) * slack,
    )
    constraints = ca.vertcat(u_ini_pred - p_u_ini, ca.sum1(alpha) - 1.0, u_future, x_future)
    lbg, ubg = _stack_bounds(
        (np.zeros(N_INPUT * n_ini + 1), np.zeros(N_INPUT * n_ini + 1)),
        _bound_rows(settings.u_min, settings.u_max, horizon),
        _bound_rows(settings.x_dyn_min, settings.x_dyn_max, horizon - 1),
    )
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
    sqrt_q, sqrt_r = _weights(settings)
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
    lbg, ubg = _stack_bounds(
        (np.zeros(N_INPUT * n_ini + 1), np.zeros(N_INPUT * n_ini + 1)),
        _bound_rows(settings.u_min, settings.u_max, horizon),
        _bound_rows(settings.x_dyn_min, settings.x_dyn_max, horizon - 1),
    )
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


def build_nmpc(settings: ControllerSettings) -> Problem:
    """Model-based NMPC with the true plant model: the bound no data-driven method beats.

    Decision ``w = u_0..u_{N-1}`` (2N, single shooting), same cost (3a) and bounds (3g).
    """
    horizon = settings.horizon
    sqrt_q, sqrt_r = _weights(settings)
    model = UnicycleModel(VelocityLagDynamics(settings.sample_time, settings.model_tau_v,
                                              settings.model_tau_omega))
    w = ca.MX.sym("u", N_INPUT * horizon)
    u_seq = ca.reshape(w, N_INPUT, horizon)
    p_x0 = ca.MX.sym("x0", N_STATE)
    p_ref = ca.MX.sym("ref", N_KIN, horizon)
    p = ca.vertcat(p_x0, ca.vec(p_ref))
    states = [p_x0]
    for k in range(horizon):
        states.append(model.step(states[-1], u_seq[:, k]))
    trajectory = ca.horzcat(*states)  # (5, N + 1), k = 0..N
    poses = trajectory[:N_KIN, 1:]
    residual = ca.vertcat(ca.vec(ca.diag(sqrt_q) @ (poses - p_ref)),
                          ca.vec(ca.diag(sqrt_r) @ u_seq))
    constraints = ca.vec(trajectory[N_KIN:, 1:horizon])
    lbg, ubg = _bound_rows(settings.x_dyn_min, settings.x_dyn_max, horizon - 1)
    lbw, ubw = _bound_rows(settings.u_min, settings.u_max, horizon)
    plan = ca.Function("plan", [w, p],
                       [u_seq, trajectory[N_KIN:, :horizon], trajectory[:N_KIN, :],
                        ca.MX(0.0)], ["w", "p"], ["u", "x_dyn", "poses", "slack_norm"])

    def pack(data: StepData) -> np.ndarray:
        return np.concatenate([data.past_states[-1], data.reference.ravel()])

    return Problem("nmpc", w, p, residual, constraints, lbg, ubg, lbw, ubw, plan, pack,
                   np.zeros(N_INPUT * horizon), shift_decision=True)


BUILDERS = {"kideepc": build_kideepc, "deepc": build_deepc, "nmpc": build_nmpc}


def build_problem(settings: ControllerSettings) -> Problem:
    """The problem of ``settings.method``, built once."""
    return BUILDERS[settings.method](settings)
