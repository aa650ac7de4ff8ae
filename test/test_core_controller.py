"""Receding-horizon controller (Algorithm 1): closed-loop regression, phases, safety."""

import numpy as np
import pytest

from kideepc_ros.core.controller import COLLECTING, RESYNC, TRACKING, RecedingHorizonController
from kideepc_ros.core.experiment import run_closed_loop
from kideepc_ros.core.metrics import summarize
from kideepc_ros.core.params import load_controller_settings, load_sim_settings
from kideepc_ros.core.plants import make_plant
from kideepc_ros.core.solvers import SolveResult


@pytest.fixture(scope="module")
def kideepc_run():
    return run_closed_loop(load_controller_settings(), load_sim_settings(), 400)


def test_kideepc_closed_loop_regression(kideepc_run):
    metrics = summarize(kideepc_run)
    assert metrics["method"] == "kideepc" and metrics["steps"] == 400
    assert metrics["solver_failures"] == 0
    assert metrics["mean_error_m"] < 0.005
    assert metrics["max_error_m"] < 0.03
    # Inputs always inside the bounds, states inside theirs during tracking.
    tracked = kideepc_run.tracking()
    assert np.all(np.abs(kideepc_run.inputs) <= 1.0)
    assert np.all(tracked.state[:, 3] >= -1e-9) and np.all(tracked.state[:, 3] <= 1.0)


@pytest.mark.parametrize(("overrides", "centre"), [
    ({}, 0.35),  # the 40 s loop's 0.305 m/s is below the amplitude: u_v stays >= 0
    ({"reference_period": 20.0}, 0.6097),
    ({"reference_period": 20.0, "excitation_center": "offset"}, 0.45),
])
def test_collection_is_centred_on_the_reference_speed(overrides, centre):
    controller = RecedingHorizonController(load_controller_settings(overrides=overrides))
    blended = controller.settings.excitation_handover_samples
    assert controller.excitation_offset[0] == pytest.approx(centre, abs=1e-4)
    assert np.mean(controller.excitation[:-blended, 0]) == pytest.approx(centre, abs=0.02)
    assert controller.excitation[:, 0].min() >= -1e-12


def test_collection_ends_at_the_speeds_the_reference_starts_at():
    """The figure-eight starts straight at 0.44 m/s: the shifted collection's last T_ini
    inputs average about that; unshifted (``none``) it is the seed's multi-sine as drawn."""
    from kideepc_ros.core.excitation import multisine

    shifted = RecedingHorizonController(load_controller_settings(
        overrides={"excitation_handover_samples": 0}))
    drawn = RecedingHorizonController(load_controller_settings(
        overrides={"excitation_handover": "none"}))
    settings = shifted.settings
    np.testing.assert_array_equal(drawn.excitation, multisine(
        settings.data_length, drawn.excitation_offset, np.array(settings.excitation_amplitude),
        drawn.pe_order, settings.excitation_seed))
    amplitude = np.array(settings.excitation_amplitude)

    def distance(inputs):  # of the last T_ini inputs' mean from (0.444, 0), in amplitudes
        return np.max(np.abs(inputs[-settings.t_ini:].mean(axis=0) - [0.444, 0.0]) / amplitude)

    assert distance(shifted.excitation) < 0.12  # the nearest shift's 0.013 + the tolerance
    assert distance(drawn.excitation) > 0.15
    np.testing.assert_array_equal(np.sort(shifted.excitation, axis=0),
                                  np.sort(drawn.excitation, axis=0))


@pytest.mark.parametrize("period", [40.0, 20.0])
def test_collection_blends_into_the_speeds_the_reference_starts_at(period):
    """The 20 s figure-eight starts at 0.89 m/s, beyond every shift's ending: the last
    25 inputs cross-fade from the shifted multi-sine to the reference's initial (v, omega)
    and the last T_ini hold it; the inputs before them are the shifted multi-sine's."""
    from kideepc_ros.core.excitation import excitation_report
    from kideepc_ros.core.reference import initial_speeds

    overrides = {"reference_period": period}
    blended = RecedingHorizonController(load_controller_settings(overrides=overrides))
    shifted = RecedingHorizonController(load_controller_settings(
        overrides={**overrides, "excitation_handover_samples": 0}))
    settings = blended.settings
    start = initial_speeds(blended._base_reference, settings.sample_time)
    assert start[0] == pytest.approx(0.888 if period == 20.0 else 0.444, abs=1e-3)
    assert np.max(np.abs(shifted.excitation[-settings.t_ini:].mean(axis=0) - start)) > (
        0.15 if period == 20.0 else 0.0)
    samples = settings.excitation_handover_samples
    np.testing.assert_allclose(blended.excitation[-settings.t_ini:], np.tile(start, (5, 1)))
    np.testing.assert_array_equal(blended.excitation[:-samples], shifted.excitation[:-samples])
    steps = np.abs(np.diff(blended.excitation[-samples - 1:], axis=0))
    assert np.all(steps <= np.abs(np.diff(shifted.excitation, axis=0)).max(axis=0) + 0.05)
    assert excitation_report(blended.excitation, blended.pe_order)["persistently_exciting"]


