"""The indirect peer: identify a velocity model from the collection data, then NMPC with it.

What a practitioner does without KiDeePC: record the same excitation, fit per channel a
first-order lag with gain, offset and input delay by least squares,

    y[k+1] = a y[k] + b u[k - d] + c        (y = v or omega, d = 0..max_delay samples),

choosing each channel's delay by the smallest residual (an ARX(1, 1, d) model; Ljung,
"System Identification", 2nd ed., Sec. 4.2 and 7.3), and predict with it in an NMPC.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_DELAY = 3
"""Largest input delay tried (samples)."""


@dataclass(frozen=True)
class ArxModel:
    """``y[k+1] = a y[k] + b u[k - d] + c`` per channel (v, omega).

    Attributes:
        a, b, c: shape (2,) each: pole, input gain, offset (units of y per sample).
        delay: shape (2,) ints: input delay d per channel (samples).
        residual_std: shape (2,): the fit's one-step residual std (m/s, rad/s).
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    delay: np.ndarray
    residual_std: np.ndarray

    def delay_weights(self, max_delay: int = MAX_DELAY) -> np.ndarray:
        """One-hot ``(2, max_delay + 1)``: row i selects channel i's delay."""
        weights = np.zeros((2, max_delay + 1))
        weights[np.arange(2), self.delay] = 1.0
        return weights

    def parameters(self, max_delay: int = MAX_DELAY) -> np.ndarray:
        """``[a, b, c, vec(delay weights)]`` as the identified NMPC reads them, (6 + 2 (D+1),)."""
        return np.concatenate([self.a, self.b, self.c,
                               self.delay_weights(max_delay).ravel(order="F")])


def fit_arx(inputs: np.ndarray, velocities: np.ndarray, max_delay: int = MAX_DELAY) -> ArxModel:
    """Least-squares ARX(1, 1, d) fit per channel, the delay by the smallest residual.

    Args:
        inputs: applied commands u_k, shape (T, 2).
        velocities: measured (v, omega) at the same steps k, shape (T, 2).
        max_delay: largest delay tried (samples).

    Returns:
        The fitted model. Raises ValueError with fewer than ``max_delay + 4`` samples.
    """
    samples = len(inputs)
    if samples < max_delay + 4:
        raise ValueError(f"{samples} samples cannot identify a delay up to {max_delay}")
    a, b, c, delay, spread = (np.zeros(2) for _ in range(5))
    delay = delay.astype(int)
    rows = np.arange(max_delay, samples - 1)  # k with u[k - d] known for every d tried
    for channel in range(2):
        y, u = velocities[:, channel], inputs[:, channel]
        best = None
        for d in range(max_delay + 1):
            regressors = np.column_stack([y[rows], u[rows - d], np.ones(rows.size)])
            theta, *_ = np.linalg.lstsq(regressors, y[rows + 1], rcond=None)
            error = float(np.sum((regressors @ theta - y[rows + 1]) ** 2))
            if best is None or error < best[0]:
                best = (error, d, theta)
        error, d, theta = best
        a[channel], b[channel], c[channel] = theta
        delay[channel] = d
        spread[channel] = np.sqrt(error / rows.size)
    return ArxModel(a, b, c, delay, spread)
