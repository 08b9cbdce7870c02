"""`micad demo`: the main job on the simulated default (what `make demo` runs).

Runs `micad run` on the shipped example plan of the `open` scene (`plans/examples/open.yaml`,
made by `micad plan plans/scenes/open.yaml -o plans/examples/open.yaml`) with three simulated
Scouts, as fast as the simulator goes, then prints the summary and how to look at the recording.
"""

from __future__ import annotations

import argparse
import json
from importlib.resources import files
from pathlib import Path

from plans.plan import PlanError

EXAMPLE_PLAN = "open.yaml"


def example_plan() -> Path:
    """The shipped example plan of the `open` scene."""
    return Path(str(files("plans") / "examples" / EXAMPLE_PLAN))


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "demo",
        help="run the example plan on three simulated Scouts and record it",
        description="Run the shipped example plan of the open scene (plans/examples/open.yaml) on three "
        "simulated Scouts through the real driver, print the summary and how to open the "
        "recording. Same exit status as micad run.",
    )
    p.add_argument(
        "--speed",
        default="max",
        metavar="K|max",
        help="simulated seconds per wall second (default: max, as fast as possible)",
    )
    p.add_argument(
        "--runs-dir",
        default="runs",
        metavar="DIR",
        help="where the run folder is made (default runs/)",
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    import sys

    from runtime.commands.run import ProgressBar, _parse_speed, execute_plan, format_summary

    plan = example_plan()
    if not plan.is_file():
        raise PlanError(
            f"{plan}: the example plan is missing; make it with "
            f"`micad plan plans/scenes/open.yaml -o {plan}`"
        )
    speed = _parse_speed(args.speed)
    print(
        f"micad demo: running {plan} on three simulated Scouts "
        f"({'as fast as possible' if speed is None else f'x{speed:g} real time'})",
        file=sys.stderr,
    )
    progress = ProgressBar(sys.stderr)
    outcome = execute_plan(
        plan, speed=speed, speed_given=True, runs_dir=args.runs_dir, on_progress=progress.update
    )
    progress.finish()
    if args.json:
        print(json.dumps(outcome.summary, indent=2))
        return outcome.exit_code
    print(format_summary(outcome, hints=False))
    rrd = outcome.summary["rrd"]
    print(
        f"\nLook at the run:\n  micad review {rrd}            # what happened, in text\n"
        f"  micad review {rrd} --open     # and the rerun viewer, when there is a display\n"
        f"  rerun {rrd}                    # the viewer directly (comes with rerun-sdk)"
    )
    return outcome.exit_code
