"""Compiled (numba) loops of :class:`~kideepc_ros.core.hankel_basis.HankelBasis`: the slide's
rank-two update of the metric inverse, and the causal fit's solves with a leading block of
one Cholesky factor.

Why compiled: the Woodbury update is about 30 000 multiply-adds, but in numpy it took eight
calls (two projections, the capacitance, its 2 x 2 inverse, the outer product). See
:meth:`~kideepc_ros.core.hankel_basis.HankelBasis._slide`. numpy has no triangular solve
(its ``solve`` factors the matrix again, O(a^3) for O(a^2) work).
"""

from __future__ import annotations

import numpy as np
from numba import njit

_FAST = {"reassoc", "contract"}  # vectorised sums; no assumption about NaN or inf


@njit(cache=True, fastmath=_FAST)
def woodbury_slide(metric_inverse: np.ndarray, basis: np.ndarray, new: np.ndarray,
                   old: np.ndarray) -> bool:
    """``M^-1`` of ``M + b_new b_new' - b_old b_old'`` in place, ``b = B' column``.

    Args:
        metric_inverse: ``M^-1`` (r, r), symmetric; updated in place.
        basis: B (rows, r).
        new, old: the column entering and the column leaving D (rows,).

    Returns:
        False, with ``metric_inverse`` untouched, if rounding would lose definiteness:
        ``M'`` stays positive definite iff ``1 + b_new' M^-1 b_new > 0`` (always) and the
        downdate keeps it so, i.e. ``det(C) < 0`` with ``C = diag(1, -1) + U' M^-1 U``.
    """
    rows, rank = basis.shape
    b_new, b_old = np.zeros(rank), np.zeros(rank)
    for i in range(rows):
        for a in range(rank):
            b_new[a] += basis[i, a] * new[i]
            b_old[a] += basis[i, a] * old[i]
    mu_new, mu_old = np.empty(rank), np.empty(rank)
    for a in range(rank):
        along_new = along_old = 0.0
        for b in range(rank):
            along_new += metric_inverse[a, b] * b_new[b]
            along_old += metric_inverse[a, b] * b_old[b]
        mu_new[a], mu_old[a] = along_new, along_old
    c00, c01, c11 = 1.0, 0.0, -1.0
    for a in range(rank):
        c00 += b_new[a] * mu_new[a]
        c01 += b_new[a] * mu_old[a]
        c11 += b_old[a] * mu_old[a]
    determinant = c00 * c11 - c01 * c01
    if not determinant < -1e-12 * max(1.0, abs(c00)):
        return False
    i00, i01, i11 = c11 / determinant, -c01 / determinant, c00 / determinant
    for a in range(rank):
        along_new = i00 * mu_new[a] + i01 * mu_old[a]
        along_old = i01 * mu_new[a] + i11 * mu_old[a]
        for b in range(rank):
            metric_inverse[a, b] -= along_new * mu_new[b] + along_old * mu_old[b]
    return True


@njit(cache=True, fastmath=_FAST)
def leading_cholesky_solve(factor: np.ndarray, size: int, rhs: np.ndarray) -> np.ndarray:
    """``X`` (size, k) with ``L_a L_a' X = rhs``, ``L_a`` the leading ``size`` x ``size``
    block of the lower Cholesky factor ``factor`` (that block is the factor of the matrix's
    leading block); ``rhs`` (size, k). Forward then back substitution, O(size^2 k)."""
    columns = rhs.shape[1]
    out = np.empty((size, columns))
    for c in range(columns):
        for i in range(size):  # L y = b
            total = rhs[i, c]
            for q in range(i):
                total -= factor[i, q] * out[q, c]
            out[i, c] = total / factor[i, i]
        for i in range(size - 1, -1, -1):  # L' x = y
            total = out[i, c]
            for q in range(i + 1, size):
                total -= factor[q, i] * out[q, c]
            out[i, c] = total / factor[i, i]
    return out


def warm_up() -> None:
    """Compile (or load from the cache) for the types the basis uses."""
    woodbury_slide(np.eye(2), np.eye(2), np.ones(2), np.zeros(2))
    leading_cholesky_solve(np.eye(2), 1, np.ones((2, 1)))
