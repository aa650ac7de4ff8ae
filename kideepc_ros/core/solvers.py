"""Solvers for a :class:`~kideepc_ros.core.problems.Problem`, each built once.

- :class:`RtiSolver`: Gauss-Newton real-time iteration. The residual and constraints are
  linearised at the warm start (a CasADi Function built once), the Gauss-Newton Hessian
  ``J' J`` is formed in numpy, and one QP is solved by a CasADi conic plugin (daqp by
  default). For DeePC, whose residual is affine, the one QP is the exact solution.
- :class:`IpoptSolver`: the full NLP with exact Hessian through IPOPT, with an iteration
  and a wall-time cap so that a step never runs away.

Both return a :class:`SolveResult` and never raise on a numerical failure: it is reported.
The reduced form's solver is :mod:`~kideepc_ros.core.reduced_rti_solver`; the one the
settings name is built by :func:`~kideepc_ros.core.builders.build_solver`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .buffered_function import BufferedFunction
from .conic import QuietFirstCall, make_conic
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
        self._qp_function, self._qp = make_conic(qp_solver, qp_structure)
        self._run_qp = QuietFirstCall(qp_solver == "qpoases")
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
