"""The finite-horizon problems, each built once as a CasADi least-squares program.

Every problem has the form::

    min_w  ||r(w, p)||^2 + w' P(p) w   s.t.  lbg <= g(w, p) <= ubg,   lbw <= w <= ubw

with the cost (3a) written as a residual ``r`` (so the same definition serves the full IPOPT
solve and the Gauss-Newton real-time iteration), an optional quadratic term ``P`` (the
reduced form's regulariser) and everything that changes from step to step (data, initial
window, measured state, reference) in the parameter vector ``p``.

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
On the future rows it is dropped: its optimum there is small against Q = 50 and it would only
loosen (3c). lambda_sigma defaults to 30 (ours, the paper has 1e6): with 1e6 the predicted
initial window must reproduce the measured one, noise included, and under 0.01 m/s odometry
noise KiDeePC was 50x worse than NMPC; at 30 the fit of the T_ini + 1 noisy samples averages
the noise and the noise-free error is unchanged (0.0033 m).

Two forms of the Hankel methods (``hankel_form``):

- **full** (the paper's (3c)): decision ``alpha`` with T - L + 1 entries, the Hankel matrices
  in ``p``. Its size, and the tick, grow with T.
- **reduced** (default): stack ``D = [H_u; H_x; 1']`` (rows x columns). Every prediction is
  ``g = D alpha``; the decision is ``z`` in R^r with ``g = B z`` for an orthonormal basis
  ``B`` (rows x r) of the data's behaviour, kept by
  :class:`~kideepc_ros.core.data.HankelBasis`. For the min-norm alpha,
  ``||alpha||^2 = z' (B' D D' B)^-1 z = z' M^-1 z``, so lambda_alpha ||alpha||^2 becomes the
  quadratic term ``lambda_alpha z' M^-1 z``; (3f) is the last row of g pinned to 1; the
  cost (3a), the slack rows, (3e), (3g) and the kinematics (3d) are written in g's rows
  exactly as in the full form. ``p`` holds B and M^-1 (independent of T), never the Hankel,
  and the Gram matrix behind M follows the sliding window in O(rows^2) a step.

  What the reduction changes: for noise-free data of exact rank r (KiDeePC: m L + n + 1 =
  73, LTI velocity dynamics) nothing, since the components of alpha in the null space of D
  only add norm; the closed loop matches the full form (mean error within 1.9 % at 400
  steps, 1.0 % at 2000 with RTI; the test allows the issue's 5 %). With noisy data
  D has full rank and the full form can fit the initial window with alpha in the noise
  directions (large alpha, tiny sigma) and predict the noise. The reduced form only
  represents trajectories in the rank-r behaviour: that is the low-rank (denoised) Hankel
  approximation, and the projection regulariser ``lambda_p ||(I - Pi) alpha||^2`` of
  Doerfler, Coulson and Markovsky (2022, "Bridging direct and indirect data-driven control
  formulations via regularizations and relaxations", IEEE TAC) in its limit lambda_p -> oo
  with Pi the projection on the rank-r row space: alpha = D' B M^-1 z lies in it by
  construction. So lambda_alpha now only weighs alpha within the behaviour (its role
  against overfitting noise is taken by the rank), and sigma takes whatever part of the
  measured initial window lies outside the behaviour (the noise) instead of alpha absorbing
  it: that is why sigma's weight had to come down.

  The basis: KiDeePC (``basis_estimate: auto`` = regression) uses the graph of the ridge-
  regularised least-squares predictor of the future velocity rows from every input, the
  initial window's velocities (T_ini + 1 samples) and the 1: the subspace predictive
  control (SPC) regressors (Favoreel, De Moor, Van Overschee 1999), so any plant whose
  velocity dynamics have order <= T_ini per channel is represented, not only the paper's
  first-order lags. Of that graph's ``m L + p (T_ini + 1) + 1`` directions the basis keeps
  those the data excites above its noise, ``m L + n + 1`` with the order n read off the data
  (:meth:`~kideepc_ros.core.data.HankelBasis._set_regression_basis`); it is the indirect
  end of the same bridge. DeePC (pca) uses the leading eigenvectors of
  D D' with rank 1.3 (m L + n + 1) (measured, see :func:`~kideepc_ros.core.dimensions.
  reduced_rank`) and follows its drifting subspace by one subspace-iteration step a slide.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .config import ControllerSettings
from .data import ColumnWindow, HankelBasis, hankel
from .dimensions import kinematics_rule, reduced_rank
from .identification import MAX_DELAY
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
from .pose_residual import PoseResidual


@dataclass(frozen=True)
class TrueModel:
    """What the true-model NMPC knows of the plant: its drive and input delay (samples)."""

    drive: Drive
    delay: int = 0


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
            on-grid samples, :class:`~kideepc_ros.core.data.ColumnWindow`); the reduced
            form follows it incrementally (one more column than last step: a slide). None:
            the Hankel of ``hankel_inputs``/``hankel_states`` (the reduced form then rebuilds
            its basis from them, O(T)).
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
        lifted: the reduced form's structure (see :class:`ReducedStructure`), or None.
        quadratic: a symmetric matrix ``P(p)`` (n_w x n_w) when the cost is
            ``r' r + w' P w`` (the reduced form's ``lambda_alpha z' M^-1 z``), or None.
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
    lifted: ReducedStructure | None = None
    quadratic: ca.MX | None = None
    model: ModelSlot | None = None

    @property
    def n_w(self) -> int:
        """Number of decision variables."""
        return int(self.w.numel())

    def parameters(self, data: StepData) -> np.ndarray:
        """The parameter vector ``p`` for one step."""
        return self.pack(data)

    def parameters_and_start(self, data: StepData,
                             w0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``p`` for one step and the previous step's ``w0`` carried over to it.

        The identity on ``w0`` except in the reduced form, where the data basis and the
        Hankel slide under the decision (see :meth:`ReducedStructure.prepare`).
        """
        if self.lifted is None:
            return self.pack(data), w0
        w0 = self.lifted.prepare(data, w0)
        return self.lifted.assemble(), w0

    def warm_start(self, w: np.ndarray) -> np.ndarray:
        """The next step's warm start from this step's solution ``w``: the input sequence
        shifted one step (NMPC); ``w`` itself for the Hankel forms, whose window shifts the
        prediction (full form: H_{t+1} alpha = rows 1.. of H_t alpha; reduced form: the
        basis shifts ``B z`` by one sample at the next :meth:`parameters_and_start`)."""
        if self.shift_decision:
            return np.concatenate([w[N_INPUT:], w[-N_INPUT:]])
        return w


