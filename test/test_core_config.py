"""Configuration: the YAML files match the specs; invalid values name the parameter."""

import dataclasses
import math

import pytest
import yaml

from kideepc_ros.core import render_params
from kideepc_ros.core.config import (
    NODE_SETTINGS,
    ConfigError,
    ControllerSettings,
    RecorderSettings,
    ReplaySettings,
    SimSettings,
    choices,
    field_specs,
)
from kideepc_ros.core.dimensions import min_data_length, order_bound, pe_order
from kideepc_ros.core.params import (
    load_controller_settings,
    load_settings,
    load_sim_settings,
    load_yaml,
    read_params_file,
)
from kideepc_ros.core.render_params import params_file_text, render_params_yaml, yaml_value


@pytest.mark.parametrize("node", sorted(NODE_SETTINGS))
def test_committed_yaml_is_the_rendering_of_the_specs(node, source_config):
    committed = (source_config / f"{node}.yaml").read_text()
    assert committed == params_file_text(node), (
        f"config/{node}.yaml is stale: run python -m kideepc_ros.core.render_params --write "
        "config/")


@pytest.mark.parametrize("node", sorted(NODE_SETTINGS))
def test_rendered_yaml_reads_back_to_the_defaults(node, tmp_path):
    settings_type = NODE_SETTINGS[node]
    path = tmp_path / f"{node}.yaml"
    path.write_text(render_params_yaml(settings_type, node, "a header\nof two lines"))
    text = path.read_text()
    assert text.startswith("# a header\n# of two lines\n" + f"{node}:\n  ros__parameters:\n")
    values = read_params_file(path, node)
    defaults = dataclasses.asdict(settings_type())
    assert values == defaults
    assert [type(v) for v in values.values()] == [type(v) for v in defaults.values()]
    for f in field_specs(settings_type):  # a comment line with type and unit precedes each
        comment = text.split(f"\n    {f.name}: ")[0].splitlines()[-1]
        assert comment.startswith(f"    # {f.metadata['description']}. [") and "unit:" in comment
    required = {"bag": "b"} if node == "replay" else {}  # no default for the bag to play
    assert load_settings(node, path, required) == settings_type(**required)


@pytest.mark.parametrize("value", [1.0e-6, 1.0e6, 0.05, 40.0, -0.0, 1e-300, 123456.789,
                                   5e-324, 0.1 + 0.2, -2.5e7, 1e5, 99999.99])
def test_floats_round_trip_through_yaml(value):
    text = yaml_value(value)
    assert yaml.safe_load(text) == value and isinstance(yaml.safe_load(text), float), text


def test_rendering_quotes_strings_yaml_would_change():
    for value in ["", "yes", "null", "1.5", "a: b", "runs/bag", "#x", "kideepc"]:
        assert yaml.safe_load(yaml_value(value)) == value
    assert yaml_value("kideepc") == "kideepc"
    assert yaml_value(["/a", "b:c"]) == '["/a", "b:c"]'
    assert (yaml_value(True), yaml_value([])) == ("true", "[]")


