"""Offset-free KiDeePC (:mod:`kideepc_ros.core.input_disturbance`): the estimate converges to
the input offset that explains a gain error, is bounded, and closes the steady offset of
the learnt model on drives whose gains change with the operating point."""

import numpy as np
import pytest

from kideepc_ros.core.config import ControllerSettings, SimSettings
from kideepc_ros.core.experiment import run_closed_loop
from kideepc_ros.core.input_disturbance import InputDisturbance
from kideepc_ros.core.metrics import summarize
from kideepc_ros.core.params import load_controller_settings, load_sim_settings
from kideepc_ros.core.wall_clock import TimingModel, run_wall_clock

A, B = 0.75, 0.25
"""First-order velocity model per channel: x_1 = a x_0 + b u_0 (the paper's lag, Ts / tau)."""


def _phi() -> np.ndarray:
    """A regression map with 1 input sample, 1 state sample and the affine 1 as regressors
    (r = [u_v, u_w, v_0, w_0, 1]) predicting (v_1, w_1)."""
    return np.array([[B, 0.0, A, 0.0, 0.0],
                     [0.0, B, 0.0, A, 0.0]])


def test_the_estimate_explains_a_gain_error_and_the_prediction_becomes_exact():
    phi, gain = _phi(), np.array([0.8, 0.6])  # the plant reaches 0.8 u_v and 0.6 u_w
    estimate = InputDisturbance(0.5, np.array([1.0, 1.0]), input_regressors=2)
    state, u = np.zeros(2), np.array([0.5, 0.4])
    for _ in range(60):
        estimate.predict(phi, np.concatenate([u, state, [1.0]]))
        predicted = estimate._prediction.copy()
        state = A * state + B * gain * u
        estimate.correct(state, phi)
    np.testing.assert_allclose(estimate.estimate, (gain - 1.0) * u, atol=1e-6)
    np.testing.assert_allclose(predicted, state, atol=1e-6)  # no error left
    np.testing.assert_allclose(estimate.offsets(phi), B * (gain - 1.0) * u, atol=1e-6)


def test_the_estimate_is_clipped_and_a_gap_leaves_it_alone():
    phi = _phi()
    estimate = InputDisturbance(1.0, np.array([0.1, 0.2]), input_regressors=2)
    estimate.predict(phi, np.array([0.0, 0.0, 0.0, 0.0, 1.0]))
    estimate.correct(np.array([5.0, -5.0]), phi)  # a wild error
    np.testing.assert_allclose(estimate.estimate, [0.1, -0.2])
    estimate.correct(np.array([0.0, 0.0]), phi)  # no prediction pending: nothing to learn
    estimate.predict(phi, np.zeros(5))
    estimate.forget()
    estimate.correct(np.array([-5.0, 5.0]), phi)
    np.testing.assert_allclose(estimate.estimate, [0.1, -0.2])


def _step(estimate, phi, state, u, plant_gain=None, saturated=False):
    """One tick: predict, move the plant, correct; returns the new state. The plant is the
    model with its input scaled by ``plant_gain`` (2,), or without one ice: no input moves
    the robot, which coasts at its velocity."""
    estimate.predict(phi, np.concatenate([u, state, [1.0]]))
    if plant_gain is not None:
        state = A * state + B * plant_gain * u
    estimate.correct(state, phi, 1e-8, saturated)
    return state


GRIP = np.ones(2)


def test_a_slide_holds_the_estimate_at_its_value_before_it_and_grip_releases_it():
    """On ice no input moves the robot and the controller, the robot falling ever further
    behind, asks for ever more: the errors grow however d moves (the estimate chases the
    input), and without the anti-windup it ran to its limit."""
    phi = _phi()
    estimate = InputDisturbance(0.5, np.array([1.0, 1.0]), input_regressors=2)
    state, u = np.zeros(2), np.array([0.3, -0.2])
    for _ in range(20):  # grip: the model is exact
        state = _step(estimate, phi, state, u, GRIP)
    np.testing.assert_allclose(estimate.estimate, 0.0, atol=1e-9)
    for k in range(40):  # ice
        state = _step(estimate, phi, state, u + 0.0005 * k * k * np.sign(u))
    assert estimate.held
    np.testing.assert_allclose(estimate.estimate, 0.0, atol=0.01)  # not wound up
    for _ in range(5):  # grip again: the model explains the plant, the estimate is free
        state = _step(estimate, phi, state, u, GRIP)
    assert not estimate.held
    np.testing.assert_allclose(estimate.estimate, 0.0, atol=0.01)


