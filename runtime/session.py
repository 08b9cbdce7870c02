"""The run session: one plan driven from its files to its summary (what `micad run` does).

    outcome = run_plan(RunRequest("plans/examples/open.yaml", sim=SimSettings(speed=None)))
    outcome.result.state, outcome.summary["steps_done"], outcome.run_dir, outcome.rrd

A `RunRequest` says what to run (the plan, the fleet, the rig, a run folder to resume, where to
record), how (the guarantee's settings, the simulator's), and the caller's hooks (`RunHooks`).
A `RunSession` runs one request and owns everything it opens through one `ExitStack`, so every
exit path closes, in reverse order of opening: localizer, simulator, recording, journal, the
SIGTERM handler.

The life cycle, in order:

1. inputs: the plan, the fleet (`--fleet`, or three simulated Scouts), the rig of a closed loop
   (runtime/closed_loop.py); each refused in one line (exit 2 through runtime/cli.py) before
   anything is started;
2. checks before anything moves: a resume's journal first (cheap), then the plan's certificate
   (plans/verify.py, judged afresh every session: nothing on disk vouches for a plan), then real
   robots (runtime/execution/preflight.py). A run that never started leaves no run folder behind;
3. the run folder and its journal (runtime/records/journal.py), the recording
   (runtime/records/recorder.py), and the run's event stream (runtime/events.py) they both follow:
   the journal first, so a completed step is durable before the recording shows it;
   `RunHooks.on_progress` follows it too;
4. a simulated fleet (all `sim` robots): the plan's scene is started in this process, three
   simulated Scouts on loopback TCP at `steps[0].robots` facing +x (or, resuming, at the beliefs
   the journal saved, the object at the last completed step's nominal pose). The executive
   drives them through the real driver, exactly as it would drive hardware. Only this module
   reads the simulator's ground truth: to record it under `sim/` and to measure the object's
   final error;
5. the localizer (the hooks' factory, or the IR-LED localizer over the rig's cameras), the
   executive (runtime/execution/executive.py) and its run;
6. the summary (`RunOutcome.summary`, what `micad run --json` prints), recorded too.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import math
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from runtime.records.final_error import object_error

if TYPE_CHECKING:  # the CLI imports this module; the heavy ones load when a run starts
    from calibration.rig import Rig
    from drivers.sim.camera_bump import CameraBump
    from drivers.sim.fleet import SimulatedFleet
    from plans.plan import Plan
    from runtime.config import Fleet
    from runtime.execution.executive import Executive
    from runtime.execution.run_start import KnownStart
    from runtime.execution.run_terms import ExecutiveOptions, RunResult
    from runtime.execution.uncertainty import Belief
    from runtime.localization.localizer import Localizer
    from runtime.records.journal import Journal
    from runtime.records.recorder import Recorder

#: Ground truth is logged every this many seconds of simulated time.
GROUND_TRUTH_EVERY_S = 0.2
#: Poll period (wall s) during motions when the simulator runs as fast as it can (each poll of
#: the three robots costs ~3 ms of recording; a shorter period starves the simulator).
MAX_SPEED_POLL_S = 0.01
#: The object counts as at rest when nothing moved by more than this (m, rad) over REST_SIM_S.
REST_TOLERANCE = 1e-4
REST_SIM_S = 0.2
REST_TIMEOUT_S = 5.0

#: Builds a run's localizer once the simulated fleet (None for real robots) is running, e.g. to
#: open simulated cameras on it: `factory(plan, fleet, sim) -> Localizer`. A class whose
#: constructor takes those three is one.
LocalizerFactory = Callable[["Plan", "Fleet", "SimulatedFleet | None"], "Localizer"]


@dataclass(frozen=True)
class SimSettings:
    """The in-process simulator: `speed` simulated seconds per wall second (None: as fast as it
    goes); `speed_given`: the operator asked for a speed (real robots refuse it); `seed`: the
    simulator's odometry errors (and the simulated cameras' calibration errors)."""

    speed: float | None = 1.0
    speed_given: bool = False
    seed: int = 0


@dataclass(frozen=True)
class RunHooks:
    """What the caller follows or injects. `on_progress(done, steps, first, elapsed_s)` after
    every completed step; `on_started(executive, sim_or_None)` just before the executive runs
    (tests inject faults through it); `on_warning(text)` once per warning (no rig: open loop);
    `localizer`: a `LocalizerFactory` instead of the rig's IR-LED localizer."""

    on_progress: Callable[[int, int, int, float], None] | None = None
    on_started: Callable[[Executive, SimulatedFleet | None], None] | None = None
    on_warning: Callable[[str], None] | None = None
    localizer: LocalizerFactory | None = None


