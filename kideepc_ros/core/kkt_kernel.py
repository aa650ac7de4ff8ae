"""The reduced RTI's equality-constrained step, compiled (numba).

Why compiled: the step is a 62 x 62 Cholesky solve and a product with the inequality rows,
but in numpy and scipy it took about a dozen calls (index, slice, copy, LAPACK ``dposv``,
product, compare): 26 us, against about 10 us here (measured, KiDeePC at the paper's sizes).
The Cholesky factorisation is written out: at this size LAPACK's ``potrf`` (numpy's, scipy's
or numba's binding) took 13-18 us against 8 us for the plain loops, whose dot products LLVM
vectorises once it may reassociate them (``fastmath`` reassoc/contract only: NaN and inf
keep their meaning, and the tests check the results against LAPACK and CasADi). See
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

_FAST = {"reassoc", "contract"}  # vectorised sums; no assumption about NaN or inf


@njit(cache=True, fastmath=_FAST)
def cholesky_block(matrix: np.ndarray, start: int, factor: np.ndarray) -> bool:
    """The lower Cholesky factor of ``matrix[start:, start:]`` into ``factor`` (only its
    lower triangle is written); False if the block is not positive definite (or not
    finite)."""
    size = matrix.shape[0] - start
    for j in range(size):
        pivot = matrix[start + j, start + j]
        for q in range(j):
            pivot -= factor[j, q] * factor[j, q]
        if not pivot > 0.0:
            return False
        diagonal = np.sqrt(pivot)
        factor[j, j] = diagonal
        for i in range(j + 1, size):
            total = matrix[start + i, start + j]
            for q in range(j):
                total -= factor[i, q] * factor[j, q]
            factor[i, j] = total / diagonal
    return True


@njit(cache=True, fastmath=_FAST)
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
    rhs = np.empty(free)
    for a in range(free):
        total = gradient[k + a]
        for b in range(k):
            total += hessian[k + a, b] * step[b]
        rhs[a] = -total
    factor = np.empty((free, free))
    if not cholesky_block(hessian, k, factor):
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
