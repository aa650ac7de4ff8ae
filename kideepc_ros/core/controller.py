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

from .buffered_function import BufferedFunction
from .builders import build_problem, build_solver
from .config import ControllerSettings
from .data import ColumnWindow, SlidingWindow, pe_rank
from .dimensions import pe_order
from .excitation import centred_offset, handover_blend, handover_shift, multisine
from .identification import ArxModel, fit_arx
from .model import N_INPUT, N_KIN, N_STATE, wrap_angle
from .problems import StepData, TrueModel
from .reference import TimedPath, builtin_reference, initial_speeds
from .solvers import SolveResult
from .trace import Phase

COLLECTING, TRACKING, RESYNC = Phase.COLLECTING, Phase.TRACKING, Phase.RESYNC
REALIGN_STEPS = 40
"""Samples (2 s) either way that the reference may move to meet the robot after a gap."""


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
        slack_weight: the slack's weight lambda_sigma this solve used (Hankel methods),
            else 0.
        model_order: rank r of the data model this solve used (reduced forms), else 0.
        reference_pose: x_kin^ref at this step (3,), NaN while not tracking.
        predicted_poses: planned poses k = 0..N (N + 1, 3), or None.
        reference_window: x_kin^ref for k = 1..N (N, 3), or None.
        tracking_step: index of this step since tracking started (-1 before).
        input_disturbance: the estimate of a persistent input disturbance (2,) the
            prediction used (offset-free KiDeePC), or None.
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
    slack_weight: float = 0.0
    model_order: int = 0
    reference_pose: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    predicted_poses: np.ndarray | None = None
    reference_window: np.ndarray | None = None
    tracking_step: int = -1
    input_disturbance: np.ndarray | None = None


