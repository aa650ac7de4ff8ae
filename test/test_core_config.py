"""Configuration: the YAML files match the specs; invalid values name the parameter."""

import dataclasses

import pytest
import yaml

from kideepc_ros.core.config import (
    ConfigError,
    ControllerSettings,
    SimSettings,
    config_dir,
    field_specs,
    load_controller_settings,
    load_sim_settings,
)


@pytest.mark.parametrize(("name", "node", "settings_type"),
                         [("controller.yaml", "controller", ControllerSettings),
                          ("ugv_sim.yaml", "ugv_sim", SimSettings)])
def test_yaml_declares_every_parameter_with_its_default(name, node, settings_type):
    text = (config_dir() / name).read_text()
    values = yaml.safe_load(text)[node]["ros__parameters"]
    specs = {f.name: f for f in field_specs(settings_type)}
    assert set(values) == set(specs)
    defaults = settings_type()
    for key, value in values.items():
        assert value == getattr(defaults, key), key
        assert f"    {key}:" in text
        assert "unit:" in text.split(f"    {key}:")[0].splitlines()[-1], key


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
    for settings_type in (ControllerSettings, SimSettings):
        for f in dataclasses.fields(settings_type):
            assert f.metadata["unit"] and f.metadata["description"], f.name
