"""The simulated UGV plant: the paper's model plus input clipping and measurement noise.

Used by the offline experiment and wrapped by the ``ugv_sim`` node, so both simulate the
same robot. Two ways to move it:

- :meth:`SimulatedUGV.step`: one Euler step of Ts, the paper's discrete-time plant (offline
  runs and the lock-stepped sim clock).
- :meth:`SimulatedUGV.advance`: any span of real time with the command held (zero-order hold),
  the velocity lags solved exactly and the pose integrated in sub-steps of at most
  :data:`SUBSTEP` (the wall-clock node: a robot does not move in steps of Ts, and a late timer
  must not lose time).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .config import SimSettings
from .model import UnicycleModel, VelocityLagDynamics

SUBSTEP = 0.002
"""Longest pose-integration sub-step of :meth:`SimulatedUGV.advance` (s)."""


class SimulatedUGV:
    """Euler-integrated UGV with state ``[p_x, p_y, theta, v, omega]``.

    Args:
        settings: plant parameters (Ts, tau_v, tau_omega, initial pose, clipping, noise).
    """

    def __init__(self, settings: SimSettings) -> None:
        self.settings = settings
        self.model = UnicycleModel(VelocityLagDynamics(settings.sample_time, settings.tau_v,
                                                       settings.tau_omega))
        self.state = np.concatenate([np.asarray(settings.initial_pose, float), np.zeros(2)])
        self._rng = np.random.default_rng(settings.noise_seed)
        self._noise_std = np.concatenate([settings.pose_noise_std, settings.twist_noise_std])
        self.steps = 0

    def set_lags(self, tau_v: float, tau_omega: float) -> None:
        """Change the velocity lags (s) from now on: the robot's dynamics change, e.g. it
        picked up a payload. The controller is not told."""
        if not (tau_v > 0.0 and tau_omega > 0.0):
            raise ValueError(f"lags must be > 0 s (got {tau_v}, {tau_omega})")
        self.settings = dataclasses.replace(self.settings, tau_v=tau_v, tau_omega=tau_omega)
        self.model = UnicycleModel(VelocityLagDynamics(self.settings.sample_time, tau_v,
                                                       tau_omega))

    def clip(self, u: np.ndarray) -> np.ndarray:
        """The command the actuators apply: non-finite -> 0, then clipped to the bounds."""
        u = np.where(np.isfinite(u), u, 0.0)
        return np.clip(u, self.settings.u_min, self.settings.u_max)

    def step(self, u: np.ndarray) -> np.ndarray:
        """Advance one Ts with command ``u`` (2,); returns the true state (5,)."""
        self.state = self.model.step(self.state, self.clip(np.asarray(u, dtype=float)))
        self.steps += 1
        return self.state

    def advance(self, seconds: float, u: np.ndarray) -> np.ndarray:
        """Advance ``seconds`` (>= 0) of continuous time with command ``u`` (2,) held.

        ``v(t) = u_v + (v_0 - u_v) exp(-t / tau_v)`` (likewise omega) is exact; the heading is
        its exact integral and the position is integrated with the midpoint rule on sub-steps
        of at most :data:`SUBSTEP`. Returns the true state (5,).
        """
        if seconds <= 0.0:
            return self.state
        u_v, u_w = self.clip(np.asarray(u, dtype=float))
        s = self.settings
        x, y, theta, v, omega = (float(value) for value in self.state)
        pieces = max(1, math.ceil(seconds / SUBSTEP))
        h = seconds / pieces

        def at(t: float) -> tuple[float, float, float]:
            decay_v, decay_w = math.exp(-t / s.tau_v), math.exp(-t / s.tau_omega)
            heading = theta + u_w * t + (omega - u_w) * s.tau_omega * (1.0 - decay_w)
            return u_v + (v - u_v) * decay_v, heading, u_w + (omega - u_w) * decay_w

        for i in range(pieces):
            v_mid, heading_mid, _ = at((i + 0.5) * h)
            x += h * v_mid * math.cos(heading_mid)
            y += h * v_mid * math.sin(heading_mid)
        v_end, theta_end, omega_end = at(seconds)
        self.state = np.array([x, y, theta_end, v_end, omega_end])
        return self.state

    def advance_held(self, start: float, end: float, command: HeldCommand) -> np.ndarray:
        """Advance from time ``start`` to ``end`` (s) under the held ``command``, which may
        time out in between (the plant then coasts on a zero command)."""
        expiry = command.expiry()
        if expiry is not None and start < expiry < end:
            self.advance(expiry - start, command.at(start))
            start = expiry
        return self.advance(end - start, command.at(min(end, start + 1e-9)))

    def measure(self) -> np.ndarray:
        """The odometry reading: true state plus Gaussian noise (std from the settings)."""
        if not np.any(self._noise_std):
            return self.state.copy()
        return self.state + self._rng.normal(0.0, 1.0, 5) * self._noise_std


class HeldCommand:
    """The last command received and when (s, on the plant's clock); zero once it is older than
    ``timeout``."""

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout
        self.value = np.zeros(2)
        self.time: float | None = None

    def set(self, value: np.ndarray, now: float) -> None:
        """A new command at time ``now`` (s)."""
        self.value, self.time = value, now

    def at(self, now: float) -> np.ndarray:
        """The command in force at ``now`` (s)."""
        if self.time is None or now - self.time > self.timeout:
            return np.zeros(2)
        return self.value

    def expiry(self) -> float | None:
        """When the held command times out (s), None without one."""
        return None if self.time is None else self.time + self.timeout
