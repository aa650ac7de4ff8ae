"""Solvers for a :class:`~kideepc_ros.core.problems.Problem`, each built once.

- :class:`RtiSolver`: Gauss-Newton real-time iteration. The residual and constraints are
  linearised at the warm start (a CasADi Function built once), the Gauss-Newton Hessian
  ``J' J`` is formed in numpy, and one QP is solved by a CasADi conic plugin (daqp by
  default). For DeePC, whose residual is affine, the one QP is the exact solution.
- :class:`IpoptSolver`: the full NLP with exact Hessian through IPOPT, with an iteration
  and a wall-time cap so that a step never runs away.

Both return a :class:`SolveResult` and never raise on a numerical failure: it is reported.
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import os
import sys
import time
import warnings
from dataclasses import dataclass

import casadi as ca
import numpy as np

from . import kkt_kernel
from .buffered_function import BufferedFunction
from .problems import Problem, StepData


@dataclass
class SolveResult:
    """Outcome of one solve.

    Attributes:
        w: decision variables at the solution (or the best iterate), shape (n_w,).
        success: the solver reports convergence (RTI: the QP was solved).
        status: solver's own return status text.
        iterations: solver iterations (RTI: the number of QPs).
        solve_time: wall time of the solver call(s) only (s).
        parameters: the problem's parameter vector ``p`` of this step (for the plan); None
            from :class:`ReducedRtiSolver`, whose plan is evaluated in numpy (forming ``p``
            would copy the basis every tick; ``problem.parameters(data)`` gives it).
        qp_time: wall time inside the QP solver (s); for IPOPT the whole solve.
    """

    w: np.ndarray
    success: bool
    status: str
    iterations: int
    solve_time: float
    parameters: np.ndarray | None
    qp_time: float = 0.0


_QP_OPTIONS = {
    "daqp": {},
    # enableEqualities: (3e)/(3f) are equalities; without it qpOASES' homotopy start failed
    # ("Initialisation failed") on some steps at lambda_sigma = 30 (measured).
    "qpoases": {"printLevel": "none", "sparse": False, "enableEqualities": True},
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7,
                      "max_iter": 20000, "polish": True}},
}


@contextlib.contextmanager
def _quiet_stdout():
    """Silence stdout (qpOASES prints its licence banner when it is created): both the C
    file descriptor and Python's ``sys.stdout``, which CasADi's messages are routed to."""
    sys.stdout.flush()
    with contextlib.redirect_stdout(io.StringIO()):
        try:
            saved = os.dup(1)
        except OSError:  # no file descriptor 1: only Python's stdout to silence
            yield
            return
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            try:
                yield
            finally:
                _flush_c_stdout()  # C stdio buffers a pipe: flush into /dev/null
                os.dup2(saved, 1)
                os.close(saved)


def _flush_c_stdout() -> None:
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # pragma: no cover - no libc symbol table
        pass


def _make_conic(qp_solver: str, structure: dict) -> tuple[ca.Function, BufferedFunction]:
    """The QP Function and its in-place buffer, built with C stdout silenced."""
    options = {"error_on_fail": False, **_QP_OPTIONS[qp_solver]}
    with _quiet_stdout():
        function = ca.conic("qp", qp_solver, structure, options)
        buffered = BufferedFunction(function)
    return function, buffered


class _QuietFirstCall:
    """Runs a buffered QP, silencing C stdout on the first call (qpOASES prints its
    licence banner when its first QP is initialised, not when it is constructed)."""

    def __init__(self, quiet: bool) -> None:
        self.pending = quiet

    def __call__(self, qp: BufferedFunction) -> int:
        if not self.pending:
            return qp()
        self.pending = False
        with _quiet_stdout():
            return qp()


class RtiSolver:
    """Gauss-Newton SQP with ``iterations`` QPs per call (1 = real-time iteration).

    Each QP is ``min 1/2 d' J'J d + (J'r)' d`` s.t. the constraints linearised at ``w``, with
    ``d`` the step. The residual Jacobian is evaluated by an SX-expanded Function and the
    constraint Jacobian is handed to the QP solver without a copy.

    Args:
        problem: the built problem.
        qp_solver: CasADi conic plugin name (daqp, qpoases, osqp).
    """

    def __init__(self, problem: Problem, qp_solver: str = "daqp") -> None:
        self.problem = problem
        w, p = problem.w, problem.p
        r, g = problem.residual, problem.constraints
        self.n_w, self.n_r, self.n_g = problem.n_w, int(r.numel()), int(g.numel())
        quadratic = (ca.densify(problem.quadratic) if problem.quadratic is not None
                     else ca.MX.zeros(self.n_w, self.n_w))
        linearise = ca.Function("linearise", [w, p], [r, ca.densify(ca.jacobian(r, w)), g,
                                                       ca.densify(ca.jacobian(g, w)),
                                                       quadratic])
        self._linearise = BufferedFunction(linearise.expand())
        qp_structure = {"h": ca.Sparsity.dense(self.n_w, self.n_w),
                        "a": ca.Sparsity.dense(self.n_g, self.n_w)}
        self._qp_function, self._qp = _make_conic(qp_solver, qp_structure)
        self._run_qp = _QuietFirstCall(qp_solver == "qpoases")
        names = self._qp_function.name_in()
        self._qp_in = {name: names.index(name) for name in names}
        self._qp_x = self._qp_function.name_out().index("x")
        # The constraint Jacobian (column-major nonzeros) is exactly the QP's "a" input.
        self._qp.bind_input(self._qp_in["a"], self._linearise.outputs[3])
        self.name = f"rti/{qp_solver}"

    def solve(self, w0: np.ndarray, data: StepData, iterations: int = 1) -> SolveResult:
        """Take ``iterations`` Gauss-Newton steps from ``w0`` on this step's ``data``."""
        problem = self.problem
        p, w0 = problem.parameters_and_start(data, w0)
        lin, qp = self._linearise, self._qp
        w = np.array(w0, dtype=float)
        lin.inputs[1][:] = p
        elapsed = qp_elapsed = 0.0
        success, status = True, "no QP"
        for _ in range(iterations):
            start = time.perf_counter()
            lin.inputs[0][:] = w
            lin()
            r, jr_cols, g = lin.outputs[0], lin.outputs[1], lin.outputs[2]
            jacobian_t = jr_cols.reshape(self.n_w, self.n_r)  # J' (column-major J)
            quadratic = lin.outputs[4].reshape(self.n_w, self.n_w)  # symmetric
            qp.inputs[self._qp_in["h"]][:] = (jacobian_t @ jacobian_t.T + quadratic).ravel()
            qp.inputs[self._qp_in["g"]][:] = jacobian_t @ r + quadratic @ w
            qp.inputs[self._qp_in["lba"]][:] = problem.lbg - g
            qp.inputs[self._qp_in["uba"]][:] = problem.ubg - g
            qp.inputs[self._qp_in["lbx"]][:] = problem.lbw - w
            qp.inputs[self._qp_in["ubx"]][:] = problem.ubw - w
            qp_start = time.perf_counter()
            code = self._run_qp(qp)
            qp_elapsed += time.perf_counter() - qp_start
            stats = qp.stats()
            elapsed += time.perf_counter() - start
            step = qp.outputs[self._qp_x]
            status = str(stats.get("return_status", code))
            success = (code == 0 and bool(stats.get("success", False))
                       and bool(np.all(np.isfinite(step))))
            if not success:
                break
            w = w + step
        return SolveResult(w, success, status, iterations, elapsed, p, qp_elapsed)


def _definite(matrix: np.ndarray) -> bool:
    """Whether the symmetric ``matrix`` is positive definite (a Cholesky factorisation)."""
    return kkt_kernel.cholesky_block(matrix, 0, np.empty_like(matrix))


class ReducedRtiSolver:
    """Real-time iteration on a reduced Hankel problem, in numpy.

    Same iteration as :class:`RtiSolver`, but the products with the basis are formed by
    BLAS instead of an expanded CasADi graph: with ``g = B z`` the Jacobian of the affine
    residual rows is ``W_lin B[lin_rows]`` and that of the constraints ``B[con_rows]``, both
    fixed until the basis is refreshed, so their Hessian ``B_lin' B_lin`` is formed once per
    refresh. Each iteration evaluates only the kinematic residual (3d) of the velocities
    ``x = B[nl_rows] z``, with its gradient and Hessian in z in closed form
    (:class:`~kideepc_ros.core.pose_residual.PoseResidual`). Nothing here depends on T.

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
        qp_structure = {"h": ca.Sparsity.dense(rank, rank),
                        "a": ca.Sparsity.dense(n_con, rank)}
        self._qp_function, self._qp = _make_conic(qp_solver, qp_structure)
        self._run_qp = _QuietFirstCall(qp_solver == "qpoases")
        names = self._qp_function.name_in()
        self._qp_in = {name: names.index(name) for name in names}
        self._qp_x = self._qp_function.name_out().index("x")
        self._qp.inputs[self._qp_in["lbx"]][:] = -np.inf
        self._qp.inputs[self._qp_in["ubx"]][:] = np.inf
        self._version = -1
        self._scaled_offset = np.zeros(lifted.lin_rows.size)
        equal = problem.lbg == problem.ubg
        self._eq, self._in = np.flatnonzero(equal), np.flatnonzero(~equal)
        self._step = np.zeros(rank)
        kkt_kernel.warm_up()
        self._pinned: np.ndarray | None = None
        self.equality_shortcut = True
        """Try the equality-only KKT solve before the QP solver (exact when it is taken)."""
        self.kkt_steps = 0
        self.line_search = True
        """Backtrack on a merit function (see :meth:`_damped`)."""
        self.damped_steps = 0
        self.name = f"rti/{qp_solver}"

    def _equality_step(self, hessian: np.ndarray, gradient: np.ndarray, lba: np.ndarray,
                       uba: np.ndarray) -> int:
        """:data:`~kideepc_ros.core.kkt_kernel.SOLVED` with the QP's solution in
        ``self._step`` if no inequality is active at it;
        :data:`~kideepc_ros.core.kkt_kernel.BOUND_ACTIVE` if one is (or there is no
        shortcut: the QP solver decides); :data:`~kideepc_ros.core.kkt_kernel.INDEFINITE`
        if the Hessian is not positive definite on the directions the equalities leave free.

        Solves the QP with the equality constraints alone (the initial window (3e) and
        (3f)) and accepts the step only if it satisfies every inequality row (bounds (3g))
        to ``1e-9``. The QP is convex, so that step, with zero inequality multipliers, is
        then its exact solution; otherwise the QP solver decides the active set. The basis
        is rotated so that the equalities read ``R' d[:k] = b_e`` (see ``pinned_rows`` of
        :class:`~kideepc_ros.core.data.HankelBasis`): ``d[:k]`` by a k x k solve, ``d[k:]``
        from the reduced (r - k) Hessian by a Cholesky solve, which reports an indefinite
        Hessian as well (compiled: :mod:`~kideepc_ros.core.kkt_kernel`). In tracking no
        bound is active in most steps, and this is several times cheaper than a QP solver
        call.
        """
        if not self.equality_shortcut or self._pinned is None:
            return kkt_kernel.BOUND_ACTIVE
        return kkt_kernel.equality_step(hessian, gradient, self._pinned_inverse, lba, uba,
                                        self._eq, self._in, self._b_con_in, self._step)

    def _use_basis(self) -> None:
        lifted = self._lifted
        basis = lifted.basis.basis
        self._b_nl = np.ascontiguousarray(basis[lifted.nl_rows])
        if self._pose is not None:
            self._pose.use_basis(self._b_nl)
        self._b_lin = basis[lifted.lin_rows] * lifted.lin_weights[:, None]
        self._h_lin = self._b_lin.T @ self._b_lin
        self._b_con = basis[lifted.con_rows]
        self._qp.inputs[self._qp_in["a"]][:] = self._b_con.ravel(order="F")
        self._b_con_in = np.ascontiguousarray(self._b_con[self._in])
        # With the basis rotated for the pinned rows, B[eq] = [R', 0].
        k = self._eq.size
        a_eq = self._b_con[self._eq]
        self._pinned = None
        if (k and np.allclose(a_eq[:, k:], 0.0, atol=1e-12)
                and np.linalg.cond(a_eq[:, :k]) < 1e10):
            self._pinned = a_eq[:, :k]
            self._pinned_inverse = np.linalg.inv(self._pinned)
        self._version = lifted.basis.version

    def solve(self, w0: np.ndarray, data: StepData, iterations: int = 1) -> SolveResult:
        """Take ``iterations`` Gauss-Newton steps from ``w0`` on this step's ``data``."""
        lifted, qp, pose = self._lifted, self._qp, self._pose
        w = np.array(lifted.prepare(data, w0), dtype=float)
        if lifted.basis.version != self._version:
            self._use_basis()
        problem = self.problem
        np.multiply(lifted.lin_weights, lifted.lin_offset, out=self._scaled_offset)
        regulariser = lifted.lambda_alpha * lifted.basis.metric_inverse
        base = self._h_lin + regulariser  # the Hessian of the affine rows and ||alpha||^2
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
                self.kkt_steps += 1
            else:
                h_in[:] = hessian.ravel()
                g_in[:] = gradient
                code = self._run_qp(qp)
                stats = qp.stats()
                step = qp.outputs[self._qp_x]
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
        return SolveResult(w, success, status, iterations, elapsed, None, qp_elapsed)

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
            trial_nl = self._pose.value(self._b_nl @ trial, lifted.p_nl)
            trial_con = self._b_con @ trial - lifted.con_offset
            if self._merit(trial, trial_lin, regulariser, trial_con, trial_nl) <= before:
                return step
            step = 0.5 * step
        self.damped_steps += 1
        return step

    LINE_SEARCH_HALVINGS = 3

    LINE_SEARCH_ABOVE = 0.1
    """The merit test runs on steps that move a planned velocity by more than this (m/s,
    rad/s). Smaller steps are taken whole: in tracking they are most steps (median 0.03,
    p99 0.06 noise-free, 0.09 with 1 cm odometry noise), the line search never shortened
    one of them, and the test costs about a tenth of the tick (measured)."""