@dataclass(frozen=True)
class RunRequest:
    """One `micad run`. `plan_path`: the plan (None with `resume`: the run's copy); `fleet_path`
    or `fleet` (a loaded Fleet, which wins): the robots, three simulated Scouts when neither is
    given (resuming: the run's fleet and rig, runtime/records/session_inputs.py); `closed_loop` (with no
    `hooks.localizer`): fixes from the IR-LED localizer over the cameras of `rig_path`, the
    fleet's rig or, simulated, the scene's shipped rig, open loop without any (and
    `hooks.on_warning` is told); `resume`: a run folder to continue; `runs_dir`: where new run
    folders are made; `rrd`: the recording's path (default RUN_DIR/recording.rrd);
    `wait_reconnect_s`: on a lost robot, pause and try to reconnect this long; `no_guarantee`,
    `fix_attempts`, `contact_slack_m`: the guarantee (runtime/execution/gating.py,
    plans/slack.py); `camera_bumps`: simulated cameras knocked out of place mid-run
    (drivers/sim/camera_bump.py); `stream_url`: a rerun gRPC proxy the recording is streamed to
    live besides its file (runtime/records/web_viewer.py); `keep_frames` (all, fixes, none):
    which frame sets go to RUN_DIR/frames (a run the disk cannot hold is refused)."""

    plan_path: str | Path | None = None
    fleet_path: str | Path | None = None
    fleet: Fleet | None = None
    rig_path: str | Path | None = None
    closed_loop: bool = False
    resume: str | Path | None = None
    runs_dir: str | Path = "runs"
    rrd: str | Path | None = None
    sim: SimSettings = field(default_factory=SimSettings)
    wait_reconnect_s: float | None = None
    no_guarantee: bool = False
    fix_attempts: int = 2
    contact_slack_m: float | None = None
    hooks: RunHooks = field(default_factory=RunHooks)
    camera_bumps: tuple[CameraBump, ...] = ()
    stream_url: str | None = None
    keep_frames: str = "all"


@dataclass(frozen=True)
class RunOutcome:
    """What a session did: the summary (plain JSON values), the executive's result, the run
    folder and the recording. Its exit status is `runtime.cli.run_status(outcome.result)`."""

    summary: dict[str, Any]
    result: RunResult
    run_dir: Path
    rrd: Path


@dataclass(frozen=True)
class _Inputs:
    """The checked inputs of a session (step 1 of the life cycle)."""

    plan_path: Path
    plan: Plan
    fleet: Fleet
    rig: Rig | None  # the rig of a closed loop over the IR-LED localizer


def run_plan(request: RunRequest) -> RunOutcome:
    """Load, check, run and summarise `request` (the module docstring has the order). Input
    errors (plan, fleet, journal, rig, arguments) raise before any robot or simulator starts."""
    with RunSession(request) as session:
        return session.run()


def check_certificate(plan: Plan, plan_path: str | Path) -> None:
    """Refuse a plan whose certificate (plans/verify.py, the independent judge) fails: one line
    naming the step (PlanError). Judged every time: a file cannot vouch for a plan."""
    import os

    from plans.plan import PlanError
    from plans.verify import verify_plan

    cert = verify_plan(plan, workers=min(2, os.cpu_count() or 1))
    if not cert.certified:
        raise PlanError(
            f"{plan_path}: step {cert.first_failure}: not certified ({cert.reason}); micad run "
            f"refuses a plan whose certificate fails (`micad verify {plan_path}` says why; "
            "--no-guarantee runs it anyway)"
        )


