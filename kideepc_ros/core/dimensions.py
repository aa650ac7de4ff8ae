"""Numbers and rules derived from :class:`~kideepc_ros.core.config.ControllerSettings`.

The Hankel arithmetic (system order bound, persistency-of-excitation order, smallest data
length, data-matrix shape, reduced rank), the pose propagation ``kinematics: auto`` stands
for, and the timing options of a reference path.
"""

from __future__ import annotations

from .config import ControllerSettings, SimSettings
from .model import N_DYN, N_INPUT, N_STATE


def order_bound(method: str) -> int:
    """Order bound n of the system the Hankel matrices have to represent.

    2 for the velocity dynamics (KiDeePC; NMPC collects the same data), 5 for the full state
    (p_x, p_y, theta, v, omega) conventional DeePC has to represent.
    """
    return N_STATE if method == "deepc" else N_DYN


def pe_order(settings: ControllerSettings) -> int:
    """Order L + n of persistency of excitation the input data must have."""
    return settings.window + order_bound(settings.method)


def path_options(settings: ControllerSettings) -> dict[str, float]:
    """Keyword arguments of :func:`~kideepc_ros.core.reference.reference_from_path` for a path
    without timing, from the ``path_*`` parameters and the bounds."""
    return {"speed": settings.path_speed, "acceleration": settings.path_acceleration,
            "v_max": settings.x_dyn_max[0], "omega_max": settings.path_turn_rate,
            "corner_tolerance": settings.path_corner_tolerance}


def min_data_length(settings: ControllerSettings) -> int:
    """Smallest T for which u can be persistently exciting of order L + n.

    A Hankel of depth ``L + n`` on ``m`` inputs has ``m (L + n)`` rows and ``T - L - n + 1``
    columns; full row rank needs ``T >= (m + 1)(L + n) - 1``, n from :func:`order_bound`.
    """
    return (N_INPUT + 1) * pe_order(settings) - 1


def hankel_shape(settings: ControllerSettings) -> tuple[int, int]:
    """(rows, columns) of the stacked data matrix ``[H_u; H_x; 1']`` of a Hankel method.

    KiDeePC: H_u and H_xdyn of depth L, T - L + 1 columns; DeePC: H_u of depth L and the full
    state of depth L + 1, T - L columns.
    """
    window = settings.window
    if settings.method == "deepc":
        return N_INPUT * window + N_STATE * (window + 1) + 1, settings.data_length - window
    return (N_INPUT + N_DYN) * window + 1, settings.data_length - window + 1


def kinematics_rule(settings: ControllerSettings) -> str:
    """The pose propagation ``kinematics`` stands for: ``euler`` or ``trapezoidal`` (auto:
    euler on the lock-stepped sim clock, whose plant is the paper's Euler one, trapezoidal on
    the wall clock, where the robot moves continuously)."""
    if settings.kinematics != "auto":
        return settings.kinematics
    return "euler" if settings.clock_mode == "sim" else "trapezoidal"


def lockstep_kinematics(settings: ControllerSettings, plant_settings: SimSettings) -> str:
    """The pose propagation (3d) ``kinematics: auto`` stands for in lock-step with
    ``plant_settings``: ``euler`` for the analytic plants, which are Euler-stepped as the
    paper's, ``trapezoidal`` for the MuJoCo robot, which moves continuously whatever the
    clock. A value other than ``auto`` is kept."""
    if settings.kinematics != "auto":
        return settings.kinematics
    return "trapezoidal" if plant_settings.plant == "mujoco" else "euler"


def reduced_rank(settings: ControllerSettings) -> int:
    """Rank r of the reduced form: ``hankel_rank``, or by default (``hankel_rank: 0``):

    - KiDeePC: ``m L + p (T_ini + 1) + 1``, the regressors of its regression basis (every
      input, the initial window's velocities, the 1); the basis keeps ``m L + n + 1`` of
      these directions, the order n chosen from the data (n >= 2), see
      :meth:`~kideepc_ros.core.hankel_basis.HankelBasis._set_regression_basis`.
    - DeePC: ``1.3 (m L + n + 1)`` (n = 5), at most the number of columns. The full-state
      system is nonlinear (the poses), its Hankel has no exact low rank. Measured (1000
      tracking steps, noise-free, basis tracking on): r = 76 (the LTI bound) 1.34 m,
      90: 0.17 m, 100: 0.15 m, 115 (every column at T = 150): 0.32 m, full form 0.19 m.
    """
    if settings.hankel_rank:
        return settings.hankel_rank
    if settings.method == "deepc":
        return min(round(1.3 * (N_INPUT * settings.window + N_STATE + 1)),
                   hankel_shape(settings)[1])
    return N_INPUT * settings.window + N_DYN * (settings.t_ini + 1) + 1