class IpoptSolver:
    """Full NLP solve with IPOPT (exact Hessian), warm-started, capped in iterations and time.

    Args:
        problem: the built problem.
        max_iterations: IPOPT ``max_iter``.
        max_wall_time: IPOPT ``max_wall_time`` (s).
    """

    def __init__(self, problem: Problem, max_iterations: int = 100,
                 max_wall_time: float = 0.04) -> None:
        self.problem = problem
        r = problem.residual
        cost = ca.dot(r, r)
        if problem.quadratic is not None:
            cost = cost + ca.bilin(problem.quadratic, problem.w, problem.w)
        nlp = {"x": problem.w, "p": problem.p, "f": cost, "g": problem.constraints}
        self._bounds = {"lbg": problem.lbg, "ubg": problem.ubg, "lbx": problem.lbw,
                        "ubx": problem.ubw}
        # Measured alternatives that were slower here (KiDeePC, paper sizes): MX without
        # expansion, alpha' G alpha with a numpy Gram matrix, lifting z = H_z alpha, a
        # Gauss-Newton hess_lag, and L-BFGS (which failed to converge).
        options = {
            "expand": True,
            "print_time": False,
            "error_on_fail": False,
            "ipopt": {"print_level": 0, "sb": "yes", "max_iter": max_iterations,
                      "max_wall_time": max_wall_time, "tol": 1e-8,
                      "warm_start_init_point": "yes", "warm_start_bound_push": 1e-9,
                      "warm_start_mult_bound_push": 1e-9, "mu_init": 1e-4},
        }
        self._nlp = ca.nlpsol("nlp", "ipopt", nlp, options)
        self._lam_g: np.ndarray | None = None
        self.name = "ipopt"

    def solve(self, w0: np.ndarray, data: StepData, iterations: int = 1) -> SolveResult:
        """Solve to convergence from ``w0`` (``iterations`` is ignored)."""
        problem = self.problem
        p, w0 = problem.parameters_and_start(data, w0)
        kwargs = {"x0": w0, "p": p, **self._bounds}
        if self._lam_g is not None:
            kwargs["lam_g0"] = self._lam_g
        start = time.perf_counter()
        solution = self._nlp(**kwargs)
        elapsed = time.perf_counter() - start
        stats = self._nlp.stats()
        w = np.asarray(solution["x"]).ravel()
        success = bool(stats.get("success", False)) and bool(np.all(np.isfinite(w)))
        if success:
            self._lam_g = np.asarray(solution["lam_g"]).ravel()
        return SolveResult(w, success, str(stats.get("return_status", "")),
                           int(stats.get("iter_count", 0)), elapsed, p, elapsed)


def build_solver(problem: Problem, solver: str, qp_solver: str = "daqp",
                 max_iterations: int = 100, max_solve_time: float = 0.04,
                 hessian: str = "exact"):
    """The solver named by the ``solver`` parameter (``rti`` or ``ipopt``); ``hessian``
    applies to the reduced form's rti solver."""
    if solver == "rti":
        if problem.lifted is not None:
            return ReducedRtiSolver(problem, qp_solver, hessian)
        if qp_solver == "osqp" and problem.name in ("kideepc", "deepc"):
            warnings.warn(
                "parameter 'qp_solver' = osqp with 'hankel_form' = full: the condensed "
                "Hessian is badly conditioned (about 1e14 at the paper's weights) and OSQP "
                "failed about half the steps; use qp_solver daqp or hankel_form reduced",
                RuntimeWarning, stacklevel=2)
        return RtiSolver(problem, qp_solver)
    if solver == "ipopt":
        return IpoptSolver(problem, max_iterations, max_solve_time)
    raise ValueError(f"unknown solver '{solver}'")
