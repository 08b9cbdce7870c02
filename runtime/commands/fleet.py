"""`micad fleet check FLEET.yaml [PLAN.yaml]` and `micad fleet stop FLEET.yaml`.

    micad fleet check plans/fleets/lab-example.yaml plans/examples/lab.yaml --png place.png
    micad fleet stop plans/fleets/lab-example.yaml

`check` is the pre-flight of `runtime/execution/preflight.py`: every robot's link at once, its state
(battery, bumpers, motor status), the plan's first step against the fleet, and where each robot
must stand and which way it must face; every problem at once. Exit status 0 ready, 2 not (a
robot not reached, not fit, or a bad file). `--json` prints the report on stdout; `--png` draws
the placements (needs PLAN.yaml).

`stop` sends st to every robot of the fleet at the same time, from any terminal, even while a
`micad run` holds their links (`runtime/execution/remote_stop.py` says how). Exit status 0 when every robot
answered, 3 when one could not be told (its line says why).
"""

from __future__ import annotations

import argparse
import json
import sys

from runtime.arguments import UsageError
from runtime.cli import ExitStatus


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "fleet",
        help="pre-flight check of a fleet for a plan, or stop every robot at once",
        description="Operator commands for the three robots of a fleet file (micad-fleet/1).",
    )
    sub = p.add_subparsers(dest="fleet_command", metavar="ACTION", required=True)

    check = sub.add_parser(
        "check",
        help="reach every robot, read its state, say where it must stand for the plan",
        description="Open every robot's link at once and read its state (battery, bumpers, motor "
        "status); with PLAN.yaml, check the plan's first step against the fleet and print where "
        "each robot must stand and which way it must face. Nothing moves. Every problem is "
        "reported at once. Exit status 0 ready, 2 not ready or bad input.",
    )
    check.add_argument("fleet", metavar="FLEET.yaml", help="fleet file (micad-fleet/1)")
    check.add_argument("plan", metavar="PLAN.yaml", nargs="?", help="plan file (micad-plan/1)")
    check.add_argument("--json", action="store_true", help="print the report as JSON on stdout")
    check.add_argument(
        "--png", metavar="OUT.png", help="draw where each robot must stand (needs PLAN.yaml)"
    )
    check.add_argument(
        "--rig",
        metavar="RIG.yaml",
        help="with PLAN.yaml: measure where each robot stands with these cameras (default: the "
        "fleet's `rig:`) and check it against the plan's step 0, as `micad run` does",
    )
    check.set_defaults(handler=run_check)

    stop = sub.add_parser(
        "stop",
        help="send st to every robot at once (works while a run holds them)",
        description="Send st to the fleet's three robots at the same time and report each "
        "reply. Works from any terminal while a `micad run` drives them (through a simulated "
        "Scout's listener or scout-bridge); a robot wired straight to this computer's serial "
        "port is locked by the run: stop the run itself. Exit status 0 all stopped, 3 not.",
    )
    stop.add_argument("fleet", metavar="FLEET.yaml", help="fleet file (micad-fleet/1)")
    stop.add_argument("--json", action="store_true", help="print the results as JSON on stdout")
    stop.set_defaults(handler=run_stop)


def run_check(args: argparse.Namespace) -> int:
    from runtime.config import load_fleet
    from runtime.execution.preflight import preflight, quiet_driver_log

    if args.png and not args.plan:
        raise UsageError("--png draws the placements for a plan: give PLAN.yaml too")
    fleet = load_fleet(args.fleet)
    plan = None
    if args.plan:
        from plans.plan import load_plan

        plan = load_plan(args.plan)
    quiet_driver_log()
    report = preflight(fleet, plan)
    placed = _placement(fleet, plan, args.rig) if plan is not None else None
    if args.png:
        from runtime.records.placement_picture import draw_placements

        out = draw_placements(plan, report, placed).save_png(args.png)
        print(f"wrote {out}", file=sys.stderr)
    ok = report.ok and (placed is None or placed.ok)
    if args.json:
        print(json.dumps({**report.to_dict(), "placement": placed and placed.to_dict()}, indent=2))
    else:
        print(report.text())
        if placed is not None:
            print("placement (measured by the cameras):")
            print("\n".join(f"  {line}" for line in placed.lines()))
        if ok and plan is not None:
            rig = f" --rig {args.rig}" if args.rig else ""
            print(f"then:  micad run {args.plan} --fleet {args.fleet}{rig}")
    return ExitStatus.OK if ok else ExitStatus.BAD_INPUT


def _placement(fleet, plan, rig_path):
    """Where the cameras of the rig see the robots, against the plan's step 0 (None: no rig, or
    the robots are `sim`, placed by the run itself)."""
    from runtime.closed_loop import check_rig_scene, is_shipped, load_rig_for, measure_with_rig
    from runtime.execution.placement import placement_needs

    rig_path = rig_path or fleet.rig_path
    if rig_path is None or fleet.is_sim:
        return None
    rig = load_rig_for(fleet, rig_path)
    check_rig_scene(rig, plan)
    if is_shipped(rig):
        print(
            f"placement not measured: {rig.source} is simulated in-process (give --rig of the "
            "rig `micad sim --write-rig` wrote)",
            file=sys.stderr,
        )
        return None
    return measure_with_rig(plan, fleet, rig, placement_needs(plan, fleet))


def run_stop(args: argparse.Namespace) -> int:
    import asyncio

    from runtime.config import load_fleet
    from runtime.execution.preflight import quiet_driver_log
    from runtime.execution.remote_stop import stop_robots

    fleet = load_fleet(args.fleet)
    if fleet.is_sim:
        raise UsageError(
            f"{fleet.source}: the robots are `sim`: they live inside the `micad run` that "
            "simulates them; stop that run (Ctrl-C)"
        )
    t = fleet.timeouts
    quiet_driver_log()
    results = asyncio.run(
        stop_robots(
            [(r.id, r.url, r.baud) for r in fleet.robots],
            reply_timeout_s=t.reply_s,
            connect_timeout_s=min(t.connect_s, 3.0),
        )
    )
    if args.json:
        print(json.dumps([r.__dict__ for r in results], indent=2))
    else:
        for r in results:
            print(r.line())
    return ExitStatus.OK if all(r.stopped for r in results) else ExitStatus.NOT_POSSIBLE
