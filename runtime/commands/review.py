"""`micad review RUN.rrd [--json] [--open] [--png OUT.png [--px-per-m N]] [--serve-web]`: what a
recorded run did, in text (or JSON) and, with --png, in a picture for headless review
(`runtime/records/review_picture.py`); with --serve-web, the recording(s) in rerun's web viewer
served on this machine (runtime/records/web_viewer.py) until Ctrl-C or SIGTERM: the way to look
at a finished or paused run without a display here."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from runtime import arguments
from runtime.records.web_viewer import add_web_options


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
    p.add_argument(
        "--png",
        metavar="OUT.png",
        default=None,
        help="also draw what happened (tracks, discs, fixes, where it stopped and why) into "
        "this picture (replaced atomically)",
    )
    p.add_argument(
        "--px-per-m",
        metavar="N",
        type=arguments.within("--px-per-m"),
        default=None,
        help="scale of the picture in pixels per metre (default: the longest side is 1400 px)",
    )
    add_web_options(p, "the recording (until Ctrl-C)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from runtime.records import review  # rerun and pyarrow load only when a recording is read

    rows, props, truncated = review.read_rows(args.recording)
    rv = review.review_read(args.recording, rows, props, truncated)
    if args.png:
        from runtime.records.review_picture import NothingToDraw, draw_run, picture_of_run

        try:
            picture = picture_of_run(rows, props, rv)
        except NothingToDraw as exc:
            raise review.ReviewError(str(exc)) from None
        out = draw_run(picture, px_per_m=args.px_per_m).save_png(args.png)
        print(f"wrote {out}", file=sys.stderr)
    if args.json:
        print(json.dumps(rv.to_dict(), indent=2))
    else:
        print(review.format_review(rv))
    if args.open:
        ok, why = review.display_available()
        if not ok:
            print(
                f"micad: cannot open the viewer: {why}; or look at it in a browser: "
                f"micad review {args.recording} --serve-web (--web-bind 0.0.0.0 to reach it "
                "from another machine)",
                file=sys.stderr,
            )
        else:
            for path in review.recording_paths(args.recording):
                review.open_viewer(path)
            print("micad: viewer started", file=sys.stderr)
    if args.serve_web:
        serve(args, review.recording_paths(args.recording))
    return 0


def serve(args: argparse.Namespace, recordings) -> None:
    """The recordings in the web viewer until Ctrl-C or SIGTERM (then it is ended, ports too)."""
    import tempfile

    from runtime.records.web_viewer import compacted_copies, live_view

    with tempfile.TemporaryDirectory(prefix="micad-review-") as folder:
        copies = compacted_copies(recordings, Path(folder))
        with live_view(args, sys.stderr, copies) as viewer:
            print("micad: serving the recording; Ctrl-C to stop", file=sys.stderr, flush=True)
            try:
                viewer.wait()
            except KeyboardInterrupt:
                pass
