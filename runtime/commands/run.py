"""`micad run PLAN.yaml`: drive three Scouts (simulated by default) through a plan and record it.

    micad run plans/examples/open.yaml --speed max
    micad run PLAN.yaml --fleet lab-fleet.yaml --wait-reconnect 10
    micad run PLAN.yaml --resume runs/20250304T050607Z-open

Without `--fleet` (or with a fleet whose robots are all `sim`) the simulated world of the plan's
scene is started in this process: three simulated Scouts on loopback TCP, robots at
`steps[0].robots` facing +x, the object at the scene's start; the executive drives them through
the real driver, exactly as it would drive hardware. When resuming such a run, the new simulated
robots are placed at the beliefs saved by the journal and the object at the nominal pose of the
last completed step. Only this command layer reads the simulator's ground truth: to record it
under `sim/` and to report the object's final error.

The guarantee (runtime/gating.py): before every step each robot's uncertainty disc must fit the
slack the plan certifies for it; a step that cannot be certified (even after asking the
localizer for fixes) is not driven: the run pauses before it, and a resume that still cannot
certify it does not move either. `--no-guarantee` is the only way past: it is printed on
stderr, recorded, and `guarantee_held` is then false for every uncertified step taken.

`--json` prints: state, steps_done, steps, duration_s, run_dir, rrd, max_disc_radius_m,
guarantee_held, fixes {asked, accepted, rejected, none}, smallest_slack_margin_m, reason (when
paused, failed or canceled), no_guarantee (when given) and, simulated, sim (final errors).

Exit status: 0 completed; 1 paused (guarantee not certifiable; resumable) or failed (a robot fault);
2 bad input (plan, fleet, journal, arguments), nothing connected; 128 + signal number when
canceled by Ctrl-C (130) or SIGTERM (143), every robot stopped.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from runtime import arguments
from runtime.final_error import format_object_error, object_error

EXIT_OK, EXIT_STOPPED, EXIT_INPUT = 0, 1, 2
#: Ground truth is logged every this many seconds of simulated time.
GROUND_TRUTH_EVERY_S = 0.2
#: Poll period (wall s) during motions when the simulator runs as fast as it can (each poll of
#: the three robots costs ~3 ms of recording; a shorter period starves the simulator).
MAX_SPEED_POLL_S = 0.01
#: The object counts as at rest when nothing moved by more than this (m, rad) over REST_SIM_S.
REST_TOLERANCE = 1e-4
REST_SIM_S = 0.2
REST_TIMEOUT_S = 5.0


NO_GUARANTEE_WARNING = (
    "micad run: --no-guarantee: steps whose uncertainty discs do not fit the plan's slack are "
    "taken anyway; the object may escape its cage; this is recorded in the run"
)


#: Where the certificates of the plans run from a runs folder are kept (by plan content hash).
CERTIFICATES_DIR = ".certificates"


def check_certificate(plan, plan_path, cache_dir: Path) -> None:
    """Refuse a plan whose certificate (plans/verify.py, the independent judge) fails: one line
    naming the step, exit 2. Computed once per plan content, then read from `cache_dir`."""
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


class RunArgumentError(ValueError):
    """A command-line argument that cannot be used (exit 2)."""

    exit_code = 2


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "run",
        help="drive three Scouts through a plan (simulated unless --fleet says otherwise)",
        description="Execute a plan: each step, every robot turns toward its target and drives straight to "
        "it, the three at once; the next step starts when all three have arrived. Keeps an "
        "uncertainty disc per robot and pauses past the fleet's hard cap. Records the run to "
        "rerun and journals every completed step so that --resume continues it. Exit status: "
        "0 completed, 1 paused or failed, 2 bad input, 130/143 canceled (Ctrl-C/SIGTERM).",
    )
    p.add_argument("plan", metavar="PLAN.yaml", help="plan file (micad-plan/1)")
    p.add_argument(
        "--fleet",
        metavar="FLEET.yaml",
        help="fleet file (micad-fleet/1); default: three simulated Scouts",
    )
    p.add_argument(
        "--speed",
        default=None,
        metavar="K|max",
        help="simulation only: simulated seconds per wall second (default 1), or 'max'",
    )
    p.add_argument(
        "--seed",
        type=arguments.seed,
        default=0,
        help="simulation only: seed of the odometry errors (default 0)",
    )
    p.add_argument(
        "--rrd", metavar="FILE", help="write the recording here instead of RUN_DIR/recording.rrd"
    )
    p.add_argument(
        "--resume",
        metavar="RUN_DIR",
        help="continue the run in RUN_DIR after its last completed step",
    )
    p.add_argument(
        "--runs-dir",
        default="runs",
        metavar="DIR",
        help="where run folders are made (default runs/)",
    )
    p.add_argument(
        "--wait-reconnect",
        type=float,
        default=None,
        metavar="S",
        help="on a robot that stops answering, pause and try to reconnect for S seconds "
        "(default: fail at once)",
    )
    p.add_argument(
        "--no-guarantee",
        action="store_true",
        help="take steps that cannot be certified (uncertainty disc past the plan's slack) "
        "instead of pausing before them; printed, recorded, and guarantee_held is then false",
    )
    p.add_argument(
        "--open-loop",
        action="store_true",
        help="no localizer: odometry only (to compare; the run pauses when the discs no longer fit)",
    )
    p.add_argument(
        "--rig",
        metavar="RIG.yaml",
        help="cameras and LED patterns for the fixes (micad-rig/1); default: the fleet file's "
        "`rig:`, or for simulated robots plans/rigs/<scene>.yaml",
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    speed = 1.0 if args.speed is None else _parse_speed(args.speed)
    if args.wait_reconnect is not None and not (
        args.wait_reconnect >= 0 and math.isfinite(args.wait_reconnect)
    ):
        raise RunArgumentError(f"--wait-reconnect {args.wait_reconnect}: expected seconds >= 0")
    if args.no_guarantee:
        print(NO_GUARANTEE_WARNING, file=sys.stderr)
    progress = ProgressBar(sys.stderr)
    outcome = execute_plan(
        args.plan,
        no_guarantee=args.no_guarantee,
        fleet_path=args.fleet,
        speed=speed,
        speed_given=args.speed is not None,
        seed=args.seed,
        rrd=args.rrd,
        resume=args.resume,
        runs_dir=args.runs_dir,
        wait_reconnect_s=args.wait_reconnect,
        on_progress=progress.update,
        closed_loop=not args.open_loop,
        rig_path=args.rig,
        on_warning=lambda text: print(f"micad run: warning: {text}", file=sys.stderr),
    )
    progress.finish()
    if args.json:
        print(json.dumps(outcome.summary, indent=2))
    else:
        print(format_summary(outcome))
    return outcome.exit_code


@dataclass(frozen=True)
class RunOutcome:
    """What `execute_plan` did: the printed summary, the executive's result, the exit status."""

    summary: dict[str, Any]
    result: Any  # runtime.executive.RunResult
    exit_code: int
    run_dir: Path
    rrd: Path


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
) -> RunOutcome:
    """Load, check, run and summarise a plan (what `micad run` does, for the demo and benchmarks).

    Input errors (plan, fleet, journal) raise before any robot or simulator is started.
    `fleet` (a Fleet) overrides `fleet_path`; `on_started(executive, sim_fleet_or_None)` is called
    when everything is set up, just before the executive runs (tests inject faults through it).

    `localizer`: anything with `async fix(robot_id, since_s) -> Fix | None` (runtime/localizer.py),
    or a callable `localizer(plan, fleet, sim)` returning one (called once the simulated fleet,
    if any, is running, e.g. to open simulated cameras on it); None: open loop. A localizer with a
    `close()` method is closed when the run ends. `no_guarantee`, `fix_attempts` and
    `contact_slack_m` go to the executive (runtime/gating.py, plans/slack.py).

    `closed_loop` (with no `localizer`): fixes from the IR-LED localizer over the cameras of
    `rig_path`, the fleet's rig or, simulated, the scene's shipped rig (runtime/closed_loop.py);
    with no rig at all the run is open loop and `on_warning` is told why.
    """
    from plans.plan import load_plan
    from runtime.config import default_fleet, load_fleet
    from runtime.journal import Journal

    plan = load_plan(plan_path)  # PlanError: one line, exit 2, nothing connected
    if fleet is None:
        fleet = load_fleet(fleet_path) if fleet_path is not None else default_fleet()
    fleet.budget_for(plan.margin_m)  # FleetError when the hard cap is below the plan's margin
    if not fleet.is_sim and speed_given:
        raise RunArgumentError(
            f"--speed applies to the simulator only; {fleet.source} drives real robots"
        )
    plan_name = Path(plan_path).stem
    rig = None  # the loaded rig (calibration.rig.Rig) of a closed loop
    if closed_loop and localizer is None:
        from runtime.closed_loop import load_rig_for, rig_for_run

        found = rig_for_run(plan, fleet, rig_path)
        if found is None:
            if on_warning is not None:
                on_warning(
                    f"{fleet.source} names no rig (rig: RIG.yaml) and --rig was not given: "
                    "running open loop, no fixes"
                )
        else:  # a bad rig is bad input: one line, exit 2, before anything starts
            rig = load_rig_for(fleet, found)
    from plans.fields import output_dir
    from runtime.preflight import preflight, require_ready

    if rrd is not None:
        output_dir(Path(rrd).parent, "folder of the recording")
    # Every input and every robot is checked before anything moves: a resume's journal first
    # (cheap), then the plan's certificate (cached by plan content hash beside the run folders),
    # then real robots (pre-flight). A run that never started leaves no run folder behind.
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
                require_ready(preflight(fleet, plan, start_poses=poses))
        except BaseException:
            journal.close()
            raise
    else:
        runs = output_dir(runs_dir, "runs folder")
        if not no_guarantee:
            check_certificate(plan, plan_path, runs / CERTIFICATES_DIR)
        if not fleet.is_sim:
            require_ready(preflight(fleet, plan))
        journal = Journal.create(
            plan_path, plan_name=plan_name, plan_hash=plan.hash, robot_ids=fleet.ids, root=runs_dir
        )
    previous_term = signal.getsignal(signal.SIGTERM)
    if (
        sys_main_thread()
    ):  # SIGTERM outside the executive's own handling still unwinds (closes files)
        signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        outcome = _execute(
            plan,
            fleet,
            journal,
            plan_name=plan_name,
            speed=speed,
            seed=seed,
            rrd=rrd,
            wait_reconnect_s=wait_reconnect_s,
            on_progress=on_progress,
            localizer=localizer,
            rig=rig,
            on_started=on_started,
            guarantee={
                "no_guarantee": no_guarantee,
                "fix_attempts": fix_attempts,
                "contact_slack_m": contact_slack_m,
            },
        )
        outcome.summary["plan"] = str(plan_path)  # what a resume names
        return outcome
    finally:
        journal.close()
        if sys_main_thread():
            signal.signal(
                signal.SIGTERM, previous_term if previous_term is not None else signal.SIG_DFL
            )