def _heading_near(state: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """A copy of ``state`` (5,) with its heading on the unwrapped branch of ``reference``'s."""
    state = np.array(state, dtype=float)
    state[2] = reference[2] + wrap_angle(state[2] - reference[2])
    return state


class RecedingHorizonController:
    """KiDeePC, DeePC or NMPC in receding horizon on a sliding data window.

    Args:
        settings: validated controller settings.
        reference: reference path; default the built-in one named by the settings. With
            ``reference_anchor = robot`` it is placed at the pose where tracking starts.
    """

    def __init__(self, settings: ControllerSettings, reference: TimedPath | None = None,
                 truth: TrueModel | None = None) -> None:
        self.settings = settings
        start = time.perf_counter()
        self.problem = build_problem(settings, truth)
        self.solver = build_solver(self.problem, settings.solver, settings.qp_solver,
                                   settings.max_iterations, settings.max_solve_time,
                                   settings.rti_hessian)
        self._plan_function = BufferedFunction(self.problem.plan.expand())
        lifted = self.problem.lifted
        self._disturbance = lifted.disturbance if lifted is not None else None
        self.build_time = time.perf_counter() - start
        """Wall time to build the problem and solver (s), paid once."""
        self.data = SlidingWindow(settings.data_length, N_INPUT, N_STATE)
        depth = self.problem.hankel_depth
        self.columns = (ColumnWindow(settings.data_length - depth + 1, depth, settings.window,
                                     N_INPUT, N_STATE) if depth else None)
        """The Hankel columns (3c) (None for NMPC); :attr:`data` keeps the samples."""
        self.recent = SlidingWindow(settings.t_ini + 2, N_INPUT, N_STATE)
        """The last T_ini + 2 pairs: the initial window (3e) is the last T_ini; on the wall
        clock the input-disturbance estimate learns from all of them, as revised."""
        self._revises = self._disturbance is not None and self._disturbance.revised
        self._base_reference = reference or builtin_reference(
            settings.reference, settings.reference_size, settings.reference_period,
            settings.reference_stop)
        self._anchor = settings.reference_anchor == "robot" if reference is None else False
        order = pe_order(settings)
        amplitude = np.array(settings.excitation_amplitude)
        self.excitation_offset = np.array(settings.excitation_offset, dtype=float)
        """The collection's mean input (2,): see ``excitation_center``."""
        if settings.excitation_center == "reference_speed":
            self.excitation_offset = centred_offset(
                self.excitation_offset, amplitude, np.array(settings.u_min),
                np.array(settings.u_max), self._base_reference.mean_speed())
        self.excitation = multisine(settings.data_length, self.excitation_offset, amplitude,
                                    order, settings.excitation_seed)
        if settings.excitation_handover == "reference_start":
            start = np.clip(initial_speeds(self._base_reference, settings.sample_time),
                            settings.u_min, settings.u_max)
            self.excitation = handover_blend(
                handover_shift(self.excitation, start, amplitude, settings.t_ini, order),
                start, settings.excitation_handover_samples, settings.t_ini)
        self.pe_order = order
        self.reference: TimedPath | None = None
        self.phase = COLLECTING
        self.tracking_step = -1
        self._reference_start = 0
        self._pending: tuple[np.ndarray, np.ndarray, bool] | None = None
        self._filled: list[tuple[np.ndarray, np.ndarray]] = []
        """Pairs at grid times after the pending one that no tick ran at (see
        :meth:`revise_previous`), recorded with it."""
        self._joins = False  # the next pair pushed into the data window joins its predecessor
        self._rebased = False
        self._resync_needed = 0
        self._floor_steps = 0  # tracking steps left with the slack at its floor
        self._heading: float | None = None
        self._w = self.problem.initial_guess.copy()
        self._offsets = np.arange(settings.horizon + 1)
        self._reference_cache: tuple | None = None
        self._solved_once = False
        self._plan: np.ndarray | None = None
        self._plan_age = 0
        self.consecutive_failures = 0
        self.failures = 0
        self.rest_skips = 0
        """Tracking pairs not pushed into the data window: repeats of rest."""
        self._last_pushed_resting = False
        self.identified: ArxModel | None = None
        """The identified NMPC's model, once fitted."""

    # ----------------------------------------------------------------------------- inputs
    def set_reference(self, reference: TimedPath, anchor: bool = False) -> None:
        """Follow ``reference`` from the next tracking step on (its t = 0 is that step)."""
        self._base_reference = reference
        self._anchor = anchor
        if self.phase != COLLECTING:
            pose = self._last_pose()
            self.reference = reference.anchored(pose) if anchor else reference
            self._reference_start = self.tracking_step + 1

    def rebase(self) -> bool:
        """The odometry frame was re-based (e.g. the robot's odometry restarted at the origin):
        a gap, the heading unwrapped afresh, and the built-in robot-anchored reference
        restarted at the robot's new pose at the next tracking step. Returns False when the
        reference was given in the old frame (a path): the caller must not track it."""
        self.mark_gap()
        self._heading = None
        self._rebased = True
        return self._anchor or self.phase == COLLECTING

    def revise_previous(self, state: np.ndarray | None, trusted: bool,
                        applied: np.ndarray | None = None, skipped: int = 0,
                        filled: list[tuple[np.ndarray, np.ndarray]] | None = None) -> None:
        """Wall clock, before the next :meth:`step`: the last step's pair as measured, and
        the ticks the timer skipped after it.

        The supervisor knows the pair better once the odometry after it has arrived: the
        state at the last tick (interpolation instead of extrapolation), ``state`` (5,), and
        the input the plant actually had over the period (the command acts from when it was
        published), ``applied`` (2,); None keeps what the step had. ``trusted`` decides
        whether the pair enters the data window (3c).

        ``skipped`` grid times after it had no tick (a stalled timer): the reference moves
        on by as many sample times, as the robot did, so that it keeps pace with the clock.
        ``filled``, pairs ``(u, x)`` ((2,), (5,)) for those times, are recorded after the
        pending pair as if the ticks had run, so the data window and the initial window stay
        on the grid; they enter the data window only when the pending pair does.
        """
        if self._pending is not None:
            u, old, _ = self._pending
            self._pending = (u if applied is None else np.asarray(applied, dtype=float),
                             old if state is None else _heading_near(state, old), trusted)
        if self.phase != COLLECTING and skipped > 0:
            self._reference_start -= skipped
        for u, x in filled or ():
            before = self._filled[-1][1] if self._filled else self._pending[1]
            self._filled.append((np.asarray(u, dtype=float), _heading_near(x, before)))

    def mark_gap(self) -> None:
        """Measurements were missing or invalid: forget the pending pair and rebuild the
        initial window from T_ini + 1 fresh consecutive samples before solving again.

        The first T_ini + 1 tracking steps after it weight the slack at ``lambda_sigma``:
        their initial window holds the robot slowing under zero commands and starting
        again, outside the data window's operating range and timing, which the residual
        variance sizing the weight does not describe, and an exact fit there can ask for a
        saturated command. At the floor the slack absorbs them until the initial window is
        tracking data again."""
        self._pending = None
        self._filled = []
        self._resync_needed = self.settings.t_ini + 1
        if self._disturbance is not None:
            self._disturbance.forget()
        self._floor_steps = self.settings.t_ini + 1

    def unwrap(self, state: np.ndarray) -> np.ndarray:
        """The state with its heading unwrapped against the previous measurement."""
        state = np.array(state, dtype=float)
        if self._heading is not None:
            state[2] = self._heading + wrap_angle(state[2] - self._heading)
        self._heading = float(state[2])
        return state

    # ------------------------------------------------------------------------------- step
    def step(self, state: np.ndarray, trusted: bool = True) -> StepResult:
        """One sample time: record data, then collect, resync or solve. Once the command is
        out, call :meth:`housekeeping` (the supervisor does): a basis refresh that came due
        runs there.

        Args:
            state: measured ``[p_x, p_y, theta, v, omega]`` (5,); theta may be wrapped.
                It must be finite: the caller drops invalid samples and calls
                :meth:`mark_gap`.
            trusted: the pair (command of this step, ``state``) is a sample of the plant on
                the tick grid. An untrusted one (e.g. a state extrapolated too far, a late
                tick) still drives the initial window (3e) but never enters the data window
                (3c): the window records a break there instead.
        """
        start = time.perf_counter()
        state = self.unwrap(state)
        if self._pending is not None:
            on_grid = self._pending[2]
            pairs = [self._pending[:2], *self._filled]
            self._filled = []
            recording = self.phase == COLLECTING or self.settings.hankel_update == "sliding"
            for u_prev, x_prev in pairs:
                if on_grid and recording:
                    self._record(u_prev, x_prev)
                self._joins = on_grid
                self.recent.push(u_prev, x_prev)
        else:
            self._joins = False
            pairs = []
        if self._revises and len(pairs) != 1:
            self._disturbance.forget()  # its kept predictions no longer line up with the pairs
        if self._resync_needed:
            self._resync_needed -= 1
        collected = (self.columns.full if self.columns is not None
                     else self.data.count >= self.settings.data_length)
        if self.phase == COLLECTING and collected:
            self._start_tracking(state)
        elif self._rebased and not self._resync_needed:  # restart once tracking resumes
            if self.phase != COLLECTING and self._anchor:
                self.reference = self._base_reference.anchored(self._anchor_pose(state))
                self._reference_start = self.tracking_step + 1
            self._rebased = False
        if self.phase == COLLECTING:
            # The multi-sine is T-periodic: after breaks in the collection it simply goes on.
            sample = self.data.count % len(self.excitation)
            result = StepResult(self.excitation[sample].copy(), COLLECTING)
        elif self._resync_needed:
            self.phase = RESYNC
            self.tracking_step += 1
            self._reference_start += 1  # the reference waits for the robot: no catch-up sprint
            result = StepResult(np.zeros(N_INPUT), RESYNC, fallback=True,
                                tracking_step=self.tracking_step,
                                reference_pose=self._reference_at(0))
        else:
            resumed = self.phase == RESYNC
            self.phase = TRACKING
            self.tracking_step += 1
            if resumed:
                self._realign_reference(state)
            lifted = self.problem.lifted
            if lifted is not None:
                lifted.at_floor = self._floor_steps > 0
            self._floor_steps = max(self._floor_steps - 1, 0)
            result = self._track(state)
        # Two numbers: plain floats are several times cheaper than numpy's clip here.
        result.u = np.array([min(max(value, low), high) if math.isfinite(value) else 0.0
                             for value, low, high in zip(result.u.tolist(),
                                                         self.settings.u_min,
                                                         self.settings.u_max,
                                                         strict=True)])
        self._pending = (result.u.copy(), state, trusted)
        result.work_time = time.perf_counter() - start
        return result

    def housekeeping(self) -> bool:
        """Work that can wait until the tick's command went out: a basis refresh that came
        due at this tick's slide (the gap test, the refit; the next tick solves with the new
        basis, the warm start carried into it). Returns whether there was any (the caller
        times it)."""
        lifted = self.problem.lifted
        if lifted is None or not lifted.basis.refresh_due:
            return False
        changed, self._w = lifted.basis.refresh_now(self._w)
        follow = getattr(self.solver, "follow_basis", None)
        if changed and follow is not None:
            follow()
        return True

    def _record(self, u: np.ndarray, x: np.ndarray) -> None:
        """Push a pair into the data window (samples and Hankel columns), except, while
        tracking, a repeat of rest.

        At rest (``|u|``, ``|v|``, ``|omega|`` <= ``rest_tolerance``) the pair is the
        equilibrium ``x_dyn = 0, u = 0`` (and a constant pose): a run of them is a
        trajectory, and so is the run shortened to one pair. Dropping the repeats keeps the
        window a trajectory of the system while a standstill no longer replaces the
        exciting data (:attr:`rest_skips` counts them).
        """
        tolerance = self.settings.rest_tolerance
        resting = (self.phase != COLLECTING and tolerance > 0.0
                   and max(map(abs, u.tolist())) <= tolerance
                   and max(map(abs, x[N_KIN:].tolist())) <= tolerance)
        if resting and self._last_pushed_resting:
            self.rest_skips += 1
            return
        self.data.push(u, x)
        if self.columns is not None:
            self.columns.push(u, x, joined=self._joins)
        self._last_pushed_resting = resting

    def _start_tracking(self, state: np.ndarray) -> None:
        self.phase = TRACKING
        self._floor_steps = 0  # a gap in the collection leaves no trace in tracking
        if self.problem.model is not None:  # the identified NMPC: fit the collection
            self.identified = fit_arx(self.data.inputs, self.data.states[:, N_KIN:])
            self.problem.model.values = self.identified.parameters()
        self.reference = (self._base_reference.anchored(self._anchor_pose(state))
                          if self._anchor else self._base_reference)
        self._reference_start = 0

    def _anchor_pose(self, state: np.ndarray) -> np.ndarray:
        """Where an anchored built-in reference starts: ``reference_offset`` from the robot's
        pose, in the robot's frame."""
        dx, dy, dtheta = self.settings.reference_offset
        c, s = np.cos(state[2]), np.sin(state[2])
        return np.array([state[0] + c * dx - s * dy, state[1] + s * dx + c * dy,
                         state[2] + dtheta])

    def _realign_reference(self, state: np.ndarray) -> None:
        """Tracking resumes after a gap: go on from the reference pose nearest the robot,
        at most :data:`REALIGN_STEPS` samples from where the reference stands.

        The reference stood still through the gap and the resync. Usually the robot did
        too (zero command), but when the computer itself stalled the base kept its last
        command until its time-out. The robot then resumes ahead of a reference that
        waited, and braking back to it cost a 0.3 m error spike (seen on the wall clock
        after a 0.4 s stall)."""
        here = self.tracking_step - self._reference_start
        steps = here + np.arange(-REALIGN_STEPS, REALIGN_STEPS + 1)
        steps = steps[steps >= 0]
        poses = self.reference.poses(steps * self.settings.sample_time)
        nearest = int(steps[np.argmin(np.hypot(*(poses[:, :2] - state[:2]).T))])
        self._reference_start -= nearest - here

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
        if self._filled:
            return self._filled[-1][1][:N_KIN]
        if self._pending is not None:
            return self._pending[1][:N_KIN]
        return self.recent.states[-1][:N_KIN]

    def _track(self, state: np.ndarray) -> StepResult:
        settings = self.settings
        window = self.data  # frozen after collection when hankel_update is fixed
        references = self._reference_at(self._offsets)  # k = 0..N in one interpolation
        reference_window = references[1:]
        recent = self.recent
        past = -settings.t_ini
        data = StepData(window.inputs, window.states, recent.inputs[past:],
                        np.concatenate((recent.states[past:], state[None])), reference_window,
                        self.columns)
        iterations = settings.gn_iterations if self._solved_once else settings.warmup_iterations
        disturbance = self._disturbance
        if disturbance is not None and self.problem.lifted.basis.phi is not None:
            phi = self.problem.lifted.basis.phi
            if not self._revises:  # the lock-step: the state at the tick is exact
                measured, applied = state[N_KIN:], recent.inputs[-1]
            else:  # the wall clock: the newest pair as revised (core/input_disturbance.py)
                measured = disturbance.revise(phi, recent.inputs, recent.states)
                applied = recent.inputs[-2]
            saturated = any(value <= low or value >= high for value, low, high in zip(
                applied.tolist(), settings.u_min, settings.u_max, strict=True))
            disturbance.correct(measured, phi, self.problem.lifted.basis.residual_variance,
                                saturated)  # saturated: the input the error answers
        solution = self.solver.solve(self._w, data, iterations)
        plan = self._evaluate_plan(solution.w, solution.parameters) if solution.success else None
        solution, plan = self._settle(solution, plan, data)
        result = StepResult(np.zeros(N_INPUT), TRACKING, solved=True, status=solution.status,
                            iterations=solution.iterations, solve_time=solution.solve_time,
                            qp_time=solution.qp_time,
                            reference_pose=references[0],
                            reference_window=reference_window, tracking_step=self.tracking_step)
        lifted = self.problem.lifted
        if lifted is not None:
            weight = lifted.slack_weight
            result.slack_weight = self.settings.lambda_sigma if weight is None else weight
            result.model_order = lifted.basis.active_rank
        elif self.problem.hankel_depth:
            result.slack_weight = self.settings.lambda_sigma
        if disturbance is not None:
            phi = self.problem.lifted.basis.phi
            if solution.success and phi is not None:
                disturbance.predict(phi, np.concatenate([
                    data.past_inputs.ravel(), plan[0].T.ravel(),
                    data.past_states[:, N_KIN:].ravel(), [1.0]]))
            else:
                disturbance.forget()
            result.input_disturbance = disturbance.estimate.copy()
        if solution.success:
            u_plan, poses, slack = plan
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

    def _settle(self, solution: SolveResult, plan: tuple | None,
                data: StepData) -> tuple[SolveResult, tuple | None]:
        """Globalise the real-time iteration: while the first input moved more than
        ``gn_step_tolerance`` from what the previous plan had for this step, take another
        Gauss-Newton QP, linearised at the new point (at most ``gn_extra_iterations``).

        One QP from a poor linearisation point can overshoot (u flipping between its bounds
        tick after tick, seen with timing noise on the wall clock); a second QP from the
        overshoot's point corrects it. Smooth tracking takes one QP (docs/methods.md,
        Globalised RTI), so the tick stays within its budget.
        """
        settings = self.settings
        if self._plan is None or not solution.success:
            return solution, plan
        expected = self._plan[:, min(self._plan_age + 1, self._plan.shape[1] - 1)].tolist()
        for _ in range(settings.gn_extra_iterations):
            first = plan[0][:, 0].tolist()  # two numbers: plain floats are cheaper
            if max(abs(first[0] - expected[0]), abs(first[1] - expected[1])) <= (
                    settings.gn_step_tolerance):
                break
            again = self.solver.solve(solution.w, data, 1)
            if not again.success:
                break
            again.solve_time += solution.solve_time
            again.qp_time += solution.qp_time
            again.iterations += solution.iterations
            expected = first
            solution, plan = again, self._evaluate_plan(again.w, again.parameters)
        return solution, plan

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
    @property
    def plan(self) -> np.ndarray | None:
        """The inputs of the last successful solve, (2, N), or None before the first."""
        return None if self._plan is None else self._plan.copy()

    @property
    def decision(self) -> np.ndarray:
        """The warm start of the next solve (the problem's decision variables, (n_w,))."""
        return self._w.copy()

    def pe_rank(self) -> tuple[int, int]:
        """(rank, required) of the input Hankel of depth L + n on the current data window."""
        window = self.data  # frozen after collection when hankel_update is fixed
        return pe_rank(window.inputs, self.pe_order), self.pe_order * N_INPUT
