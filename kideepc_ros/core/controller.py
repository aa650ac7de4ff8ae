"""Receding-horizon control (Algorithm 1): buffers + problem + solver + fallback.

:class:`RecedingHorizonController` is the one place where the method runs, for the offline
experiment and for the ROS node alike. Call :meth:`RecedingHorizonController.step` once per
sample time with the measured state; it returns the command to apply and what it planned.

Phases: ``collecting`` (the multi-sine fills the data window with T samples), ``tracking``
(one solve per step), ``resync`` (after a gap in the measurements: zero command until T_ini + 1
consecutive samples rebuild the initial window).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .config import ControllerSettings
from .data import SlidingWindow, pe_rank
from .excitation import multisine
from .model import N_INPUT, N_KIN, N_STATE
from .problems import StepData, build_problem
from .reference import TimedPath, builtin_reference
from .solvers import BufferedFunction, build_solver

COLLECTING, TRACKING, RESYNC = "collecting", "tracking", "resync"


@dataclass
class StepResult:
    """What one controller step decided.

    Attributes:
        u: command to apply (2,), finite and within [u_min, u_max].
        phase: collecting | tracking | resync.
        solved: a solve was attempted this step.
        success: that solve succeeded (True when none was attempted).
        fallback: the command came from the shifted previous plan or is the zero command.
        status: solver status text ('' when no solve).
        iterations: solver iterations.
        solve_time: solver wall time (s), 0 when no solve.
        qp_time: of which inside the QP solver (s) (IPOPT: the whole solve).
        work_time: wall time of the whole step: buffers, packing, solve, plan (s).
        slack_norm: ||sigma|| of the initial window (Hankel methods), else 0.
        reference_pose: x_kin^ref at this step (3,), NaN while not tracking.
        predicted_poses: planned poses k = 0..N (N + 1, 3), or None.
        reference_window: x_kin^ref for k = 1..N (N, 3), or None.
        tracking_step: index of this step since tracking started (-1 before).
    """

    u: np.ndarray
    phase: str
    solved: bool = False
    success: bool = True
    fallback: bool = False
    status: str = ""
    iterations: int = 0
    solve_time: float = 0.0
    qp_time: float = 0.0
    work_time: float = 0.0
    slack_norm: float = 0.0
    reference_pose: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    predicted_poses: np.ndarray | None = None
    reference_window: np.ndarray | None = None
    tracking_step: int = -1


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class RecedingHorizonController:
    """KiDeePC, DeePC or NMPC in receding horizon on a sliding data window.

    Args:
        settings: validated controller settings.
        reference: reference path; default the built-in one named by the settings. With
            ``reference_anchor = robot`` it is placed at the pose where tracking starts.
    """

    def __init__(self, settings: ControllerSettings, reference: TimedPath | None = None) -> None:
        self.settings = settings
        start = time.perf_counter()
        self.problem = build_problem(settings)
        self.solver = build_solver(self.problem, settings.solver, settings.qp_solver,
                                   settings.max_iterations, settings.max_solve_time)
        self._plan_function = BufferedFunction(self.problem.plan.expand())
        self.build_time = time.perf_counter() - start
        """Wall time to build the problem and solver (s), paid once."""
        order = settings.window + (5 if settings.method == "deepc" else 2)
        self.excitation = multisine(settings.data_length, np.array(settings.excitation_offset),
                                    np.array(settings.excitation_amplitude), order,
                                    settings.excitation_seed)
        self.pe_order = order
        self.data = SlidingWindow(settings.data_length, N_INPUT, N_STATE)
        self.recent = SlidingWindow(settings.t_ini, N_INPUT, N_STATE)
        self._base_reference = reference or builtin_reference(
            settings.reference, settings.reference_size, settings.reference_period)
        self._anchor = settings.reference_anchor == "robot" if reference is None else False
        self.reference: TimedPath | None = None
        self.phase = COLLECTING
        self.tracking_step = -1
        self._reference_start = 0
        self._pending: tuple[np.ndarray, np.ndarray] | None = None
        self._resync_needed = 0
        self._heading: float | None = None
        self._w = self.problem.initial_guess.copy()
        self._offsets = np.arange(settings.horizon + 1)
        self._reference_cache: tuple | None = None
        self._solved_once = False
        self._plan: np.ndarray | None = None
        self._plan_age = 0
        self.consecutive_failures = 0
        self.failures = 0
        self.solves = 0
        self.rest_skips = 0
        """Tracking pairs not pushed into the data window: repeats of rest."""
        self._last_pushed_resting = False

    # ----------------------------------------------------------------------------- inputs
    def set_reference(self, reference: TimedPath, anchor: bool = False) -> None:
        """Follow ``reference`` from the next tracking step on (its t = 0 is that step)."""
        self._base_reference = reference
        self._anchor = anchor
        if self.phase != COLLECTING:
            pose = self._last_pose()
            self.reference = reference.anchored(pose) if anchor else reference
            self._reference_start = self.tracking_step + 1

    def mark_gap(self) -> None:
        """Measurements were missing or invalid: forget the pending pair and rebuild the
        initial window from T_ini + 1 fresh consecutive samples before solving again."""
        self._pending = None
        self._resync_needed = self.settings.t_ini + 1

    def unwrap(self, state: np.ndarray) -> np.ndarray:
        """The state with its heading unwrapped against the previous measurement."""
        state = np.array(state, dtype=float)
        if self._heading is not None:
            state[2] = self._heading + _wrap(state[2] - self._heading)
        self._heading = float(state[2])
        return state

    # ------------------------------------------------------------------------------- step
    def step(self, state: np.ndarray) -> StepResult:
        """One sample time: record data, then collect, resync or solve.

        Args:
            state: measured ``[p_x, p_y, theta, v, omega]`` (5,); theta may be wrapped.
                It must be finite: the caller drops invalid samples and calls
                :meth:`mark_gap`.
        """
        start = time.perf_counter()
        state = self.unwrap(state)
        if self._pending is not None:
            u_prev, x_prev = self._pending
            if self.phase == COLLECTING:
                self.data.push(u_prev, x_prev)
            elif self.settings.hankel_update == "sliding":
                self._push_unless_resting(u_prev, x_prev)
            self.recent.push(u_prev, x_prev)
        if self._resync_needed:
            self._resync_needed -= 1
        if self.phase == COLLECTING and self.data.count >= self.settings.data_length:
            self._start_tracking(state)
        if self.phase == COLLECTING:
            result = StepResult(self.excitation[self.data.count].copy(), COLLECTING)
        elif self._resync_needed:
            self.phase = RESYNC
            self.tracking_step += 1
            result = StepResult(np.zeros(N_INPUT), RESYNC, fallback=True,
                                tracking_step=self.tracking_step,
                                reference_pose=self._reference_at(0))
        else:
            self.phase = TRACKING
            self.tracking_step += 1
            result = self._track(state)
        result.u = np.clip(np.where(np.isfinite(result.u), result.u, 0.0),
                           self.settings.u_min, self.settings.u_max)
        self._pending = (result.u.copy(), state)
        result.work_time = time.perf_counter() - start
        return result

    def _push_unless_resting(self, u: np.ndarray, x: np.ndarray) -> None:
        """Push a tracking pair into the data window, except a repeat of rest.

        At rest (``|u|``, ``|v|``, ``|omega|`` <= ``rest_tolerance``) the pair is the
        equilibrium ``x_dyn = 0, u = 0`` (and a constant pose): a run of them is a
        trajectory, and so is the run shortened to one pair. Dropping the repeats keeps the
        window a trajectory of the system while a standstill no longer replaces the
        exciting data (:attr:`rest_skips` counts them).
        """
        tolerance = self.settings.rest_tolerance
        resting = bool(tolerance > 0.0 and np.max(np.abs(u)) <= tolerance
                       and np.max(np.abs(x[N_KIN:])) <= tolerance)
        if resting and self._last_pushed_resting:
            self.rest_skips += 1
            return
        self.data.push(u, x)
        self._last_pushed_resting = resting

    def _start_tracking(self, state: np.ndarray) -> None:
        self.phase = TRACKING
        self.reference = (self._base_reference.anchored(state[:N_KIN]) if self._anchor
                          else self._base_reference)
        self._reference_start = 0

    def _reference_at(self, offset: int | np.ndarray) -> np.ndarray:
        if offset is self._offsets:  # k = 0..N: consecutive samples, from the block cache
            return self._reference_block(self.tracking_step - self._reference_start,
                                         offset.size)
        index = self.tracking_step - self._reference_start + np.asarray(offset)
        return self.reference.poses(index * self.settings.sample_time)

    _REFERENCE_BLOCK = 512

    def _reference_block(self, first: int, count: int) -> np.ndarray:
        """Poses at sample indices first..first+count-1, interpolated 512 samples at a time
        (the reference is sampled on the controller's grid; one interpolation serves many
        steps)."""
        cache = self._reference_cache
        if (cache is None or cache[0] is not self.reference or first < cache[1]
                or first + count > cache[1] + len(cache[2])):
            start = first
            indices = np.arange(start, start + max(count, self._REFERENCE_BLOCK))
            cache = (self.reference, start,
                     self.reference.poses(indices * self.settings.sample_time))
            self._reference_cache = cache
        offset = first - cache[1]
        return cache[2][offset:offset + count].copy()

    def _last_pose(self) -> np.ndarray:
        pending = self._pending[1] if self._pending is not None else self.recent.states[-1]
        return pending[:N_KIN]

    def _track(self, state: np.ndarray) -> StepResult:
        settings = self.settings
        window = self.data  # frozen after collection when hankel_update is fixed
        references = self._reference_at(self._offsets)  # k = 0..N in one interpolation
        reference_window = references[1:]
        data = StepData(window.inputs, window.states, self.recent.inputs,
                        np.vstack([self.recent.states, state]), reference_window,
                        window.count)
        iterations = settings.gn_iterations if self._solved_once else settings.warmup_iterations
        solution = self.solver.solve(self._w, data, iterations)
        p = solution.parameters
        self.solves += 1
        result = StepResult(np.zeros(N_INPUT), TRACKING, solved=True, status=solution.status,
                            iterations=solution.iterations, solve_time=solution.solve_time,
                            qp_time=solution.qp_time,
                            reference_pose=references[0],
                            reference_window=reference_window, tracking_step=self.tracking_step)
        if solution.success:
            u_plan, poses, slack = self._evaluate_plan(solution.w, p)
            self._plan, self._plan_age = u_plan, 0
            self._w = solution.w
            self._solved_once = True
            self.consecutive_failures = 0
            result.u = u_plan[:, 0].copy()
            result.predicted_poses = poses
            result.slack_norm = slack
        else:
            self.failures += 1
            self.consecutive_failures += 1
            result.success = False
            result.fallback = True
            result.u = self._fallback_command()
        self._w = self.problem.warm_start(self._w)
        return result

    def _evaluate_plan(self, w: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                     float]:
        """Planned inputs (2, N), poses (N + 1, 3) and slack norm at the solution."""
        if self.problem.lifted is not None:  # g = B z in numpy, then a small g-space plan
            return self.problem.lifted.plan_values(w)
        plan = self._plan_function
        plan.inputs[0][:] = w
        plan.inputs[1][:] = p
        plan()
        horizon = self.settings.horizon
        u_plan = plan.outputs[0].reshape(horizon, N_INPUT).T.copy()
        poses = plan.outputs[2].reshape(horizon + 1, N_KIN).copy()
        return u_plan, poses, float(plan.outputs[3][0])

    def _fallback_command(self) -> np.ndarray:
        """The shifted previous plan, then zero after too many failures or past its end."""
        self._plan_age += 1
        if (self._plan is None or self._plan_age >= self._plan.shape[1]
                or self.consecutive_failures > self.settings.max_consecutive_failures):
            return np.zeros(N_INPUT)
        return self._plan[:, self._plan_age].copy()

    # ---------------------------------------------------------------------------- reports
    def pe_rank(self) -> tuple[int, int]:
        """(rank, required) of the input Hankel of depth L + n on the current data window."""
        window = self.data  # frozen after collection when hankel_update is fixed
        return pe_rank(window.inputs, self.pe_order), self.pe_order * N_INPUT


def shift_plan(w: np.ndarray, block: int) -> np.ndarray:
    """Shift a stacked sequence one block forward in time, repeating the last block."""
    return np.concatenate([w[block:], w[-block:]])
