"""Compiled loops of :class:`~kideepc_ros.core.pose_residual.PoseResidual` (numba).

Why compiled: the horizon's recursion (cumulative headings and positions, sums over the
later poses, the Jacobian rows in z as running sums) is a few thousand multiply-adds, but in
numpy it took about forty array calls of a microsecond each: 67 us for the residual, the
gradient and the Hessian, a quarter of the whole tick. Here the residual, the gradient and
the Jacobian rows take about 7 us, and the Hessian about 25 us with its two BLAS products
(measured, KiDeePC at the paper's sizes). numba compiles on the first call of a process and
caches the machine code beside this file (or in the user's cache directory where that is
read-only); :func:`warm_up` makes that happen at start-up, not in the first tick.

Conventions, shared by the functions: ``horizon`` N; velocities ``x`` (2N,) interleaved
``[v_0, omega_0, ...]``; ``p_nl`` (5 + 3N,) is ``[x_dyn,0 (2), pose_0 (3), ref_1..N (3N)]``;
``shift`` is 0 (Euler) or 0.5 (trapezoidal, whose speeds and increments are means of
consecutive velocities); ``sqrt_q`` (3,); ``d_speed``, ``d_heading`` (N, r) the derivatives
of the speeds and headings in z; the residual (3N,) is k-major ``sqrt_q * (pose_k - ref_k)``.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def walk(x: np.ndarray, p_nl: np.ndarray, sample_time: float, sqrt_q: np.ndarray,
         fitted_start: bool, shift: float, residual: np.ndarray, speed: np.ndarray,
         cos_h: np.ndarray, sin_h: np.ndarray) -> None:
    """Fill ``residual`` (3N,), the speeds ``s`` (N,) and ``cos``/``sin`` of the headings
    ``phi`` (N,) at velocities ``x``."""
    n = speed.shape[0]
    increment = np.empty(n)
    for j in range(n):
        following = min(j + 1, n - 1)
        if shift == 0.0:
            following = j
        v_j, w_j = x[2 * j], x[2 * j + 1]
        v_f, w_f = x[2 * following], x[2 * following + 1]
        if not fitted_start:
            if j == 0:
                v_j, w_j = p_nl[0], p_nl[1]
            if following == 0:
                v_f, w_f = p_nl[0], p_nl[1]
        speed[j] = 0.5 * (v_j + v_f)
        increment[j] = 0.5 * (w_j + w_f)
    p_x, p_y, theta = p_nl[2], p_nl[3], p_nl[4]
    for j in range(n):
        heading = theta + shift * sample_time * increment[j]
        cos_h[j] = np.cos(heading)
        sin_h[j] = np.sin(heading)
        p_x += sample_time * speed[j] * cos_h[j]
        p_y += sample_time * speed[j] * sin_h[j]
        theta += sample_time * increment[j]
        ref = 5 + 3 * j
        residual[3 * j] = sqrt_q[0] * (p_x - p_nl[ref])
        residual[3 * j + 1] = sqrt_q[1] * (p_y - p_nl[ref + 1])
        residual[3 * j + 2] = sqrt_q[2] * (theta - p_nl[ref + 2])


@njit(cache=True)
def gradient_terms(residual: np.ndarray, speed: np.ndarray, cos_h: np.ndarray,
                   sin_h: np.ndarray, sample_time: float, sqrt_q: np.ndarray,
                   d_speed: np.ndarray, d_heading: np.ndarray, theta_jacobian: np.ndarray,
                   jacobian: np.ndarray, curvature_rows: np.ndarray,
                   gradient: np.ndarray) -> None:
    """The position Jacobian in z, ``jacobian`` (2N, r: rows p_x,1..N then p_y,1..N), the
    gradient ``J' r`` (r,), and the rows ``M`` (N, r) whose product ``d_heading' M`` and
    its transpose are the curvature ``sum_i r_i Hess(r_i)`` of the position residuals.

    Pose k depends on the steps j < k, so row k of the Jacobian is the running sum of the
    steps' rows ``Ts sqrt_q (d(s cos phi), d(s sin phi))_j``; the curvature weights are the
    sums of the residuals of the later poses.
    """
    n, rank = d_speed.shape
    scale_x, scale_y = sample_time * sqrt_q[0], sample_time * sqrt_q[1]
    later_x = later_y = 0.0
    for j in range(n - 1, -1, -1):
        later_x += scale_x * residual[3 * j]
        later_y += scale_y * residual[3 * j + 1]
        forward = cos_h[j] * later_x + sin_h[j] * later_y  # along the heading
        mixed = cos_h[j] * later_y - sin_h[j] * later_x  # d2/(ds dphi)
        half_phi = -0.5 * speed[j] * forward  # half of d2/dphi2
        for i in range(rank):
            curvature_rows[j, i] = mixed * d_speed[j, i] + half_phi * d_heading[j, i]
    for i in range(rank):
        gradient[i] = 0.0
        jacobian[0, i] = jacobian[n, i] = 0.0
    for j in range(n):
        a_x, b_x = scale_x * cos_h[j], -scale_x * speed[j] * sin_h[j]
        a_y, b_y = scale_y * sin_h[j], scale_y * speed[j] * cos_h[j]
        r_x, r_y, r_theta = residual[3 * j], residual[3 * j + 1], residual[3 * j + 2]
        for i in range(rank):
            before_x = jacobian[j - 1, i] if j else 0.0
            before_y = jacobian[n + j - 1, i] if j else 0.0
            row_x = before_x + a_x * d_speed[j, i] + b_x * d_heading[j, i]
            row_y = before_y + a_y * d_speed[j, i] + b_y * d_heading[j, i]
            jacobian[j, i] = row_x
            jacobian[n + j, i] = row_y
            gradient[i] += row_x * r_x + row_y * r_y + theta_jacobian[j, i] * r_theta


@njit(cache=True)
def symmetric_sum(gauss_newton: np.ndarray, product: np.ndarray, fixed: np.ndarray,
                  plus: np.ndarray) -> np.ndarray:
    """``G + P + P' + F + A`` (r, r), a new array: one pass instead of four numpy calls."""
    size = fixed.shape[0]
    total = np.empty((size, size))
    for a in range(size):
        for b in range(size):
            total[a, b] = (gauss_newton[a, b] + product[a, b] + product[b, a] + fixed[a, b]
                           + plus[a, b])
    return total


def warm_up() -> None:
    """Compile (or load from the cache) every function for the types the solver uses."""
    n, rank = 2, 3
    x, p_nl, sqrt_q = np.zeros(2 * n), np.zeros(5 + 3 * n), np.ones(3)
    residual, speed, cos_h, sin_h = np.zeros(3 * n), np.zeros(n), np.zeros(n), np.zeros(n)
    walk(x, p_nl, 0.05, sqrt_q, True, 0.0, residual, speed, cos_h, sin_h)
    rows = np.zeros((n, rank))
    gradient_terms(residual, speed, cos_h, sin_h, 0.05, sqrt_q, rows, rows.copy(), rows.copy(),
                   np.zeros((2 * n, rank)), rows.copy(), np.zeros(rank))
    square = np.zeros((rank, rank))
    symmetric_sum(square, square, square, square)
