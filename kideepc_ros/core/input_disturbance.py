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
"""

from __future__ import annotations

import numpy as np

from .model import N_DYN, N_INPUT

SENSITIVITY_RIDGE = 1e-3
"""``eps`` of the update, against a first-step response that a delay makes small."""


class InputDisturbance:
    """The estimate ``d`` (2,) of a persistent input disturbance and its correction.

    Args:
        gain: the observer's gain per tick, in (0, 1].
        limit: ``|d|`` is clipped to this per input (2,), e.g. half the input range.
        input_regressors: how many regressors are inputs (``m L``, the first ones).
    """

    def __init__(self, gain: float, limit: np.ndarray, input_regressors: int) -> None:
        self.gain = gain
        self.limit = np.asarray(limit, dtype=float)
        self.input_regressors = input_regressors
        self.estimate = np.zeros(N_INPUT)
        self._prediction: np.ndarray | None = None
        self._map: np.ndarray | None = None
        self._response: np.ndarray | None = None
        self._first_inverse: np.ndarray | None = None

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

    def correct(self, measured: np.ndarray, phi: np.ndarray) -> None:
        """Correct ``d`` from the measured ``x_dyn`` (2,) against the last prediction."""
        if self._prediction is None:
            return
        error = np.asarray(measured, dtype=float) - self._prediction
        self.response(phi)  # the first step's inverse, for this map
        updated = (self.estimate + self.gain * (self._first_inverse @ error)).tolist()
        self.estimate = np.array([min(max(value, -limit), limit)  # two numbers: floats
                                  for value, limit in zip(updated, self.limit.tolist(),
                                                          strict=True)])
        self._prediction = None

    def predict(self, phi: np.ndarray, regressors: np.ndarray) -> None:
        """The model's prediction of the next ``x_dyn`` from ``regressors`` (measured window,
        the inputs applied and planned, 1), the estimate included."""
        self._prediction = phi[:N_DYN] @ regressors + self.offsets(phi)[:N_DYN]

    def forget(self) -> None:
        """No prediction to correct from (a gap, a failed solve): the next tick only
        predicts."""
        self._prediction = None