def _weights(settings: ControllerSettings) -> tuple[np.ndarray, np.ndarray]:
    return np.sqrt(np.asarray(settings.q_weights)), np.sqrt(np.asarray(settings.r_weights))


def _bound_rows(low: list[float], high: list[float], count: int) -> tuple[np.ndarray, ...]:
    return np.tile(low, count), np.tile(high, count)


def _hankel_bounds(settings: ControllerSettings) -> tuple[np.ndarray, np.ndarray]:
    """(lbg, ubg) of the Hankel methods' constraints, in their row order: the initial-window
    inputs and the affine 1 pinned (3e), (3f) (T_ini m + 1 rows), then the bounds (3g) on
    u_0..u_{N-1} and on x_dyn,1..x_dyn,N-1."""
    pinned = np.zeros(N_INPUT * settings.t_ini + 1)
    u_low, u_high = _bound_rows(settings.u_min, settings.u_max, settings.horizon)
    x_low, x_high = _bound_rows(settings.x_dyn_min, settings.x_dyn_max, settings.horizon - 1)
    return (np.concatenate([pinned, u_low, x_low]), np.concatenate([pinned, u_high, x_high]))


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
    lbg, ubg = _hankel_bounds(settings)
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
    lbg, ubg = _hankel_bounds(settings)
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


