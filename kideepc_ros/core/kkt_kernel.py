"""The reduced RTI's equality-constrained step, compiled (numba).

Why compiled: the step is a 62 x 62 Cholesky solve and a product with the inequality rows,
but in numpy and scipy it took about a dozen calls (index, slice, copy, LAPACK ``dposv``,
product, compare): 26 us, against about 14 us here, most of it LAPACK's Cholesky (measured,
KiDeePC at the paper's sizes). See
:meth:`~kideepc_ros.core.solvers.ReducedRtiSolver._equality_step` for what it solves.
"""

from __future__ import annotations

import numpy as np
from numba import njit

SOLVED = 0
"""The step satisfies every inequality row: it is the QP's solution."""
BOUND_ACTIVE = 1
"""A row's bound would be violated (or the step is not finite): the QP solver decides."""
INDEFINITE = 2
"""The Hessian is not positive definite on the directions the equalities leave free."""

BOUND_TOLERANCE = 1e-9


@njit(cache=True)
def equality_step(hessian: np.ndarray, gradient: np.ndarray, pinned_inverse: np.ndarray,
                  lower: np.ndarray, upper: np.ndarray, equal_rows: np.ndarray,
                  inequality_rows: np.ndarray, b_inequality: np.ndarray,
                  step: np.ndarray) -> int:
    """Solve ``min 1/2 d'Hd + g'd`` s.t. the pinned equalities ``R' d[:k] = lower[eq]``
    into ``step`` (r,); returns :data:`SOLVED`, :data:`BOUND_ACTIVE` or :data:`INDEFINITE`.

    Args:
        hessian: H (r, r), symmetric.
        gradient: g (r,).
        pinned_inverse: ``(R')^-1`` (k, k): the equality rows of the constraint matrix are
            ``[R', 0]`` in the rotated basis.
        lower, upper: the QP's row bounds (n_con,).
        equal_rows, inequality_rows: indices of the rows with equal / unequal bounds.
        b_inequality: the inequality rows of the constraint matrix (n_in, r).
        step: output (r,).
    """
    k, rank = pinned_inverse.shape[0], hessian.shape[0]
    free = rank - k
    for a in range(k):
        total = 0.0
        for b in range(k):
            total += pinned_inverse[a, b] * lower[equal_rows[b]]
        step[a] = total
    reduced, rhs = np.empty((free, free)), np.empty(free)
    for a in range(free):
        total = gradient[k + a]
        for b in range(k):
            total += hessian[k + a, b] * step[b]
        rhs[a] = -total
        for b in range(free):
            reduced[a, b] = hessian[k + a, k + b]
    try:
        factor = np.linalg.cholesky(reduced)  # LAPACK potrf; raises if not definite
    except Exception:  # noqa: BLE001 - numba raises LinAlgError, caught as Exception
        return INDEFINITE
    for a in range(free):  # forward substitution: L y = rhs
        total = rhs[a]
        for b in range(a):
            total -= factor[a, b] * rhs[b]
        rhs[a] = total / factor[a, a]
    for a in range(free - 1, -1, -1):  # back substitution: L' d = y
        total = rhs[a]
        for b in range(a + 1, free):
            total -= factor[b, a] * step[k + b]
        step[k + a] = total / factor[a, a]
    for i in range(inequality_rows.size):
        row = inequality_rows[i]
        value = 0.0
        for b in range(rank):
            value += b_inequality[i, b] * step[b]
        # NaN fails both comparisons, so a non-finite step is refused too.
        if not (value - lower[row] >= -BOUND_TOLERANCE
                and upper[row] - value >= -BOUND_TOLERANCE):
            return BOUND_ACTIVE
    return SOLVED


def warm_up() -> None:
    """Compile (or load from the cache) for the types the solver uses."""
    rows = np.arange(1)
    equality_step(np.eye(2), np.zeros(2), np.eye(1), np.zeros(2), np.zeros(2), rows,
                  rows + 1, np.zeros((1, 2)), np.zeros(2))
