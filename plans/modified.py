"""The modified object handed to the path planner (Sec. IV, Fig. 13), in the object frame.

Two forms:

- ``"discs"`` (default, after Fig. 13(b)): the object polygon united with the region each robot
  of real radius rho can cover while its centre stays in its MICaD (a disc of radius r around
  u_i, so the robot covers the disc of radius r + rho around u_i), grown by the clearance
  epsilon. The union is kept as it is (it may be non-convex); holes it encloses are filled,
  since no obstacle can get into them.
- ``"grown"`` (Fig. 13(a)): the object grown by 2 rho + epsilon (covers the robots at the
  immobilizing grasp, where they touch the object).

Both are *outer* approximations: shapely (GEOS) approximates arcs by inscribed chords, so every
radius is enlarged by 1 / cos(a / 2), a the widest chord angle GEOS uses, to make the polygon
contain the true round shape. The modified object only guides the path planner; Algorithm 1
(CLEAR) is what guarantees the real object and robots never touch an obstacle.
"""

from __future__ import annotations

import math

from shapely.geometry import Point
from shapely.geometry import Polygon as ShapelyPolygon
from shapely.ops import unary_union

from plans.micad import Micads
from plans.scene import Scene

FORMS = ("discs", "grown")
#: epsilon (m) when neither the caller nor the scene fixes it. 0.1 m keeps paths far enough from
#: obstacles that CLEAR rarely cuts a step on the lab scene (0.05 m: 112 steps, 0.1 m: 100),
#: while the corridor doorway still lets the object through.
DEFAULT_CLEARANCE_M = 0.1
#: Segments per quarter circle in shapely buffers (a full circle has 4 * QUAD_SEGS sides).
QUAD_SEGS = 8
#: Factor that makes the chords of a buffered arc lie outside the true arc. GEOS rounds a corner
#: fillet to the nearest whole number of quanta (pi / 2 / QUAD_SEGS), so a chord can span up to
#: 1.5 quanta (a full circle: exactly one quantum).
OUTER = 1.0 / math.cos(1.5 * (math.pi / 2 / QUAD_SEGS) / 2)


class ModifiedObjectError(ValueError):
    """Bad options for the modified object, or MICaDs that do not fit the object."""


def modified_object(
    scene: Scene,
    micads: Micads | None = None,
    *,
    clearance_m: float | None = None,
    form: str = "discs",
) -> ShapelyPolygon:
    """The modified object (object frame, metres) as a shapely Polygon without holes.

    `clearance_m` is epsilon; None takes `scene.clearance_m`, else DEFAULT_CLEARANCE_M.
    `micads` is required for form "discs" and ignored for "grown".
    """
    if form not in FORMS:
        raise ModifiedObjectError(
            f"modified object form must be one of {list(FORMS)}, got {form!r}"
        )
    eps = resolve_clearance(scene, clearance_m)
    rho = scene.robot_radius_m
    obj = scene.object.shape()
    if form == "grown":
        return _without_holes(obj.buffer((2.0 * rho + eps) * OUTER, quad_segs=QUAD_SEGS))
    if micads is None:
        raise ModifiedObjectError('modified object form "discs" needs the MICaDs')
    r = micads.radius_m
    if not (math.isfinite(r) and r > 0):
        raise ModifiedObjectError(f"MICaD radius must be a finite number > 0, got {r}")
    discs = [Point(c).buffer((r + rho) * OUTER, quad_segs=QUAD_SEGS) for c in micads.centers]
    body = unary_union([obj, *discs])
    if eps > 0:
        body = body.buffer(eps * OUTER, quad_segs=QUAD_SEGS)
    if body.geom_type != "Polygon":
        # Each robot disc touches the object at the grasp (its MICaD touches the grown edge), so
        # the union is connected; a gap means the MICaDs belong to another object or radius.
        raise ModifiedObjectError(
            "the robots' discs do not touch the object: the MICaDs do not belong to this object "
            f"(radius {r} m, robot radius {rho} m)"
        )
    return _without_holes(body)


def resolve_clearance(scene: Scene, clearance_m: float | None) -> float:
    """epsilon in metres: the argument, else the scene's `clearance`, else the default."""
    eps = clearance_m if clearance_m is not None else scene.clearance_m
    eps = DEFAULT_CLEARANCE_M if eps is None else float(eps)
    if not (math.isfinite(eps) and eps >= 0):
        raise ModifiedObjectError(f"clearance must be a finite number >= 0 (metres), got {eps}")
    return eps


def _without_holes(p: ShapelyPolygon) -> ShapelyPolygon:
    return ShapelyPolygon(p.exterior.coords)
