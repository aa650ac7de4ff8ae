"""Offset-free KiDeePC: a persistent input disturbance estimated from the data model's errors.

A data model fitted to the collection is exact only near the operating point it saw; on a
drive whose gains change with the operating point (a deadband, drag, speed-dependent slip)
its steady-state gain is off where tracking runs, and the MPC tracks with a steady offset.
The standard cure is a disturbance model with an observer (offset-free MPC: Pannocchia &
Rawlings, AIChE J. 49(2), 2003; Maeder, Borrelli & Morari, Automatica 45(10), 2009): the
plant acts as if its inputs were ``u + d``, ``d`` constant over the window, and each tick
corrects ``d`` from the model's one-step prediction error,

    e_k = x_dyn,k - (Phi r_{k-1} + S d),        d <- d + gain (S_1 + eps I)^-1 e_k,

``Phi`` the regression basis's map from the regressors ``r`` (the inputs, the initial
window's velocities, 1) to the predicted velocities, ``r_{k-1}`` built from the measured
window and the inputs applied (not the slacked plan), ``S = Phi[:, inputs] (1 (x) I)`` the
predicted rows' response to a persistent input offset and ``S_1`` its first step (2 x 2).
The prediction then adds ``S d`` to the velocities the kinematics (3d) integrate; the
inputs themselves, and so their bounds, are untouched.

On the wall clock the state at a tick is extrapolated from the last odometry sample before
it; the next tick revises it (interpolated between the samples around it, with the input
the plant really had) before it enters the windows. The extrapolation's error follows the
robot's accelerations, so an estimate corrected against it learnt a slowly varying
"offset" that S d then carried over the whole horizon. There (``revised=True``) the error
is that of the pairs as revised: at tick t, the prediction made at t - 2 of x_dyn at t - 1,
recomputed from the revised window, against the revised x_dyn at t - 1 (one tick later
than on the lock-step, whose measurements are exact at the tick).

Anti-windup: a slide is not an offset. Under its own model (the plant acts on ``u + d``, d
constant) the correction contracts the error, ``e_{k+1} = (1 - gain) e_k``, from its first
correction on (a plant delay can let it grow a tick). When the plant does not respond to
the inputs as the model says (on ice no input moves the robot), it does not: the error
grows tick after tick however ``d`` moves, the estimate cancels the controller's own input
changes (``u + d`` stays put while ``u`` runs to its bound) and winds up to its limit, and
the robot leaves the slide with an estimate it then has to unlearn (the MuJoCo robots'
slippery patch, docs/plants.md: the turn back to the path cut short). So,
with ``eta_k = (S_1 + eps I)^-1 e_k`` and an error *significant* when
``e_k' e_k > SIGNIFICANCE n s^2`` (``s^2`` the regression's residual variance per row,
``n = 2`` rows):

- :data:`DIVERGENCE_TICKS` consecutive significant errors with ``|eta_k| > |eta_{k-1}|``
  are not those of an input offset: ``d`` returns to its value before that run and is
  *held* (not corrected);
- it is released when the model explains the plant again (``e_k`` not significant), or
  when the error has stayed put for :data:`DIVERGENCE_TICKS` ticks
  (``(e_k - e_{k-1})' (e_k - e_{k-1})`` not significant) with the applied input inside its
  bounds: a persistent offset leaves a constant error under a held estimate, and one the
  inputs can take up (conditional integration, Astrom & Rundqwist, "Integrator windup and
  how to avoid it", ACC 1989: the integrator is not updated while the actuator
  saturates). The test on the innovations is that of innovation-based fault detection
  (Mehra & Peschon, Automatica 7(5), 1971): a correct model's innovations do not grow.
"""

from __future__ import annotations

import math

import numpy as np

from .model import N_DYN, N_INPUT, N_KIN

SENSITIVITY_RIDGE = 1e-3
"""``eps`` of the update, against a first-step response that a delay makes small."""

SIGNIFICANCE = 16.0
"""An error is significant when its energy exceeds this many times the noise energy the
regression's residual variance predicts (4 standard deviations)."""

DIVERGENCE_TICKS = 3
"""Consecutive growing significant errors that hold the estimate (a push of 0.5 s grew its
error for one tick, the slippery patch for tens), and ticks of a stationary error that
release it."""