class RunSession:
    """One request run once; a context manager that closes everything the run opened."""

    def __init__(self, request: RunRequest):
        from runtime.malloc_arenas import few_malloc_arenas

        few_malloc_arenas()  # a process that runs many sessions keeps its memory flat
        self.request = request
        self._stack = contextlib.ExitStack()
        self._ended = False  # the journal has this session's end

    def __enter__(self) -> RunSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self._stack.close()

    def run(self) -> RunOutcome:
        from runtime.execution.run_sigint import RunInterrupted, sigint_deferred

        inputs = self._inputs()
        contents, known = self._checks(inputs)
        journal = None
        try:
            with sigint_deferred():  # Ctrl-C meanwhile: once the folder names its inputs
                journal = self._open_journal(inputs, contents)
                self._stack.callback(journal.close)
                self._record_inputs(inputs, journal)
            self._catch_sigterm()
            return self._drive(inputs, journal, known)
        except RunInterrupted as exc:  # outside the executive: no robot moves (run_sigint.py)
            if journal is not None:
                exc.run_dir = journal.run_dir
                if not self._ended:
                    journal.record_end(journal.elapsed_s, "canceled")
            raise

    # -- 1. and 2.: inputs and checks ----------------------------------------------------------
    def _inputs(self) -> _Inputs:
        from plans.fields import output_dir
        from plans.plan import load_plan
        from runtime.arguments import UsageError
        from runtime.config import default_fleet, load_fleet

        req = self.request
        rig_path = req.rig_path
        if req.resume is not None:
            chosen = self._resume_inputs()
            plan_path, fleet, rig_path = chosen.plan_path, chosen.fleet, chosen.rig_path
        elif req.plan_path is None:
            raise UsageError("give PLAN.yaml, or --resume RUN_DIR to continue a run")
        else:
            plan_path, fleet = Path(req.plan_path), req.fleet
            if fleet is None:
                fleet = load_fleet(req.fleet_path) if req.fleet_path else default_fleet()
        plan = load_plan(plan_path)  # PlanError: one line, exit 2, nothing connected
        fleet.budget_for(plan.margin_m)  # FleetError when the hard cap is below the plan's margin
        if not fleet.is_sim and req.sim.speed_given:
            raise UsageError(
                f"--speed applies to the simulator only; {fleet.source} drives real robots"
            )
        rig = None
        if req.closed_loop and req.hooks.localizer is None:
            rig = self._rig_of(plan, fleet, rig_path)
        if req.camera_bumps:
            from runtime.closed_loop import check_bumps

            check_bumps(rig, req.camera_bumps, simulated=fleet.is_sim)
        if rig is not None:
            from runtime.records.camera_views import check_free_disk

            where = Path(req.resume).parent if req.resume else Path(req.runs_dir)
            check_free_disk(where, plan, rig, req.keep_frames)
        if req.rrd is not None:
            output_dir(Path(req.rrd).parent, "folder of the recording")
        return _Inputs(plan_path, plan, fleet, rig)

    def _resume_inputs(self):
        """The plan, fleet and rig of a resume: the run's own unless the operator named them
        (runtime/records/session_inputs.py refuses what is not the run's); notes are warned."""
        from runtime.records.journal import PLAN_COPY_NAME, read_journal
        from runtime.records.session_inputs import resume_inputs

        req = self.request
        run_dir = Path(req.resume)
        contents = read_journal(run_dir)  # JournalError: no run folder, no journal
        chosen = resume_inputs(
            run_dir,
            contents.inputs[-1] if contents.inputs else None,
            Path(req.plan_path) if req.plan_path is not None else run_dir / PLAN_COPY_NAME,
            req.fleet_path,
            req.fleet,
            req.rig_path,
        )
        for note in chosen.notes:
            if req.hooks.on_warning is not None:
                req.hooks.on_warning(note)
        return chosen

    def _rig_of(self, plan: Plan, fleet: Fleet, rig_path) -> Rig | None:
        """The rig a closed loop uses (loaded and checked against the fleet: a bad rig is bad
        input, one line, before anything starts), or None, and `on_warning` says the run is
        open loop."""
        from runtime.closed_loop import check_rig_scene, load_rig_for, rig_for_run

        found = rig_for_run(plan, fleet, rig_path)
        if found is None:
            warn = self.request.hooks.on_warning
            if warn is not None:
                warn(
                    f"{fleet.source} names no rig (rig: RIG.yaml) and --rig was not given: "
                    "running open loop, no fixes"
                )
            return None
        rig = load_rig_for(fleet, found)
        check_rig_scene(rig, plan)
        return rig

    def _checks(self, inputs: _Inputs) -> tuple[Any, KnownStart | None]:
        """The checks before anything moves. Returns a resume's journal contents (None for a
        new run) and where the robots are known to stand (None: where the plan or the
        journal's last step says). A refused check leaves no new folder, and a resumed one as
        it was."""
        from plans.fields import output_dir
        from runtime.execution.preflight import preflight, require_ready
        from runtime.execution.run_start import KnownStart
        from runtime.records.journal import check_resume

        req, plan, fleet = self.request, inputs.plan, inputs.fleet
        contents = None
        if req.resume is None:
            output_dir(req.runs_dir, "runs folder")
        else:
            contents = check_resume(req.resume, plan_hash=plan.hash, robot_ids=fleet.ids)
        if not req.no_guarantee:
            check_certificate(plan, inputs.plan_path)
        step, stood, cut_short = _where_stopped(contents)
        if not fleet.is_sim:  # real robots must answer, fit for the step they start with
            poses = None if stood is None else [(b.x_m, b.y_m, b.heading_rad) for b in stood]
            require_ready(preflight(fleet, plan, start_poses=poses, step=step))
        known = self._placement(inputs, step, stood)
        if known is None and cut_short and not fleet.is_sim:  # where the odometry said they stopped
            known = KnownStart(stood, f"where the robots stopped during step {step} (odometry)")
        return contents, known

    def _open_journal(self, inputs: _Inputs, contents) -> Journal:
        """The run folder: a new one (`contents` None), or the resumed one reopened."""
        from runtime.records.journal import Journal

        req, plan, fleet = self.request, inputs.plan, inputs.fleet
        if contents is None:
            journal = Journal.create(
                inputs.plan_path,
                plan_name=inputs.plan_path.stem,
                plan_hash=plan.hash,
                robot_ids=fleet.ids,
                root=req.runs_dir,
            )
        else:
            journal = Journal.open_resume(req.resume, plan_hash=plan.hash, robot_ids=fleet.ids)
        return journal

    def _placement(self, inputs: _Inputs, step: int, stood) -> KnownStart | None:
        """Robots on the wire with a rig: a fix of each before anything moves, refused
        (PlacementError, exit 2) unless each stands where step `step` needs it (`stood`: the
        poses the journal recorded; None: the plan's step 0). The fixes are the beliefs the
        executive starts from. In-process robots are placed by the session itself."""
        from runtime.closed_loop import measure_with_rig
        from runtime.execution.placement import placement_needs, require_placed
        from runtime.execution.run_start import KnownStart

        req, plan, fleet = self.request, inputs.plan, inputs.fleet
        if fleet.is_sim:
            return None
        if inputs.rig is None:
            if req.hooks.on_warning is not None:
                req.hooks.on_warning(
                    "placement not verified (no rig, no cameras): the robots are taken to stand "
                    + ("where the plan's step 0 starts" if stood is None else "where they stopped")
                )
            return None
        needs = placement_needs(plan, fleet, stood, step=step, contact_slack_m=req.contact_slack_m)
        report = measure_with_rig(plan, fleet, inputs.rig, needs)
        require_placed(report)
        return KnownStart(tuple(report.beliefs()), "where the cameras saw the robots")

    def _record_inputs(self, inputs: _Inputs, journal: Journal) -> None:
        """The session's fleet, rig and robots into the run folder (copies and a record)."""
        from runtime.records.session_inputs import save_inputs

        rig = None if inputs.rig is None else inputs.rig.source
        journal.record_inputs(save_inputs(journal.run_dir, journal.session, inputs.fleet, rig))

    def _catch_sigterm(self) -> None:
        """SIGTERM outside the executive's own handling still unwinds (closes files)."""
        if not _on_main_thread():
            return
        previous = signal.getsignal(signal.SIGTERM)
        signal.signal(signal.SIGTERM, _raise_terminated)
        self._stack.callback(
            signal.signal, signal.SIGTERM, previous if previous is not None else signal.SIG_DFL
        )

    # -- 3. to 6.: the run ---------------------------------------------------------------------
    def _drive(self, inputs: _Inputs, journal: Journal, known) -> RunOutcome:
        from runtime.events import EventStream, Progress
        from runtime.execution.executive import Executive

        req, plan, fleet = self.request, inputs.plan, inputs.fleet
        recorder = self._recorder(fleet, journal, inputs.rig)
        events = EventStream(time_s=recorder.time_s)
        journal.follow(events)
        recorder.follow(events)
        on_progress = req.hooks.on_progress
        if on_progress is not None:
            events.subscribe(
                lambda p: on_progress(p.steps_done, p.steps, p.first, p.elapsed_s), Progress
            )
        options = self._options(journal)
        sim = None
        if fleet.is_sim:
            sim = _start_sim(plan, journal.last, req.sim, recorder)
            self._stack.callback(sim.close)
            urls = sim.urls
            options = dataclasses.replace(options, **_sim_timing(fleet, req.sim.speed))
        else:
            urls = [r.url for r in fleet.robots]
        localizer = self._localizer(inputs, sim, recorder, events, journal)
        executive = Executive(
            plan,
            fleet,
            urls,
            events=events,
            resume_from=journal.last,
            run_dir=journal.run_dir,
            localizer=localizer,
            options=options,
            known_start=known,
        )
        if req.hooks.on_started is not None:
            req.hooks.on_started(executive, sim)
        result = asyncio.run(executive.run())
        journal.record_end(recorder.time_s(), result.state)
        self._ended = True
        summary = _summary(result, plan, journal, recorder.path, localizer, inputs.rig)
        summary["plan"] = str(inputs.plan_path)
        if req.no_guarantee:
            summary["no_guarantee"] = True
            summary["uncertified_steps"] = list(result.uncertified_steps)
        if sim is not None:
            _record_truth(sim, fleet, recorder, result, plan, summary)
        recorder.log_summary(_recorded_summary(summary, result))
        return RunOutcome(
            summary=summary, result=result, run_dir=journal.run_dir, rrd=recorder.path
        )

    def _recorder(self, fleet: Fleet, journal: Journal, rig: Rig | None) -> Recorder:
        from runtime.records.recorder import Recorder

        rrd = self.request.rrd
        recorder = Recorder(
            Path(rrd) if rrd is not None else journal.recording_path,
            run_name=journal.run_dir.name,
            robot_ids=fleet.ids,
            start_s=None if journal.session == 1 else time.monotonic() - journal.elapsed_s,
            start_step=journal.next_step(),
            stream_url=self.request.stream_url,
            camera_ids=[c.id for c in rig.cameras] if rig is not None else (),
        )
        self._stack.callback(recorder.close)
        return recorder

    def _options(self, journal: Journal) -> ExecutiveOptions:
        from runtime.execution.run_terms import ExecutiveOptions

        req = self.request
        return ExecutiveOptions(
            plan_name=journal.header.plan_name,  # the run's name, not that of its plan copy
            wait_reconnect_s=req.wait_reconnect_s,
            no_guarantee=req.no_guarantee,
            fix_attempts=req.fix_attempts,
            contact_slack_m=req.contact_slack_m,
        )

    def _localizer(self, inputs, sim, recorder, events, journal) -> Localizer | None:
        """The hooks' localizer, the IR-LED one over the rig's cameras, or None (open loop);
        closed with the session when it has a `close()`."""
        factory = self.request.hooks.localizer
        if factory is not None:
            localizer = factory(inputs.plan, inputs.fleet, sim)
        elif inputs.rig is not None:
            from runtime.closed_loop import build_closed_loop
            from runtime.records.camera_views import CameraViewLog

            views = CameraViewLog(recorder, journal.run_dir / "frames", self.request.keep_frames)
            localizer = build_closed_loop(
                inputs.plan,
                inputs.fleet,
                sim,
                inputs.rig,
                views=views,
                events=events,
                seed=self.request.sim.seed,
                rig_dir=journal.run_dir / "rig",
                bumps=self.request.camera_bumps,
            )
        else:
            return None
        close = getattr(localizer, "close", None)
        if callable(close):
            self._stack.callback(close)
        return localizer


