"""The run session: one plan driven from its files to its summary (what `micad run` does).

    outcome = execute_plan("plans/examples/open.yaml", speed=None, runs_dir="runs")
    outcome.result.state, outcome.summary["steps_done"], outcome.run_dir, outcome.rrd

The life cycle, in order:

1. inputs: the plan, the fleet (`--fleet`, or three simulated Scouts), the rig of a closed loop
   (runtime/closed_loop.py); each refused in one line (exit 2 through runtime/cli.py) before
   anything is started;
2. checks before anything moves: a resume's journal first (cheap), then the plan's certificate
   (plans/verify.py, cached by plan content hash beside the run folders), then real robots
   (runtime/execution/preflight.py). A run that never started leaves no run folder behind;
3. the run folder and its journal (runtime/records/journal.py), the recording (runtime/records/recorder.py),
   and the run's event stream (runtime/events.py) they both follow: the journal first, so a
   completed step is durable before the recording shows it; `on_progress` follows it too;
4. a simulated fleet (all `sim` robots): the plan's scene is started in this process, three
   simulated Scouts on loopback TCP at `steps[0].robots` facing +x (or, resuming, at the beliefs
   the journal saved, the object at the last completed step's nominal pose). The executive
   drives them through the real driver, exactly as it would drive hardware. Only this module
   reads the simulator's ground truth: to record it under `sim/` and to measure the object's
   final error;
5. the localizer (a given one, or the IR-LED localizer over the rig's cameras), the executive
   (runtime/execution/executive.py) and its run;
6. the summary (`RunOutcome.summary`, what `micad run --json` prints), recorded too; then
   everything is closed on every exit path: localizer, simulator, recording, journal.
"""

from __future__ import annotations

import asyncio
import math
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from runtime.records.final_error import object_error

#: Ground truth is logged every this many seconds of simulated time.
GROUND_TRUTH_EVERY_S = 0.2
#: Poll period (wall s) during motions when the simulator runs as fast as it can (each poll of
#: the three robots costs ~3 ms of recording; a shorter period starves the simulator).
MAX_SPEED_POLL_S = 0.01
#: The object counts as at rest when nothing moved by more than this (m, rad) over REST_SIM_S.
REST_TOLERANCE = 1e-4
REST_SIM_S = 0.2
REST_TIMEOUT_S = 5.0
#: Where the certificates of the plans run from a runs folder are kept (by plan content hash).
CERTIFICATES_DIR = ".certificates"


@dataclass(frozen=True)
class RunOutcome:
    """What `execute_plan` did: the summary (plain JSON values), the executive's result
    (`runtime.execution.executive.RunResult`), the run folder and the recording. Its exit status is
    `runtime.cli.run_status(outcome.result)`."""

    summary: dict[str, Any]
    result: Any
    run_dir: Path
    rrd: Path


def check_certificate(plan, plan_path, cache_dir: Path) -> None:
    """Refuse a plan whose certificate (plans/verify.py, the independent judge) fails: one line
    naming the step (PlanError). Computed once per plan content, then read from `cache_dir`."""
    import os

    from plans.plan import PlanError
    from plans.verify import verify_plan_cached

    cert = verify_plan_cached(plan, cache_dir, workers=min(2, os.cpu_count() or 1))
    if not cert.certified:
        raise PlanError(
            f"{plan_path}: step {cert.first_failure}: not certified ({cert.reason}); micad run "
            f"refuses a plan whose certificate fails (`micad verify {plan_path}` says why; "
            "--no-guarantee runs it anyway)"
        )


