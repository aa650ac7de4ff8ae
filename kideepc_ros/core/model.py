"""The paper's unmanned ground vehicle (Sec. III), Euler-discretised.

State ``x = [p_x, p_y, theta, v, omega]`` (m, m, rad, m/s, rad/s), split as
``x_kin = x[:3]`` (configuration) and ``x_dyn = x[3:]`` (velocities).
Input ``u = [u_v, u_omega]`` (throttle and steering commands, dimensionless, nominally
in [-1, 1]). The heading is never wrapped: it is the integral of omega.

The same functions accept numpy arrays and CasADi symbols, so the plant simulator, the
NMPC prediction model and the KiDeePC kinematic propagation (3d) share one definition.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

N_KIN = 3
"""Number of kinematic states [p_x, p_y, theta]."""
N_DYN = 2
"""Number of dynamic states [v, omega]."""
N_STATE = N_KIN + N_DYN
N_INPUT = 2


def wrap_angle(angle: float) -> float:
    """``angle`` (rad) wrapped into [-pi, pi): for differences of headings (the heading
    itself is never wrapped)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _trig(theta):
    if isinstance(theta, (ca.SX, ca.MX, ca.DM)):
        return ca.cos(theta), ca.sin(theta)
    return np.cos(theta), np.sin(theta)


def _stack(parts):
    if any(isinstance(p, (ca.SX, ca.MX, ca.DM)) for p in parts):
        return ca.vertcat(*parts)
    return np.array(parts, dtype=float)


def f_kin(x_kin, x_dyn, sample_time: float):
    """Unicycle kinematics (1): ``x_kin[k+1] = f_kin(x_kin[k], x_dyn[k])``.

    Args:
        x_kin: pose ``[p_x, p_y, theta]`` at step k (m, m, rad), shape (3,).
        x_dyn: velocities ``[v, omega]`` at step k (m/s, rad/s), shape (2,).
        sample_time: Euler step Ts (s).

    Returns:
        The pose at step k + 1, shape (3,), same kind (numpy or CasADi) as the input.
    """
    cos_t, sin_t = _trig(x_kin[2])
    return _stack(
        [
            x_kin[0] + sample_time * x_dyn[0] * cos_t,
            x_kin[1] + sample_time * x_dyn[0] * sin_t,
            x_kin[2] + sample_time * x_dyn[1],
        ]
    )


@dataclass(frozen=True)
class VelocityLagDynamics:
    """First-order velocity lags (2): the paper's assumed UGV dynamics.

    ``v[k+1] = v[k] + Ts (u_v[k] - v[k]) / tau_v`` and likewise for omega.

    Attributes:
        sample_time: Ts (s).
        tau_v: linear-velocity time constant (s).
        tau_omega: angular-velocity time constant (s).
    """

    sample_time: float = 0.05
    tau_v: float = 0.3
    tau_omega: float = 0.2

    def __call__(self, x_dyn, u):
        """``x_dyn[k+1] = f_dyn(x_dyn[k], u[k])``; shapes (2,), (2,) -> (2,)."""
        ts = self.sample_time
        return _stack(
            [
                x_dyn[0] + ts * (u[0] - x_dyn[0]) / self.tau_v,
                x_dyn[1] + ts * (u[1] - x_dyn[1]) / self.tau_omega,
            ]
        )


@dataclass(frozen=True)
class UnicycleModel:
    """The full UGV: kinematics (1) driven by the velocity-lag dynamics (2).

    Attributes:
        dynamics: the velocity dynamics f_dyn; its ``sample_time`` is the model's Ts.
    """

    dynamics: VelocityLagDynamics = VelocityLagDynamics()

    @property
    def sample_time(self) -> float:
        """Euler step Ts (s)."""
        return self.dynamics.sample_time

    def step(self, x, u):
        """One Euler step of the full state, shapes (5,), (2,) -> (5,)."""
        x_kin_next = f_kin(x[:N_KIN], x[N_KIN:], self.sample_time)
        x_dyn_next = self.dynamics(x[N_KIN:], u)
        if isinstance(x_kin_next, np.ndarray) and isinstance(x_dyn_next, np.ndarray):
            return np.concatenate([x_kin_next, x_dyn_next])
        return ca.vertcat(x_kin_next, x_dyn_next)


def rollout_kinematics(x_kin0, x_dyn_seq, sample_time: float, rule: str = "euler"):
    """Propagate (3d) over a horizon: poses for k = 1..N from x_dyn for k = 0..N-1.

    Args:
        x_kin0: pose at k = 0, shape (3,).
        x_dyn_seq: velocities, a CasADi (2, N) matrix or numpy (N, 2) array.
        sample_time: Ts (s).
        rule: ``euler``: the paper's (3d), ``x_kin[k+1] = f_kin(x_kin[k], x_dyn[k])``, exact
            for its Euler-discretised plant. ``trapezoidal``: the mean of ``x_dyn[k]`` and
            ``x_dyn[k+1]`` over the step, at the midpoint heading (the last step, which has
            no ``x_dyn[N]``, holds ``x_dyn[N-1]``): second order for a robot that moves
            continuously, where Euler is off by about Ts |dv| / 2 a step.

    Returns:
        Poses for k = 1..N: CasADi (3, N) or numpy (N, 3), matching the input.
    """
    symbolic = isinstance(x_dyn_seq, (ca.SX, ca.MX))
    horizon = x_dyn_seq.shape[1] if symbolic else x_dyn_seq.shape[0]

    def velocities(k: int):
        return x_dyn_seq[:, k] if symbolic else x_dyn_seq[k]

    poses = []
    pose = x_kin0
    for k in range(horizon):
        if rule == "euler":
            pose = f_kin(pose, velocities(k), sample_time)
        else:
            mean = 0.5 * (velocities(k) + velocities(min(k + 1, horizon - 1)))
            cos_t, sin_t = _trig(pose[2] + 0.5 * sample_time * mean[1])
            pose = _stack([pose[0] + sample_time * mean[0] * cos_t,
                           pose[1] + sample_time * mean[0] * sin_t,
                           pose[2] + sample_time * mean[1]])
        poses.append(pose)
    return ca.horzcat(*poses) if symbolic else np.array(poses)
