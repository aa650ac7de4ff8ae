"""The analytic plant family: each drive's response, the lock-step against the wall clock,
the delay, and the true-model and identified NMPC built on them."""

import numpy as np
import pytest

from kideepc_ros.core.controller import COLLECTING, RecedingHorizonController
from kideepc_ros.core.experiment import run_closed_loop
from kideepc_ros.core.identification import fit_arx
from kideepc_ros.core.metrics import summarize
from kideepc_ros.core.params import load_controller_settings, load_sim_settings
from kideepc_ros.core.plants import DrivePlant, LagPlant, make_plant

ANALYTIC = ("lag", "delay", "second_order", "deadband_drag", "slip", "payload")


def settings(plant: str, **overrides):
    return load_sim_settings(overrides={"plant": plant, **overrides})


@pytest.mark.parametrize("plant", ANALYTIC)
def test_every_plant_settles_near_its_command_and_moves_forward(plant):
    robot = make_plant(settings(plant))
    for _ in range(200):  # 10 s
        robot.step(np.array([0.5, 0.0]))
    x, y, theta, v, omega = robot.state
    assert 0.3 < v < 0.7 and abs(omega) < 1e-9 and abs(y) < 1e-9 and theta == 0.0
    assert x > 2.0  # it drove forward for 10 s
    assert robot.time == pytest.approx(10.0)


def test_the_paper_plant_is_the_euler_lag_exactly():
    robot = make_plant(settings("lag"))
    assert isinstance(robot, LagPlant)
    robot.step(np.array([1.0, 0.5]))
    robot.step(np.array([1.0, 0.5]))
    ts, tau_v, tau_w = 0.05, 0.3, 0.2
    v1, w1 = ts / tau_v, 0.5 * ts / tau_w
    np.testing.assert_allclose(robot.state, [ts * v1, 0.0, ts * w1, v1 + ts * (1 - v1) / tau_v,
                                             w1 + ts * (0.5 - w1) / tau_w], atol=1e-15)


def test_delay_holds_the_command_back_d_samples_on_both_clocks():
    sim = settings("delay", delay_steps=2)
    lock = make_plant(sim)
    lock.step(np.array([1.0, 0.0]))
    lock.step(np.array([1.0, 0.0]))
    assert lock.state[3] == 0.0  # the command has not reached the drive yet
    lock.step(np.array([1.0, 0.0]))
    assert lock.state[3] > 0.0
    wall = make_plant(sim)
    wall.advance(0.099, np.array([1.0, 0.0]))
    assert wall.state[3] == 0.0 and wall.state[0] == 0.0
    wall.advance(0.05, np.array([1.0, 0.0]))
    assert wall.state[3] > 0.0


@pytest.mark.parametrize("plant", ("second_order", "deadband_drag", "slip"))
def test_wall_clock_integration_agrees_with_the_lock_step(plant):
    """The wall clock integrates the same ODE finely; the Euler lock-step is close to it."""
    lock, wall = make_plant(settings(plant)), make_plant(settings(plant))
    u = np.array([0.6, 0.7])
    for _ in range(100):
        lock.step(u)
    for piece in np.full(100 * 5, 0.01):
        wall.advance(piece, u)
    assert wall.time == pytest.approx(5.0)
    np.testing.assert_allclose(wall.state[3:], lock.state[3:], atol=0.03)
    assert np.hypot(*(wall.state[:2] - lock.state[:2])) < 0.05


def test_second_order_drive_overshoots_and_deadband_swallows_small_commands():
    drive = make_plant(settings("second_order"))
    speeds = [drive.step(np.array([0.5, 0.0]))[3] for _ in range(60)]
    assert max(speeds) > 0.55 and abs(speeds[-1] - 0.5) < 0.01  # underdamped
    dead = make_plant(settings("deadband_drag", deadband=[0.1, 0.1]))
    for _ in range(40):
        dead.step(np.array([0.08, -0.09]))
    assert dead.state[3] == 0.0 and dead.state[4] == 0.0