def _where_stopped(contents) -> tuple[int, tuple[Belief, ...] | None, bool]:
    """The step a session starts with, where the journal says the robots stand (None: at the
    plan's step 0 starts) and whether that is where a step was cut short, from a resumed run's
    journal contents (None: a new run)."""
    if contents is not None and contents.stopped is not None:
        return contents.in_progress, tuple(contents.stopped), True
    if contents is None or contents.last is None:
        return 0, None, False
    return contents.last.step + 1, tuple(contents.last.beliefs), False


def _sim_timing(fleet: Fleet, speed: float | None) -> dict[str, float]:
    """The executive's poll period and motion time scale for a simulator at `speed` (None: as
    fast as it goes): polls no faster than MAX_SPEED_POLL_S of wall time, deadlines stretched
    for a simulator slower than real time."""
    heartbeat_s = fleet.timeouts.heartbeat_s
    if speed is None:
        return {"poll_s": MAX_SPEED_POLL_S, "time_scale": 1.0}
    return {
        "poll_s": min(heartbeat_s, max(MAX_SPEED_POLL_S, heartbeat_s / speed)),
        "time_scale": max(1.0, 1.0 / speed),
    }


def _summary(result: RunResult, plan: Plan, journal: Journal, rrd_path: Path, localizer, rig):
    """What `micad run --json` prints (see runtime/commands/run.py), without the simulation's
    errors."""
    from plans.step_counts import plan_step_counts
    from runtime.execution.task_state import TaskState

    summary: dict[str, Any] = {
        "state": result.state,
        "steps_done": result.steps_done,
        **plan_step_counts(plan).to_json(),
        "duration_s": round(result.duration_s, 3),
        "run_dir": str(journal.run_dir),
        "rrd": str(rrd_path),
        "max_disc_radius_m": round(result.max_disc_radius_m, 6),
        "closed_loop": localizer is not None,
        **({"rig": str(getattr(localizer, "rig_path", rig.source))} if rig is not None else {}),
        "guarantee_held": result.guarantee_held,
        "fixes": dict(result.fixes),
        "smallest_slack_margin_m": None
        if result.smallest_slack_margin_m is None
        else round(result.smallest_slack_margin_m, 6),
    }
    if result.state in (TaskState.PAUSED, TaskState.FAILED, TaskState.CANCELED):
        summary["reason"] = result.reason
    return summary


