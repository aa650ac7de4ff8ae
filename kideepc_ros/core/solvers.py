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

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .problems import Problem


@dataclass
class SolveResult:
    """Outcome of one solve.

    Attributes:
        w: decision variables at the solution (or the best iterate), shape (n_w,).
        success: the solver reports convergence (RTI: the QP was solved).
        status: solver's own return status text.
        iterations: solver iterations (RTI: the number of QPs).
        solve_time: wall time of the solver call(s) only (s).
    """

    w: np.ndarray
    success: bool
    status: str
    iterations: int
    solve_time: float


_QP_OPTIONS = {
    "daqp": {},
    "qpoases": {"printLevel": "none", "sparse": False, "error_on_fail": False},
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7,
                      "max_iter": 20000, "polish": True}},
}


class RtiSolver:
    """Gauss-Newton SQP with ``iterations`` QPs per call (1 = real-time iteration).

    Args:
        problem: the built problem.
        qp_solver: CasADi conic plugin name (daqp, qpoases, osqp).
    """

    def __init__(self, problem: Problem, qp_solver: str = "daqp") -> None:
        self.problem = problem
        w, p = problem.w, problem.p
        r, g = problem.residual, problem.constraints
        self._linearise = ca.Function("linearise", [w, p],
                                      [r, ca.jacobian(r, w), g, ca.jacobian(g, w)])
        n_w, n_g = problem.n_w, int(g.numel())
        qp_structure = {"h": ca.Sparsity.dense(n_w, n_w), "a": ca.Sparsity.dense(n_g, n_w)}
        options = {"error_on_fail": False, **_QP_OPTIONS[qp_solver]}
        self._qp = ca.conic("qp", qp_solver, qp_structure, options)
        self.name = f"rti/{qp_solver}"

    def solve(self, w0: np.ndarray, p: np.ndarray, iterations: int = 1) -> SolveResult:
        """Take ``iterations`` Gauss-Newton steps from ``w0`` with parameters ``p``."""
        problem = self.problem
        w = np.array(w0, dtype=float)
        elapsed = 0.0
        success, status = True, "no QP"
        for _ in range(iterations):
            start = time.perf_counter()
            r, jr, g, jg = (np.asarray(m) for m in self._linearise(w, p))
            r, g = r.ravel(), g.ravel()
            hessian = jr.T @ jr
            gradient = jr.T @ r
            solution = self._qp(h=hessian, g=gradient, a=jg, lba=problem.lbg - g,
                                uba=problem.ubg - g, lbx=problem.lbw - w, ubx=problem.ubw - w)
            stats = self._qp.stats()
            elapsed += time.perf_counter() - start
            status = str(stats.get("return_status", ""))
            step = np.asarray(solution["x"]).ravel()
            success = bool(stats.get("success", False)) and bool(np.all(np.isfinite(step)))
            if not success:
                break
            w = w + step
        return SolveResult(w, success, status, iterations, elapsed)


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
        nlp = {"x": problem.w, "p": problem.p, "f": ca.dot(r, r), "g": problem.constraints}
        options = {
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

    def solve(self, w0: np.ndarray, p: np.ndarray, iterations: int = 1) -> SolveResult:
        """Solve to convergence from ``w0`` (``iterations`` is ignored)."""
        problem = self.problem
        kwargs = {"x0": w0, "p": p, "lbg": problem.lbg, "ubg": problem.ubg,
                  "lbx": problem.lbw, "ubx": problem.ubw}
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
                           int(stats.get("iter_count", 0)), elapsed)


def build_solver(problem: Problem, solver: str, qp_solver: str = "daqp",
                 max_iterations: int = 100, max_solve_time: float = 0.04):
    """The solver named by the ``solver`` parameter (``rti`` or ``ipopt``)."""
    if solver == "rti":
        return RtiSolver(problem, qp_solver)
    if solver == "ipopt":
        return IpoptSolver(problem, max_iterations, max_solve_time)
    raise ValueError(f"unknown solver '{solver}'")
