"""The regression basis of KiDeePC's reduced form: a causal fit of the future velocities."""

import numpy as np

from kideepc_ros.core.data import SlidingWindow
from kideepc_ros.core.hankel_basis import HankelBasis

T_INI, DEPTH, M = 2, 6, 2  # initial window, block rows L, inputs (and velocity channels)
U_ROWS = np.arange(M * DEPTH)
X_INI = M * DEPTH + np.arange(M * (T_INI + 1))
X_FUTURE = np.arange(X_INI[-1] + 1, 2 * M * DEPTH)
ONE = 2 * M * DEPTH
REGRESSORS = np.concatenate([U_ROWS, X_INI, [ONE]])


def causal_mask() -> np.ndarray:
    steps = np.arange(X_FUTURE.size) // M + 1
    mask = np.ones((X_FUTURE.size, REGRESSORS.size), dtype=bool)
    mask[:, : U_ROWS.size] = U_ROWS[None, :] < M * (T_INI + steps)[:, None]
    return mask


def fitted(noise: float, causal: bool) -> HankelBasis:
    """A basis fitted to 200 samples of first-order lags (+ noise on the velocities)."""
    rng = np.random.default_rng(7)
    window = SlidingWindow(200, M, 2 + M)
    v = np.zeros(M)
    for _ in range(200):
        u = rng.uniform(-1.0, 1.0, M)
        window.push(u, np.concatenate([np.zeros(2), v + noise * rng.normal(size=M)]))
        v = v + 0.05 / np.array([0.3, 0.2]) * (u - v)
    basis = HankelBasis(DEPTH, DEPTH, np.arange(2, 2 + M), REGRESSORS.size, refresh=0,
                        pinned_rows=np.concatenate([U_ROWS[: M * T_INI], [ONE]]),
                        regressor_rows=REGRESSORS,
                        causal_mask=causal_mask() if causal else None)
    basis.min_rank = REGRESSORS.size
    basis.update(window.inputs, window.states, window.count)
    return basis


def predict(basis: HankelBasis, regressors: np.ndarray) -> np.ndarray:
    """The future velocity rows the basis gives for these regressor values."""
    z, *_ = np.linalg.lstsq(basis.basis[REGRESSORS], regressors, rcond=None)
    return basis.basis[X_FUTURE] @ z


def test_a_future_input_never_moves_an_earlier_prediction():
    basis = fitted(noise=0.02, causal=True)
    base = np.random.default_rng(1).normal(size=REGRESSORS.size)
    base[-1] = 1.0
    for step in range(DEPTH - T_INI - 1):  # kick u_step: x_1..x_step must not change
        kicked = base.copy()
        kicked[M * (T_INI + step)] += 1.0
        change = predict(basis, kicked) - predict(basis, base)
        np.testing.assert_allclose(change[: M * step], 0.0, atol=1e-9)
        assert np.abs(change[M * step:]).max() > 1e-3  # x_(step+1) on do


def test_the_unconstrained_fit_of_noisy_data_is_not_causal():
    basis = fitted(noise=0.02, causal=False)
    base = np.zeros(REGRESSORS.size)
    base[-1] = 1.0
    kicked = base.copy()
    kicked[M * (T_INI + 2)] += 1.0  # u_2 should not move x_1, x_2
    assert np.abs((predict(basis, kicked) - predict(basis, base))[: 2 * M]).max() > 1e-4


def test_on_noise_free_lti_data_both_fits_are_the_plant():
    rng = np.random.default_rng(2)
    for _ in range(5):
        r = rng.normal(size=REGRESSORS.size)
        r[-1] = 1.0
        np.testing.assert_allclose(predict(fitted(0.0, True), r), predict(fitted(0.0, False), r),
                                   atol=1e-6)


def test_the_nested_causal_fit_with_one_factor_equals_one_solve_per_group():
    basis = fitted(noise=0.02, causal=True)
    assert basis._causal_order is not None  # each step's regressors contain the step before's
    gram = basis.gram
    g_rr, g_xr = gram[np.ix_(REGRESSORS, REGRESSORS)], gram[np.ix_(X_FUTURE, REGRESSORS)]
    prior = np.random.default_rng(3).normal(size=g_xr.shape)
    one_factor = basis._causal_fit(g_rr, g_xr, 0.1, prior)
    basis._causal_order = None
    per_group = basis._causal_fit(g_rr, g_xr, 0.1, prior)
    np.testing.assert_allclose(one_factor, per_group, rtol=1e-9, atol=1e-12)
    assert np.count_nonzero(~causal_mask() & (one_factor != 0.0)) == 0


def test_sets_that_are_not_nested_have_no_common_order():
    mask = np.array([[True, False, True], [False, True, True]])
    basis = HankelBasis(1, 1, np.arange(1), 3, refresh=0, regressor_rows=np.arange(3),
                        causal_mask=mask)
    assert basis._causal_order is None


def test_a_slide_marks_the_refresh_due_and_refresh_now_runs_it():
    rng = np.random.default_rng(11)
    window = SlidingWindow(200, M, 2 + M)
    v = np.zeros(M)

    def push() -> None:
        nonlocal v
        u = rng.uniform(-1.0, 1.0, M)
        window.push(u, np.concatenate([np.zeros(2), v]))
        v = v + 0.05 / np.array([0.3, 0.2]) * (u - v)

    for _ in range(200):
        push()
    basis = HankelBasis(DEPTH, DEPTH, np.arange(2, 2 + M), REGRESSORS.size, refresh=3,
                        gap=0.0, pinned_rows=np.concatenate([U_ROWS[: M * T_INI], [ONE]]),
                        regressor_rows=REGRESSORS, causal_mask=causal_mask())
    basis.update(window.inputs, window.states, window.count)
    warm = rng.normal(size=REGRESSORS.size)
    for slide in range(3):
        version = basis.version
        push()
        _, warm = basis.update(window.inputs, window.states, window.count, warm)
        assert basis.version == version  # a slide never replaces the basis itself
        assert basis.refresh_due == (slide == 2)
    old, g = basis.basis.copy(), basis.basis @ warm
    changed, carried = basis.refresh_now(warm)
    assert changed and basis.version == version + 1 and not basis.refresh_due
    projection = basis.basis @ basis.basis.T
    np.testing.assert_allclose(basis.basis @ carried, projection @ (old @ warm), atol=1e-12)
    np.testing.assert_allclose(basis.basis @ carried, projection @ g, atol=1e-12)
    changed, same = basis.refresh_now(carried)
    assert not changed and same is carried  # nothing due any more
