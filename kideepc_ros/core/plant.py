"""The simulated UGV plant: the paper's model plus input clipping and measurement noise.

Used by the offline experiment and wrapped by the ``ugv_sim`` node, so both simulate the
same robot.
"""

from __future__ import annotations

import numpy as np

from .config import SimSettings
from .model import UnicycleModel, VelocityLagDynamics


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

    def clip(self, u: np.ndarray) -> np.ndarray:
        """The command the actuators apply: non-finite -> 0, then clipped to the bounds."""
        u = np.where(np.isfinite(u), u, 0.0)
        return np.clip(u, self.settings.u_min, self.settings.u_max)

    def step(self, u: np.ndarray) -> np.ndarray:
        """Advance one Ts with command ``u`` (2,); returns the true state (5,)."""
        self.state = self.model.step(self.state, self.clip(np.asarray(u, dtype=float)))
        self.steps += 1
        return self.state

    def measure(self) -> np.ndarray:
        """The odometry reading: true state plus Gaussian noise (std from the settings)."""
        if not np.any(self._noise_std):
            return self.state.copy()
        return self.state + self._rng.normal(0.0, 1.0, 5) * self._noise_std
