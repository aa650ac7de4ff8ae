"""Sliding data window of the last T samples and Hankel matrices H_L (Sec. II-B).

A sample is a pair ``(u_k, x_k)``: the input applied at step k and the state it was applied
in. The window holds the T most recent pairs, oldest first (Algorithm 1, online step 1).
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view


def hankel(signal: np.ndarray, depth: int) -> np.ndarray:
    """Block-Hankel matrix ``H_depth(signal)``.

    Args:
        signal: samples, shape (T, d), oldest first.
        depth: number of block rows L.

    Returns:
        Shape (depth * d, T - depth + 1); column j stacks ``signal[j], ..., signal[j+L-1]``
        (sample-major, so rows ``k*d .. k*d+d-1`` are sample k of each column).
    """
    samples, dim = signal.shape
    if not 1 <= depth <= samples:
        raise ValueError(f"Hankel depth {depth} needs 1..{samples} samples")
    windows = sliding_window_view(signal, depth, axis=0)  # (T-L+1, d, L)
    return windows.transpose(2, 1, 0).reshape(depth * dim, samples - depth + 1)


def pe_rank(inputs: np.ndarray, order: int, rtol: float = 1e-8) -> int:
    """Numerical rank of ``H_order(inputs)``.

    The input is persistently exciting of order ``order`` when this equals
    ``order * inputs.shape[1]`` (full row rank, Willems' fundamental lemma). ``order`` is
    L + n for a system of order n.
    """
    matrix = hankel(inputs, order)
    singular_values = np.linalg.svd(matrix, compute_uv=False)
    if singular_values.size == 0 or singular_values[0] == 0.0:
        return 0
    return int(np.sum(singular_values > rtol * singular_values[0]))


class SlidingWindow:
    """The last ``length`` pairs (u_k, x_k), oldest first.

    Pushing costs one copy of the window (T x (m + n) floats, about 1 kB for the paper's
    sizes), which keeps the arrays contiguous for the Hankel views.

    Args:
        length: T (samples).
        n_input: m, size of u.
        n_state: size of x.
    """

    def __init__(self, length: int, n_input: int, n_state: int) -> None:
        self.length = length
        self._u = np.zeros((length, n_input))
        self._x = np.zeros((length, n_state))
        self.count = 0
        """Number of pairs pushed since the last clear (saturates at nothing)."""

    def push(self, u: np.ndarray, x: np.ndarray) -> None:
        """Append the pair (u_k, x_k), dropping the oldest once full."""
        self._u[:-1] = self._u[1:]
        self._x[:-1] = self._x[1:]
        self._u[-1] = u
        self._x[-1] = x
        self.count += 1

    @property
    def full(self) -> bool:
        """True once T pairs have been pushed."""
        return self.count >= self.length

    @property
    def inputs(self) -> np.ndarray:
        """u_{t-T..t-1}, shape (T, m). Rows older than ``count`` are zero."""
        return self._u

    @property
    def states(self) -> np.ndarray:
        """x_{t-T..t-1}, shape (T, n). Rows older than ``count`` are zero."""
        return self._x

    def copy(self) -> SlidingWindow:
        """An independent snapshot (used to freeze the offline data)."""
        other = SlidingWindow(self.length, self._u.shape[1], self._x.shape[1])
        other._u[:] = self._u
        other._x[:] = self._x
        other.count = self.count
        return other
