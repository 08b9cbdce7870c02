"""The placement picture of `micad fleet check --png`: where each robot must stand, facing where.

Top down, y up, axes in metres: the workspace, obstacles, the object at the plan's first step,
each robot's disc (the scene's radius) at its place with an arrow along the heading it must
face and its fleet id beside it (placed outward from the object, so it covers neither the disc
nor the object), the first step's target of each robot as a dot joined by a thin line; the
title inside the image, the legend in the right margin. A robot the check could not reach is
drawn dashed-red and its label says so. With a placement measured by the cameras
(runtime/execution/placement.py), where each robot really stands is drawn too: a thin circle
joined to its place by a dashed line, red when it is too far.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from runtime.execution.placement import PlacementReport
    from runtime.execution.preflight import PreflightReport
    from runtime.records.drawing import Canvas

#: Longest side of the workspace in the picture (px).
SIZE_PX = 1100
#: Margins (left, top, right, bottom) in px: axis labels, title, legend.
MARGINS_PX = (70, 56, 290, 56)


def draw_placements(plan, report: PreflightReport, placed: PlacementReport | None = None) -> Canvas:
    """The picture for `report` (made with `plan`); `report.placements` must not be empty;
    `placed`: where the cameras saw the robots (None: not measured)."""
    import numpy as np

    from plans.geometry import to_world
    from runtime.records import drawing
    from runtime.records.drawing import ROBOT_COLORS, Canvas

    scene = plan.scene
    xmin, ymin, xmax, ymax = scene.workspace
    canvas = Canvas(
        scene.workspace, px_per_m=SIZE_PX / max(xmax - xmin, ymax - ymin), margin_px=MARGINS_PX
    )
    canvas.polygon([(xmin, ymin), (xmax, ymin), (xmax, ymax), (xmin, ymax)], drawing.BLACK, 2)
    for o in scene.obstacles:
        canvas.polygon(o.vertices, drawing.OBSTACLE_COLOR, fill=True)
        canvas.polygon(o.vertices, (110, 110, 110), 1)
        canvas.polygon_label(o.vertices, o.name)
    step0 = plan.steps[0]
    body = to_world(step0.object, scene.object.array())
    canvas.polygon(body, drawing.OBJECT_COLOR, fill=True)
    canvas.polygon(body, drawing.BLACK, 1)
    centre = body.mean(axis=0)
    r = scene.robot_radius_m
    reached = {c.id: c.reached and not c.problems for c in report.robots}
    next_targets = plan.steps[1].robots if len(plan.steps) > 1 else step0.robots
    for p in report.placements:
        color = ROBOT_COLORS[p.index % 3]
        at = np.array([p.x_m, p.y_m])
        tip = at + 2.0 * r * np.array([math.cos(p.heading_rad), math.sin(p.heading_rad)])
        canvas.polyline([at, next_targets[p.index]], color, 1)
        canvas.point(next_targets[p.index], color, 3)
        canvas.circle(at, r, color, fill=True, alpha=0.25)
        canvas.circle(at, r, color if reached.get(p.robot_id, True) else drawing.PROBLEM_COLOR, 2)
        canvas.arrow(at, tip, drawing.BLACK, 2, tip_fraction=0.3)
        label = p.robot_id if reached.get(p.robot_id, True) else f"{p.robot_id} (problem)"
        canvas.label_beside(at, r, centre, label, color)
    entries = _draw_measured(canvas, placed, r)
    canvas.axes()
    canvas.title(
        f"fleet check: place the robots for {_name(report.plan)} step 0 ({report.first_step}), "
        f"each facing its arrow"
    )
    entries += [
        (f"{p.robot_id} at ({p.x_m:.2f}, {p.y_m:.2f}) m", ROBOT_COLORS[p.index % 3], "disc")
        for p in report.placements
    ]
    entries += [
        ("heading to face (+x: 0 deg)", drawing.BLACK, "arrow"),
        ("robot's target of step 1", (90, 90, 90), "line"),
        ("object at step 0", drawing.OBJECT_COLOR, "fill"),
        ("obstacle", drawing.OBSTACLE_COLOR, "fill"),
    ]
    if not report.ok:
        entries.append(
            (f"{len(report.problems)} problem(s): see the report", drawing.PROBLEM_COLOR, "disc")
        )
    canvas.legend(entries)
    return canvas


def _draw_measured(canvas, placed: PlacementReport | None, radius_m: float) -> list:
    """Where the cameras saw each robot; the legend entries it needs."""
    if placed is None:
        return []
    from runtime.records.drawing import PROBLEM_COLOR, ROBOT_COLORS

    entries = []
    for i, p in enumerate(placed.robots):
        if p.fix is None:
            entries.append((f"{p.robot_id}: not seen by the cameras", PROBLEM_COLOR, "disc"))
            continue
        color = ROBOT_COLORS[i % 3] if p.ok else PROBLEM_COLOR
        at = (p.fix.x_m, p.fix.y_m)
        canvas.circle(at, radius_m, color, 1)
        canvas.dashed_polyline([at, (p.needed.x_m, p.needed.y_m)], color, 2)
        state = "ok" if p.ok else "too far"
        entries.append((f"{p.robot_id} stands {p.off_m:.3f} m off ({state})", color, "dashed"))
    return entries


def _name(path: str | None) -> str:
    from pathlib import Path

    return Path(path).name if path else "the plan"
