"""The analytic robots: unicycle kinematics driven by velocity dynamics other than the paper's.

Each drive is written once, as the derivative of its internal state, with functions that
accept numpy arrays and CasADi symbols alike (as :mod:`~kideepc_ros.core.model`), so that

- the lock-step (:meth:`~kideepc_ros.core.plants.base.Plant.step`) is its Euler step of Ts,
  the discrete-time plant the paper's Sec. III uses for its own lags, poses by (1);
- the wall clock (:meth:`~kideepc_ros.core.plants.base.Plant.advance`) integrates it in
  sub-steps of at most :data:`SUBSTEP` (a robot moves continuously);
- the true-model NMPC predicts with exactly the lock-step's map (:meth:`Drive.discrete`).

Internal state ``s`` of a drive (its first two entries are always ``(v, omega)``):

========================  ==============================================================
drive                     continuous dynamics (per channel, u the command)
========================  ==============================================================
lag                       dv = (u - v) / tau                          (the paper's (2))
second_order              dv = a,  da = w_n^2 (u - v) - 2 zeta w_n a    (underdamped)
deadband_drag             dv = (g db(u) - v - c v|v|) / tau,  db(u) = sign(u) max(|u|-d, 0)
slip                      dv = (u_v (1 - c_v |omega|) - v) / tau_v,
                          domega = (u_omega / (1 + c_omega v^2) - omega) / tau_omega
========================  ==============================================================

The delay plant is the lag drive fed the command of ``delay_steps`` samples before; the
payload plant the lag drive with both lags scaled by ``payload_scale``.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..config import SimSettings
from ..model import N_KIN, UnicycleModel, VelocityLagDynamics, f_kin
from .base import Plant

SUBSTEP = 0.002
"""Longest integration sub-step of :meth:`Plant.advance` (s)."""


def _symbolic(*values) -> bool:
    return any(isinstance(v, (ca.SX, ca.MX, ca.DM)) for v in values)


def _stack(parts):
    return ca.vertcat(*parts) if _symbolic(*parts) else np.array(parts, dtype=float)


def _abs(x):
    return ca.fabs(x) if _symbolic(x) else abs(x)


DEADBAND_SMOOTHING = 0.5
"""Softness of the symbolic deadband, as a fraction of its width (see :func:`_deadband`)."""


def _deadband(u, width: float):
    """``sign(u) max(|u| - width, 0)`` (numpy); its softplus smoothing (CasADi).

    The exact deadband has zero gradient inside it, so a Gauss-Newton step of the NMPC
    that starts there never leaves; the model it solves is the smooth
    ``e (sp((u - d) / e) - sp((-u - d) / e))``, ``sp(x) = log(1 + exp(x))``, with
    ``e = DEADBAND_SMOOTHING d``: within ``e log 2`` of the exact one outside the band.
    """
    if _symbolic(u):
        if width <= 0.0:
            return u
        soft = DEADBAND_SMOOTHING * width
        return soft * (ca.log1p(ca.exp((u - width) / soft))
                       - ca.log1p(ca.exp((-u - width) / soft)))
    return math.copysign(max(abs(u) - width, 0.0), u)


@dataclass(frozen=True)
class Drive:
    """Velocity dynamics with internal state ``s`` (``s[:2] = (v, omega)``).

    Attributes:
        kind: the drive's name (a ``plant`` choice).
        size: length of ``s``.
        tau: (tau_v, tau_omega) of the first-order drives (s).
        gain, deadband, drag: deadband_drag's (g, d, c) per channel.
        frequency, damping: second_order's (w_n, zeta) per channel (rad/s, -).
        slip: slip's (c_v, c_omega).
    """

    kind: str
    size: int = 2
    tau: tuple[float, float] = (0.3, 0.2)
    gain: tuple[float, float] = (1.0, 1.0)
    deadband: tuple[float, float] = (0.0, 0.0)
    drag: tuple[float, float] = (0.0, 0.0)
    frequency: tuple[float, float] = (1.0, 1.0)
    damping: tuple[float, float] = (1.0, 1.0)
    slip: tuple[float, float] = (0.0, 0.0)

    def derivative(self, s, u):
        """``ds/dt`` at internal state ``s`` (size,) under command ``u`` (2,)."""
        tau_v, tau_w = self.tau
        if self.kind == "second_order":
            (wv, ww), (zv, zw) = self.frequency, self.damping
            return _stack([s[2], s[3],
                           wv * wv * (u[0] - s[0]) - 2.0 * zv * wv * s[2],
                           ww * ww * (u[1] - s[1]) - 2.0 * zw * ww * s[3]])
        if self.kind == "deadband_drag":
            return _stack([
                (self.gain[0] * _deadband(u[0], self.deadband[0]) - s[0]
                 - self.drag[0] * s[0] * _abs(s[0])) / tau_v,
                (self.gain[1] * _deadband(u[1], self.deadband[1]) - s[1]
                 - self.drag[1] * s[1] * _abs(s[1])) / tau_w])
        if self.kind == "slip":
            return _stack([(u[0] * (1.0 - self.slip[0] * _abs(s[1])) - s[0]) / tau_v,
                           (u[1] / (1.0 + self.slip[1] * s[0] * s[0]) - s[1]) / tau_w])
        return _stack([(u[0] - s[0]) / tau_v, (u[1] - s[1]) / tau_w])

    def discrete(self, s, u, dt: float):
        """One Euler step of ``dt`` (s): the lock-step plant's map for dt = Ts."""
        return s + dt * self.derivative(s, u)

    def internal_state(self, x_dyn_before: np.ndarray, x_dyn_now: np.ndarray,
                       u_before: np.ndarray, dt: float) -> np.ndarray:
        """The internal state beyond ``(v, omega)`` at k = 0, from the measured velocities at
        k = -1, 0 (2,) each and the command applied at k = -1 (2,): exact for the
        lock-stepped plant (second_order: its accelerations), empty for the others."""
        if self.kind != "second_order":
            return np.zeros(0)
        accel = (np.asarray(x_dyn_now) - x_dyn_before) / dt
        before = np.concatenate([x_dyn_before, accel])
        return np.asarray(self.discrete(before, u_before, dt), dtype=float)[2:]


