"""`micad demo`: the main job on the simulated default (what `make demo` runs).

Runs `micad run` on the shipped example plan of the `lab` scene (`plans/examples/lab.yaml`, the
13 m path among chairs and pillars, made by `micad plan plans/scenes/lab.yaml -o
plans/examples/lab.yaml`) with three simulated Scouts and the lab's three simulated overhead
IR cameras (`plans/rigs/lab.yaml`) closing the loop, as fast as the simulator goes, then prints
the summary and how to look at the recording. `--plan open` runs the short open-floor plan.
"""

from __future__ import annotations

import argparse
import json
from importlib.resources import files
from pathlib import Path

from runtime.records.web_viewer import add_web_options

EXAMPLE_PLANS = ("lab", "open", "corridor")


def example_plan(name: str = "lab") -> Path:
    """The shipped example plan of scene `name`."""
    return Path(str(files("plans") / "examples" / f"{name}.yaml"))


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "demo",
        help="push the object 13 m through the simulated lab, closed loop, and record it",
        description="Run the shipped example plan of the lab scene (plans/examples/lab.yaml) on three "
        "simulated Scouts through the real driver, with the lab's simulated overhead cameras and "
        "the IR-LED localizer closing the loop; print the summary and how to open the "
        "recording. Same exit status as micad run.",
    )
    p.add_argument(
        "--plan",
        default="lab",
        choices=EXAMPLE_PLANS,
        help="which shipped example plan (default: lab)",
    )
    p.add_argument(
        "--speed",
        default=None,
        metavar="K|max",
        help="simulated seconds per wall second (default: max, as fast as possible; with "
        "--serve-web: 1, real time)",
    )
    p.add_argument(
        "--runs-dir",
        default="runs",
        metavar="DIR",
        help="where the run folder is made (default runs/)",
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    add_web_options(p, "the demonstration")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    import sys

    from plans.plan import PlanError
    from runtime.arguments import speed_factor
    from runtime.cli import run_status
    from runtime.records.web_viewer import live_view
    from runtime.run_output import ProgressBar, format_summary
    from runtime.session import RunHooks, RunRequest, SimSettings, run_plan

    plan = example_plan(args.plan)
    if not plan.is_file():
        raise PlanError(
            f"{plan}: the example plan is missing; make it with "
            f"`micad plan plans/scenes/{args.plan}.yaml -o {plan}`"
        )
    speed = speed_factor(args.speed or ("1" if args.serve_web else "max"))
    print(
        f"micad demo: running {plan} on three simulated Scouts, closed loop with the "
        f"simulated overhead cameras "
        f"({'as fast as possible' if speed is None else f'x{speed:g} real time'})",
        file=sys.stderr,
    )
    progress = ProgressBar(sys.stderr)
    with live_view(args, sys.stderr) as viewer:  # `view: URL` before anything moves
        outcome = run_plan(
            RunRequest(
                plan,
                closed_loop=True,
                runs_dir=args.runs_dir,
                sim=SimSettings(speed=speed, speed_given=True),
                hooks=RunHooks(on_progress=progress.update),
                stream_url=viewer.grpc_url if viewer is not None else None,
            )
        )
    progress.finish()
    if args.json:
        print(json.dumps(outcome.summary, indent=2))
        return run_status(outcome.result)
    print(format_summary(outcome, hints=False))
    rrd = outcome.summary["rrd"]
    print(
        f"\nLook at the run:\n  micad review {rrd}            # what happened, in text\n"
        f"  micad review {rrd} --open     # and the rerun viewer, when there is a display\n"
        f"  rerun {rrd}                    # the viewer directly (comes with rerun-sdk)"
    )
    return run_status(outcome.result)
