"""The problem and the solver the settings name, each built once.

:func:`build_problem`: the problem of a method in a Hankel form; :func:`build_solver`: its
solver (``rti`` or ``ipopt``).
"""

from __future__ import annotations

import warnings

from .config import ControllerSettings
from .problems import Problem, TrueModel
from .problems_hankel import build_deepc, build_kideepc
from .problems_nmpc import build_model_nmpc, build_nmpc
from .problems_reduced import build_deepc_reduced, build_kideepc_reduced
from .reduced_rti_solver import ReducedRtiSolver
from .solvers import IpoptSolver, RtiSolver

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


def build_solver(problem: Problem, solver: str, qp_solver: str = "daqp",
                 max_iterations: int = 100, max_solve_time: float = 0.04,
                 hessian: str = "exact") -> RtiSolver | ReducedRtiSolver | IpoptSolver:
    """The solver named by the ``solver`` parameter (``rti`` or ``ipopt``); ``hessian``
    applies to the reduced form's rti solver."""
    if solver == "rti":
        if problem.lifted is not None:
            return ReducedRtiSolver(problem, qp_solver, hessian)
        if qp_solver == "osqp" and problem.name in ("kideepc", "deepc"):
            warnings.warn(
                "parameter 'qp_solver' = osqp with 'hankel_form' = full: the condensed "
                "Hessian is badly conditioned and OSQP fails on many steps (docs/methods.md, "
                "Solvers); use qp_solver daqp or hankel_form reduced",
                RuntimeWarning, stacklevel=2)
        return RtiSolver(problem, qp_solver)
    if solver == "ipopt":
        return IpoptSolver(problem, max_iterations, max_solve_time)
    raise ValueError(f"unknown solver '{solver}'")