def drive_for(settings: SimSettings) -> Drive:
    """The drive of ``settings.plant`` (an analytic plant) with its parameters."""
    tau = (settings.tau_v, settings.tau_omega)
    kind = settings.plant
    if kind == "payload":
        return Drive("lag", tau=(tau[0] * settings.payload_scale,
                                 tau[1] * settings.payload_scale))
    if kind == "second_order":
        return Drive(kind, 4, frequency=tuple(settings.drive_frequency),
                     damping=tuple(settings.drive_damping))
    if kind == "deadband_drag":
        return Drive(kind, tau=tau, gain=tuple(settings.drive_gain),
                     deadband=tuple(settings.deadband), drag=tuple(settings.drag))
    if kind == "slip":
        return Drive(kind, tau=tau, slip=tuple(settings.slip))
    return Drive("lag", tau=tau)


def input_delay(settings: SimSettings) -> int:
    """Input delay of ``settings.plant`` in samples (only the delay plant has one)."""
    return settings.delay_steps if settings.plant == "delay" else 0


class LagPlant(Plant):
    """The paper's UGV (Sec. III): Euler-stepped unicycle with first-order velocity lags.

    :meth:`step` is the paper's discrete-time plant exactly; :meth:`advance` solves the lags
    exactly over the held command, the heading by its exact integral and the position by the
    midpoint rule on sub-steps of at most :data:`SUBSTEP`. The payload plant is this plant
    with slower lags.
    """

    def __init__(self, settings: SimSettings) -> None:
        super().__init__(settings)
        drive = drive_for(settings)
        self.tau_v, self.tau_omega = drive.tau
        self.model = UnicycleModel(VelocityLagDynamics(settings.sample_time, self.tau_v,
                                                       self.tau_omega))

    def set_lags(self, tau_v: float, tau_omega: float) -> None:
        """Change the velocity lags (s) from now on (a payload); the controller is not told."""
        if not (tau_v > 0.0 and tau_omega > 0.0):
            raise ValueError(f"lags must be > 0 s (got {tau_v}, {tau_omega})")
        self.settings = dataclasses.replace(self.settings, tau_v=tau_v, tau_omega=tau_omega)
        self.tau_v, self.tau_omega = tau_v, tau_omega
        self.model = UnicycleModel(VelocityLagDynamics(self.settings.sample_time, tau_v,
                                                       tau_omega))

    def _step(self, u: np.ndarray) -> None:
        self.state = self.model.step(self.state, u)

    def _advance(self, seconds: float, u: np.ndarray) -> None:
        u_v, u_w = u
        tau_v, tau_w = self.tau_v, self.tau_omega
        x, y, theta, v, omega = (float(value) for value in self.state)
        pieces = max(1, math.ceil(seconds / SUBSTEP))
        h = seconds / pieces

        def at(t: float) -> tuple[float, float, float]:
            decay_v, decay_w = math.exp(-t / tau_v), math.exp(-t / tau_w)
            heading = theta + u_w * t + (omega - u_w) * tau_w * (1.0 - decay_w)
            return u_v + (v - u_v) * decay_v, heading, u_w + (omega - u_w) * decay_w

        for i in range(pieces):
            v_mid, heading_mid, _ = at((i + 0.5) * h)
            x += h * v_mid * math.cos(heading_mid)
            y += h * v_mid * math.sin(heading_mid)
        v_end, theta_end, omega_end = at(seconds)
        self.state = np.array([x, y, theta_end, v_end, omega_end])