@dataclass
class ReducedStructure:
    """How a reduced Hankel problem is assembled from its rank-r basis (see module docstring).

    The prediction is ``g = B z`` (rows of ``D = [H_u; H_x; 1']``). The cost is ``r' r +
    lambda_alpha z' M^-1 z`` with the residual ``r = [r_nl(g[nl_rows], p_nl);
    lin_weights * (g[lin_rows] - lin_offset)]`` and ``M^-1`` from
    :class:`~kideepc_ros.core.data.HankelBasis`; the constraints are
    ``g[con_rows] - con_offset`` in static bounds. The per-step
    values (``p_nl``, ``lin_offset``, ``con_offset``) are filled by :meth:`prepare`; the
    symbolic problem reads them, with ``B`` and ``M^-1``, from ``p``.

    Attributes:
        basis: the data basis, updated as the window slides.
        rank: r.
        lambda_alpha: weight of ``||alpha||^2 = z' M^-1 z``.
        nl: CasADi Function ``(x, p_nl) -> r_nl`` of ``x = g[nl_rows]``, or None when the
            residual is affine in g (DeePC).
        nl_rows, lin_rows, con_rows: row indices into g.
        lin_weights: weights of the affine residual rows.
        fill: ``StepData -> (p_nl, lin_offset, con_offset)``.
        pose: the same residual with its derivatives in z, in numpy (the solver's), or
            None.
    """

    basis: HankelBasis
    rank: int
    lambda_alpha: float
    nl: ca.Function | None
    nl_rows: np.ndarray
    lin_rows: np.ndarray
    lin_weights: np.ndarray
    con_rows: np.ndarray
    fill: object
    pose: PoseResidual | None = None
    p_nl: np.ndarray | None = None
    lin_offset: np.ndarray | None = None
    con_offset: np.ndarray | None = None
    _p: np.ndarray | None = None
    _p_version: int = -1
    _plan: object = None

    def prepare(self, data: StepData, warm: np.ndarray | None = None) -> np.ndarray | None:
        """Follow the data window and fill this step's values.

        Returns ``warm`` (the previous step's decision) carried over to the current data:
        time-shifted as the full form's ``H_{t+1} alpha`` after a slide of the window
        (:meth:`HankelBasis.update`), re-expressed after a basis change.
        """
        if data.columns is not None:
            _, warm = self.basis.follow(data.columns, warm)
        else:
            _, warm = self.basis.update(data.hankel_inputs, data.hankel_states, None, warm)
        self.p_nl, self.lin_offset, self.con_offset = self.fill(data)
        return warm

    def assemble(self) -> np.ndarray:
        """The parameter vector ``p = [vec B, vec M^-1, p_nl, lin_offset, con_offset]``."""
        basis = self.basis.basis
        n_b, n_m = basis.size, self.rank * self.rank
        if self._p is None:
            self._p = np.empty(n_b + n_m + self.p_nl.size + self.lin_offset.size
                               + self.con_offset.size)
        p = self._p
        if self._p_version != self.basis.version:
            p[:n_b] = basis.ravel(order="F")
            self._p_version = self.basis.version
        p[n_b:n_b + n_m] = self.basis.metric_inverse.ravel()  # symmetric
        np.concatenate([self.p_nl, self.lin_offset, self.con_offset], out=p[n_b + n_m:])
        return p.copy()

    def plan_values(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Planned inputs (2, N), poses (N + 1, 3) and slack norm of ``z = w`` on the data
        last prepared: ``g = B z`` in numpy, then the small g-space plan Function."""
        plan = self._plan
        np.matmul(self.basis.basis, w, out=plan.inputs[0])
        plan.inputs[1][:] = self.p_nl
        plan.inputs[2][:] = self.lin_offset
        plan()
        horizon = plan.outputs[0].size // N_INPUT
        return (plan.outputs[0].reshape(horizon, N_INPUT).T.copy(),
                plan.outputs[2].reshape(horizon + 1, N_KIN).copy(), float(plan.outputs[3][0]))

    def pack(self, data: StepData) -> np.ndarray:
        """:meth:`prepare` then :meth:`assemble`."""
        self.prepare(data)
        return self.assemble()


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
    p = ca.vertcat(ca.vec(p_b), ca.vec(p_m), p_nl, p_lin, p_con)
    g = ca.mtimes(p_b, z)
    parts = []
    if structure.nl is not None:
        parts.append(structure.nl.call([g[structure.nl_rows.tolist()], p_nl])[0])
    parts.append(structure.lin_weights * (g[structure.lin_rows.tolist()] - p_lin))
    residual = ca.vertcat(*parts)
    constraints = g[structure.con_rows.tolist()] - p_con
    u_seq, x_dyn, poses, slack = plan_outputs(g, p_nl, p_lin)
    plan = ca.Function("plan", [z, p], [u_seq, x_dyn, poses, ca.norm_2(slack)],
                       ["w", "p"], ["u", "x_dyn", "poses", "slack_norm"])
    g_sym = ca.MX.sym("g", n_rows)
    plan_g = ca.Function("plan_g", [g_sym, p_nl, p_lin],
                         [ca.densify(e) for e in plan_outputs(g_sym, p_nl, p_lin)[:3]]
                         + [ca.norm_2(plan_outputs(g_sym, p_nl, p_lin)[3])])
    from .solvers import BufferedFunction  # noqa: PLC0415 (solvers imports this module)

    structure._plan = BufferedFunction(plan_g.expand())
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
    sqrt_q, sqrt_r = _weights(settings)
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
    p_nl = ca.SX.sym("p_nl", N_DYN + N_KIN + N_KIN * horizon)
    x_dyn0 = xf[:N_DYN] if fitted else p_nl[:N_DYN]
    pose0 = p_nl[N_DYN:N_DYN + N_KIN]
    ref = ca.reshape(p_nl[N_DYN + N_KIN:], N_KIN, horizon)
    x_dyn = ca.horzcat(x_dyn0, ca.reshape(xf[N_DYN:], N_DYN, horizon - 1))
    poses = rollout_kinematics(pose0, x_dyn, settings.sample_time, kinematics_rule(settings))
    r_nl = ca.vec(ca.diag(sqrt_q) @ (poses - ref))
    nl = ca.Function("pose_residual", [xf, p_nl], [r_nl])
    pose = PoseResidual(horizon, settings.sample_time, kinematics_rule(settings), sqrt_q,
                        fitted)

    lin_rows = np.concatenate([u_future, x_ini])
    lin_weights = np.concatenate([np.tile(sqrt_r, horizon),
                                  np.full(x_ini.size, np.sqrt(settings.lambda_sigma))])
    con_rows = np.concatenate([u_ini, one, u_future, x_future])
    lbg, ubg = _hankel_bounds(settings)
    zeros_lin, zeros_con = np.zeros(u_future.size), np.zeros(u_future.size + x_future.size)

    def fill(data: StepData):
        measured = data.past_states[-1]
        return (np.concatenate([measured[N_KIN:], measured[:N_KIN], data.reference.ravel()]),
                np.concatenate([zeros_lin, data.past_states[:, N_KIN:].ravel()]),
                np.concatenate([data.past_inputs.ravel(), [1.0], zeros_con]))

    # Regression basis: every row from the inputs, the state at k = 0 (the current
    # measurement's sample) and the affine 1: exactly m L + n + 1 regressors.
    regressors = (np.concatenate([np.arange(N_INPUT * window), x_ini, one])
                  if settings.basis_estimate != "pca" and rank == x_ini.size + 2 * window + 1
                  else None)
    basis = HankelBasis(window, window, np.arange(N_KIN, N_STATE), rank,
                        settings.basis_refresh, settings.basis_gap,
                        settings.basis_tracking == "on", np.concatenate([u_ini, one]),
                        regressors)
    basis.min_rank = min(rank, 2 * window + N_DYN + 1)  # the order is at least x_dyn's
    structure = ReducedStructure(basis, rank, settings.lambda_alpha, nl, nl_rows,
                                 lin_rows, lin_weights, con_rows, fill, pose)

    def plan_outputs(g, p_nl_sym, p_lin):
        x_dyn_now = g[x_now.tolist()] if fitted else p_nl_sym[:N_DYN]
        x_dyn_plan = ca.horzcat(x_dyn_now,
                                ca.reshape(g[x_future.tolist()], N_DYN, horizon - 1))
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
    sqrt_q, sqrt_r = _weights(settings)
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
    lbg, ubg = _hankel_bounds(settings)
    zeros_u, zeros_con = np.zeros(u_future.size), np.zeros(u_future.size + dyn_rows.size)

    def fill(data: StepData):
        return (np.zeros(0),
                np.concatenate([data.reference.ravel(), zeros_u, data.past_states.ravel()]),
                np.concatenate([data.past_inputs.ravel(), [1.0], zeros_con]))

    if settings.basis_estimate == "regression":
        raise ValueError("basis_estimate: regression needs an LTI behaviour (KiDeePC); "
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


def build_nmpc(settings: ControllerSettings) -> Problem:
    """Model-based NMPC with the true plant model: the bound no data-driven method beats.

    Decision ``w = u_0..u_{N-1}`` (2N, single shooting), same cost (3a) and bounds (3g).
    The model follows ``kinematics``: ``euler`` is the paper's Euler-stepped plant (the sim
    clock); ``trapezoidal`` (the wall clock, where the robot moves continuously) takes the
    velocity lags' exact solution over each sample and the poses by the trapezoidal rule.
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
    lbg, ubg = _bound_rows(settings.x_dyn_min, settings.x_dyn_max, horizon - 1)
    lbw, ubw = _bound_rows(settings.u_min, settings.u_max, horizon)
    plan = ca.Function("plan", [w, p],
                       [u_seq, trajectory[N_KIN:, :horizon], trajectory[:N_KIN, :],
                        ca.MX(0.0)], ["w", "p"], ["u", "x_dyn", "poses", "slack_norm"])

    def pack(data: StepData) -> np.ndarray:
        return np.concatenate([data.past_states[-1], data.reference.ravel()])

    return Problem("nmpc", w, p, residual, constraints, lbg, ubg, lbw, ubw, plan, pack,
                   np.zeros(N_INPUT * horizon), shift_decision=True)


