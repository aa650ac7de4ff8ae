"""The MuJoCo plant (core.plants.mujoco_robot): both packaged robots on their wheels.

Commands are the paper's normalised (u_v, u_omega): the steady state should be v = u_v m/s,
omega = u_omega rad/s. Thresholds are the physics' own: a dragging caster loses speed and
drifts sideways, a lost contact shows as a jumping chassis height.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from kideepc_ros.core.config import SimSettings
from kideepc_ros.core.experiment import run_closed_loop
from kideepc_ros.core.metrics import summarize
from kideepc_ros.core.params import load_controller_settings
from kideepc_ros.core.plants.mujoco_robot import (
    ROBOTS,
    MujocoPlant,
    build_model,
    straight_line_inertia,
)

TS = SimSettings().sample_time


def make(robot: str, **overrides) -> MujocoPlant:
    return MujocoPlant(SimSettings(plant="mujoco", mujoco_robot=robot, **overrides))


def run(plant: MujocoPlant, u: tuple[float, float], seconds: float) -> np.ndarray:
    """States after each step of Ts under the held ``u``, shape (steps, 5)."""
    return np.array([plant.step(np.array(u)).copy() for _ in range(round(seconds / TS))])


@pytest.mark.parametrize("robot", ROBOTS)
def test_straight_line_reaches_the_commanded_speed_without_drift(robot):
    plant = make(robot)
    states = run(plant, (0.5, 0.0), 3.0)
    v, omega = states[-1, 3], states[-1, 4]
    assert abs(v - 0.5) < 0.05 * 0.5, v
    assert abs(omega) < 0.01, omega
    assert np.abs(states[:, 1]).max() < 0.01  # a dragging caster pulls it sideways
    assert states[-1, 0] > 1.0  # it went somewhere, forward


@pytest.mark.parametrize("robot", ROBOTS)
def test_constant_turn_reaches_the_commanded_rates_on_the_ground(robot):
    plant = make(robot)
    heights = []
    states = []
    for _ in range(round(5.0 / TS)):
        states.append(plant.step(np.array([0.4, 0.8])).copy())
        heights.append(plant.chassis_height)
    states, heights = np.array(states), np.array(heights)
    last_second = states[-round(1.0 / TS):]
    omega, v = last_second[:, 4].mean(), last_second[:, 3].mean()
    assert abs(omega - 0.8) < 0.1 * 0.8, omega
    assert abs(v - 0.4) < 0.1 * 0.4, v
    # The axle stays one wheel radius up (less the contacts' sub-millimetre give): no hop.
    assert np.ptp(heights) < 1e-3, np.ptp(heights)
    assert abs(heights.mean() - plant.wheel_radius) < 1e-3
    # The turn is the commanded circle: radius v / omega = 0.5 m about a fixed centre.
    centres = last_second[:, :2] + 0.5 * np.column_stack([-np.sin(last_second[:, 2]),
                                                          np.cos(last_second[:, 2])])
    assert np.ptp(centres, axis=0).max() < 0.02


@pytest.mark.parametrize("robot", ROBOTS)
def test_heading_is_unwrapped_over_two_full_turns(robot):
    plant = make(robot)
    states = run(plant, (0.2, 1.0), 14.0)
    theta = states[:, 2]
    assert theta[-1] > 4.0 * math.pi
    assert np.all(np.diff(theta) > 0.0)  # continuous: no 2 pi jumps back
    assert abs(theta[-1] - np.sum(states[:, 4]) * TS) < 0.1  # the integral of omega


@pytest.mark.parametrize("robot", ROBOTS)
def test_initial_pose_is_the_start(robot):
    plant = make(robot, initial_pose=[1.0, -2.0, 10.0])
    assert np.array_equal(plant.state, [1.0, -2.0, 10.0, 0.0, 0.0])
    state = run(plant, (0.3, 0.0), 1.0)[-1]
    assert abs(state[2] - 10.0) < 1e-3  # unwrapped from 10 rad, not from wrap(10)
    moved = state[:2] - [1.0, -2.0]
    heading = math.atan2(moved[1], moved[0])
    assert abs(math.remainder(heading - 10.0, 2.0 * math.pi)) < 1e-3
    assert 0.2 < np.hypot(*moved) < 0.3


@pytest.mark.parametrize("robot", ROBOTS)
def test_advance_in_uneven_pieces_equals_stepping(robot):
    stepped, advanced = make(robot), make(robot)
    for _ in range(20):
        stepped.step(np.array([0.5, 0.4]))
    pieces = [0.013, 0.037, 0.021, 0.0007, 0.029, 0.05, 0.011, 0.039, 0.0013]
    total, i = 0.0, 0
    while total < 1.0 - 1e-12:
        piece = min(pieces[i % len(pieces)], 1.0 - total)
        advanced.advance(piece, np.array([0.5, 0.4]))
        total += piece
        i += 1
    assert i > 20
    assert abs(stepped.time - 1.0) < 1e-9 and abs(advanced.time - 1.0) < 1e-9
    assert stepped.physics_time == pytest.approx(1.0) == advanced.physics_time
    # The same whole physics steps under the same wheel targets: the same state.
    np.testing.assert_allclose(advanced.state, stepped.state, rtol=0.0, atol=1e-9)


@pytest.mark.parametrize("robot", ROBOTS)
def test_many_short_advances_lose_no_time(robot):
    plant = make(robot)
    for _ in range(1000):  # shorter than one physics step each: the remainder is carried
        plant.advance(0.0013, np.array([0.5, 0.0]))
    assert plant.time == pytest.approx(1.3)
    assert 0.0 <= plant.time - plant.physics_time < plant.dt
    reference = make(robot)
    for _ in range(26):
        reference.step(np.array([0.5, 0.0]))
    assert abs(plant.state[0] - reference.state[0]) < 2e-3  # the pose agrees within 2 mm


@pytest.mark.parametrize("robot", ROBOTS)
def test_steps_are_deterministic(robot):
    commands = np.random.default_rng(3).uniform(-1.0, 1.0, (60, 2))
    first, second = make(robot), make(robot)
    for u in commands:
        assert np.array_equal(first.step(u), second.step(u))


@pytest.mark.parametrize("robot", ROBOTS)
def test_a_push_changes_the_trajectory_and_the_robot_recovers(robot):
    plant = make(robot)
    force = -0.25 * plant.mass * 9.81  # backwards, a quarter of the weight, for 0.3 s
    pushed = make(robot, push=[1.0, 0.3, force, 0.0])
    free = run(plant, (0.5, 0.0), 4.0)
    hit = run(pushed, (0.5, 0.0), 4.0)
    before = round(1.0 / TS) - 1
    np.testing.assert_array_equal(hit[:before], free[:before])  # nothing before the start
    during = round(1.3 / TS) - 1
    assert hit[during, 3] < 0.6 * free[during, 3]
    assert free[-1, 0] - hit[-1, 0] > 0.05  # it is behind for good
    assert abs(hit[-1, 3] - 0.5) < 0.05 * 0.5  # and back at the commanded speed
    assert abs(hit[-1, 1]) < 0.01 and abs(hit[-1, 4]) < 0.01


@pytest.mark.parametrize("robot", ROBOTS)
def test_a_sideways_push_slides_the_robot(robot):
    plant = make(robot)
    pushed = make(robot, push=[1.0, 0.2, 0.0, 1.5 * plant.mass * 9.81])  # beyond friction
    free = run(plant, (0.5, 0.0), 3.0)
    hit = run(pushed, (0.5, 0.0), 3.0)
    assert abs(free[-1, 1]) < 1e-3
    assert hit[-1, 1] > 0.05
    assert abs(hit[-1, 3] - 0.5) < 0.05 * 0.5


@pytest.mark.parametrize("robot", ROBOTS)
def test_a_weak_left_motor_reduces_speed_and_turns_the_robot(robot):
    # Torque is needed to accelerate: a weak left wheel lags, the robot is slower and turns
    # towards it (to the left, positive theta). Before the fault nothing differs.
    healthy, weak = make(robot), make(robot, weak_motor=[1.0, 0.05])
    np.testing.assert_array_equal(run(weak, (0.0, 0.0), 1.0), run(healthy, (0.0, 0.0), 1.0))
    good = run(healthy, (0.5, 0.0), 0.4)
    bad = run(weak, (0.5, 0.0), 0.4)
    assert bad[-1, 3] < 0.95 * good[-1, 3]
    assert bad[-1, 2] > 0.05 and abs(good[-1, 2]) < 1e-6
    assert weak.model.actuator_forcerange[0, 1] == pytest.approx(
        0.05 * healthy.model.actuator_forcerange[0, 1])


@pytest.mark.parametrize("robot", ROBOTS)
def test_a_slippery_patch_changes_the_motion_inside_it(robot):
    # Patch over the start up to x = 0.5 m: the wheels spin on it, the robot barely
    # accelerates and cannot turn; past it the grip and the commanded motion return.
    dry = make(robot)
    wet = make(robot, slippery_patch=[-1.0, -1.0, 0.5, 1.0, 0.05])
    on_dry = run(dry, (0.6, 0.6), 0.5)
    on_wet = run(wet, (0.6, 0.6), 0.5)
    assert on_wet[-1, 0] < 0.5  # still on the patch
    assert on_wet[-1, 3] < 0.7 * on_dry[-1, 3]
    assert abs(on_wet[-1, 2]) < 0.5 * on_dry[-1, 2]
    later = run(wet, (0.6, 0.6), 3.0)
    assert later[-1, 0] > 0.5
    assert abs(later[-1, 3] - 0.6) < 0.05 * 0.6 and abs(later[-1, 4] - 0.6) < 0.05 * 0.6


def test_empty_disturbances_change_nothing():
    plain = make("jackal")
    inert = make("jackal", push=[1.0, 0.0, 50.0, 0.0], slippery_patch=[1.0, -1.0, 1.0, 1.0, 0.1],
                 weak_motor=[0.5, 1.0])
    np.testing.assert_array_equal(run(inert, (0.5, 0.3), 2.0), run(plain, (0.5, 0.3), 2.0))


def test_commands_map_to_clipped_wheel_targets():
    plant = make("turtlebot3")
    r, b = plant.wheel_radius, plant.track
    assert (r, b) == (pytest.approx(0.033), pytest.approx(0.160))
    np.testing.assert_allclose(plant.wheel_targets(np.array([0.4, 0.8])),
                               [(0.4 - 0.8 * b / 2) / r, (0.4 + 0.8 * b / 2) / r])
    limit = plant.wheel_speed_limit
    assert limit == pytest.approx(1.2 / r, rel=1e-3)
    np.testing.assert_allclose(plant.wheel_targets(np.array([5.0, 0.0])), [limit, limit])


def test_unknown_robot_is_refused():
    with pytest.raises(ValueError, match="unknown mujoco_robot"):
        make("husky")


@pytest.mark.parametrize("robot", ROBOTS)
def test_the_pi_wheel_servo_overshoots_and_settles_on_the_target(robot):
    """The integrating servo answers a speed step as a second-order loop of
    ``mujoco_wheel_loop`` (omega_n 6 rad/s, zeta 0.5: about 16 % overshoot), the packaged
    velocity servo as a first-order lag (no overshoot); both settle on the command."""
    lag = run(make(robot), (0.5, 0.0), 3.0)[:, 3]
    loop = run(make(robot, mujoco_wheel_servo="pi"), (0.5, 0.0), 3.0)[:, 3]
    assert lag.max() < 0.505 and np.all(np.diff(lag) > -1e-4)  # monotone
    assert 0.55 < loop.max() < 0.61  # 0.5 (1 + exp(-pi zeta / sqrt(1 - zeta^2)))
    assert abs(loop[-1] - lag[-1]) < 0.005  # the same steady speed (the rolling radius)


def test_the_pi_wheel_servo_gains_follow_the_straight_line_inertia():
    """kp = J omega_n^2 and kd = 2 zeta omega_n J, J the inertia one wheel drives (the
    packaged velocity servos are kv = J / 0.2 s, by their design)."""
    settings = SimSettings(plant="mujoco", mujoco_robot="jackal", mujoco_wheel_servo="pi",
                           mujoco_wheel_loop=[8.0, 0.7])
    velocity_servos = build_model(SimSettings(plant="mujoco"))
    inertia = straight_line_inertia(velocity_servos)
    packaged = velocity_servos.actuator_gainprm[0, 0]
    assert inertia == pytest.approx(0.2 * packaged, rel=2e-3)
    model = build_model(settings)
    assert model.actuator_gainprm[0, 0] == pytest.approx(inertia * 64.0)
    assert model.actuator_biasprm[0, 2] == pytest.approx(-2.0 * 0.7 * 8.0 * inertia)
    assert model.na == 2  # one integrator a wheel


def test_kideepc_learns_the_pi_servo_robot_that_the_identified_model_misses():
    """Behind PI wheel servos the speed answers as a second-order loop; the identified
    NMPC's ARX(1, 1, d) model (a first-order lag) cannot hold it, KiDeePC learns it from
    the same collection (docs/plants.md, Wheel servos)."""
    robot = SimSettings(plant="mujoco", mujoco_robot="jackal", mujoco_wheel_servo="pi")
    learnt = summarize(run_closed_loop(load_controller_settings(), robot, 400))
    identified = summarize(run_closed_loop(load_controller_settings(
        overrides={"method": "nmpc", "nmpc_model": "identified"}), robot, 400))
    assert learnt["solver_failures"] == 0
    assert learnt["mean_error_m"] < 0.005
    assert learnt["mean_error_m"] < 0.4 * identified["mean_error_m"]
    assert learnt["max_error_m"] < 5.0 * learnt["mean_error_m"]