def test_handover_blend_must_leave_the_collection_mostly_multisine():
    from kideepc_ros.core.config import ConfigError

    with pytest.raises(ConfigError, match="'excitation_handover_samples' = 80 must be <= "
                                          "data_length / 2 = 75"):
        load_controller_settings(overrides={"excitation_handover_samples": 80})


def test_excitation_amplitude_must_fit_beside_a_centred_collection():
    from kideepc_ros.core.config import ConfigError

    with pytest.raises(ConfigError, match="'excitation_amplitude'\\[0\\] = 0.6 must be <= 0.5"):
        load_controller_settings(overrides={"excitation_amplitude": [0.6, 0.8]})
    settings = load_controller_settings(overrides={"excitation_amplitude": [0.6, 0.8],
                                                   "excitation_center": "offset",
                                                   "excitation_offset": [0.4, 0.0]})
    assert settings.excitation_center == "offset"


@pytest.mark.slow  # over 10 s in the fast tier
def test_nmpc_bound_and_deepc_run():
    nmpc = summarize(run_closed_loop(load_controller_settings(overrides={"method": "nmpc"}),
                                     load_sim_settings(), 300))
    assert nmpc["solver_failures"] == 0 and nmpc["mean_error_m"] < 0.005
    deepc = summarize(run_closed_loop(load_controller_settings(overrides={"method": "deepc"}),
                                      load_sim_settings(), 300))
    assert deepc["steps"] == 300 and np.isfinite(deepc["mean_error_m"])


def test_reference_starts_at_the_robot_and_collection_is_the_multisine(kideepc_run):
    settings = load_controller_settings()
    phases = [r.phase for r in kideepc_run.records]
    assert phases[: settings.data_length] == [COLLECTING] * settings.data_length
    assert kideepc_run.excitation["persistently_exciting"]
    tracked = kideepc_run.tracking()
    np.testing.assert_allclose(tracked.reference[0], tracked.state[0, :3], atol=1e-12)
    assert tracked.time[0] == 0.0 and tracked.records[0].tracking_step == 0


def _controller_after_collection(**overrides):
    settings = load_controller_settings(overrides=overrides)
    controller = RecedingHorizonController(settings)
    plant = make_plant(load_sim_settings())
    phases = []
    for _ in range(settings.data_length + 5):
        result = controller.step(plant.measure())
        phases.append(result.phase)
        plant.step(result.u)
    return settings, controller, plant, phases


def test_phases_collect_then_track():
    settings, _, _, phases = _controller_after_collection()
    assert phases[: settings.data_length] == [COLLECTING] * settings.data_length
    assert phases[settings.data_length:] == [TRACKING] * 5


def test_solver_failure_uses_shifted_plan_then_zero():
    settings, controller, plant, _ = _controller_after_collection(max_consecutive_failures=3)
    plan = controller.plan

    def failing(w0, data, iterations=1):
        return SolveResult(np.full_like(w0, np.nan), False, "forced", 1, 0.0, np.zeros(1))

    controller.solver.solve = failing
    commands = []
    for _ in range(5):
        result = controller.step(plant.measure())
        assert not result.success and result.fallback
        commands.append(result.u)
        plant.step(result.u)
    np.testing.assert_allclose(commands[0], plan[:, 1])
    np.testing.assert_allclose(commands[2], plan[:, 3])
    np.testing.assert_array_equal(commands[3], [0.0, 0.0])
    assert controller.failures == 5 and controller.consecutive_failures == 5
    assert all(np.all(np.isfinite(c)) for c in commands)


def test_gap_resyncs_before_solving_again():
    settings, controller, plant, _ = _controller_after_collection()
    controller.mark_gap()
    phases = []
    for _ in range(settings.t_ini + 3):
        result = controller.step(plant.measure())
        phases.append(result.phase)
        if result.phase == RESYNC:
            np.testing.assert_array_equal(result.u, [0.0, 0.0])
            assert not result.solved
        plant.step(result.u)
    # T_ini fresh pairs plus the current measurement rebuild the initial window (3e).
    assert phases[: settings.t_ini] == [RESYNC] * settings.t_ini
    assert phases[settings.t_ini:] == [TRACKING] * 3


