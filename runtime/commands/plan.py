"""`micad plan SCENE.yaml -o PLAN.yaml [--seed N] [--margin M] [--clearance E] [--json]`."""

from __future__ import annotations

import argparse
import json
import sys

from plans.plan import save_plan
from plans.planner import DEFAULT_MARGIN_M, make_plan
from plans.scene import load_scene
from runtime import arguments


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "plan",
        help="plan a scene: MICaDs, object path, Algorithm 1 steps -> plan file",
        description="Compute the MICaDs, the modified object, a collision-free object path (OMPL) and the "
        "Algorithm 1 steps, and write a micad-plan/1 file. Exit 0 on success, 2 for bad input, "
        "3 when no path or no clear step is found.",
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
        type=arguments.non_negative_float,
        default=DEFAULT_MARGIN_M,
        help=f"safety margin in metres: targets lie this far inside their discs (default {DEFAULT_MARGIN_M})",
    )
    p.add_argument(
        "--clearance",
        type=arguments.non_negative_float,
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
        type=arguments.positive_float,
        default=5.0,
        help="path planner time limit in seconds",
    )
    p.add_argument("--json", action="store_true", help="print figures as JSON on stdout")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    scene = load_scene(args.scene)
    plan, report = make_plan(
        scene,
        seed=args.seed,
        margin_m=args.margin,
        clearance_m=args.clearance,
        form=args.form,
        time_limit_s=args.time_limit,
        free_bound=not args.json,
        log=lambda s: print(s, file=sys.stderr, end="" if s.startswith("\r") else "\n"),
    )
    print(file=sys.stderr)
    save_plan(plan, args.output)
    if args.json:
        print(
            json.dumps(
                {
                    k: report[k]
                    for k in (
                        "steps",
                        "path_length_m",
                        "efficiency_m_per_step",
                        "radius_m",
                        "timings_s",
                    )
                }
            )
        )
    else:
        print(
            f"wrote {args.output}: {report['steps']} push steps over {report['path_length_m']:.3f} m "
            f"({report['efficiency_m_per_step']:.4f} m/step; obstacle-free bound {report['free_steps_bound']} steps), "
            f"r = {report['radius_m']:.4f} m"
        )
    return 0