def test_slip_turns_less_at_speed():
    slow, fast = make_plant(settings("slip")), make_plant(settings("slip"))
    for _ in range(100):
        slow.step(np.array([0.1, 0.5]))
        fast.step(np.array([0.9, 0.5]))
    assert fast.state[4] < 0.7 * slow.state[4]


def test_lags_change_only_on_the_lag_plants():
    make_plant(settings("payload")).set_lags(0.5, 0.5)
    with pytest.raises(ValueError, match="no velocity lags"):
        make_plant(settings("slip")).set_lags(0.5, 0.5)
    assert isinstance(make_plant(settings("slip")), DrivePlant)


def test_identification_finds_the_delay_and_the_lag():
    robot = make_plant(settings("delay", delay_steps=2))
    rng = np.random.default_rng(3)
    inputs = rng.uniform(-1.0, 1.0, (400, 2))
    states = np.array([robot.state[3:].copy() for u in inputs if robot.step(u) is not None])
    states = np.vstack([np.zeros(2), states[:-1]])  # (u_k, x_k): the state u_k met
    model = fit_arx(inputs, states)
    np.testing.assert_array_equal(model.delay, [2, 2])
    np.testing.assert_allclose(model.a, [1 - 0.05 / 0.3, 1 - 0.05 / 0.2], atol=1e-9)
    np.testing.assert_allclose(model.b, [0.05 / 0.3, 0.05 / 0.2], atol=1e-9)


@pytest.mark.parametrize("plant", ("delay", "second_order"))
def test_true_model_nmpc_and_kideepc_track_plants_of_other_order(plant):
    """The true model is the bound; KiDeePC learns the plant's order from the data.

    No divergence: the error stays within 5x its mean, the handover included (the
    collection ends at about the figure-eight's initial 0.44 m/s, ``excitation_handover``);
    drawn as the seed gives, the robot meets that start at 0.27 m/s on the second-order
    drive, which peaks at 0.023 m in the first 0.2 s (over 5x the mean)."""
    sim = settings(plant)
    true = summarize(run_closed_loop(
        load_controller_settings(overrides={"method": "nmpc", "nmpc_model": "true"}), sim, 400))
    trace = run_closed_loop(load_controller_settings(), sim, 400)
    learnt = summarize(trace)
    assert true["solver_failures"] == 0 and learnt["solver_failures"] == 0
    assert true["mean_error_m"] < 0.006
    assert learnt["mean_error_m"] < 1.25 * true["mean_error_m"]
    assert learnt["max_error_m"] < 5.0 * learnt["mean_error_m"]


def test_a_slow_drive_is_learnt_with_the_longer_initial_window():
    """A second-order drive slower than the family's (omega_n 4 rad/s, zeta 0.7): the
    paper's T_ini = 5 and T = 150 track well off the true-model bound, T_ini = 10 with a
    15 s collection close to it (docs/plants.md, Slow drives)."""
    sim = settings("second_order", drive_frequency=[4.0, 4.0], drive_damping=[0.7, 0.7])
    bound = summarize(run_closed_loop(
        load_controller_settings(overrides={"method": "nmpc", "nmpc_model": "true"}), sim,
        400))["mean_error_m"]
    paper = summarize(run_closed_loop(load_controller_settings(), sim, 400))
    longer = summarize(run_closed_loop(
        load_controller_settings(overrides={"t_ini": 10, "data_length": 300}), sim, 400))
    assert paper["mean_error_m"] > 1.4 * bound
    assert longer["solver_failures"] == 0
    assert longer["mean_error_m"] < 1.15 * bound
    assert longer["max_error_m"] < 5.0 * longer["mean_error_m"]


