"""Real-time iteration on a reduced Hankel problem, in numpy: :class:`ReducedRtiSolver`."""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from . import kkt_kernel
from .conic import QuietFirstCall, make_conic
from .problems import Problem, StepData
from .solvers import SolveResult


def _definite(matrix: np.ndarray) -> bool:
    """Whether the symmetric ``matrix`` is positive definite (a Cholesky factorisation)."""
    return kkt_kernel.cholesky_block(matrix, 0, np.empty_like(matrix))


class ReducedRtiSolver:
    """Real-time iteration on a reduced Hankel problem, in numpy.

    Same iteration as :class:`~kideepc_ros.core.solvers.RtiSolver`, but the products with the
    basis are formed by BLAS instead of an expanded CasADi graph: with ``g = B z`` the Jacobian
    of the affine residual rows is ``W_lin B[lin_rows]`` and that of the constraints
    ``B[con_rows]``, both fixed until the basis is refreshed, so their Hessian ``B_lin' B_lin``
    is formed once per refresh. Each iteration evaluates only the kinematic residual (3d) of the
    velocities ``x = B[nl_rows] z``, with its gradient and Hessian in z in closed form
    (:class:`~kideepc_ros.core.pose_residual.PoseResidual`). Nothing here depends on T. It
    works on the basis's active columns only (``active_rank``: the regression keeps
    ``m L + n + 1`` of its ``r`` directions, the others are zero): a zero column's coordinate
    reaches no row of g, its metric holds it at zero, so dropping it changes nothing but the
    cost (about (r'/r)^2).

    ``hessian``: ``exact`` takes ``J'J + sum_i r_i Hess(r_i)``, the true Hessian of
    ``1/2 ||r||^2``, whenever the QP's Hessian is then positive definite, else the
    Gauss-Newton ``J'J``. Gauss-Newton drops the curvature term, which is only small
    when the residual is (near the reference); far from it (a reference the robot cannot
    follow) its steps overshoot and the input chatters, while SQP with the exact Hessian
    converges as IPOPT does (Nocedal & Wright, Numerical Optimization, 2nd ed., Sec. 10.3
    and 18.1; Gros et al., "From linear to nonlinear MPC: bridging the gap via the
    real-time iteration", IJC 2020, Sec. 4).

    Args:
        problem: a reduced problem (``problem.lifted`` set).
        qp_solver: CasADi conic plugin name.
        hessian: ``exact`` or ``gauss_newton``.
    """

    def __init__(self, problem: Problem, qp_solver: str = "daqp",
                 hessian: str = "exact") -> None:
        if hessian not in ("exact", "gauss_newton"):
            raise ValueError(f"unknown hessian '{hessian}'")
        self.problem = problem
        lifted = problem.lifted
        self._lifted = lifted
        rank, n_con = lifted.rank, lifted.con_rows.size
        self._pose = lifted.pose
        self._x = np.zeros(lifted.nl_rows.size)
        self.exact_hessian = hessian == "exact"
        self.exact_steps = 0
        """Iterations that took the exact Hessian (the others: Gauss-Newton)."""
        # One QP of the full rank, built once; a basis with fewer active columns (see
        # _use_basis) fills its leading block and pins the others to zero.
        qp_structure = {"h": ca.Sparsity.dense(rank, rank),
                        "a": ca.Sparsity.dense(n_con, rank)}
        self._qp_function, self._qp = make_conic(qp_solver, qp_structure)
        self._run_qp = QuietFirstCall(qp_solver == "qpoases")
        names = self._qp_function.name_in()
        self._qp_in = {name: names.index(name) for name in names}
        self._qp_x = self._qp_function.name_out().index("x")
        self._qp.inputs[self._qp_in["lbx"]][:] = -np.inf
        self._qp.inputs[self._qp_in["ubx"]][:] = np.inf
        self._qp_hessian = np.eye(rank)
        self._qp_constraints = np.zeros((n_con, rank))
        self._use_size(rank)
        self._version: tuple[int, int] | None = None
        self._scaled_offset = np.zeros(lifted.lin_rows.size)
        equal = problem.lbg == problem.ubg
        self._eq, self._in = np.flatnonzero(equal), np.flatnonzero(~equal)
        kkt_kernel.warm_up()
        self._pinned: np.ndarray | None = None
        self.line_search = True
        """Backtrack on a merit function (see :meth:`_damped`)."""
        self.name = f"rti/{qp_solver}"

    def _equality_step(self, hessian: np.ndarray, gradient: np.ndarray, lba: np.ndarray,
                       uba: np.ndarray) -> int:
        """:data:`~kideepc_ros.core.kkt_kernel.SOLVED` with the QP's solution in
        ``self._step`` if no inequality is active at it;
        :data:`~kideepc_ros.core.kkt_kernel.BOUND_ACTIVE` if one is (or the basis has no
        pinned rows: the QP solver decides); :data:`~kideepc_ros.core.kkt_kernel.INDEFINITE`
        if the Hessian is not positive definite on the directions the equalities leave free.

        Solves the QP with the equality constraints alone (the initial window (3e) and
        (3f)) and accepts the step only if it satisfies every inequality row (bounds (3g))
        to ``1e-9``. The QP is convex, so that step, with zero inequality multipliers, is
        then its exact solution; otherwise the QP solver decides the active set. The basis
        is rotated so that the equalities read ``R' d[:k] = b_e`` (see ``pinned_rows`` of
        :class:`~kideepc_ros.core.hankel_basis.HankelBasis`): ``d[:k]`` by a k x k solve, ``d[k:]``
        from the reduced (r - k) Hessian by a Cholesky solve, which reports an indefinite
        Hessian as well (compiled: :mod:`~kideepc_ros.core.kkt_kernel`). In tracking no
        bound is active in most steps, and this is several times cheaper than a QP solver
        call.
        """
        if self._pinned is None:
            return kkt_kernel.BOUND_ACTIVE
        return kkt_kernel.equality_step(hessian, gradient, self._pinned_inverse, lba, uba,
                                        self._eq, self._in, self._b_con_in, self._step)

    def _use_size(self, size: int) -> None:
        """Work on the first ``size`` coordinates of z (the basis's active columns)."""
        self._size = size
        self._step = np.zeros(size)
        self._regulariser, self._base = np.empty((size, size)), np.empty((size, size))

    def _use_basis(self) -> None:
        lifted = self._lifted
        lifted.follow_weights()  # the slack's weight follows the basis's data
        self._use_size(lifted.basis.active_rank)
        basis = lifted.basis.basis[:, :self._size]
        self._b_nl = np.ascontiguousarray(basis[lifted.nl_rows])
        if self._pose is not None:
            self._pose.use_basis(self._b_nl)
        self._b_lin = basis[lifted.lin_rows] * lifted.lin_weights[:, None]
        self._h_lin = self._b_lin.T @ self._b_lin
        self._b_con = basis[lifted.con_rows]
        self._qp_constraints[:, :self._size] = self._b_con
        self._qp_constraints[:, self._size:] = 0.0
        self._qp.inputs[self._qp_in["a"]][:] = self._qp_constraints.ravel(order="F")
        self._qp_hessian[:] = np.eye(self._qp_hessian.shape[0])
        self._b_con_in = np.ascontiguousarray(self._b_con[self._in])
        # With the basis rotated for the pinned rows, B[eq] = [R', 0].
        k = self._eq.size
        a_eq = self._b_con[self._eq]
        self._pinned = None
        if (k and np.allclose(a_eq[:, k:], 0.0, atol=1e-12)
                and np.linalg.cond(a_eq[:, :k]) < 1e10):
            self._pinned = a_eq[:, :k]
            self._pinned_inverse = np.linalg.inv(self._pinned)
        self._version = lifted.version

    def follow_basis(self) -> None:
        """Form the per-basis products now if the basis changed (else at the next solve)."""
        if self._lifted.version != self._version:
            self._use_basis()

    def solve(self, w0: np.ndarray, data: StepData, iterations: int = 1) -> SolveResult:
        """Take ``iterations`` Gauss-Newton steps from ``w0`` on this step's ``data``."""
        lifted, pose = self._lifted, self._pose
        full = np.array(lifted.prepare(data, w0), dtype=float)
        if lifted.version != self._version:
            self._use_basis()
        size, qp = self._size, self._qp
        w = full[:size].copy()  # the other coordinates reach no row of g: they stay zero
        problem = self.problem
        np.multiply(lifted.lin_weights, lifted.lin_offset, out=self._scaled_offset)
        regulariser = np.multiply(lifted.basis.metric_inverse[:size, :size],
                                  lifted.lambda_alpha, out=self._regulariser)
        # The Hessian of the affine rows and ||alpha||^2.
        base = np.add(self._h_lin, regulariser, out=self._base)
        # Their gradient B_lin'(B_lin w - offset) + P w is base w - B_lin' offset.
        offset_gradient = self._b_lin.T @ self._scaled_offset
        h_in, g_in = qp.inputs[self._qp_in["h"]], qp.inputs[self._qp_in["g"]]
        lba, uba = qp.inputs[self._qp_in["lba"]], qp.inputs[self._qp_in["uba"]]
        elapsed = qp_elapsed = 0.0
        success, status = True, "no QP"
        for _ in range(iterations):
            start = time.perf_counter()
            hessian = base
            gradient = base @ w
            gradient -= offset_gradient
            exact, r_nl = False, None
            if pose is not None:
                exact = self.exact_hessian
                np.matmul(self._b_nl, w, out=self._x)
                if lifted.nl_offset is not None:
                    self._x += lifted.nl_offset
                r_nl, kinematic_gradient = pose.evaluate(self._x, lifted.p_nl)
                gradient += kinematic_gradient
                hessian = pose.hessian(curvature=exact, plus=base)
            constraint = self._b_con @ w - lifted.con_offset
            np.subtract(problem.lbg, constraint, out=lba)
            np.subtract(problem.ubg, constraint, out=uba)
            qp_start = time.perf_counter()
            outcome = self._equality_step(hessian, gradient, lba, uba)
            if exact and (outcome == kkt_kernel.INDEFINITE or (
                    outcome == kkt_kernel.BOUND_ACTIVE and not _definite(hessian))):
                # The exact Hessian is not convex here: this iteration is Gauss-Newton.
                exact = False
                hessian = pose.hessian(curvature=False, plus=base)
                if outcome == kkt_kernel.INDEFINITE:
                    outcome = self._equality_step(hessian, gradient, lba, uba)
            self.exact_steps += exact
            if outcome == kkt_kernel.SOLVED:
                step = self._step.copy()
                status, success = "equality KKT, no bound active", True
            else:
                self._qp_hessian[:size, :size] = hessian
                h_in[:] = self._qp_hessian.ravel()
                g_in[:size] = gradient
                g_in[size:] = 0.0
                code = self._run_qp(qp)
                stats = qp.stats()
                step = qp.outputs[self._qp_x][:size]
                status = str(stats.get("return_status", code))
                success = (code == 0 and bool(stats.get("success", False))
                           and bool(np.isfinite(step).all()))
            qp_elapsed += time.perf_counter() - qp_start
            if not success:
                elapsed += time.perf_counter() - start
                break
            # DeePC's residual is affine: its QP step is the exact minimiser, nothing to damp.
            if self.line_search and pose is not None and not (
                    np.abs(self._b_nl @ step).max() <= self.LINE_SEARCH_ABOVE):
                step = self._damped(w, step, regulariser, constraint, r_nl)
            elapsed += time.perf_counter() - start
            w = w + step
        full[:size] = w
        full[size:] = 0.0
        return SolveResult(full, success, status, iterations, elapsed, None, qp_elapsed)

    MERIT_PENALTY = 1e3
    """Weight of the constraint violation (1-norm) in the line search's merit function."""

    def _merit(self, w: np.ndarray, r_lin: np.ndarray, regulariser: np.ndarray,
               constraint: np.ndarray, r_nl: np.ndarray) -> float:
        """``||r||^2 + w' P w + rho * violation`` from residuals already evaluated at ``w``."""
        problem = self.problem
        violation = (np.sum(np.maximum(problem.lbg - constraint, 0.0))
                     + np.sum(np.maximum(constraint - problem.ubg, 0.0)))
        cost = float(r_lin @ r_lin + w @ (regulariser @ w) + r_nl @ r_nl)
        return cost + self.MERIT_PENALTY * float(violation)

    def _damped(self, w: np.ndarray, step: np.ndarray, regulariser: np.ndarray,
                constraint: np.ndarray, r_nl: np.ndarray) -> np.ndarray:
        """The step, halved (at most :data:`LINE_SEARCH_HALVINGS` times) until the merit
        function decreases: far from the reference the linearised kinematics can
        overshoot, and a full step then flips the input between its bounds tick after tick.
        Near the solution the full step decreases the merit and is taken unchanged."""
        lifted = self._lifted
        r_lin = self._b_lin @ w - self._scaled_offset
        before = self._merit(w, r_lin, regulariser, constraint, r_nl)
        for _ in range(self.LINE_SEARCH_HALVINGS + 1):
            trial = w + step
            trial_lin = self._b_lin @ trial - self._scaled_offset
            trial_x = self._b_nl @ trial
            if lifted.nl_offset is not None:
                trial_x += lifted.nl_offset
            trial_nl = self._pose.value(trial_x, lifted.p_nl)
            trial_con = self._b_con @ trial - lifted.con_offset
            if self._merit(trial, trial_lin, regulariser, trial_con, trial_nl) <= before:
                return step
            step = 0.5 * step
        return step

    LINE_SEARCH_HALVINGS = 3

    LINE_SEARCH_ABOVE = 0.1
    """The merit test runs on steps that move a planned velocity by more than this (m/s,
    rad/s). Smaller steps are taken whole: in tracking they are most steps (median 0.03,
    p99 0.06 noise-free, 0.09 with 1 cm odometry noise), the line search never shortened
    one of them, and the test costs about a tenth of the tick (measured)."""
