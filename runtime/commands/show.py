"""`micad show PLAN.yaml --png OUT.png [--every K] [--px-per-m N] [--fleet FLEET.yaml]`: a plan
as a top-down picture (the paper's Fig. 20).

Drawn: workspace, obstacles (named), the reference point's path, the object at start, goal and
every K-th push step with its three MICaDs (radius r, where each robot centre may be) and the
robot targets (discs of the real radius), each robot's track through its targets, and the
approach from the robots' start positions, each start labelled with the robot's fleet id (the
built-in fleet's scout-1..3 unless --fleet). Inside the picture: a title (plan, scene, step
counts, path), axes in metres along the left and bottom, a legend in the right margin.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

from runtime import arguments

if TYPE_CHECKING:  # numpy, OpenCV and the plan model load when the command runs (fast start)
    import numpy as np

    from plans.plan import Plan
    from runtime.records.drawing import Canvas

#: Longest side of the workspace in the picture (px) when --px-per-m is not given.
AUTO_SIZE_PX = 1600
#: Margins (px) left (y tick labels), top (title), bottom (x tick labels); the right margin is
#: as wide as the legend needs.
LEFT_PX, TOP_PX, BOTTOM_PX = 64, 56, 56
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
        type=arguments.within("--every"),
        default=None,
        help=f"draw the object every K push steps (default: about {AUTO_OBJECTS} along the path)",
    )
    p.add_argument(
        "--px-per-m",
        metavar="N",
        type=arguments.within("--px-per-m"),
        default=None,
        help=f"scale in pixels per metre (default: the longest side is {AUTO_SIZE_PX} px)",
    )
    p.add_argument(
        "--fleet",
        metavar="FLEET.yaml",
        default=None,
        help="label the robots with this fleet's ids (default: the built-in fleet's, scout-1..3)",
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from plans.plan import load_plan
    from plans.step_counts import plan_step_counts
    from runtime.robot_names import fleet_robot_ids

    plan = load_plan(args.plan)
    ids = fleet_robot_ids(args.fleet)
    canvas, drawn = render_plan(plan, every=args.every, px_per_m=args.px_per_m, robot_ids=ids)
    out = canvas.save_png(args.png)
    print(
        f"wrote {out} ({canvas.width_px}x{canvas.height_px} px): {plan_step_counts(plan).phrase()}, "
        f"the object drawn at {drawn} of them"
    )
    return 0


def render_plan(
    plan: Plan,
    every: int | None = None,
    px_per_m: float | None = None,
    robot_ids: Sequence[str] | None = None,
) -> tuple[Canvas, int]:
    """The picture of `plan`, and how many object configurations it shows. Robot i is labelled
    `robot_ids[i]` (default: the built-in fleet's ids). A `px_per_m` that would make an absurdly
    large picture is refused (`DrawingError`, exit 2) before drawing."""
    from pathlib import Path

    from plans.plan import object_path
    from plans.step_counts import plan_step_counts
    from runtime.records import drawing
    from runtime.records.drawing import Canvas, legend_width_px
    from runtime.robot_names import fleet_robot_ids

    ids = tuple(robot_ids) if robot_ids is not None else fleet_robot_ids()
    scene = plan.scene
    xmin, ymin, xmax, ymax = scene.workspace
    if px_per_m is None:
        px_per_m = AUTO_SIZE_PX / max(xmax - xmin, ymax - ymin)
    pushes = [i for i, s in enumerate(plan.steps) if s.kind == "push"]
    if every is None:
        every = max(1, math.ceil(len(pushes) / AUTO_OBJECTS))
    shown = shown_steps(plan, every)
    entries = _legend(plan, ids, every)
    margins = (LEFT_PX, TOP_PX, legend_width_px(entries), BOTTOM_PX)
    canvas = Canvas(scene.workspace, px_per_m=px_per_m, margin_px=margins, scale="--px-per-m")
    canvas.polygon([(xmin, ymin), (xmax, ymin), (xmax, ymax), (xmin, ymax)], drawing.BLACK, 2)
    for o in scene.obstacles:
        canvas.polygon(o.vertices, drawing.OBSTACLE_COLOR, fill=True)
        canvas.polygon(o.vertices, (90, 90, 90), 1)
    _draw_configurations(canvas, plan, shown)
    p = object_path(plan)  # the reference point's path (exact: linear between waypoints)
    canvas.polyline(p.waypoints[:, :2], drawing.PATH_COLOR, 2)
    _draw_tracks_and_names(canvas, plan, ids)
    name = Path(plan.source).name if plan.source and plan.source != "<plan>" else "plan"
    canvas.title(
        f"{name}: scene {scene.name}, {plan_step_counts(plan).phrase()}; object path "
        f"{p.length_m:.2f} m, {p.length_m / max(len(pushes), 1):.3f} m per push step"
    )
    canvas.axes()
    canvas.legend(entries)
    return canvas, len(shown)


def shown_steps(plan: Plan, every: int) -> list[int]:
    """The steps whose object is drawn: the start (g(0)), every `every`-th push, the grasp."""
    pushes = [i for i, s in enumerate(plan.steps) if s.kind == "push"]
    first_push = next(
        (i for i, s in enumerate(plan.steps) if s.kind != "approach"), len(plan.steps) - 1
    )
    start = first_push - 1 if first_push > 0 else 0
    return sorted({start, *pushes[every - 1 :: every], len(plan.steps) - 1})


def _legend(plan: Plan, ids: Sequence[str], every: int) -> list[tuple[str, tuple, str]]:
    from runtime.records import drawing
    from runtime.records.drawing import ROBOT_COLORS

    scene, micads = plan.scene, plan.micads
    entries = [
        (f"{ids[k]}: start (thick), targets, track", ROBOT_COLORS[k], "disc") for k in range(3)
    ]
    return entries + [
        ("object path (reference point)", drawing.PATH_COLOR, "line"),
        (
            f"object every {every} push step{'s' if every > 1 else ''}",
            _half(drawing.OBJECT_COLOR),
            "fill",
        ),
        ("object at the grasp (goal)", drawing.OBJECT_COLOR, "fill"),
        ("object heading", drawing.BLACK, "arrow"),
        (f"small ring: MICaD, r = {micads.radius_m * 1000:.1f} mm", drawing.GREY, "disc"),
        (
            f"large ring + dot: robot at a target, {scene.robot_radius_m:.2f} m",
            drawing.GREY,
            "disc",
        ),
        ("obstacle", drawing.OBSTACLE_COLOR, "fill"),
    ]


def _draw_configurations(canvas: Canvas, plan: Plan, shown: Sequence[int]) -> None:
    """The object (half-tone; the goal full) with its heading, MICaDs and robot targets at each
    step of `shown`."""
    import numpy as np

    from plans.geometry import to_world
    from runtime.records import drawing
    from runtime.records.drawing import ROBOT_COLORS

    scene, micads = plan.scene, plan.micads
    vertices = scene.object.array()
    centers = np.asarray(micads.centers)
    for i in shown:
        s = plan.steps[i]
        body = to_world(s.object, vertices)
        alpha = 1.0 if i == len(plan.steps) - 1 else 0.5
        canvas.polygon(body, drawing.OBJECT_COLOR, fill=True, alpha=alpha)
        canvas.polygon(body, drawing.BLACK, 1)
        tip = to_world(s.object, np.array([[0.6 * _reach(vertices), 0.0]]))[0]
        canvas.arrow(s.object[:2], tip, drawing.BLACK, 1)
        for k, c in enumerate(to_world(s.object, centers)):
            canvas.circle(c, micads.radius_m, ROBOT_COLORS[k], 1)
        for k, q in enumerate(s.robots):
            canvas.circle(q, scene.robot_radius_m, ROBOT_COLORS[k], 1)
            canvas.point(q, ROBOT_COLORS[k], 2)


def _draw_tracks_and_names(canvas: Canvas, plan: Plan, ids: Sequence[str]) -> None:
    """Each robot's track through its targets (the approach included) and its start; names last,
    on a halo, beside what they name: obstacles, then robots (away from the object)."""
    from plans.geometry import to_world
    from runtime.records.drawing import ROBOT_COLORS

    scene = plan.scene
    for k in range(3):
        canvas.polyline([s.robots[k] for s in plan.steps], ROBOT_COLORS[k], 1)
    starts = scene.robots_start if scene.robots_start is not None else plan.steps[0].robots
    for k, q in enumerate(starts):
        canvas.circle(q, scene.robot_radius_m, ROBOT_COLORS[k], 2)
    for o in scene.obstacles:
        canvas.polygon_label(o.vertices, o.name)
    centre = to_world(plan.steps[0].object, scene.object.array()).mean(axis=0)
    for k, q in enumerate(starts):
        canvas.label_beside(q, scene.robot_radius_m, centre, ids[k], ROBOT_COLORS[k])


def _half(color: tuple[int, int, int]) -> tuple[int, int, int]:
    """`color` as it looks filled at alpha 0.5 on white (the legend shows what the eye sees)."""
    return tuple((c + 255) // 2 for c in color)  # type: ignore[return-value]


def _reach(vertices: np.ndarray) -> float:
    import numpy as np

    return float(np.max(np.hypot(vertices[:, 0], vertices[:, 1])))