def _execute(
    plan,
    fleet,
    journal,
    *,
    plan_name,
    speed,
    seed,
    rrd,
    wait_reconnect_s,
    on_progress,
    localizer,
    rig,
    on_started,
    guarantee,
) -> RunOutcome:
    from runtime.executive import Executive
    from runtime.recorder import Recorder

    last = journal.last
    rrd_path = Path(rrd) if rrd is not None else journal.recording_path
    start_s = None if last is None else time.monotonic() - last.time_s
    recorder = Recorder(
        rrd_path, run_name=journal.run_dir.name, robot_ids=fleet.ids, start_s=start_s
    )
    sim = None
    try:
        if fleet.is_sim:
            sim = _start_sim(plan, fleet, last, speed=speed, seed=seed, recorder=recorder)
            urls = sim.urls
            poll_s = (
                MAX_SPEED_POLL_S
                if speed is None
                else min(
                    fleet.timeouts.heartbeat_s,
                    max(MAX_SPEED_POLL_S, fleet.timeouts.heartbeat_s / speed),
                )
            )
            time_scale = 1.0 if speed is None else max(1.0, 1.0 / speed)
        else:
            urls = [r.url for r in fleet.robots]
            poll_s, time_scale = None, 1.0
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
                seed=seed,
            )
        executive = Executive(
            plan,
            fleet,
            urls,
            journal=journal,
            recorder=recorder,
            localizer=localizer,
            **guarantee,
            plan_name=plan_name,
            wait_reconnect_s=wait_reconnect_s,
            poll_s=poll_s,
            time_scale=time_scale,
            on_progress=on_progress,
        )
        if on_started is not None:
            on_started(executive, sim)
        result = asyncio.run(executive.run())
        summary: dict[str, Any] = {
            "state": result.state,
            "steps_done": result.steps_done,
            "steps": result.steps,
            "duration_s": round(result.duration_s, 3),
            "run_dir": str(journal.run_dir),
            "rrd": str(rrd_path),
            "max_disc_radius_m": round(result.max_disc_radius_m, 6),
            "closed_loop": localizer is not None,
            **({"rig": rig.source} if rig is not None else {}),
            "guarantee_held": result.guarantee_held,
            "fixes": dict(result.fixes),
            "smallest_slack_margin_m": None
            if result.smallest_slack_margin_m is None
            else round(result.smallest_slack_margin_m, 6),
        }
        if result.state in ("paused", "failed", "canceled"):
            summary["reason"] = result.reason
        if guarantee["no_guarantee"]:
            summary["no_guarantee"] = True
            summary["uncertified_steps"] = list(result.uncertified_steps)
        if sim is not None:
            truth = wait_for_rest(sim)
            for rid, pose in zip(
                fleet.ids, truth.robot_poses
            ):  # the resting truth, for the recording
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
    return RunOutcome(
        summary=summary,
        result=result,
        exit_code=exit_code(result),
        run_dir=journal.run_dir,
        rrd=rrd_path,
    )


