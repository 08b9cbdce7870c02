"""`micad verify PLAN.yaml [--json] [--jobs N]`: the plan's certificate from the brute-force judge,
judged afresh every time (no file on disk stands in for the judge)."""

from __future__ import annotations

import argparse
import json
import os
import sys

from runtime import arguments

#: Progress into a log file or pipe: a line every this many steps (and the last).
PROGRESS_EVERY = 10


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "verify",
        help="certify a plan: every step keeps the object caged and clear of obstacles",
        description="Check a plan with the brute-force capture judge (independent of the planner's "
        "MICaDs and CLEAR): its declared discs proven capture discs for its object and robot "
        "radius, targets inside their discs up to the margin, the object caged at the 8 "
        "corner configurations of every step, its envelope and the robots clear of obstacles. "
        "Exit 0 certified, 1 not certified (naming the refused disc field and the radius the "
        "geometry allows, or the first failing step), 2 unreadable plan.",
    )
    p.add_argument("plan", metavar="PLAN.yaml")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument(
        "--jobs",
        type=arguments.within("--jobs"),
        default=os.cpu_count() or 1,
        help="processes checking steps in parallel (default: one per CPU)",
    )
    p.add_argument(
        "--fleet",
        metavar="FLEET.yaml",
        default=None,
        help="name the robots by this fleet's ids (default: the built-in fleet's, scout-1..3)",
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from plans.plan import load_plan  # imported here: the CLI starts without the judge
    from plans.step_counts import plan_step_counts
    from plans.verify import verify_plan
    from runtime.progress_line import ProgressLine
    from runtime.robot_names import fleet_robot_ids, name_robots

    plan = load_plan(args.plan)
    ids = fleet_robot_ids(args.fleet)
    say = ProgressLine(sys.stderr)

    def progress(k: int, n: int) -> None:
        # every step on a terminal (redrawn in place); in a log every PROGRESS_EVERY-th and the last
        if say.tty or k % PROGRESS_EVERY == 0 or k == n - 1:
            say(f"\rverifying step {k} of steps 0..{n - 1}")

    show = None if args.json else progress
    cert = verify_plan(plan, workers=args.jobs, progress=show)
    say.end()
    counts = plan_step_counts(plan)
    reason = None if cert.reason is None else name_robots(cert.reason, ids)
    if args.json:
        print(
            json.dumps(
                {
                    "certified": cert.certified,
                    **counts.to_json(),
                    "steps_checked": cert.steps_checked,
                    "first_failure": cert.first_failure,
                    "reason": reason,
                }
            )
        )
    elif cert.certified:
        print(
            f"{args.plan}: certified: {counts.phrase()}; every step after step 0 (where the "
            "robots stand) checked: approaches clear, pushes and the grasp caged and clear at "
            "every corner configuration"
        )
    else:
        k = cert.first_failure
        where = "" if k is None else f"step {k} ({plan.steps[k].kind}): "
        print(f"{args.plan}: NOT certified ({counts.phrase()}): {where}{reason}")
    return 0 if cert.certified else 1