def test_fixed_hankel_freezes_the_offline_data():
    settings, controller, plant, _ = _controller_after_collection(hankel_update="fixed")
    frozen = controller.data.inputs.copy()
    for _ in range(10):
        plant.step(controller.step(plant.measure()).u)
    np.testing.assert_array_equal(controller.data.inputs, frozen)
    assert controller.failures == 0


def test_wrapped_heading_is_unwrapped():
    controller = RecedingHorizonController(load_controller_settings())
    headings = [3.1, -3.1, -3.0, 3.1]
    unwrapped = [controller.unwrap(np.array([0, 0, h, 0, 0]))[2] for h in headings]
    np.testing.assert_allclose(unwrapped, [3.1, 2 * np.pi - 3.1, 2 * np.pi - 3.0,
                                           3.1 + 0.0], atol=1e-9)


def test_commands_are_clipped_and_finite():
    settings, controller, plant, _ = _controller_after_collection()

    def wild(w0, data, iterations=1):  # an absurd plan, reported as a success
        return SolveResult(w0 * 1e6, True, "ok", 1, 0.0, controller.problem.parameters(data))

    controller.solver.solve = wild
    result = controller.step(plant.measure())
    assert np.all(np.isfinite(result.u))
    assert np.all(result.u >= settings.u_min) and np.all(result.u <= settings.u_max)


@pytest.mark.slow  # over 10 s in the fast tier
def test_reduced_form_matches_the_full_form_in_closed_loop():
    # Noise-free data of exact rank m L + n + 1: the same optimisation problem (issue 10).
    # Over 400 steps the two differed by 0.1-5 % with the rounding of one build to the
    # next (the start-up transient); over 1000 by about 1 %.
    runs = {form: run_closed_loop(load_controller_settings(overrides={"hankel_form": form}),
                                  load_sim_settings(), 1000) for form in ("reduced", "full")}
    reduced, exact = summarize(runs["reduced"]), summarize(runs["full"])
    assert reduced["solver_failures"] == exact["solver_failures"] == 0
    assert abs(reduced["mean_error_m"] / exact["mean_error_m"] - 1.0) < 0.05
    assert np.max(np.abs(runs["reduced"].inputs - runs["full"].inputs)) < 0.05


def test_noisy_odometry_stays_near_the_model_based_bound():
    # Issue 9: 1 cm / 0.01 rad pose and 0.01 m/s / 0.01 rad/s twist noise. With the
    # paper's lambda_sigma = 1e6 and the full form KiDeePC was ~50x worse than NMPC here.
    noise = {"pose_noise_std": [0.01, 0.01, 0.01], "twist_noise_std": [0.01, 0.01],
             "noise_seed": 4}
    errors = {}
    for method in ("kideepc", "nmpc"):
        metrics = summarize(run_closed_loop(
            load_controller_settings(overrides={"method": method, "excitation_seed": 4}),
            load_sim_settings(overrides=noise), 600))
        assert metrics["solver_failures"] == 0
        errors[method] = metrics["mean_error_m"]
    assert errors["kideepc"] < 2.0 * errors["nmpc"], errors


@pytest.mark.parametrize(("tolerance", "keeps_excitation"), [(1e-3, True), (0.0, False)])
def test_standstill_does_not_flood_the_data_window(tolerance, keeps_excitation):
    from kideepc_ros.core.reference import TimedPath

    # A short straight path from where the collection leaves the robot, then its final
    # pose held: the robot stands for longer than the data window T = 150.
    settings = load_controller_settings(overrides={"rest_tolerance": tolerance})
    controller = RecedingHorizonController(settings)
    plant = make_plant(load_sim_settings())
    times = np.arange(0.0, 6.0, 0.5)
    path = TimedPath.from_waypoints(times, np.column_stack([0.2 * times, 0.0 * times]))
    for _ in range(settings.data_length):
        plant.step(controller.step(plant.measure()).u)
    controller.set_reference(path, anchor=True)
    from kideepc_ros.core.data import hankel

    def excitation() -> float:
        """Smallest singular value of the window's H_{L+n}(u) (the relative rank test of
        pe_rank counts the ~1e-8 commands at rest as exciting)."""
        return np.linalg.svd(hankel(controller.data.inputs, controller.pe_order),
                             compute_uv=False)[-1]

    results = []
    for step in range(600):
        results.append(controller.step(plant.measure()))
        plant.step(results[-1].u)
        if step == 150:  # 7.5 s: the path ended 2 s ago; the robot has just come to rest
            before = excitation()
    assert all(r.success for r in results)
    assert np.max(np.abs(plant.state[3:])) < 1e-3  # at rest
    # 22 s later (2.9 windows): the window keeps what it had, or is flooded with rest.
    assert bool(excitation() > 0.5 * before) is keeps_excitation, (excitation(), before)
    assert (controller.rest_skips > 0) is keeps_excitation


