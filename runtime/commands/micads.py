"""`micad micads SCENE.yaml [--json] [--png OUT.png]`: the MICaDs of a scene's object."""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # heavy modules load when the command runs (a fast `micad --version`)
    from plans.micad import Micads
    from plans.scene import Scene
    from runtime.records.drawing import Canvas


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "micads",
        help="compute the maximum independent capture discs of a scene's object",
        description="Compute the MICaDs (Sec. II of the paper) of the scene's object for its robot radius: "
        "every edge triple whose inward normals positively span the plane is tried, and the one "
        "with the largest common radius is chosen. Coordinates are in the object frame, metres.",
    )
    p.add_argument("scene", metavar="SCENE.yaml", help="a micad-scene/1 file")
    p.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    p.add_argument("--png", metavar="OUT.png", help="draw object, grown object, discs and contacts")
    p.set_defaults(handler=run)


def micads_json(m: Micads) -> dict:
    return {
        "edges": list(m.edges),
        "radius_m": m.radius_m,
        "method": m.method,
        "centers": [list(c) for c in m.centers],
        "contacts": [list(c) for c in m.contacts],
        "normal_point": list(m.normal_point),
        "candidates": [
            {"edges": list(c.edges), "radius_m": c.radius_m, "method": c.method}
            for c in m.candidates
        ],
    }


def run(args: argparse.Namespace) -> int:
    from plans.micad import scene_micads
    from plans.scene import load_scene

    scene = load_scene(args.scene)
    m = scene_micads(scene)
    if args.png:
        draw_micads(scene, m).save_png(args.png)
    if args.json:
        print(json.dumps(micads_json(m)))
        return 0
    print(
        f"scene {scene.name}: object {scene.object.name} ({len(scene.object.vertices)} edges), "
        f"robot radius {scene.robot_radius_m:g} m"
    )
    print(f"chosen: edges {list(m.edges)}  radius {m.radius_m:.5f} m  method {m.method}")
    print(f"normal point (s, t) = ({m.normal_point[0]:.4f}, {m.normal_point[1]:.4f}) m")
    for i, (c, g) in enumerate(zip(m.centers, m.contacts)):
        print(
            f"  disc {i}: edge {m.edges[i]}  centre ({c[0]:+.4f}, {c[1]:+.4f})  contact ({g[0]:+.4f}, {g[1]:+.4f})"
        )
    print("candidates:")
    print(f"  {'edges':<12} {'radius_m':>10}  method")
    for c in sorted(m.candidates, key=lambda c: -c.radius_m):
        print(f"  {str(list(c.edges)):<12} {c.radius_m:>10.5f}  {c.method}")
    if args.png:
        print(f"wrote {args.png}")
    return 0


def draw_micads(scene: Scene, m: Micads, size_px: int = 900) -> Canvas:
    """Object (filled), grown object, the three discs and contacts (the paper's Fig. 18), with a
    title, axes in metres (object frame) and a legend beside the drawing."""
    import numpy as np

    from plans.geometry import grown_polygon
    from runtime.records import drawing
    from runtime.records.drawing import ROBOT_COLORS, Canvas, legend_width_px

    grown = grown_polygon(scene.object.array(), scene.robot_radius_m)
    pts = np.vstack(
        [
            np.asarray(grown.exterior.coords),
            np.array(m.centers) + m.radius_m,
            np.array(m.centers) - m.radius_m,
        ]
    )
    lo, hi = pts.min(axis=0) - 0.05, pts.max(axis=0) + 0.05
    entries = [
        ("object", drawing.GREY, "fill"),
        (f"object grown by the robot radius {scene.robot_radius_m:.3f} m", drawing.BLACK, "line"),
        (f"MICaD, r = {1000 * m.radius_m:.1f} mm (label: its edge)", drawing.GREY, "disc"),
        ("robot at its grasp contact", drawing.GREY, "disc"),
        ("grasp contact", drawing.BLACK, "dot"),
        ("normal point (grasp normals meet)", drawing.RED, "dot"),
    ]
    canvas = Canvas(
        (lo[0], lo[1], hi[0], hi[1]),
        px_per_m=size_px / float(max(hi - lo)),
        margin_px=(64, 56, legend_width_px(entries), 56),
    )
    canvas.polygon(scene.object.array(), drawing.GREY, fill=True)
    canvas.shape(grown, drawing.BLACK, 1)
    for i, (c, g) in enumerate(zip(m.centers, m.contacts)):
        color = ROBOT_COLORS[i % len(ROBOT_COLORS)]
        canvas.circle(c, m.radius_m, color, 2)
        canvas.circle(g, scene.robot_radius_m, color, 1)  # a robot at its grasp position
        canvas.point(g, drawing.BLACK, 3)
    canvas.point(m.normal_point, drawing.RED, 3)
    centre = np.asarray(scene.object.array()).mean(axis=0)
    for i, c in enumerate(m.centers):  # names last, beside the disc they name
        canvas.label_beside(c, m.radius_m, centre, f"E{m.edges[i]}", ROBOT_COLORS[i % 3])
    canvas.title(
        f"{scene.name}: maximum independent capture discs, r = {m.radius_m:.4f} m ({m.method})"
    )
    canvas.axes()
    canvas.legend(entries)
    return canvas