def _start_sim(plan, fleet, last, *, speed, seed, recorder):
    """The simulated world of the plan's scene: robots at steps[0] facing +x (or at the saved
    beliefs when resuming, the object at the last completed step's nominal pose)."""
    from drivers.sim.fleet import SimulatedFleet
    from runtime.executive import START_HEADING_RAD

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


def exit_code(result) -> int:
    if result.state == "completed":
        return EXIT_OK
    if result.state == "canceled" and result.signal is not None:
        return 128 + int(result.signal)
    return EXIT_STOPPED


def format_summary(outcome: RunOutcome, *, hints: bool = True) -> str:
    s, r = outcome.summary, outcome.result
    lines = [
        f"state:      {s['state']}: {r.reason}",
        f"steps:      {s['steps_done']}/{s['steps']} done"
        + (f" (this session from step {r.first_step})" if r.first_step else ""),
        f"duration:   {s['duration_s']:.1f} s (this session {r.session_s:.1f} s of wall time)",
        f"max disc:   {s['max_disc_radius_m']:.4f} m",
        "loop:       "
        + (
            f"closed, fixes from the cameras of {s['rig']}"
            if s.get("closed_loop") and "rig" in s
            else "closed (a given localizer)"
            if s.get("closed_loop")
            else "open (odometry only)"
        ),
        f"guarantee:  {'held' if s['guarantee_held'] else 'NOT held (--no-guarantee)'} at every "
        f"executed step; smallest slack margin {_m(s['smallest_slack_margin_m'])}",
        "fixes:      " + ", ".join(f"{k} {v}" for k, v in s["fixes"].items()),
        f"run folder: {s['run_dir']}",
        f"recording:  {s['rrd']}",
    ]
    error = format_object_error(s.get("sim"))
    if error is not None:
        lines.append(f"simulation: {error}")
    if s["state"] in ("paused", "failed", "canceled"):
        lines.append(f"resume:     micad run {s.get('plan', 'PLAN.yaml')} --resume {s['run_dir']}")
    if hints:
        lines.append(f"review:     micad review {s['rrd']}   (viewer: rerun {s['rrd']})")
    return "\n".join(lines)