def test_write_and_check_regenerate_the_files(tmp_path, capsys, source_config):
    assert render_params.main(["--check", str(source_config)]) == 0
    assert render_params.main(["--write", str(tmp_path)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"{n}.yaml" for n in
                                                                NODE_SETTINGS)
    assert render_params.main(["--check", str(tmp_path)]) == 0
    path = tmp_path / "controller.yaml"
    path.write_text(path.read_text().replace("horizon: 30", "horizon: 20"))
    assert render_params.main(["--check", str(tmp_path)]) == 1
    assert "controller.yaml is not the rendering" in capsys.readouterr().err


def test_paper_values_are_the_defaults():
    s = load_controller_settings()
    assert (s.t_ini, s.horizon, s.data_length, s.window) == (5, 30, 150, 35)
    assert s.q_weights == [50.0, 50.0, 10.0] and s.r_weights == [1.0, 1.0]
    # lambda_sigma is ours (30, not the paper's 1e6): robust to measurement noise.
    assert (s.lambda_alpha, s.lambda_sigma, s.sample_time) == (1e-6, 30.0, 0.05)
    assert (s.u_min, s.u_max, s.x_dyn_min, s.x_dyn_max) == ([-1, -1], [1, 1], [0, -1], [1, 1])
    sim = load_sim_settings()
    assert (sim.sample_time, sim.tau_v, sim.tau_omega) == (0.05, 0.3, 0.2)


@pytest.mark.parametrize(("override", "message"), [
    ({"horizon": 0}, "'horizon' must be >= 1"),
    ({"t_ini": 2.5}, "'t_ini' must be an integer"),
    ({"data_length": 100}, "'data_length' must be >= 110"),
    ({"method": "deepc", "data_length": 115}, "'data_length' must be >= 119"),
    ({"q_weights": [50.0, 0.0, 10.0]}, "'q_weights' must be > 0.0"),
    ({"r_weights": [1.0]}, "'r_weights' must be a list of 2"),
    ({"lambda_sigma": -1.0}, "'lambda_sigma' must be > 0.0"),
    ({"u_min": [2.0, -1.0]}, "'u_min'[0] = 2.0 must be <= 'u_max'[0]"),
    ({"x_dyn_min": [0.0, 2.0]}, "'x_dyn_min'[1] = 2.0 must be <= 'x_dyn_max'[1]"),
    ({"method": "mpc"}, "'method' must be one of kideepc, deepc, nmpc"),
    ({"sample_time": float("nan")}, "'sample_time' must be finite"),
    ({"excitation_amplitude": [0.9, 0.8]}, "'excitation_amplitude'[0]"),
    ({"horizn": 30}, "unknown parameter(s) horizn"),
])
def test_invalid_values_fail_with_the_parameter_name(override, message):
    with pytest.raises(ConfigError) as error:
        load_controller_settings(overrides=override)
    assert message in str(error.value)


def test_sim_settings_validation():
    with pytest.raises(ConfigError, match="'tau_v' must be > 0.0"):
        load_sim_settings(overrides={"tau_v": 0.0})
    with pytest.raises(ConfigError, match="'clock_mode' must be one of wall, sim"):
        load_sim_settings(overrides={"clock_mode": "fast"})


def test_params_file_layout_errors_are_clear(tmp_path):
    bad = tmp_path / "c.yaml"
    bad.write_text("other:\n  ros__parameters: {}\n")
    with pytest.raises(ConfigError, match="no 'controller: ros__parameters:' section"):
        load_controller_settings(bad)
    wildcard = tmp_path / "w.yaml"
    wildcard.write_text("/**:\n  ros__parameters:\n    horizon: 20\n    use_sim_time: true\n")
    assert load_controller_settings(wildcard).horizon == 20


def test_every_field_has_unit_and_description():
    for settings_type in NODE_SETTINGS.values():
        for f in dataclasses.fields(settings_type):
            assert f.metadata["unit"] and f.metadata["description"], f.name


def test_choices_come_from_the_specs():
    assert choices(ControllerSettings, "method") == ("kideepc", "deepc", "nmpc")
    assert choices(ControllerSettings, "solver") == ("rti", "ipopt")
    assert choices(ControllerSettings, "qp_solver") == ("daqp", "qpoases", "osqp")
    assert choices(SimSettings, "clock_mode") == ("wall", "sim")
    with pytest.raises(KeyError, match="no choices"):
        choices(ControllerSettings, "horizon")
    with pytest.raises(KeyError, match="no parameter 'horizn'"):
        choices(ControllerSettings, "horizn")


def test_one_pe_order_rule():
    assert (order_bound("kideepc"), order_bound("nmpc"), order_bound("deepc")) == (2, 2, 5)
    s = load_controller_settings()
    assert pe_order(s) == s.window + 2 == 37 and min_data_length(s) == 3 * 37 - 1
    deepc = load_controller_settings(overrides={"method": "deepc"})
    assert pe_order(deepc) == 40 and min_data_length(deepc) == 119


@pytest.mark.parametrize(("node", "override", "message"), [
    ("recorder", {"flush_period": 0.0}, "'flush_period' must be > 0.0"),
    ("recorder", {"topics": ["/a", 1]}, "'topics' must be a list of strings"),
    ("recorder", {"topics": "/a"}, "'topics' must be a list of strings"),
    ("recorder", {"output": 3}, "'output' must be a string"),
    ("replay", {}, "'bag' is required"),
    ("replay", {"bag": "b", "rate": -1.0}, "'rate' must be > 0.0"),
    ("replay", {"bag": "b", "publish_clock": "yes"}, "'publish_clock' must be true or false"),
    ("replay", {"bag": "b", "wait_for_subscribers": -1}, "'wait_for_subscribers' must be >= 0"),
])
def test_recorder_and_replay_values_are_validated(node, override, message):
    with pytest.raises(ConfigError) as error:
        load_settings(node, overrides=override)
    assert message in str(error.value)


def test_recorder_and_replay_defaults():
    assert load_settings("recorder") == RecorderSettings(output="", flush_period=1.0, topics=[])
    replay = load_settings("replay", overrides={"bag": "runs/demo/bag"})
    assert replay == ReplaySettings(bag="runs/demo/bag", rate=1.0, publish_clock=False,
                                    wait_for_subscribers=0, prefix="/replay", topics=[])
    assert math.isclose(load_settings("recorder", overrides={"flush_period": 2}).flush_period,
                        2.0)


def test_an_exponent_without_a_dot_is_a_number_as_rcl_reads_it(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text("controller:\n  ros__parameters:\n    lambda_alpha: 1e-7\n")
    assert load_controller_settings(path).lambda_alpha == 1e-7
    assert load_yaml("[1e-3, 2, .inf, abc, 1e5x]") == [1e-3, 2, math.inf, "abc", "1e5x"]


def test_the_simulated_base_runs_below_the_controller():
    """On the wall clock both nodes run at SCHED_FIFO; the base's threads must never hold up
    a tick, so its default priority is below the controller's."""
    assert 0 < SimSettings().realtime_priority < ControllerSettings().realtime_priority