def test_a_held_estimate_learns_a_persistent_offset_once_the_inputs_can_take_it_up():
    phi, gain = _phi(), np.array([0.8, 0.6])
    estimate = InputDisturbance(0.5, np.array([1.0, 1.0]), input_regressors=2)
    state, u = np.zeros(2), np.array([0.5, 0.4])
    for _ in range(20):
        state = _step(estimate, phi, state, u, GRIP)
    for k in range(10):  # a slide holds it
        state = _step(estimate, phi, state, u + 0.005 * k * k)
    assert estimate.held
    for _ in range(20):  # an offset, its error stationary, but the input at its bound
        state = _step(estimate, phi, state, u, gain, saturated=True)
    assert estimate.held
    for _ in range(60):  # ... and inside its bounds: released, the offset learnt
        state = _step(estimate, phi, state, u, gain)
    assert not estimate.held
    np.testing.assert_allclose(estimate.estimate, (gain - 1.0) * u, atol=1e-6)

@pytest.mark.slow
@pytest.mark.parametrize("plant", ("deadband_drag", "slip"))
def test_offset_free_kideepc_closes_the_learnt_models_offset(plant):
    # Collected at the fixed 0.45 m/s, above the 40 s loop's 0.305 m/s: the learnt gains
    # are off where the robot tracks, the offset the estimate must close. The slack's
    # weight is fixed here: sized by noise-free data (the default) the estimate closes
    # less of the offset on slip (0.0086 -> 0.0066 m; fixed 0.0100 -> 0.0054;
    # docs/plants.md).
    sim = load_sim_settings(overrides={"plant": plant})
    runs = {gain: summarize(run_closed_loop(load_controller_settings(overrides={
        "disturbance_gain": gain, "excitation_center": "offset", "lambda_sigma_max": 30.0}),
        sim, 800))
        for gain in (0.0, 0.5)}
    assert runs[0.5]["solver_failures"] == 0
    assert runs[0.5]["mean_error_m"] < 0.7 * runs[0.0]["mean_error_m"], runs
    assert runs[0.5]["max_error_m"] < 5.0 * runs[0.5]["mean_error_m"]


def test_revised_pairs_teach_the_offset_where_the_tick_states_are_biased():
    """Wall clock: the state at a tick is extrapolated (here 0.05 off in every tick), the
    next tick revises it. Corrected against the tick states the estimate learns the bias
    as an offset; corrected against the revised pairs (two ticks late) it learns the gain
    error alone."""
    phi, gain, bias = _phi(), np.array([0.8, 0.6]), np.array([0.05, -0.05])
    u = np.array([0.5, 0.4])

    def learnt(revised: bool) -> np.ndarray:
        estimate = InputDisturbance(0.5, np.array([1.0, 1.0]), 2, revised=revised)
        inputs, states = np.zeros((2, 2)), np.zeros((2, 5))  # the last 2 revised pairs
        state = np.zeros(2)
        for _ in range(80):
            measured = state + bias  # what the tick sees
            if revised:
                estimate.correct(estimate.revise(phi, inputs, states), phi)
            else:
                estimate.correct(measured, phi)
            estimate.predict(phi, np.concatenate([u, measured, [1.0]]))
            inputs = np.vstack([inputs[1:], u])  # the next tick revises this one's pair
            states = np.vstack([states[1:], np.concatenate([np.zeros(3), state])])
            state = A * state + B * gain * u
        return estimate.estimate

    np.testing.assert_allclose(learnt(revised=True), (gain - 1.0) * u, atol=1e-6)
    # x + b predicted from x + b: the error b (1 - a) is explained as b (1 - a) / b_u of input
    np.testing.assert_allclose(learnt(revised=False), (gain - 1.0) * u + bias * (1 - A) / B,
                               atol=1e-6)


@pytest.mark.parametrize(("plant", "most"), [("lag", 1.03), ("slip", 0.7)])
def test_on_the_wall_clock_the_estimate_pays_where_the_model_is_off_only(plant, most):
    """Commands 2.1 ms after their tick, odometry 4 ms out of phase with it: on the paper's
    plant (whose model is right) the estimate must cost next to nothing (1.08x the run without it
    when it learnt from the extrapolated tick states, 0.996x from the revised pairs), on
    slip (whose learnt gain is off) it must still close most of the offset (0.56x)."""
    timing = TimingModel(work=0.0016, latency=0.0005, odom_phase=0.004)
    sim = SimSettings(plant=plant)
    with_it, without = (
        summarize(run_wall_clock(ControllerSettings(disturbance_gain=gain), sim, 600, timing),
                  600) for gain in (0.5, 0.0))
    assert with_it["solver_failures"] == 0
    assert with_it["mean_error_m"] < most * without["mean_error_m"], (with_it, without)