def _recorded_summary(summary: dict[str, Any], result: RunResult) -> dict[str, Any]:
    """The summary as the recording keeps it (with the session's own figures)."""
    return {
        **{k: v for k, v in summary.items() if k != "uncertified_steps"},
        "reason": result.reason,
        "first_step": result.first_step,
        "session_s": round(result.session_s, 3),
        **({"stop_latency_s": result.stop_latency_s} if result.stop_latency_s is not None else {}),
    }


def _record_truth(sim, fleet: Fleet, recorder: Recorder, result, plan: Plan, summary) -> None:
    """The simulator's resting ground truth, recorded, and the object's final error in
    `summary["sim"]`."""
    truth = wait_for_rest(sim)
    for rid, pose in zip(fleet.ids, truth.robot_poses):
        recorder.log_sim_robot(rid, pose)
    recorder.log_sim_object(truth.object_pose)
    error = object_error(result.state, truth.object_pose, plan, result.steps_done)
    if error is not None:
        summary["sim"] = error


def _start_sim(plan: Plan, last, settings: SimSettings, recorder: Recorder) -> SimulatedFleet:
    """The simulated world of the plan's scene: robots at steps[0] facing +x (or at the saved
    beliefs when resuming, the object at the last completed step's nominal pose), its ground
    truth recorded every GROUND_TRUTH_EVERY_S of simulated time."""
    from drivers.sim.fleet import SimulatedFleet
    from runtime.execution.run_start import START_HEADING_RAD

    if last is None:
        starts = [tuple(p) for p in plan.steps[0].robots]
        headings = [START_HEADING_RAD] * 3
        object_pose = None  # the scene's start
    else:
        starts = [(b.x_m, b.y_m) for b in last.beliefs]
        headings = [b.heading_rad for b in last.beliefs]
        object_pose = plan.steps[last.step].object
    sim = SimulatedFleet(
        plan.scene,
        starts,
        robot_headings_rad=headings,
        speed=settings.speed,
        seed=settings.seed,
        object_pose=object_pose,
    )
    ids = recorder.robot_ids

    def log_truth(truth) -> None:  # on the simulator's thread; the recorder is thread-safe
        recorder.log_sim_object(truth.object_pose)
        for rid, pose in zip(ids, truth.robot_poses):
            recorder.log_sim_robot(rid, pose)

    sim.on_ground_truth(log_truth, GROUND_TRUTH_EVERY_S)
    return sim.start()


def wait_for_rest(sim, timeout_s: float = REST_TIMEOUT_S):
    """The ground truth once nothing has moved for REST_SIM_S of simulated time (the object may
    still slide after the robots stop), or the latest after `timeout_s` of wall time."""
    deadline = time.monotonic() + timeout_s
    ref = sim.ground_truth()
    while time.monotonic() < deadline:
        time.sleep(0.01)  # polling the simulator's published snapshot
        now = sim.ground_truth()
        if now.sim_time_s - ref.sim_time_s >= REST_SIM_S:
            if _max_change(ref, now) <= REST_TOLERANCE:
                return now
            ref = now
    return sim.ground_truth()


def _max_change(a, b) -> float:
    poses = [(a.object_pose, b.object_pose)] + list(zip(a.robot_poses, b.robot_poses))
    return max(
        max(abs(p[0] - q[0]), abs(p[1] - q[1]), abs(math.remainder(p[2] - q[2], 2 * math.pi)))
        for p, q in poses
    )


def _raise_terminated(signum, frame):
    raise SystemExit(128 + signum)


def _on_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()
