"""One configuration source: ROS 2 params YAML -> validated, typed settings.

``config/controller.yaml`` and ``config/ugv_sim.yaml`` use the ROS 2 parameter-file layout
(``<node>: {ros__parameters: {...}}``). The offline tools read the same files through this
module and the nodes declare their parameters from the same field specs, so an offline run
and a ROS run of one YAML solve the same problem.

Every field carries its unit, description and allowed range in ``dataclasses.field`` metadata;
:func:`validate` checks them and raises :class:`ConfigError` naming the parameter.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

PACKAGE = "kideepc_ros"


class ConfigError(ValueError):
    """A parameter is missing, of the wrong type or outside its allowed range."""


def _spec(default, unit: str, description: str, *, low=None, high=None, choices=None,
          length: int | None = None, low_open: bool = False, node_only: bool = False):
    """Field with the metadata used for validation and ROS parameter descriptors."""
    meta = {"unit": unit, "description": description, "low": low, "high": high,
            "choices": choices, "length": length, "low_open": low_open, "node_only": node_only}
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata=meta)
    return field(default=default, metadata=meta)


@dataclass
class ControllerSettings:
    """Parameters of the receding-horizon controller (node ``controller``).

    Defaults are the paper's (Sec. III) unless the description says otherwise.
    """

    method: str = _spec("kideepc", "-", "kideepc (3a)-(3h), deepc (full-state Hankel) or nmpc "
                        "(true model)", choices=("kideepc", "deepc", "nmpc"))
    solver: str = _spec("rti", "-", "rti: one Gauss-Newton QP per step; ipopt: full NLP solve",
                        choices=("rti", "ipopt"))
    qp_solver: str = _spec("daqp", "-", "CasADi conic plugin used by the rti solver",
                           choices=("daqp", "qpoases", "osqp"))
    hankel_update: str = _spec("sliding", "-", "sliding: Hankel from the last T samples "
                               "(Algorithm 1); fixed: offline data only",
                               choices=("sliding", "fixed"))
    hankel_form: str = _spec("reduced", "-", "reduced: decision z in the rank-r basis of "
                             "[H_u; H_x; 1'] (size independent of T; ours); full: alpha with "
                             "T - L + 1 entries (the paper's (3c))",
                             choices=("reduced", "full"))
    hankel_rank: int = _spec(0, "-", "rank r of the reduced form; 0: m L + n + 1 for KiDeePC "
                             "(n = 2, exact), 1.3 (m L + n + 1) for DeePC (n = 5, measured)",
                             low=0, high=2000)
    basis_refresh: int = _spec(100, "samples", "reduced form: slides of the data window "
                               "between eigendecompositions of D D' (the metric follows every "
                               "slide; 0: never)", low=0, high=100000)
    basis_gap: float = _spec(100.0, "-", "reduced form: a refresh replaces the basis only "
                             "if the window's eigenvalues have the gap lambda_r >= basis_gap "
                             "lambda_(r+1) (weakly exciting noisy data keeps the old basis; "
                             "0: always)", low=0.0)
    basis_tracking: str = _spec("auto", "-", "reduced form: on: one subspace-iteration step "
                                "of the basis every slide; auto: on for DeePC (its pose rows "
                                "drift with the robot), off for KiDeePC (LTI: the behaviour's "
                                "subspace does not move)", choices=("auto", "on", "off"))
    basis_estimate: str = _spec("auto", "-", "reduced form: pca: leading eigenvectors of "
                                "D D'; regression: graph of the least-squares predictor of "
                                "the states from the inputs, the state at k = 0 and 1 (needs "
                                "rank m L + n + 1); auto: regression for KiDeePC, pca for "
                                "DeePC", choices=("auto", "pca", "regression"))
    initial_velocity: str = _spec("measured", "-", "reduced KiDeePC: x_dyn at k = 0 in the "
                                  "kinematics (3d): measured (3b), or fitted: the prediction "
                                  "g at k = 0 (the data's least-squares estimate from the "
                                  "initial window)", choices=("measured", "fitted"))
    rest_tolerance: float = _spec(1e-3, "-, m/s, rad/s", "sliding window: a pair (u_k, x_k) "
                                  "with |u|, |v|, |omega| all <= this is not pushed when the "
                                  "last pushed pair was at rest too (a standstill would "
                                  "otherwise flood the window and lose persistency of "
                                  "excitation; rest samples are an equilibrium, so dropping "
                                  "repeats keeps the window a trajectory); 0: push all",
                                  low=0.0)
    sample_time: float = _spec(0.05, "s", "controller period Ts", low=0.0, high=1.0,
                               low_open=True)
    t_ini: int = _spec(5, "samples", "past window T_ini", low=1, high=50)
    horizon: int = _spec(30, "samples", "prediction horizon N", low=1, high=200)
    data_length: int = _spec(150, "samples", "data window T (checked for persistency of "
                             "excitation of order L + n)", low=2, high=5000)
    q_weights: list = _spec([50.0, 50.0, 10.0], "1/m^2, 1/m^2, 1/rad^2",
                            "diag(Q) on (p_x, p_y, theta)", low=0.0, length=3, low_open=True)
    r_weights: list = _spec([1.0, 1.0], "-", "diag(R) on (u_v, u_omega)", low=0.0, length=2,
                            low_open=True)
    lambda_alpha: float = _spec(1.0e-6, "-", "regularisation of alpha", low=0.0, low_open=True)
    lambda_sigma: float = _spec(30.0, "-", "penalty of the slack sigma (ours; the paper's "
                                "1e6 makes the initial window fit measurement noise exactly)",
                                low=0.0, low_open=True)
    u_min: list = _spec([-1.0, -1.0], "-", "lower input bound (u_v, u_omega)", length=2)
    u_max: list = _spec([1.0, 1.0], "-", "upper input bound (u_v, u_omega)", length=2)
    x_dyn_min: list = _spec([0.0, -1.0], "m/s, rad/s", "lower bound on (v, omega)", length=2)
    x_dyn_max: list = _spec([1.0, 1.0], "m/s, rad/s", "upper bound on (v, omega)", length=2)
    excitation_offset: list = _spec([0.45, 0.0], "-", "mean of the multi-sine input "
                                    "(u_v, u_omega) during collection (ours: keeps v >= 0)",
                                    length=2)
    excitation_amplitude: list = _spec([0.35, 0.8], "-", "peak deviation of the multi-sine "
                                       "from its offset (ours)", low=0.0, length=2,
                                       low_open=True)
    excitation_seed: int = _spec(1, "-", "seed of the multi-sine phases", low=0)
    reference: str = _spec("figure_eight", "-", "built-in reference (a nav_msgs/Path on "
                           "~/reference overrides it in the node)",
                           choices=("figure_eight", "circle"))
    reference_size: list = _spec([2.0, 1.0], "m", "figure-eight half-width and half-height "
                                 "(lobe radius) / circle radius (first value) (ours)",
                                 low=0.0, length=2, low_open=True)
    reference_period: float = _spec(40.0, "s", "time for one loop of the reference (ours)",
                                    low=0.0, low_open=True)
    reference_anchor: str = _spec("robot", "-", "robot: the reference starts at the pose the "
                                  "collection phase ends in; origin: as defined",
                                  choices=("robot", "origin"))
    model_tau_v: float = _spec(0.3, "s", "tau_v of the NMPC model (nmpc only: assumed "
                               "known)", low=0.0, low_open=True)
    model_tau_omega: float = _spec(0.2, "s", "tau_omega of the NMPC model (nmpc only)",
                                   low=0.0, low_open=True)
    max_iterations: int = _spec(100, "-", "IPOPT iteration cap", low=1, high=10000)
    max_solve_time: float = _spec(0.04, "s", "solver time cap per step (IPOPT wall time; "
                                  "keeps a tick inside its period)", low=0.0, low_open=True)
    gn_iterations: int = _spec(1, "-", "Gauss-Newton QPs per step (rti); 1 is real-time "
                               "iteration", low=1, high=20)
    warmup_iterations: int = _spec(10, "-", "Gauss-Newton QPs at the first tracking step "
                                   "(no previous plan to linearise about)", low=1, high=100)
    max_consecutive_failures: int = _spec(5, "-", "failed solves in a row served from the "
                                          "shifted previous plan before commanding zero",
                                          low=0, high=1000)
    odom_timeout: float = _spec(0.25, "s", "odometry older than this stops the robot",
                                low=0.0, low_open=True, node_only=True)
    clock_mode: str = _spec("wall", "-", "wall: 20 Hz wall timer; sim: ROS time from /clock "
                            "(set use_sim_time too)", choices=("wall", "sim"), node_only=True)

    @property
    def window(self) -> int:
        """L = T_ini + N (samples)."""
        return self.t_ini + self.horizon


@dataclass
class SimSettings:
    """Parameters of the simulated UGV (node ``ugv_sim``)."""

    sample_time: float = _spec(0.05, "s", "Euler step Ts of the plant", low=0.0, high=1.0,
                               low_open=True)
    tau_v: float = _spec(0.3, "s", "linear-velocity lag", low=0.0, low_open=True)
    tau_omega: float = _spec(0.2, "s", "angular-velocity lag", low=0.0, low_open=True)
    initial_pose: list = _spec([0.0, 0.0, 0.0], "m, m, rad", "start (p_x, p_y, theta)",
                               length=3)
    u_min: list = _spec([-1.0, -1.0], "-", "commands are clipped to [u_min, u_max]", length=2)
    u_max: list = _spec([1.0, 1.0], "-", "upper clip of (u_v, u_omega)", length=2)
    pose_noise_std: list = _spec([0.0, 0.0, 0.0], "m, m, rad", "odometry pose noise std",
                                 low=0.0, length=3)
    twist_noise_std: list = _spec([0.0, 0.0], "m/s, rad/s", "odometry twist noise std",
                                  low=0.0, length=2)
    noise_seed: int = _spec(0, "-", "seed of the measurement noise", low=0)
    cmd_timeout: float = _spec(0.5, "s", "a command older than this is no longer applied "
                               "(as ros2_control's diff drive)", low=0.0, low_open=True)
    clock_mode: str = _spec("wall", "-", "wall: step at 1/Ts in real time; sim: publish "
                            "/clock and step when the command for the step has arrived",
                            choices=("wall", "sim"))
    step_timeout: float = _spec(1.0, "s", "sim clock: wall time to wait for the command "
                                "before stepping anyway", low=0.0, low_open=True)
    subscribers: int = _spec(1, "-", "odom (and, sim clock, /clock) subscribers to wait for "
                             "before the first step, 10 s at most (kideepc demo asks for 2 "
                             "when it records: the controller and the recorder)", low=1,
                             high=100)


def field_specs(settings_type: type) -> list[dataclasses.Field]:
    """The dataclass fields of a settings type, each with its metadata."""
    return list(dataclasses.fields(settings_type))


def _check_field(f: dataclasses.Field, value: Any) -> Any:
    meta = f.metadata
    name = f.name
    expected = f.type if isinstance(f.type, str) else f.type.__name__

    def fail(why: str) -> ConfigError:
        return ConfigError(f"parameter '{name}' {why} (got {value!r}; unit {meta['unit']}: "
                           f"{meta['description']})")

    def check_number(x: Any, kind: type) -> float | int:
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise fail(f"must be a {kind.__name__}")
        if kind is int and not float(x).is_integer():
            raise fail("must be an integer")
        if not math.isfinite(x):
            raise fail("must be finite")
        low, high = meta["low"], meta["high"]
        if low is not None and (x <= low if meta["low_open"] else x < low):
            raise fail(f"must be {'>' if meta['low_open'] else '>='} {low}"
                       + (f" and <= {high}" if high is not None else ""))
        if high is not None and x > high:
            raise fail(f"must be <= {high}" + (f" and >= {low}" if low is not None else ""))
        return kind(x)

    if expected == "str":
        if not isinstance(value, str) or value not in meta["choices"]:
            raise fail(f"must be one of {', '.join(meta['choices'])}")
        return value
    if expected == "int":
        return check_number(value, int)
    if expected == "float":
        return check_number(value, float)
    if expected == "list":
        if not isinstance(value, (list, tuple)) or len(value) != meta["length"]:
            raise fail(f"must be a list of {meta['length']} numbers")
        return [check_number(v, float) for v in value]
    raise AssertionError(f"unsupported field type {expected}")  # pragma: no cover


def _check_pair(settings: Any, low: str, high: str) -> None:
    lows, highs = getattr(settings, low), getattr(settings, high)
    for i, (a, b) in enumerate(zip(lows, highs, strict=True)):
        if a > b:
            raise ConfigError(f"parameter '{low}'[{i}] = {a} must be <= '{high}'[{i}] = {b}")


def min_data_length(settings: ControllerSettings) -> int:
    """Smallest T for which u can be persistently exciting of order L + n.

    A Hankel of depth ``L + n`` on ``m`` inputs has ``m (L + n)`` rows and ``T - L - n + 1``
    columns; full row rank needs ``T >= (m + 1)(L + n) - 1``. The order bound n is 2 for the
    velocity dynamics (KiDeePC, NMPC) and 5 for the full state DeePC has to represent.
    """
    order = 5 if settings.method == "deepc" else 2
    return 3 * (settings.window + order) - 1


def hankel_shape(settings: ControllerSettings) -> tuple[int, int]:
    """(rows, columns) of the stacked data matrix ``[H_u; H_x; 1']`` of a Hankel method.

    KiDeePC: H_u and H_xdyn of depth L, T - L + 1 columns; DeePC: H_u of depth L and the full
    state of depth L + 1, T - L columns.
    """
    window = settings.window
    if settings.method == "deepc":
        return 2 * window + 5 * (window + 1) + 1, settings.data_length - window
    return 4 * window + 1, settings.data_length - window + 1


def reduced_rank(settings: ControllerSettings) -> int:
    """Rank r of the reduced form: ``hankel_rank``, or by default (``hankel_rank: 0``):

    - KiDeePC: ``m L + n + 1`` (n = 2): the exact rank of ``[H_u; H_xdyn; 1']`` for the LTI
      velocity dynamics, so the reduced problem equals the full one on noise-free data.
    - DeePC: ``1.3 (m L + n + 1)`` (n = 5), at most the number of columns. The full-state
      system is nonlinear (the poses), its Hankel has no exact low rank. Measured (1000
      tracking steps, noise-free, basis tracking on): r = 76 (the LTI bound) 1.34 m,
      90: 0.17 m, 100: 0.15 m, 115 (every column at T = 150): 0.32 m, full form 0.19 m.
    """
    if settings.hankel_rank:
        return settings.hankel_rank
    if settings.method == "deepc":
        return min(round(1.3 * (2 * settings.window + 5 + 1)), hankel_shape(settings)[1])
    return 2 * settings.window + 2 + 1


def validate(settings: Any) -> Any:
    """Check every field of ``settings`` in place; return it. Raises :class:`ConfigError`."""
    for f in field_specs(type(settings)):
        setattr(settings, f.name, _check_field(f, getattr(settings, f.name)))
    _check_pair(settings, "u_min", "u_max")
    if isinstance(settings, ControllerSettings):
        _check_pair(settings, "x_dyn_min", "x_dyn_max")
        needed = min_data_length(settings)
        if settings.data_length < needed:
            raise ConfigError(
                f"parameter 'data_length' must be >= {needed} for method '{settings.method}' "
                f"with t_ini={settings.t_ini}, horizon={settings.horizon} (persistency of "
                f"excitation of order L + n needs T >= 3 (L + n) - 1); got "
                f"{settings.data_length}")
        if settings.method != "nmpc" and settings.hankel_form == "reduced":
            rows, columns = hankel_shape(settings)
            rank = reduced_rank(settings)
            if rank > min(rows, columns):
                raise ConfigError(
                    f"parameter 'hankel_rank' = {rank} must be <= {min(rows, columns)} "
                    f"(rows {rows}, columns {columns} of [H_u; H_x; 1'] for method "
                    f"'{settings.method}')")
        for i in range(2):
            lo = settings.excitation_offset[i] - settings.excitation_amplitude[i]
            hi = settings.excitation_offset[i] + settings.excitation_amplitude[i]
            if lo < settings.u_min[i] or hi > settings.u_max[i]:
                raise ConfigError(
                    f"parameter 'excitation_amplitude'[{i}] with 'excitation_offset'[{i}] "
                    f"spans [{lo}, {hi}], outside [u_min, u_max] = "
                    f"[{settings.u_min[i]}, {settings.u_max[i]}]")
    return settings


def from_mapping(settings_type: type, values: dict[str, Any], *, source: str = "") -> Any:
    """Build and validate settings from a flat ``{name: value}`` mapping.

    Unknown names are refused so a typo cannot silently fall back to a default.
    """
    known = {f.name for f in field_specs(settings_type)}
    unknown = sorted(set(values) - known)
    if unknown:
        where = f" in {source}" if source else ""
        raise ConfigError(f"unknown parameter(s) {', '.join(unknown)}{where}; known: "
                          f"{', '.join(sorted(known))}")
    return validate(settings_type(**values))


def _flatten(params: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in params.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(_flatten(value, f"{name}."))
        else:
            flat[name] = value
    return flat


def read_params_file(path: str | os.PathLike, node_name: str) -> dict[str, Any]:
    """The ``ros__parameters`` of ``node_name`` (or ``/**``) in a ROS 2 params YAML file."""
    path = Path(path)
    try:
        document = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as error:
        raise ConfigError(f"cannot read parameter file {path}: {error}") from error
    for key in (node_name, f"/{node_name}", "/**"):
        section = document.get(key)
        if isinstance(section, dict) and "ros__parameters" in section:
            params = dict(_flatten(section["ros__parameters"] or {}))
            params.pop("use_sim_time", None)
            return params
    raise ConfigError(f"{path} has no '{node_name}: ros__parameters:' section")


def config_dir() -> Path:
    """Directory holding the packaged ``controller.yaml`` and ``ugv_sim.yaml``.

    Looked up, in order: ``$KIDEEPC_CONFIG_DIR``; the ament index (colcon install, or a
    pip install whose prefix is on ``AMENT_PREFIX_PATH``); ``<sys.prefix>/share/kideepc_ros``
    (``pip install .``); the source tree (``pip install -e .``).
    """
    candidates: list[Path] = []
    if os.environ.get("KIDEEPC_CONFIG_DIR"):
        candidates.append(Path(os.environ["KIDEEPC_CONFIG_DIR"]))
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        candidates.append(Path(prefix) / "share" / PACKAGE / "config")
    candidates.append(Path(sys.prefix) / "share" / PACKAGE / "config")
    candidates.append(Path(__file__).resolve().parents[2] / "config")
    for candidate in candidates:
        if (candidate / "controller.yaml").is_file():
            return candidate
    raise ConfigError("cannot find the kideepc_ros config directory; looked in "
                      + ", ".join(str(c) for c in candidates)
                      + " (set KIDEEPC_CONFIG_DIR)")


def load_controller_settings(path: str | os.PathLike | None = None,
                             overrides: dict[str, Any] | None = None) -> ControllerSettings:
    """Settings of node ``controller`` from a params file (default: the packaged one)."""
    path = Path(path) if path else config_dir() / "controller.yaml"
    values = read_params_file(path, "controller")
    values.update(overrides or {})
    return from_mapping(ControllerSettings, values, source=str(path))


def load_sim_settings(path: str | os.PathLike | None = None,
                      overrides: dict[str, Any] | None = None) -> SimSettings:
    """Settings of node ``ugv_sim`` from a params file (default: the packaged one)."""
    path = Path(path) if path else config_dir() / "ugv_sim.yaml"
    values = read_params_file(path, "ugv_sim")
    values.update(overrides or {})
    return from_mapping(SimSettings, values, source=str(path))
