"""Sliding data window of the last T samples and Hankel matrices H_L (Sec. II-B).

A sample is a pair ``(u_k, x_k)``: the input applied at step k and the state it was applied
in. The window holds the T most recent pairs, oldest first (Algorithm 1, online step 1).
The reduced form's low-rank basis of these data is :mod:`~kideepc_ros.core.hankel_basis`.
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
    sizes), which keeps the arrays contiguous.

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
        """Number of pairs pushed since the start."""

    def push(self, u: np.ndarray, x: np.ndarray) -> None:
        """Append the pair (u_k, x_k), dropping the oldest once full."""
        self._u[:-1] = self._u[1:]
        self._x[:-1] = self._x[1:]
        self._u[-1] = u
        self._x[-1] = x
        self.count += 1

    @property
    def inputs(self) -> np.ndarray:
        """u_{t-T..t-1}, shape (T, m). Rows older than ``count`` are zero."""
        return self._u

    @property
    def states(self) -> np.ndarray:
        """x_{t-T..t-1}, shape (T, n). Rows older than ``count`` are zero."""
        return self._x


class ColumnWindow:
    """The newest ``columns`` Hankel columns, each a trajectory of consecutive on-grid pairs.

    The Hankel matrices of (3c) need columns that are trajectories of the plant: L pairs one
    sample time apart. :class:`SlidingWindow` keeps the samples; this keeps the columns. A
    pair that does not join its predecessor (a gap, an off-grid tick) starts a new segment;
    a column is added only once ``depth`` joined pairs follow each other, and the oldest
    column is dropped for it. Between segments nothing is added, so the data never loses the
    columns it had (Willems' lemma holds for columns taken from several trajectories: van
    Waarde et al., "Willems' fundamental lemma for state-space systems and its extension to
    multiple datasets", IEEE L-CSS 2020). Without breaks the columns are exactly those of
    :func:`hankel` on the sliding window.

    Args:
        columns: C, the number of columns kept.
        depth: samples per column (L; DeePC's state Hankel L + 1).
        u_depth: of which inputs in the column (the first ``u_depth`` samples' inputs).
        n_input, n_state: sizes of u and x.
    """

    def __init__(self, columns: int, depth: int, u_depth: int, n_input: int,
                 n_state: int) -> None:
        self.depth, self.u_depth = depth, u_depth
        # A ring of columns: a push writes one column instead of shifting C of them (the
        # ordered matrices are formed only when asked for, e.g. by the full form).
        self._inputs = np.zeros((u_depth * n_input, columns))
        self._states = np.zeros((depth * n_state, columns))
        self._ordered: tuple[np.ndarray, np.ndarray] | None = None
        self._tail_u = np.zeros((depth, n_input))
        self._tail_x = np.zeros((depth, n_state))
        self._run = 0
        self.count = 0
        """Columns added since the start."""

    def push(self, u: np.ndarray, x: np.ndarray, joined: bool = True) -> bool:
        """Append the pair (u_k, x_k); True when that completed a new column."""
        self._run = self._run + 1 if joined else 1
        self._tail_u[:-1] = self._tail_u[1:]
        self._tail_x[:-1] = self._tail_x[1:]
        self._tail_u[-1], self._tail_x[-1] = u, x
        if self._run < self.depth:
            return False
        slot = self.count % self._inputs.shape[1]
        self._inputs[:, slot] = self._tail_u[: self.u_depth].ravel()
        self._states[:, slot] = self._tail_x.ravel()
        self.count += 1
        self._ordered = None
        return True

    def column(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        """Column ``j`` (0: the oldest, -1: the newest) of (:attr:`inputs`, :attr:`states`),
        without forming the matrices."""
        slot = (self.count + j) % self._inputs.shape[1]
        return self._inputs[:, slot], self._states[:, slot]

    def _in_order(self) -> tuple[np.ndarray, np.ndarray]:
        if self._ordered is None:
            shift = -(self.count % self._inputs.shape[1])
            self._ordered = (np.roll(self._inputs, shift, axis=1),
                             np.roll(self._states, shift, axis=1))
        return self._ordered

    @property
    def inputs(self) -> np.ndarray:
        """Input Hankel, shape (u_depth m, C), oldest column first (columns never filled
        are zero)."""
        return self._in_order()[0]

    @property
    def states(self) -> np.ndarray:
        """State Hankel (full state), shape (depth n, C), oldest column first."""
        return self._in_order()[1]

    @property
    def full(self) -> bool:
        """Every column holds data."""
        return self.count >= self._inputs.shape[1]

    def state_rows(self, components: slice) -> np.ndarray:
        """The state Hankel restricted to ``components`` of the state (e.g. x_dyn)."""
        depth, columns = self.depth, self.states.shape[1]
        n_state = self._tail_x.shape[1]
        return self.states.reshape(depth, n_state, columns)[:, components, :].reshape(
            -1, columns)