def _offset_run_du(overrides: dict, line_search: bool = True) -> float:
    """Mean |du| of 200 tracking steps with the reference 3 m behind the robot, turned by
    180 degrees."""
    settings = load_controller_settings(overrides={**overrides,
                                                   "reference_offset": [-3.0, 0.0, np.pi]})
    controller = RecedingHorizonController(settings)
    controller.solver.line_search = line_search
    plant = make_plant(load_sim_settings())
    inputs = []
    for _ in range(settings.data_length + 200):
        result = controller.step(plant.measure())
        plant.step(result.u)
        if result.phase == TRACKING:
            inputs.append(result.u)
    inputs = np.array(inputs)
    assert np.all(np.abs(inputs) <= 1.0)
    return float(np.mean(np.abs(np.diff(inputs, axis=0))))


def test_large_start_offset_does_not_chatter():
    # Issue 9: one undamped Gauss-Newton step a tick made the input flip between its bounds.
    # The line search stops that; the exact Hessian (the default) needs no damping here.
    gauss_newton = {"rti_hessian": "gauss_newton"}
    undamped = _offset_run_du(gauss_newton, line_search=False)
    damped = _offset_run_du(gauss_newton)
    exact = _offset_run_du({})
    assert damped < 0.5 * undamped, (damped, undamped)
    # Measured 0.0189, as IPOPT's 0.0189 on the same case.
    assert exact < 0.9 * damped and exact < 0.25 * undamped, (exact, damped, undamped)


def test_unfollowable_circle_does_not_chatter():
    # Issue 9: a 1.5 m/s circle (the robot's v <= 1): the robot stays about 1 m off the
    # reference. One Gauss-Newton QP a tick made u_omega flip between its bounds (mean |du|
    # 0.84); IPOPT on the same case: 0.0019-0.0027 over five excitation seeds (measured).
    circle = {"reference": "circle", "reference_size": [2.0, 1.0],
              "reference_period": 8.3776}
    trace = run_closed_loop(load_controller_settings(overrides=circle), load_sim_settings(),
                            250)
    metrics = summarize(trace)
    assert metrics["solver_failures"] == 0
    assert metrics["mean_abs_du"] < 0.005, metrics["mean_abs_du"]  # measured 0.0008-0.002
    assert np.all(np.abs(trace.inputs) <= 1.0)


def test_closed_loop_does_not_amplify_rounding():
    # A change of the data at the 1e-13 level (what another BLAS kernel or build gives)
    # moved the inputs by up to 0.07 while the data window's metric had directions at
    # 1e-14 of its largest eigenvalue; with its ridge (HankelBasis.METRIC_RIDGE) and the
    # shifted-prediction warm start by 2e-3 at most (measured over 1000 steps).
    runs = [run_closed_loop(load_controller_settings(
                overrides={"excitation_amplitude": [0.35 * (1.0 + change), 0.8]}),
                load_sim_settings(), 600) for change in (0.0, 1e-13)]
    assert np.max(np.abs(runs[0].inputs - runs[1].inputs)) < 0.01
    errors = [summarize(run)["mean_error_m"] for run in runs]
    assert abs(errors[1] / errors[0] - 1.0) < 0.01, errors


def test_reference_with_a_stop_longer_than_the_data_window():
    # Issue 9: a 15 s stop (the data window is 7.5 s). It used to fill the window with rest
    # data: the robot stayed still for ~6 s after the reference moved on, then raced.
    settings = load_controller_settings(overrides={"reference_stop": [10.0, 15.0]})
    trace = run_closed_loop(settings, load_sim_settings(), 1000)
    tracked = trace.tracking()
    since = tracked.time - tracked.time[0]
    error = np.hypot(*(tracked.state[:, :2] - tracked.reference[:, :2]).T)
    assert summarize(trace)["solver_failures"] == 0
    # measured 0.003 m mean, 0.006 m max once moving again
    assert error.mean() < 0.01 and error[since > 10.0 + 15.0 + 6.0].max() < 0.01
    # The window keeps the excitation it had when the stop began: the stop's repeats of
    # rest are kept out of it.
    ranks = np.array([r.pe_rank for r in trace.records if r.tracking_step >= 0])
    assert ranks[np.searchsorted(since, 27.5)] >= ranks[np.searchsorted(since, 9.5)] - 2
    assert trace.window_excitation["rest_skips"] > 200
