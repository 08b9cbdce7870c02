"""The fleet executive: drives three Scouts through a plan, one certified barrier step at a time.

    executive = Executive(plan, fleet, urls, events=events, resume_from=journal.last)
    result = asyncio.run(executive.run())       # RunResult: state, steps done, why

What it does is published as typed events on the run's stream (`events`, runtime/events.py):
the journal and the recorder subscribe to it (the session, runtime/session.py, wires them), so
the control flow below never calls either. `resume_from` is the journal's last completed step
(None for a new run): where a resumed run starts.

Structure (asyncio, one event loop): one worker task per robot (`RobotWorker`, robot_worker.py:
its motions through `RobotLink`, and its heartbeat whenever it has nothing to do) and the
supervisor (`Executive._supervise`), which runs the plan:

1. queued: connect the three robots, arm their watchdogs (`timeouts.watchdog_s`), send the motion
   limits, and define each robot's odometry origin (run_start.py): position = `steps[0].robots[i]`
   (or the belief saved by the journal when resuming, or where the session's placement fixes saw
   the robot), heading `START_HEADING_RAD` = 0: **the robots are placed
   facing the world's +x axis** (the simulated ones start so). Everything after that is computed
   from the believed pose, i.e. the odometry the robot reports.
2. underway, for each step k: log the step (object nominal pose, targets); **the guarantee
   before moving** (`Gate.before_step` for the three robots at once: radius within the plan's
   slack, plans/slack.py, with the growth the fleet's error model predicts for the step; fixes
   from the localizer as needed, accepted ones redefine the robot's odometry); journal `start`;
   robots whose large turn alone is in the way turn in place first and get a fix before the
   drive (`Gate.after_turn`); every worker is given its target (the three move at once,
   independently), wait for all three (the barrier), grow each disc by the error model for the
   path the robot reported, journal the step (fsync), log beliefs, radius vs slack and progress.
   The localizer is the constructor's, `NullLocalizer` by default: open loop.
3. completed after the last step; paused before a step that cannot be certified (nothing of it
   driven; beliefs changed by fixes or turns are journalled, so `--resume` starts from them and
   checks again); failed on a robot fault. `no_guarantee` takes uncertified steps anyway (never
   past the fleet's hard cap) and records them (`RunResult.guarantee_held` false).

Faults: a request without an answer, a lost link or garbled replies (`RobotFault` LINK), or a
motion that does not end in time (MOTION) stop every robot at once (stopping.py); a link that
breaks is a fault the moment the client's reader sees it, not at the robot's next poll. LINK
faults with `wait_reconnect_s` pause the run and try to reconnect for that long
(reconnection.py); on success the interrupted step is done again from the believed poses
(robots already at their targets do not move; the path already driven still counts toward the
disc), else the run fails.

Every exit path (completed, paused, failed, Ctrl-C / SIGTERM, an exception) cancels the workers
and sends `st` to every connected robot, then closes the links and flushes the recording. The
signal handlers (stop_signals.py) start the stop at once; `RunResult.stop_latency_s` is the time
from the signal to the last robot's acknowledgement of `st`.

The executive never reads the simulator's ground truth: it only talks to robots through their
links (real bytes over TCP or serial) and to the localizer through the `Localizer` seam.
"""

from __future__ import annotations

import asyncio
import dataclasses
import os
import signal
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from drivers.scout.client import ScoutState
from plans.plan import Plan
from plans.slack import plan_slack
from plans.step_counts import plan_step_counts
from runtime.config import Fleet
from runtime.events import (
    BeliefChanged,
    BeliefsSaved,
    EventStream,
    FixAttempted,
    GateDecided,
    PlanStarted,
    Progress,
    RunEnded,
    StateChanged,
    StepCompleted,
    StepMoving,
    StepStarted,
    StepStopped,
)
from runtime.execution.fleet_link import MotionTiming, RobotLink
from runtime.execution.gating import Decision, FixStatus, Gate, GateDecision, GateOptions
from runtime.execution.grasp_geometry import closes_grasp
from runtime.execution.grasp_settle import settle_grasp
from runtime.execution.interrupted_step import beliefs_moved, read_after_stop
from runtime.execution.pause_reasons import outside_stop_reason, uncertified_reason
from runtime.execution.reconnection import ReconnectFailed, reconnect_lost
from runtime.execution.robot_fault import FaultKind, RobotFault, without_robot_prefix
from runtime.execution.robot_worker import RobotWorker, all_at_once, unless_fault
from runtime.execution.run_start import KnownStart, run_start
from runtime.execution.run_terms import ExecutiveOptions, RunResult
from runtime.execution.stop_signals import SIGNAL_NAMES, install_stop_signals
from runtime.execution.stopping import stop_every_robot
from runtime.execution.task_state import TaskState, TaskStateMachine
from runtime.execution.uncertainty import Belief
from runtime.localization.localizer import Localizer, NullLocalizer

