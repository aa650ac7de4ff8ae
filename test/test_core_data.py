"""Sliding window, Hankel construction and the persistency-of-excitation check."""

import numpy as np
import pytest

from kideepc_ros.core.data import ColumnWindow, SlidingWindow, hankel, pe_rank
from kideepc_ros.core.excitation import (
    HANDOVER_TOLERANCE,
    centred_offset,
    excitation_report,
    handover_blend,
    handover_shift,
    multisine,
    pe_margin,
)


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
    assert window.count == 5
    np.testing.assert_array_equal(window.inputs.ravel(), [2, 3, 4])
    np.testing.assert_array_equal(window.states[:, 1], [-2, -3, -4])


def test_column_window_equals_the_hankel_of_the_sliding_window_without_breaks():
    samples, depth = 12, 4
    u = np.arange(2.0 * samples).reshape(samples, 2)
    x = -np.arange(3.0 * samples).reshape(samples, 3)
    window = SlidingWindow(8, 2, 3)
    columns = ColumnWindow(8 - depth + 1, depth, depth - 1, 2, 3)
    for k in range(samples):
        window.push(u[k], x[k])
        columns.push(u[k], x[k])
    assert columns.full and columns.count == samples - depth + 1
    np.testing.assert_array_equal(columns.states, hankel(window.states, depth))
    np.testing.assert_array_equal(columns.inputs, hankel(window.inputs[:-1], depth - 1))
    np.testing.assert_array_equal(columns.state_rows(slice(1, 3)),
                                  hankel(window.states[:, 1:], depth))


def test_column_window_never_spans_a_break_and_keeps_its_old_columns():
    columns = ColumnWindow(3, 2, 2, 1, 1)
    for k in range(4):  # columns (0,1) (1,2) (2,3)
        columns.push(np.array([k]), np.array([k]))
    assert columns.full
    before = columns.inputs.copy()
    assert not columns.push(np.array([10]), np.array([10]), joined=False)  # a new segment
    np.testing.assert_array_equal(columns.inputs, before)
    assert columns.push(np.array([11]), np.array([11]))
    np.testing.assert_array_equal(columns.inputs[:, -1], [10, 11])
    np.testing.assert_array_equal(columns.inputs[:, 0], [1, 2])
    assert columns.count == 4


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
    from kideepc_ros.core.data import SlidingWindow
    from kideepc_ros.core.hankel_basis import HankelBasis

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
    # The basis is held; the metric is (B' G B + eps I)^-1 of the current data, eps the
    # ridge fixed when the basis was set (METRIC_RIDGE times its largest eigenvalue then).
    np.testing.assert_array_equal(basis.basis, first)
    ridge = basis.METRIC_RIDGE * max(basis.eigenvalues[0], 1.0)
    np.testing.assert_allclose(
        basis.metric_inverse,
        np.linalg.inv(first.T @ d @ d.T @ first + ridge * np.eye(first.shape[1])),
        rtol=1e-6, atol=1e-9)
    assert basis.rebuilds == 1


def test_collection_centre_follows_the_reference_speed_within_the_bounds():
    """u_v's mean is the reference's speed, kept where offset +- amplitude is >= 0 and <= u_max;
    u_omega's stays the offset."""
    offset, amplitude = np.array([0.45, 0.1]), np.array([0.35, 0.8])
    low, high = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    for speed, centre in ((0.5, 0.5), (0.1, 0.35), (0.9, 0.65), (-0.2, 0.35)):
        np.testing.assert_allclose(centred_offset(offset, amplitude, low, high, speed),
                                   [centre, 0.1])
    # A positive lower bound raises the floor with it.
    np.testing.assert_allclose(
        centred_offset(offset, amplitude, np.array([0.2, -1.0]), high, 0.3), [0.55, 0.1])


def test_handover_shift_ends_near_the_target_with_the_best_pe_margin():
    """A circular shift (same samples, spectrum and PE rank) whose last 5 inputs average
    within the tolerance of the nearest ending to the target, and of those the one whose
    Hankel has the largest smallest singular value (brute force over all 150 shifts)."""
    amplitude = np.array([0.35, 0.8])
    u = multisine(150, np.array([0.35, 0.0]), amplitude, order=37, seed=1)
    target = np.array([0.2, 0.3])  # no window of 5 averages it: nearest 0.2 amplitudes off
    shifted = handover_shift(u, target, amplitude, 5, 37)
    rolls = [np.roll(u, k, axis=0) for k in range(150)]
    assert sum(np.array_equal(r, shifted) for r in rolls) == 1
    np.testing.assert_allclose(np.abs(np.fft.rfft(shifted, axis=0)),
                               np.abs(np.fft.rfft(u, axis=0)), atol=1e-9)
    assert pe_rank(shifted, 37) == pe_rank(u, 37) == 74

    def distance(x):
        return np.max(np.abs(x[-5:].mean(axis=0) - target) / amplitude)

    nearest = min(distance(r) for r in rolls)
    assert distance(shifted) <= nearest + HANDOVER_TOLERANCE
    candidates = [r for r in rolls if distance(r) <= nearest + HANDOVER_TOLERANCE]
    assert 1 < len(candidates) < 150
    margin = pe_margin(shifted, 37, amplitude)
    assert margin == pytest.approx(max(pe_margin(r, 37, amplitude) for r in candidates))
    assert distance(u) > nearest + HANDOVER_TOLERANCE  # unshifted, this seed ends far off


def test_handover_blend_cross_fades_linearly_and_holds_the_target():
    """The last 10 of 150 inputs: weights 1/6, 2/6, ... 1 over 6 samples, then the target
    for the last 4; the samples before them untouched, 0 samples the signal itself."""
    u = multisine(150, np.array([0.35, 0.0]), np.array([0.35, 0.8]), order=37, seed=1)
    target = np.array([0.9, -0.1])
    blended = handover_blend(u, target, 10, 4)
    np.testing.assert_array_equal(blended[:140], u[:140])
    weight = np.minimum(np.arange(1, 11) / 6.0, 1.0)[:, None]
    np.testing.assert_allclose(blended[140:], (1 - weight) * u[140:] + weight * target)
    np.testing.assert_allclose(blended[-4:], np.tile(target, (4, 1)))
    np.testing.assert_array_equal(handover_blend(u, target, 0, 4), u)
    assert pe_rank(blended, 37) == 74


def test_pe_margin_is_the_smallest_singular_value_of_the_scaled_hankel():
    amplitude = np.array([0.35, 0.8])
    u = multisine(150, np.array([0.35, 0.0]), amplitude, order=37, seed=1)
    scaled = (u - u.mean(axis=0)) / amplitude
    expected = np.linalg.svd(hankel(scaled, 37), compute_uv=False).min()
    assert pe_margin(u, 37, amplitude) == pytest.approx(expected)
    k = np.arange(150)
    poor = np.column_stack([np.sin(0.3 * k), np.sin(0.7 * k)])  # 4 directions of 74
    assert pe_margin(poor, 37, np.ones(2)) < 1e-6 * pe_margin(u, 37, amplitude)
