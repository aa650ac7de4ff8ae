"""KiDeePC's pose residual (3a)/(3d) with its derivatives in the reduced form's coordinates.

The unicycle's poses over the horizon are, for both propagation rules of
:func:`~kideepc_ros.core.model.rollout_kinematics`,

    theta_k = theta_0 + Ts sum_{j<k} h_j,   p_k = p_0 + Ts sum_{j<k} s_j [cos phi_j, sin phi_j],

with the speed ``s``, the heading increment ``h`` and the heading ``phi`` affine in the
velocities ``x_dyn`` (Euler: ``s_j = v_j``, ``h_j = omega_j``, ``phi_j = theta_j``;
trapezoidal: means of consecutive velocities and the mid-step heading). The velocities are
rows of ``g = B z``, so for a basis the derivatives ``S = [ds; dphi]`` (2N x r) of ``s`` and
``phi`` in ``z`` are constant. The Jacobian of the positions in z is then a running sum over
the steps,

    J_x[k] = Ts sqrt(q_x) sum_{j<k} (cos phi_j ds_j - s_j sin phi_j dphi_j)   (J_y alike),

its Gauss-Newton Hessian ``J'J`` one product, and the curvature
``sum_i r_i Hess(r_i)`` is ``dphi' M + M' dphi`` with the rows
``M_j = m_j ds_j - s_j f_j dphi_j / 2``, ``f``, ``m`` the later poses' residuals along and
across the heading. The heading residual is affine (its ``J'J`` is fixed per basis).

Why by hand: CasADi would form the dense 3N x 2N Jacobian and 2N x 2N Hessian in the
velocities (a VM evaluation about as long as the rest of the step), then ``J'J`` and two
products with the basis; this forms no Jacobian in the velocities at all. The recursions
are compiled (:mod:`~kideepc_ros.core.pose_kernel`). CasADi still defines the same residual
symbolically (IPOPT, the plan, the full form), and the tests check that both agree.
"""

from __future__ import annotations

import numpy as np

from . import pose_kernel
from .model import N_KIN


class PoseResidual:
    """The pose residual ``r = vec(diag(sqrt_q) (poses_{1..N} - ref))``, k-major, of the
    velocities ``x = [v_0, omega_0, ..., v_{N-1}, omega_{N-1}]`` (the ``nl_rows`` of g).

    Args:
        horizon: N.
        sample_time: Ts (s).
        rule: ``euler`` or ``trapezoidal`` (see
            :func:`~kideepc_ros.core.model.rollout_kinematics`).
        sqrt_q: square roots of diag(Q), (3,).
        fitted_start: ``x_dyn,0`` is a decision (the first two rows of x); otherwise it is
            the measurement in the step's parameters and the first two rows of x are unused.
    """

    def __init__(self, horizon: int, sample_time: float, rule: str, sqrt_q: np.ndarray,
                 fitted_start: bool) -> None:
        if rule not in ("euler", "trapezoidal"):
            raise ValueError(f"unknown kinematics rule '{rule}'")
        self.horizon, self.sample_time = horizon, sample_time
        self.sqrt_q = np.asarray(sqrt_q, dtype=float)
        self.fitted_start = fitted_start
        # s = A v, h = A omega (A: identity, or the mean of consecutive samples), and
        # phi_j = theta_j + shift Ts h_j.
        self._average: np.ndarray | None = None
        self._shift = 0.0
        if rule == "trapezoidal":
            following = np.minimum(np.arange(horizon) + 1, horizon - 1)
            self._average = 0.5 * (np.eye(horizon) + np.eye(horizon)[following])
            self._shift = 0.5
        self._residual = np.zeros(N_KIN * horizon)
        self._speed, self._cos, self._sin = (np.zeros(horizon) for _ in range(3))
        self._theta_hessian: np.ndarray | None = None
        pose_kernel.warm_up()

    def _averaged(self, values: np.ndarray) -> np.ndarray:
        return values if self._average is None else self._average @ values

    def use_basis(self, b_nl: np.ndarray) -> None:
        """The velocity rows of the basis, (2N, r): their derivatives in z from now on."""
        d_v, d_omega = b_nl[0::2].copy(), b_nl[1::2].copy()
        if not self.fitted_start:
            d_v[0] = d_omega[0] = 0.0
        ts = self.sample_time
        d_increment = self._averaged(d_omega)
        d_theta = ts * np.cumsum(d_increment, axis=0)  # theta_1..theta_N
        d_heading = np.vstack([np.zeros((1, d_v.shape[1])), d_theta[:-1]])
        d_heading += self._shift * ts * d_increment  # phi_0..phi_{N-1}
        self._d_speed = np.ascontiguousarray(self._averaged(d_v))
        self._d_heading = np.ascontiguousarray(d_heading)
        self._theta_jacobian = np.ascontiguousarray(self.sqrt_q[2] * d_theta)
        self._theta_hessian = self._theta_jacobian.T @ self._theta_jacobian
        rank = b_nl.shape[1]
        self._jacobian = np.zeros((2 * self.horizon, rank))
        self._curvature_rows = np.zeros((self.horizon, rank))
        self._gradient = np.zeros(rank)
        self._zero_square = np.zeros((rank, rank))

    def _walk(self, x: np.ndarray, p_nl: np.ndarray) -> np.ndarray:
        """The residual (3N,) at velocities ``x``; speeds and headings kept for the
        derivatives."""
        residual = self._residual
        pose_kernel.walk(x, p_nl, self.sample_time, self.sqrt_q, self.fitted_start,
                         self._shift, residual, self._speed, self._cos, self._sin)
        return residual

    def value(self, x: np.ndarray, p_nl: np.ndarray) -> np.ndarray:
        """The residual (3N,) at velocities ``x`` (2N,) for the step's ``p_nl``."""
        return self._walk(x, p_nl).copy()

    def evaluate(self, x: np.ndarray, p_nl: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The residual (3N,) and the gradient ``(J B)' r`` (r,) at velocities
        ``x = B[nl_rows] z``; :meth:`hessian` then gives the Hessian there. Both arrays are
        overwritten by the next call."""
        residual = self._walk(x, p_nl)
        pose_kernel.gradient_terms(residual, self._speed, self._cos, self._sin,
                                   self.sample_time, self.sqrt_q, self._d_speed,
                                   self._d_heading, self._theta_jacobian, self._jacobian,
                                   self._curvature_rows, self._gradient)
        return residual, self._gradient

    def hessian(self, curvature: bool = True, plus: np.ndarray | None = None) -> np.ndarray:
        """At the point of the last :meth:`evaluate`: ``(J B)'(J B)`` plus, with
        ``curvature``, ``B' (sum_i r_i Hess_x(r_i)) B``, plus ``plus`` (r, r; e.g. the
        Hessian of the other cost terms), a new array (r, r)."""
        jacobian = self._jacobian
        curvature_part = (self._d_heading.T @ self._curvature_rows if curvature
                          else self._zero_square)
        return pose_kernel.symmetric_sum(jacobian.T @ jacobian, curvature_part,
                                         self._theta_hessian,
                                         self._zero_square if plus is None else plus)