@dataclass
class ModelSlot:
    """The identified NMPC's model parameters, filled once the collection is identified
    (:func:`~kideepc_ros.core.identification.fit_arx`); read by the problem's ``pack``."""

    values: np.ndarray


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
    sqrt_q, sqrt_r = _weights(settings)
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
    lbg, ubg = _bound_rows(settings.x_dyn_min, settings.x_dyn_max, horizon - 1)
    lbw, ubw = _bound_rows(settings.u_min, settings.u_max, horizon)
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


def nominal_arx(settings: ControllerSettings):
    """The nominal lags (``model_tau_*``) as an ARX model: the identified NMPC's start."""
    from .identification import ArxModel  # noqa: PLC0415

    a = 1.0 - settings.sample_time / np.array([settings.model_tau_v, settings.model_tau_omega])
    return ArxModel(a, 1.0 - a, np.zeros(2), np.zeros(2, int), np.zeros(2))


BUILDERS = {"kideepc": build_kideepc, "deepc": build_deepc, "nmpc": build_nmpc}


REDUCED_BUILDERS = {"kideepc": build_kideepc_reduced, "deepc": build_deepc_reduced}


def build_problem(settings: ControllerSettings, truth: TrueModel | None = None) -> Problem:
    """The problem of ``settings.method`` (in ``settings.hankel_form``), built once.

    ``truth``: the plant's drive and input delay, for ``nmpc_model: true`` (required then).
    """
    if settings.method == "nmpc" and settings.nmpc_model == "identified":
        return build_model_nmpc(settings)
    if settings.method == "nmpc" and settings.nmpc_model == "true":
        if truth is None:
            raise ValueError("nmpc_model: true needs the plant's model (only the offline "
                             "tools and ugv_sim know it)")
        return build_model_nmpc(settings, truth.drive, truth.delay)
    if settings.hankel_form == "reduced" and settings.method in REDUCED_BUILDERS:
        return REDUCED_BUILDERS[settings.method](settings)
    return BUILDERS[settings.method](settings)