def test_the_blended_handover_takes_the_20_s_loops_start_without_a_peak():
    """The 20 s figure-eight starts at 0.89 m/s, beyond every ending of the multi-sine:
    blended into that speed the collection hands the delayed drive over without a peak
    (2.4x its mean over 400 steps); the shift alone leaves it at 0.70 m/s, and the first
    half second peaks at 5.8x."""
    sim = settings("delay")

    def run(**overrides):
        return summarize(run_closed_loop(load_controller_settings(
            overrides={"reference_period": 20.0, **overrides}), sim, 400))

    blended, shifted = run(), run(excitation_handover_samples=0)
    assert blended["solver_failures"] == 0
    assert blended["max_error_m"] < 3.0 * blended["mean_error_m"]
    assert shifted["max_error_m"] > 5.0 * shifted["mean_error_m"]
    assert blended["mean_error_m"] < shifted["mean_error_m"]


def test_kideepc_learns_the_slip_drive_at_the_speed_it_tracks():
    """The slip drive's turn gain falls with speed: a collection centred on the reference's
    speed learns the gain the 40 s loop meets, one at the old fixed 0.45 m/s does not."""
    sim = settings("slip")
    bound = summarize(run_closed_loop(
        load_controller_settings(overrides={"method": "nmpc", "nmpc_model": "true"}), sim,
        600))["mean_error_m"]
    centred = summarize(run_closed_loop(load_controller_settings(), sim, 600))
    fixed = summarize(run_closed_loop(
        load_controller_settings(overrides={"excitation_center": "offset"}), sim, 600))
    assert centred["solver_failures"] == 0
    assert centred["mean_error_m"] < 1.25 * bound  # 1.23 measured
    assert fixed["mean_error_m"] > 1.3 * bound  # 1.47 measured


def test_symbolic_deadband_is_smooth_and_close_outside_the_band():
    """The NMPC's deadband has a gradient inside the band and meets the exact one outside."""
    import casadi as ca

    from kideepc_ros.core.plants.analytic import DEADBAND_SMOOTHING, _deadband

    u = ca.SX.sym("u")
    smooth = ca.Function("db", [u], [_deadband(u, 0.05)])
    slope = ca.Function("dslope", [u], [ca.jacobian(_deadband(u, 0.05), u)])
    for value in (-0.6, -0.2, 0.2, 0.6):
        assert abs(float(smooth(value)) - _deadband(value, 0.05)) < DEADBAND_SMOOTHING * 0.05 * 0.7
    assert float(slope(0.0)) > 0.1  # a Gauss-Newton step from rest can leave the band


def test_true_model_nmpc_leaves_the_deadband():
    sim = settings("deadband_drag")
    true = summarize(run_closed_loop(
        load_controller_settings(overrides={"method": "nmpc", "nmpc_model": "true"}), sim, 400))
    assert true["solver_failures"] == 0 and true["mean_error_m"] < 0.01


def first_fit_order(plant: str, noise: float, shift: int) -> int:
    """The number of directions the data model keeps (m L + n + 1) after the collection,
    the multi-sine started ``shift`` samples later (a circular shift: the same samples)."""
    controller = RecedingHorizonController(
        load_controller_settings(overrides={"reference_period": 20.0}))
    controller.excitation = np.roll(controller.excitation, shift, axis=0)
    robot = make_plant(settings(plant, pose_noise_std=[noise] * 3, twist_noise_std=[noise] * 2))
    while controller.phase == COLLECTING or controller.tracking_step < 0:
        robot.step(controller.step(robot.measure()).u)
    return controller.problem.lifted.basis.kept


@pytest.mark.parametrize(("plant", "order"), [("lag", 2), ("second_order", 4)])
def test_the_data_model_finds_the_drives_order_under_noise_whatever_the_phase(plant, order):
    """m L + n + 1 = 70 + n + 1 directions, n the drive's order (2 channels). With 1 cm
    noise the second-order drive's weakest mode held 1.8x the noise energy in one phase of
    the collection: a margin of 4 dropped it (0.23 m tracking error instead of 0.011)."""
    for shift in (0, 27, 75):
        assert first_fit_order(plant, 0.0, shift) == 71 + order
        assert first_fit_order(plant, 0.01, shift) == 71 + order