class InputDisturbance:
    """The estimate ``d`` (2,) of a persistent input disturbance and its correction.

    Args:
        gain: the observer's gain per tick, in (0, 1].
        limit: ``|d|`` is clipped to this per input (2,), e.g. half the input range.
        input_regressors: how many regressors are inputs (``m L``, the first ones).
        revised: correct from the pairs as revised at the next tick (the wall clock, see
            the module), through :meth:`revise`, instead of from the state at the tick.
    """

    def __init__(self, gain: float, limit: np.ndarray, input_regressors: int,
                 revised: bool = False) -> None:
        self.gain = gain
        self.limit = np.asarray(limit, dtype=float)
        self.input_regressors = input_regressors
        self.revised = revised
        self._regressors: list[np.ndarray] = []  # revised: those of the last two predictions
        self.estimate = np.zeros(N_INPUT)
        self._prediction: np.ndarray | None = None
        self._map: np.ndarray | None = None
        self._response: np.ndarray | None = None
        self._first_inverse: np.ndarray | None = None
        self._last_size = 0.0  # |eta| of the last correction
        self._last_error = (0.0, 0.0)  # the last one-step error (2 floats)
        self._growing = 0  # consecutive significant errors whose |eta| grew
        self._steady = 0  # while held: consecutive stationary errors, inputs inside bounds
        self._anchor = self.estimate.copy()  # the estimate before that run began
        self.held = False
        """The estimate is held: the errors are not those of an input offset (a slide)."""

    def response(self, phi: np.ndarray) -> np.ndarray:
        """``S`` (predicted rows, 2): the predicted velocities' response to a unit
        persistent offset of each input (cached per map)."""
        if phi is not self._map:
            inputs = self.input_regressors
            self._response = phi[:, :inputs] @ np.tile(np.eye(N_INPUT), (inputs // N_INPUT, 1))
            self._first_inverse = np.linalg.inv(self._response[:N_DYN]
                                                + SENSITIVITY_RIDGE * np.eye(N_INPUT))
            self._map = phi
        return self._response

    def offsets(self, phi: np.ndarray) -> np.ndarray:
        """``S d``: what the estimate adds to each predicted velocity row."""
        return self.response(phi) @ self.estimate

    def correct(self, measured: np.ndarray, phi: np.ndarray, noise_variance: float = 0.0,
                saturated: bool = False) -> None:
        """Correct ``d`` from the measured ``x_dyn`` (2,) against the last prediction, or
        hold it (see the module's anti-windup).

        Args:
            measured: ``x_dyn`` now (2,).
            phi: the regression's map the prediction used.
            noise_variance: ``s^2``, the regression's residual variance per row (0: every
                nonzero error is significant).
            saturated: the input applied since the prediction was at one of its bounds.
        """
        if self._prediction is None:
            return
        # Two numbers each: plain floats, several times cheaper than numpy calls here.
        (m_v, m_omega), (p_v, p_omega) = (np.asarray(measured, dtype=float).tolist(),
                                          self._prediction.tolist())
        e_v, e_omega = m_v - p_v, m_omega - p_omega
        self._prediction = None
        self.response(phi)  # the first step's inverse, for this map
        (a, b), (c, d) = self._first_inverse.tolist()
        step_v, step_omega = a * e_v + b * e_omega, c * e_v + d * e_omega
        size = math.hypot(step_v, step_omega)
        noise = SIGNIFICANCE * N_DYN * noise_variance
        significant = e_v * e_v + e_omega * e_omega > noise
        growing = significant and size > self._last_size
        last_v, last_omega = self._last_error
        change_v, change_omega = e_v - last_v, e_omega - last_omega
        self._last_size, self._last_error = size, (e_v, e_omega)
        if self.held:
            stationary = (change_v * change_v + change_omega * change_omega <= noise
                          and not saturated)
            self._steady = self._steady + 1 if stationary else 0
            if significant and self._steady < DIVERGENCE_TICKS:
                return
            self.held = False
        self._growing = self._growing + 1 if growing else 0
        if not growing:
            self._anchor = self.estimate  # never changed in place: rebound
        if self._growing >= DIVERGENCE_TICKS:
            self.estimate = self._anchor
            self.held, self._steady, self._growing = True, 0, 0
            return
        (d_v, d_omega), (l_v, l_omega) = self.estimate.tolist(), self.limit.tolist()
        d_v, d_omega = d_v + self.gain * step_v, d_omega + self.gain * step_omega
        self.estimate = np.array([min(max(d_v, -l_v), l_v),
                                  min(max(d_omega, -l_omega), l_omega)])

    def predict(self, phi: np.ndarray, regressors: np.ndarray) -> None:
        """The model's prediction of the next ``x_dyn`` from ``regressors`` (measured window,
        the inputs applied and planned, 1), the estimate included; ``revised``: the
        regressors are kept for :meth:`revise` instead."""
        if self.revised:
            self._regressors = [*self._regressors[-1:], regressors]
            return
        self._prediction = (phi[:N_DYN] @ regressors
                            + self.response(phi)[:N_DYN] @ self.estimate)

    def revise(self, phi: np.ndarray, inputs: np.ndarray, states: np.ndarray) -> np.ndarray:
        """``revised``: the prediction :meth:`correct` checks, made two ticks before from the
        revised pairs, and the revised ``x_dyn`` it predicted.

        Args:
            phi: the regression's map.
            inputs, states: the last ``T_ini + 2`` revised pairs, ``u`` (T_ini + 2, 2) and
                ``x`` (T_ini + 2, 5), oldest first, pushed one a tick since those
                predictions (else :meth:`forget` was called).

        Returns:
            The revised ``x_dyn`` (2,) of the newest pair; without two kept predictions
            there is nothing to check and :meth:`correct` does nothing.
        """
        measured = states[-1, N_KIN:]
        if len(self._regressors) < 2:
            self._prediction = None
            return measured
        t_ini = inputs.shape[0] - 2
        regressors = self._regressors[0].copy()
        regressors[:N_INPUT * t_ini] = inputs[:t_ini].ravel()  # the past, as applied
        regressors[N_INPUT * t_ini:N_INPUT * (t_ini + 1)] = inputs[t_ini]  # the first input
        first = self.input_regressors
        regressors[first:first + N_DYN * (t_ini + 1)] = states[:t_ini + 1, N_KIN:].ravel()
        self._prediction = (phi[:N_DYN] @ regressors
                            + self.response(phi)[:N_DYN] @ self.estimate)
        return measured

    def forget(self) -> None:
        """No prediction to correct from (a gap, a failed solve): the next tick only
        predicts, and the next error is compared with none before it."""
        self._prediction = None
        self._regressors = []
        self._last_size, self._last_error = 0.0, (0.0, 0.0)