if TYPE_CHECKING:
    from runtime.records.journal import StepRecord


class Executive:
    """Runs `plan` with `fleet` on the robots at `urls` (robot i at urls[i]), publishing what
    it does on `events` (the recorder and the journal follow it).

    `resume_from`: the journal's last completed step (`runtime.records.journal.StepRecord`; None: a new
    run); `run_dir`: the run folder, named in the resume hints. `localizer`: the seam for closed
    loop (`runtime/localization/localizer.py`), `NullLocalizer()` by default. `options`: how
    (`ExecutiveOptions`); `clock`: the time fixes are judged by (seconds, monotonic).
    `known_start`: where the robots are known to stand as the session begins (run_start.py:
    placement fixes, or the poses read when a step was cut short), instead of the plan's step 0
    or the journal's beliefs.
    """

    def __init__(
        self,
        plan: Plan,
        fleet: Fleet,
        urls: Sequence[str],
        *,
        events: EventStream,
        resume_from: StepRecord | None = None,
        run_dir: str | os.PathLike = "RUN_DIR",
        localizer: Localizer | None = None,
        options: ExecutiveOptions = ExecutiveOptions(),  # noqa: B008 (frozen)
        clock: Callable[[], float] = time.monotonic,
        known_start: KnownStart | None = None,
    ):
        if len(urls) != len(fleet.robots):
            raise ValueError(f"{len(urls)} urls for {len(fleet.robots)} robots")
        self.plan = plan
        self.fleet = fleet
        self.events = events
        self.run_dir = run_dir
        # the last completed step and the beliefs it left (what the journal has last)
        self._last_step: int | None = None if resume_from is None else resume_from.step
        self._last_beliefs: tuple[Belief, ...] = (
            () if resume_from is None else tuple(resume_from.beliefs)
        )
        self._known_start = known_start
        self.plan_name = options.plan_name or plan.scene.name
        self.localizer = localizer if localizer is not None else NullLocalizer()
        self.budget_m = fleet.budget_for(plan.margin_m)
        self.no_guarantee = bool(options.no_guarantee)
        self.slack = plan_slack(plan, contact_slack_m=options.contact_slack_m)
        self.gate = Gate(
            self.localizer,
            plan_slack=self.slack,
            models=[r.odometry for r in fleet.robots],
            options=GateOptions.for_fleet(fleet, self.budget_m, options),
            clock=clock,
        )
        self.fixes = {"asked": 0, **{status.value: 0 for status in FixStatus}}  # plain keys
        self.uncertified: list[int] = []
        self.smallest_margin_m: float | None = None
        wait_s = options.wait_reconnect_s
        self.wait_reconnect_s = wait_s if wait_s is not None and wait_s > 0 else None
        self.handle_signals = options.handle_signals
        self.clock = clock
        self.links = self._make_links(urls, options)
        self.state = TaskStateMachine(
            lambda was, now, why: events.publish(StateChanged(was, now, why)), clock=clock
        )
        self.beliefs: list[Belief] = []
        self.max_radius_m = 0.0
        self._in_step = False
        self._current_step: int | None = None  # the step whose motions are under way
        # When the last step's motions were seen to end (clock()): the robots have stood still
        # since, so a frame taken after it serves the next step's fixes (None: not known).
        self._still_since: float | None = None
        self._workers: list[RobotWorker] = []
        self._fault: RobotFault | None = None
        self._fault_event: asyncio.Event | None = None
        self._fault_t: float | None = None  # perf_counter() when the current fault was reported
        self._main: asyncio.Task | None = None
        self._signal: int | None = None
        self._signal_t = 0.0
        self._stop_task: asyncio.Task | None = None
        self._stop_latency_s: float | None = None
        self._overheads: list[float] = []
        self._closing = False

    def _make_links(self, urls: Sequence[str], options: ExecutiveOptions) -> list[RobotLink]:
        t = self.fleet.timeouts
        timing = MotionTiming(
            time_scale=max(1e-6, float(options.time_scale)), slack_s=t.motion_slack_s
        )
        poll = (
            t.heartbeat_s if options.poll_s is None else min(float(options.poll_s), t.heartbeat_s)
        )
        return [
            RobotLink(
                r,
                url,
                t,
                poll_s=poll,
                timing=timing,
                events=self.events,
                on_state=self._on_state,
                on_lost=self._on_link_lost,
            )
            for r, url in zip(self.fleet.robots, urls)
        ]

    async def run(self) -> RunResult:
        loop = asyncio.get_running_loop()
        self._main = asyncio.current_task()
        self._fault_event = asyncio.Event()
        session_t0 = time.perf_counter()
        first = 0 if self._last_step is None else self._last_step + 1
        restore = install_stop_signals(loop, self.interrupt) if self.handle_signals else []
        try:
            try:
                await self._supervise(first)
            except asyncio.CancelledError:
                if self._signal is None:
                    raise
                self._main.uncancel()
            except _Ended:
                pass  # the final state is recorded already
            except RobotFault as fault:
                await self._stop_all()
                if fault.kind == FaultKind.STOPPED:
                    what = without_robot_prefix(fault, fault.robot_id)
                    why = outside_stop_reason(fault.robot_id, what, self._current_step)
                    self._change(TaskState.PAUSED, why)
                else:
                    self._change(TaskState.FAILED, f"{fault}; all robots stopped")
            except BaseException as exc:
                await self._stop_all()
                self._change(
                    TaskState.FAILED,
                    f"internal error: {type(exc).__name__}: {exc}; all robots stopped",
                )
                raise
            if self._signal is not None:
                await self._finish_stop()
                name = SIGNAL_NAMES.get(self._signal, f"signal {self._signal}")
                self._change(
                    TaskState.CANCELED,
                    f"interrupted by {name}; every robot acknowledged st "
                    f"{1000 * (self._stop_latency_s or 0.0):.1f} ms after the signal",
                )
        finally:
            self._closing = (
                True  # a signal from here on changes nothing: the robots are being stopped
            )
            try:
                await self._finish_stop()
                if self._stop_task is None or self._workers:
                    await self._stop_all()
                if self._in_step:
                    await self._journal_stop_poses()
                for link in self.links:
                    await link.close()
            finally:
                for undo in restore:
                    undo()
                self.events.publish(RunEnded())
        last = self._last_step
        return RunResult(
            state=self.state.state or TaskState.QUEUED,
            reason=self.state.reason,
            steps_done=0 if last is None else last + 1,
            steps=len(self.plan.steps),
            first_step=first,
            duration_s=self.events.time_s(),
            session_s=time.perf_counter() - session_t0,
            max_disc_radius_m=self.max_radius_m,
            beliefs=tuple(self.beliefs),
            stop_latency_s=self._stop_latency_s,
            signal=self._signal,
            signal_received_perf_s=self._signal_t if self._signal is not None else None,
            step_overhead_s=tuple(self._overheads),
            guarantee_held=not self.uncertified,
            fixes=dict(self.fixes),
            smallest_slack_margin_m=self.smallest_margin_m,
            uncertified_steps=tuple(self.uncertified),
        )

    def interrupt(self, signum: int = signal.SIGINT) -> None:
        """Stop the run as Ctrl-C does (call on the executive's loop)."""
        if self._signal is not None or self._closing or self._main is None or self._main.done():
            return
        self._signal = signum
        self._signal_t = time.perf_counter()
        self._stop_task = asyncio.get_running_loop().create_task(self._stop_all())
        self._main.cancel()

    async def _supervise(self, first: int) -> None:
        plan, events = self.plan, self.events
        n = len(plan.steps)
        events.publish(PlanStarted(plan, self.plan_name))
        start = run_start(plan, self.fleet, self._last_step, self._last_beliefs, self._known_start)
        self.beliefs = list(start.beliefs)
        self.max_radius_m = max(b.radius_m for b in self.beliefs)
        self._change(
            TaskState.QUEUED,
            f"plan {self.plan_name} ({plan_step_counts(plan).phrase()}, hash {plan.hash[:12]}): {start.where}",
        )
        if first >= n:
            self._change(TaskState.COMPLETED, f"nothing to do: all {n} steps were completed before")
            return
        await self._start_robots()
        guarantee = (
            "WITHOUT the guarantee (--no-guarantee): uncertified steps are taken anyway"
            if self.no_guarantee
            else "every step certified before it moves (radius within its slack) or paused"
        )
        self._change(
            TaskState.UNDERWAY,
            f"robots connected, watchdogs armed ({self.fleet.timeouts.watchdog_s} s), "
            f"odometry defined at {start.origin}; {guarantee}; budget {self.budget_m:.4f} m, "
            f"hard cap {self.fleet.gating.hard_cap_m:.4f} m, "
            f"{'open loop' if self.gate.open_loop else 'localizer ' + type(self.localizer).__name__}",
        )
        if self.no_guarantee:
            events.message(
                "--no-guarantee: steps that cannot be certified are taken anyway",
                level="WARN",
                kind="no-guarantee",
            )
        session_t0 = time.perf_counter()
        for k in range(first, n):
            redo = False
            while True:
                try:
                    paused = await self._step(k, redo=redo)
                    break
                except RobotFault as fault:
                    await self._stop_all()
                    if fault.kind != FaultKind.LINK or self.wait_reconnect_s is None:
                        raise
                    await self._reconnect(fault, k)
                    redo = True
            if paused:
                await self._stop_all()
                why = uncertified_reason(paused, k, self.run_dir, self.gate.open_loop)
                self._change(TaskState.PAUSED, why)
                return
            events.publish(Progress(k + 1, n, first, time.perf_counter() - session_t0))
        self._change(TaskState.COMPLETED, f"all {n} steps done")

    async def _start_robots(self) -> None:
        t = self.fleet.timeouts
        await all_at_once(link.connect() for link in self.links)
        await all_at_once(link.configure(t.watchdog_s) for link in self.links)
        await all_at_once(
            link.define_pose(b.x_m, b.y_m, b.heading_rad)
            for link, b in zip(self.links, self.beliefs)
        )
        self._start_workers()

    def _start_workers(self) -> None:
        self._check_not_stopped(workers=False)
        for link in self.links:
            link.release()
        self._fault = None
        self._fault_t = None
        self._fault_event = asyncio.Event()
        self._workers = [RobotWorker(link, self._on_fault) for link in self.links]

    async def _step(self, k: int, *, redo: bool) -> list[str]:
        """Step k: the guarantee for every robot (fixes as needed), then the motions. Returns
        the pause reasons (nothing has driven then), or [] once the step is completed."""
        plan, events = self.plan, self.events
        step = plan.steps[k]
        self._check_not_stopped()
        t_step = time.perf_counter()
        events.publish(StepStarted(k, step.object, step.robots, step.kind, len(plan.steps)))
        if redo:
            events.message(
                f"step {k}: done again from the believed poses after the reconnection", kind="redo"
            )
        # The robots stand still from `since` until the step is sent: from the end of the last
        # step's motions when this session saw them end, else from now.
        since = self.clock() if self._still_since is None else self._still_since
        self._still_since = None
        decisions = list(
            await self._guarded(
                asyncio.gather(
                    *(
                        self.gate.before_step(b, t, step=k, robot=i, since_s=since)
                        for i, (b, t) in enumerate(zip(self.beliefs, step.robots))
                    )
                )
            )
        )
        await self._take(decisions)
        paused = [d.reason for d in decisions if d.pause]
        if paused:
            self._save_beliefs(k, decisions)
            return paused
        events.publish(StepMoving(k, events.time_s()))
        if not redo:
            for link in self.links:
                link.begin_step()
        self._in_step, self._current_step = True, k
        t_wait = time.perf_counter()
        turners = [i for i, d in enumerate(decisions) if d.kind == Decision.TURN_FIRST]
        if turners:
            paused = await self._turn_first(k, turners, decisions)
            if paused:
                self._in_step = False
                self._save_beliefs(k, decisions)
                return paused
        for d in decisions:
            self._log_check(d)
        if any(d.moves_uncertified for d in decisions):
            self.uncertified.append(k)
            for d in decisions:
                if d.moves_uncertified:
                    events.message(d.reason, level="WARN", kind="uncertified", robot_id=d.robot_id)
        contact_ok = closes_grasp(plan, k)
        shorts = await self._guarded(
            asyncio.gather(*(w.submit(t, contact_ok) for w, t in zip(self._workers, step.robots)))
        )
        still_since = self.clock()
        waited = time.perf_counter() - t_wait
        self._check_not_stopped()  # only motions that really ended make a completed step
        for link, short in zip(self.links, shorts):
            if short:
                events.message(
                    f"{link.id}: {short}", level="WARN", kind="contact", robot_id=link.id
                )
        self._in_step = False
        self._grow_discs(k, decisions)
        if (
            k == len(plan.steps) - 1 and step.kind == "grasp"
        ):  # part of the step, journalled with it
            self.beliefs = await self._guarded(
                settle_grasp(plan, self.links, self.beliefs, self.gate, events.message)
            )
        completed = StepCompleted(
            k,
            len(plan.steps),
            tuple(self.beliefs),
            events.time_s(),
            extra={
                "gate": {d.robot_id: d.kind for d in decisions},
                "fixes": {d.robot_id: [a.status for a in d.attempts] for d in decisions},
                "check": {d.robot_id: _rounded(d.check.to_dict()) for d in decisions},
                "moved_m": {link.id: round(link.moved_m, 6) for link in self.links},
                "turned_rad": {link.id: round(link.turned_rad, 6) for link in self.links},
            },
        )
        events.publish(completed)  # journalled (fsync'ed) before anything else happens
        self._last_step, self._last_beliefs = k, completed.beliefs
        self.max_radius_m = max(self.max_radius_m, *(b.radius_m for b in self.beliefs))
        self._overheads.append(time.perf_counter() - t_step - waited)
        self._still_since = still_since
        return []

    def _grow_discs(self, k: int, decisions: list[GateDecision]) -> None:
        """After step k's motions: every belief moves to its robot's odometry, its disc grown by
        the path the robot reported; a disc past its target slack is said (the next step's check
        asks for a fix)."""
        self.beliefs = beliefs_moved(self.beliefs, self.links)
        for i, (b, d) in enumerate(zip(self.beliefs, decisions)):
            slack = self.slack.at(k, i).target_slack_m
            if slack is not None and b.radius_m > slack and not d.moves_uncertified:
                self.events.message(
                    f"{b.robot_id}: after step {k} the disc is {b.radius_m:.4f} m, past the "
                    f"target slack {slack:.4f} m (the robot drove more than predicted); the next "
                    "step's check asks for a fix",
                    level="WARN",
                    kind="over-slack",
                    robot_id=b.robot_id,
                )

    async def _turn_first(self, k: int, turners: list[int], decisions: list) -> list[str]:
        """Turn the TURN_FIRST robots in place toward their targets, grow their discs by the
        turn, then ask for the fix that certifies the drive. Returns pause reasons or []."""
        step = self.plan.steps[k]
        await self._guarded(
            asyncio.gather(
                *(self._workers[i].submit(step.robots[i], turn_only=True) for i in turners)
            )
        )
        self._check_not_stopped()
        since = self.clock()
        for i in turners:
            link = self.links[i]
            self.beliefs[i] = self.beliefs[i].moved(
                *link.pose,
                distance_m=link.moved_m,
                angle_rad=link.turned_rad,
                model=link.robot.odometry,
            )
            link.begin_step()  # the turn is in the disc now; the drive counts from here
        after = list(
            await self._guarded(
                asyncio.gather(
                    *(
                        self.gate.after_turn(
                            self.beliefs[i], step.robots[i], step=k, robot=i, since_s=since
                        )
                        for i in turners
                    )
                )
            )
        )
        await self._take(after, indices=turners)
        for i, d in zip(turners, after):  # keep the requests made before the turn too
            decisions[i] = dataclasses.replace(d, attempts=decisions[i].attempts + d.attempts)
        return [d.reason for d in after if d.pause]

    async def _take(self, decisions: list[GateDecision], indices=None) -> None:
        """Log every fix request of `decisions` and follow the accepted ones: the belief moves
        to the fix and the robot's odometry is redefined there."""
        idx = range(len(decisions)) if indices is None else indices
        for i, d in zip(idx, decisions):
            for a in d.attempts:
                self.fixes["asked"] += 1
                self.fixes[a.status] += 1
                self.events.publish(FixAttempted(a))
            if d.accepted is not None:
                b = d.belief
                await self._guarded(self.links[i].define_pose(b.x_m, b.y_m, b.heading_rad))
            self.beliefs[i] = d.belief
            if d.pause:
                self._log_check(d)

    def _save_beliefs(self, k: int, decisions: list[GateDecision]) -> None:
        """A pause before step k after fixes or turns: the journal keeps the beliefs the robots
        stand at now, so that a resume starts from them (not from the last step's)."""
        if self._last_step is not None and tuple(self.beliefs) != self._last_beliefs:
            why = "; ".join(
                f"{d.robot_id}: {len(d.attempts)} fix request(s), {d.kind}" for d in decisions
            )
            saved = BeliefsSaved(
                self._last_step,
                tuple(self.beliefs),
                self.events.time_s(),
                f"paused before step {k}: {why}",
            )
            self.events.publish(saved)
            self._last_beliefs = saved.beliefs

    def _log_check(self, d: GateDecision) -> None:
        c = d.check
        self.events.publish(GateDecided(d))
        if c.start_slack_m is not None and d.kind != Decision.OVERRIDDEN and not d.pause:
            m = c.margin_m
            self.smallest_margin_m = (
                m if self.smallest_margin_m is None else min(self.smallest_margin_m, m)
            )

    def _check_not_stopped(self, workers: bool = True) -> None:
        """The stop has begun (a signal): this step cannot go on. Raised as a cancellation in case
        the one the signal sent was swallowed (3.11's wait_for); without workers, a bug."""
        if self._signal is not None:
            raise asyncio.CancelledError()
        if workers and len(self._workers) != len(self.links):
            raise RuntimeError(
                f"{len(self._workers)} robot workers running, expected {len(self.links)}"
            )

    def _on_state(self, link: RobotLink, state: ScoutState) -> None:
        """Every reported state: the believed pose and the disc grown by the path so far."""
        i = self.links.index(link)
        if i >= len(self.beliefs) or link.pose is None:
            return
        radius = self.beliefs[i].radius_m
        if self._in_step:
            radius += link.robot.odometry.growth_m(
                link.moved_m, link.turned_rad, self.beliefs[i].heading_bound_rad
            )
        self.max_radius_m = max(self.max_radius_m, radius)
        self.events.publish(BeliefChanged(link.id, link.pose, radius))

    def _change(self, to_state: TaskState, reason: str) -> None:
        if self.state.final:  # e.g. a fault while stopping after the run had failed already
            self.events.message(f"after {self.state.state}: {reason}", level="WARN", kind="late")
            return
        if self.state.state is None and to_state != TaskState.QUEUED:
            self.state.change(TaskState.QUEUED, "run started")
        self.state.change(to_state, reason)

    async def _journal_stop_poses(self) -> None:
        """The step under way was cut short: read where every robot stopped and journal it
        (the beliefs a resume starts that step from)."""
        self._in_step = False
        await read_after_stop(self.links)
        self.beliefs = beliefs_moved(self.beliefs, self.links)
        self.max_radius_m = max(self.max_radius_m, *(b.radius_m for b in self.beliefs))
        k = self._current_step
        why = self.state.reason or "stopped"
        self.events.publish(StepStopped(k, tuple(self.beliefs), self.events.time_s(), why))

    def _on_fault(self, fault: RobotFault) -> None:
        if self._fault is None:
            self._fault = fault
            self._fault_t = time.perf_counter()
        if self._fault_event is not None:
            self._fault_event.set()

    def _on_link_lost(self, link: RobotLink, exc: Exception) -> None:
        """A link broke (the client's reader saw EOF, a reset or an I/O error), between polls or
        during a request: while the robots work, that is a LINK fault now, not at the robot's next
        poll. Every link is halted at once (no motion command goes out any more) and the
        supervisor, woken by the fault event, sends st to the others. At other times (setting
        up, the reconnection pause, stopping) the request that meets the lost link reports it."""
        if not self._workers or self._closing:
            return
        for other in self.links:
            other.halt()
        text = without_robot_prefix(exc, link.id)
        self._on_fault(RobotFault(link.id, FaultKind.LINK, text, exc))

    async def _guarded(self, aw):
        """Await `aw` unless a worker reports a fault first (then raise it)."""
        assert self._fault_event is not None
        return await unless_fault(aw, self._fault_event, lambda: self._fault)

    async def _stop_all(self) -> None:
        """Halt every link (no motion command goes out any more), end the workers, and st every
        connected robot at once (runtime/execution/stopping.py)."""
        for link in self.links:
            link.halt()
        workers, self._workers = self._workers, []
        for w in workers:
            w.cancel()
        await stop_every_robot(
            self.links,
            workers,
            timeouts=self.fleet.timeouts,
            events=self.events,
            on_first_acked=self._stop_acknowledged,
        )

    def _stop_acknowledged(self) -> tuple[float | None, float | None]:
        """The first st of a stop was answered: (signal to st, fault report to st) in s."""
        if self._signal is not None and self._stop_latency_s is None:
            self._stop_latency_s = time.perf_counter() - self._signal_t
        # from the fault's report (a lost link: the moment its socket said so) to st answered
        after_fault_s, self._fault_t = (
            (None, None) if self._fault_t is None else (time.perf_counter() - self._fault_t, None)
        )
        return self._stop_latency_s, after_fault_s

    async def _finish_stop(self) -> None:
        if self._stop_task is not None:
            try:
                await self._stop_task
            except Exception as exc:  # noqa: BLE001 - recorded; the run ends anyway
                self.events.message(f"stopping failed: {exc}", level="ERROR", kind="stop-failed")

    async def _reconnect(self, fault: RobotFault, k: int) -> None:
        """Pause, reconnect the lost robots within `wait_reconnect_s` (the others kept polled
        meanwhile: runtime/execution/reconnection.py), then go on; the run fails when one does
        not come back in time or its odometry jumped."""
        assert self.wait_reconnect_s is not None
        s = self.wait_reconnect_s
        lost = [link for link in self.links if link.id == fault.robot_id or not link.connected]
        healthy = [link for link in self.links if link not in lost]
        kept = (
            f"; {', '.join(link.id for link in healthy)} kept polled every "
            f"{self.fleet.timeouts.heartbeat_s:g} s meanwhile"
            if healthy
            else ""
        )
        self._change(
            TaskState.PAUSED,
            f"{fault}; all robots stopped at step {k}; trying to reconnect for {s:g} s{kept}",
        )
        t0 = time.perf_counter()
        try:
            back = await reconnect_lost(
                lost, healthy, fault, wait_s=s, timeouts=self.fleet.timeouts, events=self.events
            )
        except ReconnectFailed as exc:
            hint = f" Put it back and resume with --resume {self.run_dir}" if exc.jumped else ""
            self._change(TaskState.FAILED, f"{exc}{hint}")
            raise _Ended() from None
        self._start_workers()
        self._change(
            TaskState.UNDERWAY,
            f"{', '.join(link.id for link in back)} reconnected after "
            f"{time.perf_counter() - t0:.2f} s; step {k} is done again from the believed poses",
        )


def _rounded(d: dict) -> dict:
    return {k: round(v, 6) if isinstance(v, float) else v for k, v in d.items()}


class _Ended(Exception):
    """The run has reached a final state already (recorded); unwind."""
