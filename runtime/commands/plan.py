"""`micad plan SCENE.yaml -o PLAN.yaml [--seed N] [--margin M | --fleet FLEET.yaml [--rig RIG.yaml]]
[--clearance E] [--form F] [--time-limit S] [--no-replan] [--margins] [--json]`.

With --fleet / --rig the safety margin is the execution's error budget (execution_margin_m):
the localizer's bound (from the rig's camera calibrations, and its LED height and lean
tolerances at the worst image corner) plus one step of odometry growth
(the fleet's worst error model for the longest in-disc drive, 2 r, after a half turn). The
planner gets only that number (plans never read fleets). With --margins (and not --json) a
table of step counts for other margins is printed so the user can choose, and the obstacle-free
bound (the push steps MaxDelta alone would need); each runs Algorithm 1 or MaxDelta once more
along the same object path, so they are asked for, not printed by default;
a warning is printed when the margin takes more than half of the MICaD radius.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from dataclasses import dataclass

from plans.defaults import DEFAULT_MARGIN_M
from runtime import arguments

#: Fit noise of an LED fix (m, 99 % radius) assumed before any fix is seen: the part of the
#: localizer's bound that comes from the frames, not the calibration (runtime/localization/fix_bound.py).
NOISE_ALLOWANCE_M = 0.001
#: The turn (rad) before the longest drive of a step: a robot may have to face backwards.
STEP_TURN_RAD = math.pi


@dataclass(frozen=True)
class ExecutionMargin:
    """The margin (m) a fleet and rig need, and its parts (m)."""

    margin_m: float
    localizer_m: float
    odometry_step_m: float
    note: str


def execution_margin_m(fleet, rig, radius_m: float) -> ExecutionMargin:
    """Localizer bound (cal_factor x the worst camera's floor rms + floor + NOISE_ALLOWANCE_M +
    the rig's LED height and lean tolerances at the worst image corner; 0 without a rig) plus the largest one-step odometry growth of the fleet's robots for a drive
    of 2 r (the farthest a robot moves inside its disc) after a turn of STEP_TURN_RAD."""
    from runtime.localization.fix_bound import BoundParams
    from runtime.localization.lab_tolerance import worst_tolerance_m
    from runtime.localization.led_localizer import DEFAULT_LOCALIZER

    bound = BoundParams()
    if rig is not None and rig.cameras:
        rms = []
        for cam in rig.cameras:
            floor = cam.calibration.floor or {}
            rms.append(float(floor.get("rms_m", DEFAULT_LOCALIZER.unknown_cal_rms_m)))
        lab = worst_tolerance_m(rig)  # LED height and lean: bounded shifts, not averaged away
        localizer = bound.cal_factor * max(rms) + bound.floor_m + NOISE_ALLOWANCE_M + lab
        note = (
            f"localizer {localizer * 1e3:.2f} mm (worst camera floor rms {max(rms) * 1e3:.2f} mm, "
            f"LED height and lean tolerances {lab * 1e3:.2f} mm)"
        )
    else:
        localizer = 0.0
        note = "no rig: the localizer's bound is not included"
    step = max(r.odometry.growth_m(2 * radius_m, STEP_TURN_RAD) for r in fleet.robots)
    note += (
        f" + odometry {step * 1e3:.2f} mm per step (drive {2 * radius_m:.4f} m after a half turn)"
    )
    return ExecutionMargin(localizer + step, localizer, step, note)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "plan",
        help="plan a scene: MICaDs, object path, Algorithm 1 steps -> plan file",
        description="Compute the MICaDs, the modified object, a collision-free object path (OMPL) and the "
        "Algorithm 1 steps, and write a micad-plan/1 file. Where Algorithm 1 cannot step, the path "
        "is re-planned (locally with more clearance, then with other seeds, clearances and forms) "
        "and every attempt is reported. Exit 0 on success, 2 for bad input, 3 when no plan is "
        "found (naming the place and the obstacle).",
    )
    p.add_argument("scene", metavar="SCENE.yaml")
    p.add_argument(
        "-o", "--output", metavar="PLAN.yaml", required=True, help="plan file to write (atomically)"
    )
    p.add_argument(
        "--seed", type=arguments.seed, default=0, help="seed of the path planner (default 0)"
    )
    p.add_argument(
        "--margin",
        type=arguments.within("--margin"),
        default=None,
        help="safety margin in metres: targets lie this far inside their discs (default: from "
        f"--fleet/--rig, else {DEFAULT_MARGIN_M})",
    )
    p.add_argument(
        "--fleet",
        metavar="FLEET.yaml",
        default=None,
        help="take the margin from this fleet's odometry model (and its rig, unless --rig)",
    )
    p.add_argument(
        "--rig",
        metavar="RIG.yaml",
        default=None,
        help="take the localizer's bound from this camera rig (with the built-in fleet unless --fleet)",
    )
    p.add_argument(
        "--clearance",
        type=arguments.within("--clearance"),
        default=None,
        help="clearance epsilon of the modified object in metres (default: the scene's, else 0.1)",
    )
    p.add_argument(
        "--form",
        choices=["discs", "grown"],
        default="discs",
        help="modified object: object + robots swept in their MICaDs (default), or object grown by 2 rho + eps",
    )
    p.add_argument(
        "--time-limit",
        type=arguments.within("--time-limit"),
        default=5.0,
        help="path planner time limit in seconds (per attempt)",
    )
    p.add_argument(
        "--no-replan",
        action="store_true",
        help="fail at the first attempt instead of re-planning where Algorithm 1 gets stuck",
    )
    p.add_argument(
        "--margins",
        action="store_true",
        help="also print the push steps the same object path takes with margins of 2, 5 and 10 mm "
        "and half the MICaD radius, and without obstacles (the obstacle-free bound); each is "
        "one more pass of Algorithm 1 or MaxDelta along the path",
    )
    p.add_argument("--json", action="store_true", help="print figures as JSON on stdout")
    p.set_defaults(handler=run)


def _margin(args, scene) -> tuple[float, ExecutionMargin | None]:
    from plans.micad import scene_micads

    if args.fleet is None and args.rig is None:
        return (DEFAULT_MARGIN_M if args.margin is None else args.margin), None
    from calibration.rig import load_rig
    from runtime.config import default_fleet, load_fleet

    fleet = load_fleet(args.fleet) if args.fleet else default_fleet()
    rig_path = args.rig if args.rig else fleet.rig_path
    rig = load_rig(rig_path, require_pose=False) if rig_path else None
    needed = execution_margin_m(fleet, rig, scene_micads(scene).radius_m)
    return (needed.margin_m if args.margin is None else args.margin), needed


def run(args: argparse.Namespace) -> int:
    # The planner's matrices have a few elements: an OpenBLAS thread pool would only cost start-up
    # time (set before numpy is first imported, else it has no effect).
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    # imported here: `micad --help` and the other commands start without the planner
    from plans.path import PlanningError
    from plans.plan import save_plan
    from plans.planner import make_plan
    from plans.scene import load_scene
    from plans.step_counts import plan_step_counts
    from runtime.progress_line import ProgressLine
    from runtime.robot_names import fleet_robot_ids, name_robots

    scene = load_scene(args.scene)
    # a bad fleet file is bad input before planning; the built-in fleet's ids are looked up
    # only to name robots in an error
    ids = fleet_robot_ids(args.fleet) if args.fleet is not None else None
    margin, needed = _margin(args, scene)
    say = ProgressLine(sys.stderr)

    if needed is not None:
        say(f"execution margin {needed.margin_m:.4f} m = {needed.note}")
        if margin < needed.margin_m:
            say(
                f"warning: --margin {margin} m is below what the fleet and rig need "
                f"({needed.margin_m:.4f} m): a robot may leave its disc"
            )
    try:
        plan, report = make_plan(
            scene,
            seed=args.seed,
            margin_m=margin,
            clearance_m=args.clearance,
            form=args.form,
            time_limit_s=args.time_limit,
            free_bound=args.margins and not args.json,
            complete=not args.no_replan,
            log=say,
        )
    except PlanningError as exc:  # the planner says "robot 0": the reader knows the fleet's ids
        exc.args = (name_robots(str(exc), ids or fleet_robot_ids()), *exc.args[1:])
        raise
    say.end()
    save_plan(plan, args.output)
    counts = plan_step_counts(plan)
    if args.json:
        out = {
            **counts.to_json(),
            **{
                k: report[k]
                for k in ("path_length_m", "efficiency_m_per_step", "radius_m", "timings_s")
            },
            "attempts": report["attempts"],
            "margin_m": margin,
        }
        print(json.dumps(out))
        return 0
    bound = report["free_steps_bound"]
    print(
        f"wrote {args.output}: {counts.phrase()} over {report['path_length_m']:.3f} m "
        f"({report['efficiency_m_per_step']:.4f} m per push step"
        + ("" if bound is None else f"; obstacle-free bound {bound} push steps")
        + f"), r = {report['radius_m']:.4f} m, margin {margin:.4f} m"
    )
    if len(report["attempts"]) > 1:
        print(f"planned after {len(report['attempts'])} attempts: {report['strategy']}")
    _margin_lines(args, scene, plan, report, margin, counts.count("push"))
    return 0


def _margin_lines(args, scene, plan, report: dict, margin: float, pushes: int) -> None:
    """With --margins the table of push steps against the margin; the warning when the margin
    takes more than half of the MICaD radius (Algorithm 1 is run for half the radius only
    then, or for the table)."""
    from plans.margins import (
        TABLE_MARGINS_M,
        WARN_SHARE,
        margin_table,
        margin_warning,
        steps_for_margins,
    )
    from plans.plan import object_path

    radius = report["radius_m"]
    warn = margin > WARN_SHARE * radius
    if not (args.margins or warn):
        return
    margins = sorted({*TABLE_MARGINS_M, margin, 0.5 * radius} if args.margins else {0.5 * radius})
    rows = steps_for_margins(scene, plan.micads, object_path(plan), margins, known={margin: pushes})
    if args.margins:
        print(margin_table(rows, report["path_length_m"], margin))
    half = next((r.steps for r in rows if abs(r.margin_m - 0.5 * radius) < 1e-12), None)
    warning = margin_warning(margin, radius, pushes, half)
    if warning:
        print(warning, file=sys.stderr)
