"""KiDeePC's pose residual (3a)/(3d) with its derivatives in the reduced form's coordinates.

The unicycle's poses over the horizon are, for both propagation rules of
:func:`~kideepc_ros.core.model.rollout_kinematics`,

    theta_k = theta_0 + Ts sum_{j<k} h_j,   p_k = p_0 + Ts sum_{j<k} s_j [cos phi_j, sin phi_j],

with the speed ``s``, the heading increment ``h`` and the heading ``phi`` affine in the
velocities ``x_dyn`` (Euler: ``s_j = v_j``, ``h_j = omega_j``, ``phi_j = theta_j``;
trapezoidal: means of consecutive velocities and the mid-step heading). The velocities are
rows of ``g = B z``, so for a basis the derivatives ``S = [ds; dphi]`` (2N x r) of ``s`` and
``phi`` in ``z`` are constant. The Gauss-Newton Hessian of the position residuals and their
curvature ``sum_i r_i Hess(r_i)`` are then ``S' K S`` with a 2N x 2N kernel ``K`` formed
elementwise each step:

    K = q_x Ts^2 (W2 .* a a') + q_y Ts^2 (W2 .* b b') + [[0, diag(m)], [diag(m), diag(n)]],

``a = [cos phi; -s sin phi]``, ``b = [sin phi; s cos phi]``, ``W2 = [[W, W], [W, W]]`` with
``W_ij = N - max(i, j)`` (the cumulative sums), ``m``, ``n`` the second derivatives weighted
by the later poses' residuals; the heading residual is affine (its ``J'J`` is fixed).

Why by hand: CasADi would form the dense 3N x 2N Jacobian and 2N x 2N Hessian in the
velocities (a VM evaluation about as long as the rest of the step), then ``J'J`` and two
products with the basis; this takes one product less and no Jacobian at all (measured about
twice as fast). CasADi still defines the same residual symbolically (IPOPT, the plan, the
full form), and the tests check that both agree.
"""

from __future__ import annotations

import numpy as np

from .model import N_DYN, N_KIN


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
        index = np.arange(horizon)
        cumulative = horizon - np.maximum(index[:, None], index[None, :])  # W = L'L
        self._kernel_pattern = np.tile(cumulative.astype(float), (2, 2))
        self._summed = sample_time * np.tril(np.ones((horizon, horizon)))
        self._scales = (sample_time * self.sqrt_q[:2]) ** 2
        self._derivatives: np.ndarray | None = None
        self._theta_jacobian: np.ndarray | None = None
        self._theta_hessian: np.ndarray | None = None
        self._kernel = np.zeros((2 * horizon, 2 * horizon))
        self._state: tuple | None = None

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
        self._derivatives = np.vstack([self._averaged(d_v), d_heading])  # S = [ds; dphi]
        self._derivatives_t = np.ascontiguousarray(self._derivatives.T)
        self._theta_jacobian = self.sqrt_q[2] * d_theta
        self._theta_hessian = self._theta_jacobian.T @ self._theta_jacobian

    def _walk(self, x: np.ndarray, p_nl: np.ndarray):
        """(residual (N, 3), speeds s, cos phi, sin phi) at velocities ``x``."""
        ts = self.sample_time
        velocities = x.reshape(self.horizon, N_DYN)
        if not self.fitted_start:
            velocities = velocities.copy()
            velocities[0] = p_nl[:N_DYN]
        if self._average is not None:
            velocities = self._average @ velocities
        speed, increment = velocities[:, 0], velocities[:, 1]
        pose0 = p_nl[N_DYN:N_DYN + N_KIN]
        theta = np.cumsum(increment)
        theta *= ts
        theta += pose0[2]  # theta_1..theta_N
        heading = np.concatenate(([pose0[2]], theta[:-1]))
        if self._shift:
            heading += self._shift * ts * increment
        trig = np.empty((self.horizon, 2))
        np.cos(heading, out=trig[:, 0])
        np.sin(heading, out=trig[:, 1])
        residual = np.empty((self.horizon, N_KIN))
        residual[:, :2] = self._summed @ (trig * speed[:, None])  # Ts sum_{j<k}
        residual[:, :2] += pose0[:2]
        residual[:, 2] = theta
        residual -= p_nl[N_DYN + N_KIN:].reshape(self.horizon, N_KIN)
        residual *= self.sqrt_q
        return residual, speed, trig[:, 0], trig[:, 1]

    def value(self, x: np.ndarray, p_nl: np.ndarray) -> np.ndarray:
        """The residual (3N,) at velocities ``x`` (2N,) for the step's ``p_nl``."""
        return self._walk(x, p_nl)[0].ravel()

    def evaluate(self, x: np.ndarray, p_nl: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The residual (3N,) and the gradient ``(J B)' r`` (r,) at velocities
        ``x = B[nl_rows] z``; :meth:`hessian` then gives the Hessian there."""
        ts, sqrt_q = self.sample_time, self.sqrt_q
        residual, speed, cos_h, sin_h = self._walk(x, p_nl)
        # Sums over the later poses k > j of r_k sqrt(q) Ts: the weights of step j.
        later_x = np.cumsum(residual[::-1, 0])[::-1] * (ts * sqrt_q[0])
        later_y = np.cumsum(residual[::-1, 1])[::-1] * (ts * sqrt_q[1])
        # The rows of d(s cos phi) and d(s sin phi) in [s; phi], as columns.
        along = np.empty((2 * self.horizon, 2))
        along[: self.horizon, 0], along[: self.horizon, 1] = cos_h, sin_h
        np.multiply(-speed, sin_h, out=along[self.horizon:, 0])
        np.multiply(speed, cos_h, out=along[self.horizon:, 1])
        forward = cos_h * later_x + sin_h * later_y  # later residuals along the heading
        mixed = cos_h * later_y - sin_h * later_x  # weight of d2/(ds dphi)
        weights = np.concatenate([forward, speed * mixed])
        gradient = self._derivatives_t @ weights + self._theta_jacobian.T @ residual[:, 2]
        self._state = (speed, along, forward, mixed)
        return residual.ravel(), gradient

    def hessian(self, curvature: bool = True) -> np.ndarray:
        """At the point of the last :meth:`evaluate`: ``(J B)'(J B)`` plus, with
        ``curvature``, ``B' (sum_i r_i Hess_x(r_i)) B`` (r, r)."""
        speed, along, forward, mixed = self._state
        kernel, n = self._kernel, self.horizon
        np.multiply((along * self._scales) @ along.T, self._kernel_pattern, out=kernel)
        if curvature:
            # Diagonals of the blocks [s, phi], [phi, s] and [phi, phi], as strided views.
            flat, stride = kernel.reshape(-1), 2 * n + 1
            flat[n: 2 * n * n: stride] += mixed
            flat[2 * n * n:: stride] += mixed
            flat[2 * n * n + n:: stride] -= speed * forward
        return self._derivatives_t @ (kernel @ self._derivatives) + self._theta_hessian
