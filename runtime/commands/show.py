"""`micad show PLAN.yaml --png OUT.png [--every K]`: a plan as a top-down picture (the paper's Fig. 20).

Drawn: workspace, obstacles (named), the reference point's path, the object at start, goal and
every K-th push step with its three MICaDs (radius r, where each robot centre may be) and the
robot targets (discs of the real radius), each robot's track through its targets, and the
approach from the robots' start positions.
"""

from __future__ import annotations

import argparse
import math
from typing import TYPE_CHECKING

from runtime import arguments

if TYPE_CHECKING:  # numpy, OpenCV and the plan model load when the command runs (fast start)
    import numpy as np

    from plans.plan import Plan
    from runtime.drawing import Canvas

#: Robots' colours (BGR), by MICaD index.
ROBOT_COLORS = ((200, 110, 30), (40, 150, 40), (40, 40, 210))
PATH_COLOR = (30, 140, 250)
#: Longest side of the picture (px) when --px-per-m is not given.
AUTO_SIZE_PX = 1600
MARGIN_PX = 24
#: Objects drawn along the path when --every is not given.
AUTO_OBJECTS = 12


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "show",
        help="draw a plan as a PNG picture",
        description="Draw a plan file top-down like the paper's Fig. 20: obstacles, the object path, the "
        "object and its MICaDs every K push steps, the robots' targets and tracks.",
    )
    p.add_argument("plan", metavar="PLAN.yaml", help="a plan file written by `micad plan`")
    p.add_argument(
        "--png", metavar="OUT.png", required=True, help="picture to write (replaced atomically)"
    )
    p.add_argument(
        "--every",
        metavar="K",
        type=arguments.positive_int,
        default=None,
        help=f"draw the object every K push steps (default: about {AUTO_OBJECTS} along the path)",
    )
    p.add_argument(
        "--px-per-m",
        metavar="N",
        type=arguments.positive_float,
        default=None,
        help=f"scale in pixels per metre (default: the longest side is {AUTO_SIZE_PX} px)",
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from plans.plan import load_plan

    plan = load_plan(args.plan)
    canvas, drawn = render_plan(plan, every=args.every, px_per_m=args.px_per_m)
    out = canvas.save_png(args.png)
    print(
        f"wrote {out} ({canvas.width_px}x{canvas.height_px} px, object at {drawn} of {len(plan.steps)} steps)"
    )
    return 0


def render_plan(
    plan: Plan, every: int | None = None, px_per_m: float | None = None
) -> tuple[Canvas, int]:
    """The picture of `plan`, and how many object configurations it shows. A `px_per_m` that
    would make an absurdly large picture is refused (`DrawingError`, exit 2) before drawing."""
    import numpy as np

    from plans.geometry import to_world
    from plans.plan import object_path
    from runtime import drawing
    from runtime.drawing import Canvas

    scene, micads = plan.scene, plan.micads
    xmin, ymin, xmax, ymax = scene.workspace
    if px_per_m is None:
        px_per_m = AUTO_SIZE_PX / max(xmax - xmin, ymax - ymin)
    canvas = Canvas(scene.workspace, px_per_m=px_per_m, margin_px=MARGIN_PX, scale="--px-per-m")
    canvas.polygon([(xmin, ymin), (xmax, ymin), (xmax, ymax), (xmin, ymax)], drawing.BLACK, 2)
    for o in scene.obstacles:
        canvas.polygon(o.vertices, (170, 170, 170), fill=True)
        canvas.polygon(o.vertices, (90, 90, 90), 1)
        c = o.shape().centroid
        canvas.text((c.x, c.y), o.name, (60, 60, 60), scale=0.35, center=True)

    # Which steps show the object: start (g(0)), every K-th push, the final grasp.
    pushes = [i for i, s in enumerate(plan.steps) if s.kind == "push"]
    if every is None:
        every = max(1, math.ceil(len(pushes) / AUTO_OBJECTS))
    first_push = next(
        (i for i, s in enumerate(plan.steps) if s.kind != "approach"), len(plan.steps) - 1
    )
    shown = sorted(
        {first_push - 1 if first_push > 0 else 0, *pushes[every - 1 :: every], len(plan.steps) - 1}
    )

    vertices = scene.object.array()
    centers = np.asarray(micads.centers)
    for i in shown:
        s = plan.steps[i]
        last = i == len(plan.steps) - 1
        body = to_world(s.object, vertices)
        canvas.polygon(body, (200, 200, 120) if not last else (120, 200, 120), fill=True, alpha=0.5)
        canvas.polygon(body, drawing.BLACK, 1)
        canvas.arrow(
            s.object[:2],
            to_world(s.object, np.array([[0.6 * _reach(vertices), 0.0]]))[0],
            drawing.BLACK,
            1,
        )
        for k, c in enumerate(to_world(s.object, centers)):
            canvas.circle(c, micads.radius_m, ROBOT_COLORS[k], 1)
        for k, q in enumerate(s.robots):
            canvas.circle(q, scene.robot_radius_m, ROBOT_COLORS[k], 1)
            canvas.point(q, ROBOT_COLORS[k], 2)

    # The reference point's path (exact: p(t) is linear in x, y between waypoints).
    p = object_path(plan)
    canvas.polyline(p.waypoints[:, :2], PATH_COLOR, 2)
    # Robot tracks: straight segments between consecutive targets, the approach included.
    for k in range(3):
        track = [s.robots[k] for s in plan.steps]
        canvas.polyline(track, ROBOT_COLORS[k], 1)
    if scene.robots_start is not None:
        for k, q in enumerate(scene.robots_start):
            canvas.circle(q, scene.robot_radius_m, ROBOT_COLORS[k], 2)
            canvas.text(
                (q[0] + scene.robot_radius_m, q[1]), f"robot {k}", ROBOT_COLORS[k], scale=0.4
            )

    n_push = len(pushes)
    label = (
        f"{scene.name}: {len(plan.steps)} steps ({n_push} push), path {p.length_m:.2f} m, "
        f"{p.length_m / max(n_push, 1):.3f} m/step, MICaD r = {micads.radius_m * 1000:.1f} mm"
    )
    canvas.text((xmin, ymax), label, drawing.BLACK, scale=0.5)  # in the top margin
    return canvas, len(shown)


def _reach(vertices: np.ndarray) -> float:
    import numpy as np

    return float(np.max(np.hypot(vertices[:, 0], vertices[:, 1])))