class DrivePlant(Plant):
    """Unicycle kinematics (1) driven by a :class:`Drive`, optionally behind an input delay.

    The delay holds the command ``delay_steps`` Ts back: the lock-step applies the command
    of ``d`` steps before; the wall clock the command in force ``d Ts`` seconds before.
    """

    def __init__(self, settings: SimSettings) -> None:
        super().__init__(settings)
        self.drive = drive_for(settings)
        self.delay = input_delay(settings)
        self._internal = np.zeros(self.drive.size)
        self._queue: deque[np.ndarray] = deque([np.zeros(2)] * self.delay)
        # Wall clock: (plant time from which it acts, command), oldest first.
        self._timed: deque[tuple[float, np.ndarray]] = deque([(-math.inf, np.zeros(2))])

    def _delayed(self, u: np.ndarray) -> np.ndarray:
        if not self.delay:
            return u
        self._queue.append(u)
        return self._queue.popleft()

    def _step(self, u: np.ndarray) -> None:
        ts = self.settings.sample_time
        applied = self._delayed(u)
        pose = f_kin(self.state[:N_KIN], self._internal[:2], ts)
        self._internal = self.drive.discrete(self._internal, applied, ts)
        self.state = np.concatenate([pose, self._internal[:2]])

    def _advance(self, seconds: float, u: np.ndarray) -> None:
        lag = self.delay * self.settings.sample_time
        self._timed.append((self.time + lag, u))
        pieces = max(1, math.ceil(seconds / SUBSTEP))
        h = seconds / pieces
        x, y, theta = (float(value) for value in self.state[:N_KIN])
        s = self._internal
        for i in range(pieces):
            now = self.time + i * h
            while len(self._timed) > 1 and self._timed[1][0] <= now + 1e-12:
                self._timed.popleft()
            applied = self._timed[0][1]
            # Midpoint rule for the drive and the pose (second order in h).
            mid = s + 0.5 * h * self.drive.derivative(s, applied)
            v_mid, w_mid = float(mid[0]), float(mid[1])
            heading_mid = theta + 0.5 * h * w_mid
            x += h * v_mid * math.cos(heading_mid)
            y += h * v_mid * math.sin(heading_mid)
            theta += h * w_mid
            s = s + h * self.drive.derivative(mid, applied)
        self._internal = np.asarray(s, dtype=float)
        self.state = np.array([x, y, theta, s[0], s[1]], dtype=float)