def execute_plan(
    plan_path: str | Path,
    *,
    fleet_path: str | Path | None = None,
    speed: float | None = 1.0,
    speed_given: bool = False,
    seed: int = 0,
    rrd: str | Path | None = None,
    resume: str | Path | None = None,
    runs_dir: str | Path = "runs",
    wait_reconnect_s: float | None = None,
    on_progress: Callable | None = None,
    localizer=None,
    fleet=None,
    on_started: Callable[[Any, Any], None] | None = None,
    no_guarantee: bool = False,
    fix_attempts: int = 2,
    contact_slack_m: float | None = None,
    closed_loop: bool = False,
    rig_path: str | Path | None = None,
    on_warning: Callable[[str], None] | None = None,
    keep_frames: str = "all",
) -> RunOutcome:
    """Load, check, run and summarise a plan (the module docstring has the order).

    `speed`: simulated seconds per wall second, None as fast as possible (simulation only;
    `speed_given` says the caller asked for it, which real robots refuse); `seed`: the
    simulator's odometry errors; `rrd`: the recording's path (default RUN_DIR/recording.rrd);
    `resume`: a run folder to continue; `runs_dir`: where new run folders are made;
    `wait_reconnect_s`: on a lost robot, pause and try to reconnect this long.

    Input errors (plan, fleet, journal, rig, arguments) raise before any robot or simulator is
    started. `fleet` (a Fleet) overrides `fleet_path`; `on_started(executive, sim_fleet_or_None)`
    is called when everything is set up, just before the executive runs (tests inject faults
    through it); `on_progress(done, steps, first, elapsed_s)` after every completed step.

    `localizer`: anything with `async fix(robot_id, since_s) -> Fix | None` (runtime/localization/localizer.py),
    or a callable `localizer(plan, fleet, sim)` returning one (called once the simulated fleet,
    if any, is running, e.g. to open simulated cameras on it); None: open loop. A localizer with a
    `close()` method is closed when the run ends. `no_guarantee`, `fix_attempts` and
    `contact_slack_m` go to the executive (runtime/execution/gating.py, plans/slack.py).

    `closed_loop` (with no `localizer`): fixes from the IR-LED localizer over the cameras of
    `rig_path`, the fleet's rig or, simulated, the scene's shipped rig (runtime/closed_loop.py:
    simulated over a shipped rig, its cameras calibrated for `seed` into RUN_DIR/rig/); with no
    rig at all the run is open loop and `on_warning` is told why. `keep_frames` (all, fixes,
    none): which frame sets go to RUN_DIR/frames; a run the disk cannot hold is refused.
    """
    from plans.fields import output_dir
    from plans.plan import load_plan
    from runtime.arguments import UsageError
    from runtime.config import default_fleet, load_fleet
    from runtime.execution.preflight import preflight, require_ready
    from runtime.execution.run_terms import ExecutiveOptions
    from runtime.records.journal import Journal

    plan = load_plan(plan_path)  # PlanError: one line, exit 2, nothing connected
    if fleet is None:
        fleet = load_fleet(fleet_path) if fleet_path is not None else default_fleet()
    fleet.budget_for(plan.margin_m)  # FleetError when the hard cap is below the plan's margin
    if not fleet.is_sim and speed_given:
        raise UsageError(
            f"--speed applies to the simulator only; {fleet.source} drives real robots"
        )
    plan_name = Path(plan_path).stem
    rig = None  # the loaded rig (calibration.rig.Rig) of a closed loop
    if closed_loop and localizer is None:
        rig = _rig_of(plan, fleet, rig_path, on_warning)
    if rig is not None:
        from runtime.records.camera_views import check_free_disk

        check_free_disk(Path(resume).parent if resume else Path(runs_dir), plan, rig, keep_frames)
    if rrd is not None:
        output_dir(Path(rrd).parent, "folder of the recording")
    if resume is not None:
        journal = Journal.open_resume(resume, plan_hash=plan.hash, robot_ids=fleet.ids)
        try:
            if not no_guarantee:
                check_certificate(plan, plan_path, Path(resume).parent / CERTIFICATES_DIR)
            if not fleet.is_sim:  # real robots must answer, and stand where the journal left them
                last = journal.last
                poses = (
                    None if last is None else [(b.x_m, b.y_m, b.heading_rad) for b in last.beliefs]
                )
                start = 0 if last is None else last.step + 1  # at the object after a grasp
                require_ready(preflight(fleet, plan, start_poses=poses, start_step=start))
        except BaseException:
            journal.close()
            raise
        plan_name = journal.header.plan_name  # the run's name, not that of its plan copy
    else:
        runs = output_dir(runs_dir, "runs folder")
        if not no_guarantee:
            check_certificate(plan, plan_path, runs / CERTIFICATES_DIR)
        if not fleet.is_sim:
            require_ready(preflight(fleet, plan))
        journal = Journal.create(
            plan_path, plan_name=plan_name, plan_hash=plan.hash, robot_ids=fleet.ids, root=runs_dir
        )
    options = ExecutiveOptions(
        plan_name=plan_name,
        wait_reconnect_s=wait_reconnect_s,
        no_guarantee=no_guarantee,
        fix_attempts=fix_attempts,
        contact_slack_m=contact_slack_m,
    )
    previous_term = signal.getsignal(signal.SIGTERM)
    if (
        _on_main_thread()
    ):  # SIGTERM outside the executive's own handling still unwinds (closes files)
        signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        outcome = _execute(
            plan,
            fleet,
            journal,
            options,
            speed=speed,
            seed=seed,
            rrd=rrd,
            on_progress=on_progress,
            localizer=localizer,
            rig=rig,
            on_started=on_started,
            keep_frames=keep_frames,
        )
        outcome.summary["plan"] = str(plan_path)  # what a resume names
        return outcome
    finally:
        journal.close()
        if _on_main_thread():
            signal.signal(
                signal.SIGTERM, previous_term if previous_term is not None else signal.SIG_DFL
            )


