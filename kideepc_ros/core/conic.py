"""The QP solvers (CasADi conic plugins): their options, built with stdout silenced.

qpOASES prints a licence banner when it is created and when its first QP is initialised;
:func:`make_conic` and :class:`QuietFirstCall` keep it out of the output.
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import os
import sys

import casadi as ca

from .buffered_function import BufferedFunction

QP_OPTIONS = {
    "daqp": {},
    # enableEqualities: (3e)/(3f) are equalities; without it qpOASES' homotopy start failed
    # ("Initialisation failed") on some steps at lambda_sigma = 30 (measured).
    "qpoases": {"printLevel": "none", "sparse": False, "enableEqualities": True},
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7,
                      "max_iter": 20000, "polish": True}},
}


@contextlib.contextmanager
def quiet_stdout():
    """Silence stdout (qpOASES prints its licence banner when it is created): both the C
    file descriptor and Python's ``sys.stdout``, which CasADi's messages are routed to."""
    sys.stdout.flush()
    with contextlib.redirect_stdout(io.StringIO()):
        try:
            saved = os.dup(1)
        except OSError:  # no file descriptor 1: only Python's stdout to silence
            yield
            return
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            try:
                yield
            finally:
                _flush_c_stdout()  # C stdio buffers a pipe: flush into /dev/null
                os.dup2(saved, 1)
                os.close(saved)


def _flush_c_stdout() -> None:
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # pragma: no cover - no libc symbol table
        pass


def make_conic(qp_solver: str, structure: dict) -> tuple[ca.Function, BufferedFunction]:
    """The QP Function and its in-place buffer, built with C stdout silenced."""
    options = {"error_on_fail": False, **QP_OPTIONS[qp_solver]}
    with quiet_stdout():
        function = ca.conic("qp", qp_solver, structure, options)
        buffered = BufferedFunction(function)
    return function, buffered


class QuietFirstCall:
    """Runs a buffered QP, silencing C stdout on the first call (qpOASES prints its
    licence banner when its first QP is initialised, not when it is constructed)."""

    def __init__(self, quiet: bool) -> None:
        self.pending = quiet

    def __call__(self, qp: BufferedFunction) -> int:
        if not self.pending:
            return qp()
        self.pending = False
        with quiet_stdout():
            return qp()
