"""The compiled equality-constrained step agrees with a dense KKT solve and with LAPACK."""

import numpy as np
import pytest

from kideepc_ros.core import kkt_kernel


def _convex_problem(rank=12, pinned=3, rows=8, seed=0):
    rng = np.random.default_rng(seed)
    factor = rng.standard_normal((rank, rank))
    hessian = factor @ factor.T + rank * np.eye(rank)
    gradient = rng.standard_normal(rank)
    r_t = rng.standard_normal((pinned, pinned)) + 3 * np.eye(pinned)  # R' of [R', 0]
    b_in = rng.standard_normal((rows, rank))
    n_con = pinned + rows
    equal, unequal = np.arange(pinned), np.arange(pinned, n_con)
    lower, upper = np.full(n_con, -np.inf), np.full(n_con, np.inf)
    lower[equal] = upper[equal] = rng.standard_normal(pinned)
    return hessian, gradient, r_t, b_in, equal, unequal, lower, upper


def _kkt(hessian, gradient, r_t, equality_rhs):
    """The equality-constrained minimiser by one dense KKT solve."""
    rank, pinned = hessian.shape[0], r_t.shape[0]
    a_eq = np.hstack([r_t, np.zeros((pinned, rank - pinned))])
    kkt = np.block([[hessian, a_eq.T], [a_eq, np.zeros((pinned, pinned))]])
    return np.linalg.solve(kkt, np.concatenate([-gradient, equality_rhs]))[:rank]


def test_step_is_the_kkt_solution_when_no_bound_is_active():
    hessian, gradient, r_t, b_in, equal, unequal, lower, upper = _convex_problem()
    step = np.zeros(hessian.shape[0])
    outcome = kkt_kernel.equality_step(hessian, gradient, np.linalg.inv(r_t), lower, upper,
                                       equal, unequal, b_in, step)
    assert outcome == kkt_kernel.SOLVED
    np.testing.assert_allclose(step, _kkt(hessian, gradient, r_t, lower[equal]), atol=1e-10)


def test_an_active_bound_is_left_to_the_qp_solver():
    hessian, gradient, r_t, b_in, equal, unequal, lower, upper = _convex_problem()
    free = _kkt(hessian, gradient, r_t, lower[equal])
    row = unequal[2]
    upper[row] = b_in[2] @ free - 0.1  # the unconstrained step violates this row
    outcome = kkt_kernel.equality_step(hessian, gradient, np.linalg.inv(r_t), lower, upper,
                                       equal, unequal, b_in, np.zeros(hessian.shape[0]))
    assert outcome == kkt_kernel.BOUND_ACTIVE


@pytest.mark.parametrize("broken", ["indefinite", "nan"])
def test_an_indefinite_or_non_finite_hessian_is_reported(broken):
    hessian, gradient, r_t, b_in, equal, unequal, lower, upper = _convex_problem()
    if broken == "indefinite":
        hessian[5, 5] = -100.0 * np.abs(hessian).max()
    else:
        hessian[4, 6] = hessian[6, 4] = np.nan
    outcome = kkt_kernel.equality_step(hessian, gradient, np.linalg.inv(r_t), lower, upper,
                                       equal, unequal, b_in, np.zeros(hessian.shape[0]))
    assert outcome == kkt_kernel.INDEFINITE


def test_cholesky_block_matches_lapack():
    rng = np.random.default_rng(1)
    factor = rng.standard_normal((70, 70))
    matrix = factor @ factor.T + np.eye(70)
    lower = np.zeros((62, 62))
    assert kkt_kernel.cholesky_block(matrix, 8, lower)
    np.testing.assert_allclose(np.tril(lower), np.linalg.cholesky(matrix[8:, 8:]),
                               atol=1e-10)
    assert not kkt_kernel.cholesky_block(-matrix, 8, lower)