def _rig_of(plan, fleet, rig_path, on_warning):
    """The rig a closed loop uses (loaded and checked against the fleet: a bad rig is bad input,
    one line, before anything starts), or None, and `on_warning` says the run is open loop."""
    from runtime.closed_loop import load_rig_for, rig_for_run

    found = rig_for_run(plan, fleet, rig_path)
    if found is None:
        if on_warning is not None:
            on_warning(
                f"{fleet.source} names no rig (rig: RIG.yaml) and --rig was not given: "
                "running open loop, no fixes"
            )
        return None
    return load_rig_for(fleet, found)


def _execute(
    plan,
    fleet,
    journal,
    options,
    *,
    speed,
    seed,
    rrd,
    on_progress,
    localizer,
    rig,
    on_started,
    keep_frames="all",
) -> RunOutcome:
    """Steps 3 to 6 of the life cycle, once the inputs are checked and the journal is open."""
    import dataclasses

    from runtime.events import EventStream, Progress
    from runtime.execution.executive import Executive
    from runtime.records.recorder import Recorder

    last = journal.last
    rrd_path = Path(rrd) if rrd is not None else journal.recording_path
    start_s = None if journal.session == 1 else time.monotonic() - journal.elapsed_s
    recorder = Recorder(
        rrd_path,
        run_name=journal.run_dir.name,
        robot_ids=fleet.ids,
        start_s=start_s,
        start_step=journal.next_step(),
    )
    events = EventStream(time_s=recorder.time_s)
    journal.follow(events)
    recorder.follow(events)
    if on_progress is not None:
        events.subscribe(
            lambda p: on_progress(p.steps_done, p.steps, p.first, p.elapsed_s), Progress
        )
    sim = None
    try:
        if fleet.is_sim:
            sim = _start_sim(plan, fleet, last, speed=speed, seed=seed, recorder=recorder)
            urls = sim.urls
            options = dataclasses.replace(options, **_sim_timing(fleet, speed))
        else:
            urls = [r.url for r in fleet.robots]
        if localizer is not None and (isinstance(localizer, type) or not hasattr(localizer, "fix")):
            localizer = localizer(plan, fleet, sim)  # a factory (or a class): build it now
        elif localizer is None and rig is not None:
            from runtime.closed_loop import build_closed_loop

            localizer = build_closed_loop(
                plan,
                fleet,
                sim,
                rig,
                recorder=recorder,
                frames_dir=journal.run_dir / "frames",
                events=events,
                seed=seed,
                rig_dir=journal.run_dir / "rig",
                keep_frames=keep_frames,
            )
        executive = Executive(
            plan,
            fleet,
            urls,
            events=events,
            resume_from=last,
            run_dir=journal.run_dir,
            localizer=localizer,
            options=options,
        )
        if on_started is not None:
            on_started(executive, sim)
        result = asyncio.run(executive.run())
        journal.record_end(recorder.time_s(), result.state)
        summary = _summary(result, plan, journal, rrd_path, localizer, rig, options.no_guarantee)
        if sim is not None:
            truth = wait_for_rest(sim)
            for rid, pose in zip(fleet.ids, truth.robot_poses):  # the resting truth, recorded
                recorder.log_sim_robot(rid, pose)
            recorder.log_sim_object(truth.object_pose)
            error = object_error(result.state, truth.object_pose, plan, result.steps_done)
            if error is not None:
                summary["sim"] = error
        recorder.log_summary(
            {
                **{k: v for k, v in summary.items() if k != "uncertified_steps"},
                "reason": result.reason,
                "first_step": result.first_step,
                "session_s": round(result.session_s, 3),
                **(
                    {"stop_latency_s": result.stop_latency_s}
                    if result.stop_latency_s is not None
                    else {}
                ),
            }
        )
    finally:
        try:
            close = getattr(localizer, "close", None)
            if callable(close):
                close()
        finally:
            try:
                if sim is not None:
                    sim.close()
            finally:
                recorder.close()
    return RunOutcome(summary=summary, result=result, run_dir=journal.run_dir, rrd=rrd_path)


def _sim_timing(fleet, speed: float | None) -> dict[str, float]:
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


def _summary(result, plan, journal, rrd_path: Path, localizer, rig, no_guarantee: bool) -> dict:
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
    if no_guarantee:
        summary["no_guarantee"] = True
        summary["uncertified_steps"] = list(result.uncertified_steps)
    return summary


def _start_sim(plan, fleet, last, *, speed, seed, recorder):
    """The simulated world of the plan's scene: robots at steps[0] facing +x (or at the saved
    beliefs when resuming, the object at the last completed step's nominal pose), its ground
    truth recorded every GROUND_TRUTH_EVERY_S of simulated time."""
    from drivers.sim.fleet import SimulatedFleet
    from runtime.execution.executive import START_HEADING_RAD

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
        speed=speed,
        seed=seed,
        object_pose=object_pose,
    )
    ids = fleet.ids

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