class ProgressBar:
    """`step k/n [#####.....] elapsed 12.3 s ETA 4.5 s` on a terminal (redrawn in place), or a
    line every few seconds into a file or pipe."""

    WIDTH = 24
    EVERY_S = 2.0

    def __init__(self, stream: TextIO):
        self.stream = stream
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self._last_print = -math.inf
        self._shown = False
        self._line = ""

    def update(self, done: int, steps: int, first: int, elapsed_s: float) -> None:
        rate_steps = done - first
        eta = elapsed_s / rate_steps * (steps - done) if rate_steps > 0 else float("nan")
        filled = int(self.WIDTH * done / steps) if steps else self.WIDTH
        eta_text = f"{eta:.1f} s" if math.isfinite(eta) else "?"
        self._line = (
            f"step {done}/{steps} [{'#' * filled}{'.' * (self.WIDTH - filled)}] "
            f"elapsed {elapsed_s:.1f} s ETA {eta_text}"
        )
        now = time.monotonic()
        if self.tty:
            self.stream.write("\r" + self._line)
            self.stream.flush()
            self._shown = True
        elif now - self._last_print >= self.EVERY_S or done == steps:
            self.stream.write(self._line + "\n")
            self.stream.flush()
            self._last_print = now

    def finish(self) -> None:
        if self.tty and self._shown:
            self.stream.write("\n")
            self.stream.flush()


def _m(value) -> str:
    """Metres shown in millimetres: slack margins are a few of them, or a fraction of one."""
    return "-" if value is None else f"{value * 1000:.2f} mm"


def _parse_speed(text: str) -> float | None:
    from runtime.commands.sim import SimArgumentError, parse_speed

    try:
        return parse_speed(text)
    except SimArgumentError as exc:
        raise RunArgumentError(str(exc)) from None


def _raise_terminated(signum, frame):
    raise SystemExit(128 + signum)


def sys_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()
