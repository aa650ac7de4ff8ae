"""A CasADi Function evaluated in place on numpy arrays (no DM conversion per call)."""

from __future__ import annotations

import casadi as ca
import numpy as np


class BufferedFunction:
    """A CasADi Function evaluated in place on numpy arrays.

    CasADi's ordinary call converts every numpy argument to a DM and back, which costs more
    than the evaluation itself here (docs/methods.md, Solvers).
    ``Function.buffer()`` binds caller-owned contiguous arrays once; this wrapper owns
    those arrays. Values are the nonzeros in column-major order, as CasADi stores them.

    Args:
        function: the Function; its outputs should be dense.
    """

    def __init__(self, function: ca.Function) -> None:
        self.function = function
        self.inputs = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self.outputs = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        self._buffer, self._evaluate = function.buffer()
        for i, array in enumerate(self.inputs):
            self._buffer.set_arg(i, memoryview(array))
        for i, array in enumerate(self.outputs):
            self._buffer.set_res(i, memoryview(array))

    def bind_input(self, index: int, array: np.ndarray) -> None:
        """Read input ``index`` from ``array`` (1-D, contiguous, kept alive by the caller)."""
        self.inputs[index] = array
        self._buffer.set_arg(index, memoryview(array))

    def __call__(self) -> int:
        """Evaluate on the bound arrays; returns CasADi's return code (0 on success)."""
        self._evaluate()
        return int(self._buffer.ret())

    def stats(self) -> dict:
        """Statistics of the last evaluation (e.g. a solver's return status)."""
        return dict(self._buffer.stats())
