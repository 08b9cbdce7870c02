"""`micad review RUN.rrd [--json] [--open]`: what a recorded run did."""

from __future__ import annotations

import argparse
import json
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "review",
        help="summarise a run from its recording",
        description="Read a run's rerun recording and print what happened: plan, steps done, duration, "
        "state changes, rejected fixes, final errors (simulation). A run folder stands for "
        "all its recordings (the first run and each resume).",
    )
    p.add_argument(
        "recording", metavar="RUN.rrd", help="a recording file, or a run folder (runs/...)"
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    p.add_argument(
        "--open", action="store_true", help="also open the rerun viewer, when a display exists"
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from runtime import review  # rerun and pyarrow load only when a recording is read

    rv = review.review_recording(args.recording)
    if args.json:
        print(json.dumps(rv.to_dict(), indent=2))
    else:
        print(review.format_review(rv))
    if args.open:
        ok, why = review.display_available()
        if not ok:
            print(f"micad: cannot open the viewer: {why}", file=sys.stderr)
        else:
            for path in review.recording_paths(args.recording):
                review.open_viewer(path)
            print("micad: viewer started", file=sys.stderr)
    return 0
