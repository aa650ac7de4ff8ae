"""Sliding window, Hankel construction and the persistency-of-excitation check."""

import numpy as np
import pytest

from kideepc_ros.core.data import SlidingWindow, hankel, pe_rank
from kideepc_ros.core.excitation import excitation_report, multisine


def test_hankel_layout_matches_the_paper():
    signal = np.arange(12.0).reshape(6, 2)  # u_k = (2k, 2k + 1)
    h = hankel(signal, 3)
    assert h.shape == (6, 4)
    np.testing.assert_array_equal(h[:, 0], signal[0:3].ravel())
    np.testing.assert_array_equal(h[:, 3], signal[3:6].ravel())
    np.testing.assert_array_equal(h[2:4, 1], signal[2])  # block row 1 of column 1 = u_2


def test_hankel_rejects_impossible_depth():
    with pytest.raises(ValueError):
        hankel(np.zeros((4, 2)), 5)


def test_sliding_window_keeps_last_samples_in_order():
    window = SlidingWindow(3, 1, 2)
    for k in range(5):
        window.push(np.array([k]), np.array([k, -k]))
    assert window.full and window.count == 5
    np.testing.assert_array_equal(window.inputs.ravel(), [2, 3, 4])
    np.testing.assert_array_equal(window.states[:, 1], [-2, -3, -4])
    snapshot = window.copy()
    window.push(np.array([9]), np.array([9, 9]))
    np.testing.assert_array_equal(snapshot.inputs.ravel(), [2, 3, 4])


def test_multisine_is_persistently_exciting_and_bounded():
    u = multisine(150, np.array([0.45, 0.0]), np.array([0.35, 0.8]), order=37, seed=3)
    assert u.shape == (150, 2)
    assert np.all(u[:, 0] >= 0.1 - 1e-12) and np.all(u[:, 0] <= 0.8 + 1e-12)
    assert np.all(np.abs(u[:, 1]) <= 0.8 + 1e-12)
    report = excitation_report(u, 37)
    assert report == {"order": 37, "rank": 74, "required": 74, "persistently_exciting": True}


def test_pe_check_detects_a_poor_input():
    k = np.arange(150)
    u = np.column_stack([np.sin(0.1 * k), np.sin(0.1 * k)])  # one frequency, both channels
    assert pe_rank(u, 37) <= 3
    assert not excitation_report(u, 37)["persistently_exciting"]


def test_multisine_refuses_an_order_it_cannot_reach():
    with pytest.raises(ValueError, match="harmonics"):
        multisine(40, np.zeros(2), np.ones(2), order=37)


def test_hankel_basis_follows_the_sliding_window_incrementally():
    from kideepc_ros.core.data import HankelBasis, SlidingWindow

    rng = np.random.default_rng(3)
    window = SlidingWindow(60, 2, 5)
    for _ in range(60):
        window.push(rng.normal(size=2), rng.normal(size=5))
    basis = HankelBasis(8, 8, np.arange(3, 5), 20, refresh=0)
    assert basis.update(window.inputs, window.states, window.count)[0]
    first = basis.basis.copy()
    for _ in range(25):
        window.push(rng.normal(size=2), rng.normal(size=5))
        assert not basis.update(window.inputs, window.states, window.count)[0]
    d = basis.matrix(window.inputs, window.states)
    assert d.shape == (4 * 8 + 1, 60 - 8 + 1)
    np.testing.assert_allclose(basis.gram, d @ d.T, atol=1e-9)
    np.testing.assert_allclose(basis.cross, d[:, 1:] @ d[:, :-1].T, atol=1e-9)
    # The basis is held; the metric is (B' G B)^-1 of the current data.
    np.testing.assert_array_equal(basis.basis, first)
    np.testing.assert_allclose(basis.metric_inverse,
                               np.linalg.inv(first.T @ d @ d.T @ first), rtol=1e-6,
                               atol=1e-9)
    assert basis.rebuilds == 1
