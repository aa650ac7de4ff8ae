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
  :class:`~kideepc_ros.core.hankel_basis.HankelBasis`. For the min-norm alpha,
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
  (:meth:`~kideepc_ros.core.hankel_basis.HankelBasis._set_regression_basis`); it is the indirect
  end of the same bridge. DeePC (pca) uses the leading eigenvectors of
  D D' with rank 1.3 (m L + n + 1) (measured, see :func:`~kideepc_ros.core.dimensions.
  reduced_rank`) and follows its drifting subspace by one subspace-iteration step a slide.
"""


from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .buffered_function import BufferedFunction
from .config import ControllerSettings
from .data import ColumnWindow
from .hankel_basis import HankelBasis
from .input_disturbance import InputDisturbance
from .model import N_INPUT, N_KIN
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
    pack: Callable[[StepData], np.ndarray]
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


def cost_weights(settings: ControllerSettings) -> tuple[np.ndarray, np.ndarray]:
    return np.sqrt(np.asarray(settings.q_weights)), np.sqrt(np.asarray(settings.r_weights))


def bound_rows(low: list[float], high: list[float], count: int) -> tuple[np.ndarray, ...]:
    return np.tile(low, count), np.tile(high, count)


def hankel_bounds(settings: ControllerSettings) -> tuple[np.ndarray, np.ndarray]:
    """(lbg, ubg) of the Hankel methods' constraints, in their row order: the initial-window
    inputs and the affine 1 pinned (3e), (3f) (T_ini m + 1 rows), then the bounds (3g) on
    u_0..u_{N-1} and on x_dyn,1..x_dyn,N-1."""
    pinned = np.zeros(N_INPUT * settings.t_ini + 1)
    u_low, u_high = bound_rows(settings.u_min, settings.u_max, settings.horizon)
    x_low, x_high = bound_rows(settings.x_dyn_min, settings.x_dyn_max, settings.horizon - 1)
    return (np.concatenate([pinned, u_low, x_low]), np.concatenate([pinned, u_high, x_high]))


@dataclass
class SlackWeight:
    """The slack's weight sized by the data's noise (reduced KiDeePC).

    The initial window's fit should average measurement noise but be exact where there is
    none: the weight is ``floor variance / s2`` kept within ``[floor, ceiling]``, with s2
    the data model's residual variance per row (:class:`HankelBasis`), the maximum-
    likelihood scaling of a penalty on noisy residuals (weight ~ 1 / noise variance).

    Attributes:
        positions: the slack rows' positions in ``lin_rows``.
        floor: ``lambda_sigma``, the weight at ``variance`` and above.
        ceiling: ``lambda_sigma_max``, the weight of (nearly) noise-free data.
        variance: ``lambda_sigma_variance`` ((m/s)^2).
    """

    positions: np.ndarray
    floor: float
    ceiling: float
    variance: float

    def value(self, residual_variance: float) -> float:
        """The weight for residual variance ``residual_variance``; ``floor`` before a fit."""
        if not np.isfinite(residual_variance):
            return self.floor
        if residual_variance <= 0.0:
            return self.ceiling
        return float(np.clip(self.floor * self.variance / residual_variance, self.floor,
                             self.ceiling))


@dataclass
class ReducedStructure:
    """How a reduced Hankel problem is assembled from its rank-r basis (see module docstring).

    The prediction is ``g = B z`` (rows of ``D = [H_u; H_x; 1']``). The cost is ``r' r +
    lambda_alpha z' M^-1 z`` with the residual ``r = [r_nl(g[nl_rows], p_nl);
    lin_weights * (g[lin_rows] - lin_offset)]`` (the slack rows' weights following the
    data with ``slack``, see :meth:`follow_weights`) and ``M^-1`` from
    :class:`~kideepc_ros.core.hankel_basis.HankelBasis`; the constraints are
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
        g_plan: the plan of g (inputs, velocities, poses, slack norm), buffered; set by
            the builder (:mod:`~kideepc_ros.core.problems_reduced`).
        disturbance: the input-disturbance estimate whose effect on the predicted rows
            (the last rows of ``nl_rows`` and of ``con_rows``, the tail of ``p_nl``)
            :meth:`prepare` adds (:mod:`~kideepc_ros.core.input_disturbance`), or None.
        nl_offset: what that adds to ``g[nl_rows]`` this step (None without it).
        slack: sizes the slack rows' weights from the data (None: fixed).
    """

    basis: HankelBasis
    rank: int
    lambda_alpha: float
    nl: ca.Function | None
    nl_rows: np.ndarray
    lin_rows: np.ndarray
    lin_weights: np.ndarray
    con_rows: np.ndarray
    fill: Callable[[StepData], tuple[np.ndarray, np.ndarray, np.ndarray]]
    pose: PoseResidual | None = None
    p_nl: np.ndarray | None = None
    lin_offset: np.ndarray | None = None
    con_offset: np.ndarray | None = None
    _p: np.ndarray | None = None
    _p_version: int = -1
    g_plan: BufferedFunction | None = None
    disturbance: InputDisturbance | None = None
    nl_offset: np.ndarray | None = None
    slack: SlackWeight | None = None
    weights_version: int = 0
    """Counts the changes of the slack's weight (a solver re-forms its products on one)."""
    _weights_key: tuple[int, bool] | None = None
    at_floor: bool = False
    """Weight the slack at its floor whatever the data (set by the controller for the
    first solves after a gap, see :meth:`RecedingHorizonController.mark_gap`)."""

    @property
    def version(self) -> tuple[int, int]:
        """Changes whenever the basis or the weights do."""
        return self.basis.version, self.weights_version

    def follow_weights(self) -> None:
        """Size the slack rows' weights from the basis's residual variance, once a basis
        (the floor while :attr:`at_floor`)."""
        if self.slack is None:
            return
        key = (self.basis.version, self.at_floor)
        if key == self._weights_key:
            return
        self._weights_key = key
        root = np.sqrt(self.slack.floor if self.at_floor
                       else self.slack.value(self.basis.residual_variance))
        if self.lin_weights[self.slack.positions[0]] != root:  # the solver re-forms on one
            self.lin_weights[self.slack.positions] = root
            self.weights_version += 1

    @property
    def slack_weight(self) -> float | None:
        """The slack rows' weight lambda_sigma in use (None without ``slack``)."""
        if self.slack is None:
            return None
        return float(self.lin_weights[self.slack.positions[0]] ** 2)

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
        self.follow_weights()
        self.p_nl, self.lin_offset, self.con_offset = self.fill(data)
        phi = self.basis.phi
        if self.disturbance is not None and phi is not None:
            offsets = self.disturbance.offsets(phi)
            self.p_nl[-offsets.size:] = offsets
            self.con_offset[-offsets.size:] -= offsets
            self.nl_offset = np.concatenate([np.zeros(self.nl_rows.size - offsets.size),
                                             offsets])
        return warm

    def assemble(self) -> np.ndarray:
        """The parameter vector ``p = [vec B, vec M^-1, p_nl, lin_offset, con_offset,
        lin_weights]``."""
        basis = self.basis.basis
        n_b, n_m = basis.size, self.rank * self.rank
        if self._p is None:
            self._p = np.empty(n_b + n_m + self.p_nl.size + self.lin_offset.size
                               + self.con_offset.size + self.lin_weights.size)
        p = self._p
        if self._p_version != self.basis.version:
            p[:n_b] = basis.ravel(order="F")
            self._p_version = self.basis.version
        p[n_b:n_b + n_m] = self.basis.metric_inverse.ravel()  # symmetric
        np.concatenate([self.p_nl, self.lin_offset, self.con_offset, self.lin_weights],
                       out=p[n_b + n_m:])
        return p.copy()

    def plan_values(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Planned inputs (2, N), poses (N + 1, 3) and slack norm of ``z = w`` on the data
        last prepared: ``g = B z`` in numpy, then the small g-space plan Function."""
        plan = self.g_plan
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



@dataclass
class ModelSlot:
    """The identified NMPC's model parameters, filled once the collection is identified
    (:func:`~kideepc_ros.core.identification.fit_arx`); read by the problem's ``pack``."""

    values: np.ndarray


