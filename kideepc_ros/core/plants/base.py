"""What every simulated robot offers: a pose-and-velocity state, a lock-step and a real-time step.

A plant's observable state is ``[p_x, p_y, theta, v, omega]`` (m, m, rad, m/s, rad/s), as the
odometry reports it; whatever else it integrates (delayed inputs, accelerations, a physics
engine's joints) stays inside. Two ways to move it, as the paper's plant always had:

- :meth:`Plant.step`: one sample time Ts with the command held (offline runs, the lock-stepped
  sim clock);
- :meth:`Plant.advance`: any span of real time with the command held (the wall-clock node: a
  late timer must not lose time).
"""

from __future__ import annotations

import abc

import numpy as np

from ..config import SimSettings


class Plant(abc.ABC):
    """Base of the simulated robots: clipping, seeded odometry noise, held commands.

    Args:
        settings: the ``ugv_sim`` parameters (Ts, bounds, noise, the plant's own parameters).
    """

    def __init__(self, settings: SimSettings) -> None:
        self.settings = settings
        self.state = np.concatenate([np.asarray(settings.initial_pose, float), np.zeros(2)])
        """True ``[p_x, p_y, theta, v, omega]``, shape (5,)."""
        self.time = 0.0
        """Plant time since the start (s): what :meth:`step` and :meth:`advance` added up."""
        self.steps = 0
        self._rng = np.random.default_rng(settings.noise_seed)
        self._noise_std = np.concatenate([settings.pose_noise_std, settings.twist_noise_std])

    def clip(self, u: np.ndarray) -> np.ndarray:
        """The command the actuators apply: non-finite -> 0, then clipped to the bounds."""
        u = np.where(np.isfinite(u), u, 0.0)
        return np.clip(u, self.settings.u_min, self.settings.u_max)

    def step(self, u: np.ndarray) -> np.ndarray:
        """Advance one Ts with command ``u`` (2,) held; returns the true state (5,)."""
        self._step(self.clip(np.asarray(u, dtype=float)))
        self.time += self.settings.sample_time
        self.steps += 1
        return self.state

    def advance(self, seconds: float, u: np.ndarray) -> np.ndarray:
        """Advance ``seconds`` (>= 0) of continuous time with command ``u`` (2,) held; returns
        the true state (5,)."""
        if seconds <= 0.0:
            return self.state
        self._advance(seconds, self.clip(np.asarray(u, dtype=float)))
        self.time += seconds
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

    def set_lags(self, tau_v: float, tau_omega: float) -> None:
        """Change the velocity lags (s) from now on (a payload); the controller is not told.

        Raises:
            ValueError: a lag is not > 0, or this plant has no lags to change.
        """
        raise ValueError(f"plant {type(self).__name__} has no velocity lags to change")

    @abc.abstractmethod
    def _step(self, u: np.ndarray) -> None:
        """Move ``self.state`` on by Ts under the clipped command ``u`` (2,)."""

    @abc.abstractmethod
    def _advance(self, seconds: float, u: np.ndarray) -> None:
        """Move ``self.state`` on by ``seconds`` (> 0) under the clipped command ``u`` (2,)."""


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
