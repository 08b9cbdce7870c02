"""`micad verify PLAN.yaml [--json] [--jobs N] [--cache DIR]`: the plan's certificate from the
brute-force judge (with --cache: reused when the same judge already judged the same content)."""

from __future__ import annotations

import argparse
import json
import os
import sys

from runtime import arguments


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "verify",
        help="certify a plan: every step keeps the object caged and clear of obstacles",
        description="Check every step of a plan with the brute-force capture judge (independent of the "
        "planner's CLEAR): targets inside their discs up to the margin, the object caged at the 8 "
        "corner configurations of every step, its envelope and the robots clear of obstacles. "
        "Exit 0 certified, 1 not certified (naming the first failing step), 2 unreadable plan.",
    )
    p.add_argument("plan", metavar="PLAN.yaml")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument(
        "--jobs",
        type=arguments.positive_int,
        default=os.cpu_count() or 1,
        help="processes checking steps in parallel (default: one per CPU)",
    )
    p.add_argument(
        "--cache",
        metavar="DIR",
        default=None,
        help="reuse / store the certificate in DIR, keyed by the plan's content hash and the judge",
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from plans.plan import load_plan  # imported here: the CLI starts without the judge
    from plans.verify import verify_plan, verify_plan_cached

    plan = load_plan(args.plan)
    progress = (
        None
        if args.json
        else lambda k, n: print(f"\rverifying step {k}/{n - 1}", end="", file=sys.stderr)
    )
    if args.cache is None:
        cert = verify_plan(plan, workers=args.jobs, progress=progress)
    else:
        cert = verify_plan_cached(plan, args.cache, workers=args.jobs, progress=progress)
    if not args.json:
        print(file=sys.stderr)
    if args.json:
        print(
            json.dumps(
                {
                    "certified": cert.certified,
                    "steps_checked": cert.steps_checked,
                    "first_failure": cert.first_failure,
                    "reason": cert.reason,
                }
            )
        )
    elif cert.certified:
        print(
            f"{args.plan}: certified ({cert.steps_checked} steps: caged and clear at every corner configuration)"
        )
    else:
        print(f"{args.plan}: NOT certified: step {cert.first_failure}: {cert.reason}")
    return 0 if cert.certified else 1
