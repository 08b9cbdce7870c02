"""`micad run PLAN.yaml`: drive three Scouts (simulated by default) through a plan and record it.

    micad run plans/examples/open.yaml --speed max
    micad run PLAN.yaml --fleet lab-fleet.yaml --wait-reconnect 10
    micad run --resume runs/20250304T050607Z-open

This command parses the arguments and prints; the run itself, from the files to the summary, is
the session's (runtime/session.py): without `--fleet` (or with a fleet whose robots are all
`sim`) the simulated world of the plan's scene is started in this process and the executive
drives it through the real driver, exactly as it would drive hardware.

The guarantee (runtime/execution/gating.py): before every step each robot's uncertainty disc must fit the
slack the plan certifies for it; a step that cannot be certified (even after asking the
localizer for fixes) is not driven: the run pauses before it, and a resume that still cannot
certify it does not move either. `--no-guarantee` is the only way past: it is printed on
stderr, recorded, and `guarantee_held` is then false for every uncertified step taken.

`--json` prints: state, steps_done, steps, duration_s, run_dir, rrd, max_disc_radius_m,
guarantee_held, fixes {asked, accepted, rejected, none}, smallest_slack_margin_m, reason (when
paused, failed or canceled), no_guarantee (when given) and, simulated, sim (final errors).

Exit status (runtime/cli.py): 0 completed; 1 paused (guarantee not certifiable; resumable) or
failed (a robot fault); 2 bad input (plan, fleet, journal, arguments), nothing connected;
128 + signal number when canceled by Ctrl-C (130) or SIGTERM (143), every robot stopped.
"""

from __future__ import annotations

import argparse
import json
import sys

from runtime import arguments
from runtime.records.web_viewer import add_web_options

NO_GUARANTEE_WARNING = (
    "micad run: --no-guarantee: steps whose uncertainty discs do not fit the plan's slack are "
    "taken anyway; the object may escape its cage; this is recorded in the run"
)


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
    p.add_argument(
        "plan",
        metavar="PLAN.yaml",
        nargs="?",
        help="plan file (micad-plan/1); with --resume optional (given, it must be the run's plan)",
    )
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
        help="continue the run in RUN_DIR after its last completed step, with the run's plan, "
        "fleet and rig (a --rig with the same cameras may update their calibrations)",
    )
    p.add_argument(
        "--runs-dir",
        default="runs",
        metavar="DIR",
        help="where run folders are made (default runs/)",
    )
    p.add_argument(
        "--wait-reconnect",
        type=arguments.within("--wait-reconnect"),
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
    arguments.add_bump_camera(p)
    p.add_argument(
        "--keep-frames",
        choices=("all", "fixes", "none"),
        default="all",
        help="which camera frame sets go losslessly to RUN_DIR/frames for `micad localize`: all "
        "the localizer used (default), only those that gave a fix, or none",
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    add_web_options(p)
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from runtime.cli import run_status
    from runtime.execution.run_sigint import RunInterrupted
    from runtime.records.web_viewer import live_view
    from runtime.run_output import ProgressBar, format_summary, resume_line

    speed = 1.0 if args.speed is None else arguments.speed_factor(args.speed)
    if args.no_guarantee:
        print(NO_GUARANTEE_WARNING, file=sys.stderr)
    progress = ProgressBar(sys.stderr)
    try:
        with live_view(args, sys.stderr) as viewer:  # `view: URL` before anything moves
            outcome = _run_plan(args, speed, viewer, progress)
    except RunInterrupted as exc:  # Ctrl-C while no robot moves (runtime/execution/run_sigint.py)
        progress.finish()
        if exc.run_dir is not None:
            reason = "interrupted by SIGINT (Ctrl-C) while no robot was driving"
            summary = {"state": "canceled", "reason": reason, "run_dir": str(exc.run_dir)}
            print(
                json.dumps(summary, indent=2)
                if args.json
                else f"state:      canceled: {reason}\nrun folder: {exc.run_dir}\n"
                + resume_line(exc.run_dir),
                flush=True,
            )
        raise
    progress.finish()
    if args.json:
        print(json.dumps(outcome.summary, indent=2))
    else:
        print(format_summary(outcome))
    return run_status(outcome.result)


def _run_plan(args: argparse.Namespace, speed: float, viewer, progress):
    from runtime.session import RunHooks, RunRequest, SimSettings, run_plan

    return run_plan(
        RunRequest(
            args.plan,
            fleet_path=args.fleet,
            rig_path=args.rig,
            closed_loop=not args.open_loop,
            resume=args.resume,
            runs_dir=args.runs_dir,
            rrd=args.rrd,
            sim=SimSettings(speed=speed, speed_given=args.speed is not None, seed=args.seed),
            wait_reconnect_s=args.wait_reconnect,
            no_guarantee=args.no_guarantee,
            hooks=RunHooks(
                on_progress=progress.update,
                on_warning=lambda text: print(f"micad run: warning: {text}", file=sys.stderr),
            ),
            camera_bumps=tuple(args.bump_camera),
            stream_url=viewer.grpc_url if viewer is not None else None,
            keep_frames=args.keep_frames,
        )
    )
