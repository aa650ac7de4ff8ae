"""One call per control tick: odometry checks, gaps, counters and health around Algorithm 1.

:class:`Supervisor` is what the ``controller`` node and the offline loop both run. The node
hands it each odometry sample as it arrives (:meth:`Supervisor.add_odometry`) and calls
:meth:`Supervisor.step` at each tick of its clock, with a callback that publishes the command
(and says when); it gets back the command, the tick's
:class:`~kideepc_ros.core.trace.TickRecord` and a health level with its message. No ROS
here: every safety rule below is a plain function of times and numbers, tested without
starting a node.

Safety rules (each tick):

- No odometry yet, odometry that is not finite, older than ``odom_timeout`` by its stamp or
  by the time it was received, or stamped more than ``odom_future_tolerance`` ahead of the
  tick: zero command, phase ``stopped``, WARN, and nothing enters the data window; the first
  such tick of a gap calls :meth:`RecedingHorizonController.mark_gap`, so the initial window
  is rebuilt from fresh samples (``resync``) before the next solve.
- Lock-stepped clock (``clock_mode: sim``): a tick at time t must use the odometry stamped t
  (within Ts/2); another stamp counts a stamp mismatch (WARN) and is used as it is.
- Wall clock: the data pairs ``(u_k, x_k)`` are on the controller's own schedule k Ts,
  whatever the odometry's rate and phase and whenever the tick started: ``x_k`` is the state
  at the scheduled time (for control: interpolated, or the newest sample carried forward;
  for the data window, once the odometry after it has arrived:
  :func:`~kideepc_ros.core.odometry.fitted`), ``u_k`` the mean command the robot had over
  the period, from the publication times (what :meth:`Supervisor.step`'s ``publish``
  returns). Ticks the timer skipped are filled in alike. A tick with no odometry newer than
  the previous tick's counts a stamp mismatch (WARN). A pair whose time no two odometry
  samples at most ``odom_gap_tolerance`` apart bracket is used for control
  but kept out of the data window (counted as ``off_grid``): the window records a break, and
  no Hankel column spans it.
- A failed solve: WARN (shifted previous plan), ERROR once the zero command takes over.
- Tick work longer than Ts: a deadline miss (WARN), counted, never queued.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .config import ControllerSettings
from .controller import RecedingHorizonController, StepResult
from .data_pairing import COMMAND_LOG, applied_input, grid_states
from .model import N_INPUT
from .odometry import (
    HISTORY,
    REBASE_SAMPLES,
    OdomSample,
    jump_reason,
    odometry_problem,
    state_at,
)
from .reference import TimedPath
from .reference_gate import checked_reference, reference_size_problem
from .trace import Health, Phase, TickRecord

PE_RANK_TICKS = 200
"""Ticks between two PE-rank evaluations (an SVD of the input Hankel, ~1-4 ms: every 10 s
keeps it out of the p99 tick); it is also evaluated
whenever the phase changes (e.g. when tracking starts)."""


NOTE_TICKS = 20
"""Ticks a one-off event (a refused reference, a glitch) stays in the diagnostics (1 s)."""


@dataclass
class TickOutput:
    """What one tick decided.

    Attributes:
        command: ``[u_v, u_omega]`` to publish, finite and within the input bounds.
        record: the tick's record (counters included once the tick is closed).
        result: the controller's step result (plans for the paths), None when stopped.
        notes: (level, text) of everything that deserves a diagnostic.
        level, message: the diagnostic, set when the tick is closed.
        started, started_cpu: ``time.perf_counter()`` and ``time.thread_time()`` when the
            tick started (for its work time, wall and CPU).
    """

    command: np.ndarray
    record: TickRecord
    result: StepResult | None = None
    notes: list[tuple[Health, str]] = field(default_factory=list)
    level: Health = Health.OK
    message: str = ""
    started: float = 0.0
    started_cpu: float = 0.0


class Supervisor:
    """Odometry in, command and tick record out: Algorithm 1 with its safety rules.

    Args:
        settings: validated controller settings (``clock_mode`` picks the stamp rule).
        controller: the receding-horizon controller; built from ``settings`` if omitted.
    """

    def __init__(self, settings: ControllerSettings,
                 controller: RecedingHorizonController | None = None) -> None:
        self.settings = settings
        self.core = controller or RecedingHorizonController(settings)
        self.lockstep = settings.clock_mode == "sim"
        self._odom: OdomSample | None = None
        self._used_stamp: float | None = None
        self._had_odom = False
        self._in_gap = False
        self.ticks = 0
        self._housekeeping = 0.0  # s: the controller's work after the last tick closed
        self.stale_odom = 0
        self.stamp_mismatches = 0
        self.deadline_misses = 0
        self.off_grid = 0
        self.skipped_ticks = 0
        self._pe = (0, self.core.pe_order * N_INPUT)
        self._pe_tick = -PE_RANK_TICKS
        self._pe_phase = ""
        self._pe_due = False
        self._good: OdomSample | None = None  # the last accepted valid sample
        self._history: deque[OdomSample] = deque(maxlen=HISTORY)
        self._previous_tick: float | None = None
        """Scheduled time of the last tick that stepped (wall clock)."""
        self._commands: deque[tuple[float, np.ndarray]] = deque(maxlen=COMMAND_LOG)
        """(publication time, command) of the last ticks' commands, oldest first."""
        self._candidates: list[OdomSample] = []
        self._events: list[tuple[Health, str, int]] = []
        self._awaiting_reference = False

    # ------------------------------------------------------------------------- inputs
    def add_odometry(self, sample: OdomSample) -> None:
        """The newest odometry sample (used by the next tick), unless it jumped.

        A sample whose pose moved further since the last accepted one than the bounds on v
        and omega allow (plus ``odom_jump_tolerance``) is ignored as a glitch, so the ticks
        go on with the last good sample until it goes stale; :data:`REBASE_SAMPLES` such
        samples in a row that agree with each other are a re-based frame (e.g. the robot's
        odometry restarted): accepted, with a gap and a WARN, and the robot-anchored built-in
        reference restarts at the new pose (a path given in the old frame is dropped: the
        robot stops until a new one arrives).
        """
        last = self._good
        usable = not sample.problem and bool(np.isfinite(sample.state).all())
        jump = jump_reason(last, sample, self.settings) if usable and last is not None else ""
        if not jump:
            self._odom = sample  # an invalid one too: the tick stops on it
            self._good = sample if usable else last
            if usable:
                self._history.append(sample)
            self._candidates.clear()
            return
        if self._candidates and jump_reason(self._candidates[-1], sample, self.settings):
            self._candidates.clear()
        self._candidates.append(sample)
        if len(self._candidates) < REBASE_SAMPLES:
            self._note(Health.WARN, f"odometry ignored: {jump}")
            return
        self._candidates.clear()
        self._odom = self._good = sample
        self._history.clear()
        self._history.append(sample)
        self._used_stamp = None
        if self.core.rebase():
            self._note(Health.WARN, f"odometry frame re-based ({jump}): resync, the reference "
                       "restarts at the robot's new pose")
        else:
            self._awaiting_reference = True
            self._note(Health.WARN, f"odometry frame re-based ({jump})")

    def _note(self, level: Health, text: str) -> None:
        """A one-off event, shown in the diagnostics of the next :data:`NOTE_TICKS` ticks."""
        self._events = [e for e in self._events if e[1] != text] + [(level, text, NOTE_TICKS)]

    def reference_size_ok(self, poses: int) -> bool:
        """Whether a reference of ``poses`` poses may be read at all (refused, with a note in
        the diagnostics, above ``max_reference_poses``): check before converting a message."""
        problem = reference_size_problem(poses, self.settings)
        if not problem:
            return True
        self._note(Health.ERROR, problem)
        return False

    def offer_reference(self, times: np.ndarray, xy: np.ndarray, frame: str = "",
                        odom_frame: str = "odom") -> TimedPath | None:
        """Check a reference (e.g. a ``nav_msgs/Path``) and follow it if it is acceptable.

        Increasing pose times are its timing; without (all stamps equal or zero, as a planner
        sends a path) it is time-parametrised with the ``path_*`` parameters.

        Args:
            times: pose times (s, from the first), shape (n,).
            xy: positions (m), shape (n, 2).
            frame: its frame id ('' = unstated).
            odom_frame: the odometry's frame id.

        Returns:
            The reference followed (possibly slowed down, see ``infeasible_reference``), or
            None when it was refused; either way the reason is in the diagnostics.
        """
        if not self.reference_size_ok(len(times)):
            return None
        reference, notes = checked_reference(times, xy, frame, odom_frame, self.settings,
                                             self._odom)
        for level, text in notes:
            self._note(level, text)
        if reference is None:
            return None
        self.core.set_reference(reference)
        self._awaiting_reference = False
        self._note(Health.OK, f"following a {len(times)}-pose reference of "
                   f"{reference.duration:.1f} s")
        return reference

    def mark_gap(self) -> None:
        """The samples before and after now do not join up (e.g. ROS time jumped back)."""
        self.core.mark_gap()
        self._used_stamp = None

    # --------------------------------------------------------------------------- tick
    def step(self, now: float, jitter: float = 0.0,
             publish: Callable[[TickOutput], float | None] | None = None,
             work_time: float | None = None) -> TickOutput:
        """The one call a tick: decide the command, have it published, close the tick.

        Runs :meth:`tick`, then ``publish(output)``, then :meth:`finish`; a host calls these
        three itself only where it cannot hand over a callback, and then in this order, once
        each per tick.

        Args:
            now: the tick's time (s, the clock of the stamps).
            jitter: how late the tick started against its schedule (s).
            publish: sends ``output.command`` (and whatever else the host sends each tick,
                e.g. the plans) and returns when the command went out (s, the tick clock;
                taken right after sending it): the wall clock's data pairs take the input
                the plant had over each period from these times. None from it (or no
                callback): at the tick's scheduled time, ``now - jitter`` (what a
                lock-stepped clock uses).
            work_time: the tick's work (s) for the deadline check; default the time from
                the start of :meth:`tick` to :meth:`finish`, the callback included.
        """
        output = self.tick(now, jitter)
        if publish is not None:
            at = publish(output)
            if at is not None:
                self.commanded(at)
        return self.finish(output, work_time)

    def tick(self, now: float, jitter: float = 0.0) -> TickOutput:
        """The first part of :meth:`step`: one control step at time ``now`` (s, the clock of
        the stamps); the command is in the output, the tick is closed by :meth:`finish`.

        Args:
            now: the tick's time (s).
            jitter: how late the tick started against its schedule (s), for the record.
        """
        started, started_cpu = time.perf_counter(), time.thread_time()
        settings = self.settings
        record = TickRecord(stamp=now, method=settings.method, jitter_ms=1e3 * jitter)
        output = TickOutput(np.zeros(N_INPUT), record, started=started,
                            started_cpu=started_cpu)
        problem, mismatch = odometry_problem(self._odom, now, record, self.settings,
                                             self.lockstep, self._used_stamp)
        if not problem and self._awaiting_reference:
            problem = ("the odometry frame was re-based: the reference given in the old "
                       "frame is dropped; send a new one on ~/reference")
        self.stamp_mismatches += mismatch
        for level, text, _ in self._events:
            output.notes.append((level, text))
        self._events = [(level, text, left - 1) for level, text, left in self._events
                        if left > 1]
        if problem:
            record.phase = Phase.STOPPED.value
            if self._odom is not None:
                record.x, record.y, record.theta, record.v, record.omega = (
                    float(v) for v in self._odom.state)
            if self._had_odom:
                self.stale_odom += 1
                if not self._in_gap:
                    self.core.mark_gap()
                    self._in_gap = True
            self._used_stamp = None
            self._previous_tick = None
            output.notes.append((Health.WARN, f"stopped: {problem}"))
        else:
            odom = self._odom
            self._had_odom, self._in_gap = True, False
            self._used_stamp = odom.stamp
            if self.lockstep:
                state = self.core.unwrap(odom.state)
                self.off_grid += mismatch
                result = self.core.step(state, trusted=not mismatch)
            else:
                scheduled = now - jitter
                self._record_previous_tick(scheduled)
                state = self.core.unwrap(state_at(self._history, scheduled, odom,
                                                  settings.odom_gap_tolerance))
                result = self.core.step(state, trusted=False)  # decided at the next tick
                self._previous_tick = scheduled
            output.result = result
            output.command = result.u
            _fill(record, state, result)
            output.notes += self._assess(result)
        self._commands.append((now - jitter, output.command.copy()))
        if mismatch:
            expected = "the tick time" if self.lockstep else "newer than the previous tick's"
            output.notes.append((Health.WARN, f"odometry stamp {record.odom_stamp:.3f} s is "
                                 f"not {expected} (tick at {now:.3f} s)"))
        record.tracking_step = self.core.tracking_step
        record.u_v, record.u_omega = float(output.command[0]), float(output.command[1])
        self._update_pe_rank(record)
        return output

    def commanded(self, at: float) -> None:
        """Part of :meth:`step`, between :meth:`tick` and :meth:`finish`: the command of the
        last :meth:`tick` was published at ``at`` (s, the tick clock; without this call: at
        the tick's scheduled time). The wall clock's data pairs take
        the input the plant had over each sample period from these times (see
        :meth:`_record_previous_tick`)."""
        if self._commands:
            self._commands[-1] = (at, self._commands[-1][1])

    def finish(self, output: TickOutput, work_time: float | None = None) -> TickOutput:
        """The last part of :meth:`step`: close the tick: work time (s, default: since
        :meth:`tick` started), deadline check, counters and the diagnostic level and
        message."""
        record, settings = output.record, self.settings
        work = time.perf_counter() - output.started if work_time is None else work_time
        record.housekeeping_ms = 1e3 * self._housekeeping
        late = work > settings.sample_time
        self.deadline_misses += late
        self.ticks += 1
        record.work_ms = 1e3 * work
        record.work_cpu_ms = 1e3 * (time.thread_time() - output.started_cpu)
        record.failures = self.core.failures
        record.consecutive_failures = self.core.consecutive_failures
        record.deadline_misses = self.deadline_misses
        record.stamp_mismatches = self.stamp_mismatches
        record.stale_odom = self.stale_odom
        record.off_grid = self.off_grid
        record.skipped_ticks = self.skipped_ticks
        notes = list(output.notes)
        if late:
            notes.append((Health.WARN, f"tick work {record.work_ms:.1f} ms > period "
                          f"{1e3 * settings.sample_time:.0f} ms"))
        if notes:
            output.level = max(level for level, _ in notes)
            output.message = "; ".join(text for _, text in notes)
        elif record.phase == Phase.COLLECTING:
            output.message = f"collecting data {self.core.data.count}/{settings.data_length}"
        else:
            output.message = record.phase
        # The tick is closed (its work measured, its command out): what can wait runs now,
        # its time goes into the next tick's record.
        started = time.perf_counter()
        ran = self.core.housekeeping()
        if self._pe_due:  # a diagnostic: the SVD of the input Hankel, about 0.5 ms
            self._pe_rank_now(self._pe_phase)
            ran = True
        self._housekeeping = time.perf_counter() - started if ran else 0.0
        return output

    # ---------------------------------------------------------------------- the rules
    def _record_previous_tick(self, scheduled: float) -> None:
        """Wall clock: the previous tick's pair enters the data window on the controller's
        own grid: the state at the previous tick's scheduled time, interpolated between the
        odometry samples around it, and the input the plant actually had over the period
        that followed (the commands as published: a late tick's command acts for part of its
        period only). Grid times in between at which the timer skipped a tick are filled in
        alike. The pairs are kept out (``off_grid``) when no two odometry samples at most
        ``odom_gap_tolerance`` apart bracket one of those times. Skipped ticks move the
        reference on (it keeps the clock's pace, as the robot does)."""
        previous = self._previous_tick
        if previous is None:
            return
        period, widest = self.settings.sample_time, self.settings.odom_gap_tolerance
        grid, states = grid_states(self._history, self._commands, previous, scheduled, period,
                                   widest)
        skipped = len(grid) - 1
        trusted = all(state is not None for state in states)
        self.off_grid += not trusted
        self.skipped_ticks += skipped
        # The timer skipped the ticks after the previous one (it ran past them): their pairs
        # are filled in from the odometry and the command held meanwhile.
        filled = ([(applied_input(self._commands, when, when + period), state)
                   for when, state in zip(grid[1:], states[1:], strict=True)]
                  if skipped and trusted else None)
        self.core.revise_previous(states[0], trusted,
                                  applied_input(self._commands, grid[0], grid[0] + period),
                                  skipped, filled)

    def _assess(self, result: StepResult) -> list[tuple[Health, str]]:
        if result.phase == Phase.RESYNC:
            return [(Health.WARN, "resync: rebuilding the initial window after a gap in the "
                     "odometry")]
        if result.solved and not result.success:
            if self.core.consecutive_failures > self.settings.max_consecutive_failures:
                return [(Health.ERROR, f"{self.core.consecutive_failures} failed solves in a "
                         f"row ({result.status}): zero command")]
            return [(Health.WARN, f"solve failed ({result.status}): shifted previous plan")]
        return []

    def _update_pe_rank(self, record: TickRecord) -> None:
        """PE rank of the data window: when the phase changes (in the tick: that record
        shows it), else every PE_RANK_TICKS (after the tick, see :meth:`_pe_rank_now`:
        the next record shows it)."""
        if self.core.data.count:
            if record.phase != self._pe_phase:
                self._pe_rank_now(record.phase)
            elif self.ticks - self._pe_tick >= PE_RANK_TICKS:
                self._pe_due = True
        record.pe_rank, record.pe_required = self._pe

    def _pe_rank_now(self, phase: str) -> None:
        self._pe = self.core.pe_rank()
        self._pe_tick, self._pe_phase, self._pe_due = self.ticks, phase, False


def _fill(record: TickRecord, state: np.ndarray, result: StepResult) -> None:
    """Copy a controller step into the tick record."""
    record.phase = str(result.phase)
    record.x, record.y, record.theta, record.v, record.omega = state.tolist()
    record.ref_x, record.ref_y, record.ref_theta = result.reference_pose.tolist()
    record.solved, record.success = result.solved, result.success
    record.fallback, record.status = result.fallback, result.status
    record.iterations = int(result.iterations)
    record.solve_ms = 1e3 * result.solve_time
    record.qp_ms = 1e3 * result.qp_time
    record.slack_norm = float(result.slack_norm)
    record.slack_weight = float(result.slack_weight)
    record.model_order = int(result.model_order)
    if result.input_disturbance is not None:
        record.disturbance_v, record.disturbance_omega = result.input_disturbance.tolist()
