"""Which part of the floor nothing can check: no beacon sees a camera move there, no overlap.

A camera is checked by its beacons when at least `BeaconParams.min_beacons` of the rig's beacons
lie inside its image; the floor a checked camera sees is covered, and so is the floor two
cameras see (a disagreement there shows, though with two cameras alone it cannot say which one
moved). What is left, on the LED plane of the rig, is said at the start of a run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from shapely.geometry import MultiPoint, Polygon
from shapely.ops import unary_union

from calibration.markers import marker_array
from calibration.projection import footprint_on_plane, project_points
from calibration.rig import Rig
from runtime.localization.beacons import DEFAULT_BEACONS, BeaconParams


@dataclass(frozen=True)
class UncheckedFloor:
    """Per camera without enough beacons, the floor only it sees (m^2), and the total."""

    area_m2: float
    by_camera: dict[str, float]
    bounds: tuple[float, float, float, float] | None  # xmin, ymin, xmax, ymax of all of it

    def describe(self) -> str:
        if self.area_m2 <= 0:
            return "every camera is checked by its beacons or its overlaps"
        cams = ", ".join(f"{c} {a:.1f} m^2" for c, a in sorted(self.by_camera.items()) if a > 0)
        x0, y0, x1, y1 = self.bounds or (0, 0, 0, 0)
        return (
            f"{self.area_m2:.1f} m^2 of the floor (within x {x0:.2f}..{x1:.2f} m, y {y0:.2f}.."
            f"{y1:.2f} m) is seen by one camera with fewer than 2 beacons and no overlap: a "
            f"camera moved there goes unnoticed ({cams}); beacons there would check it"
        )


def _footprint(cal, height_m: float) -> Polygon:
    pts = footprint_on_plane(cal, height_m)
    return MultiPoint([tuple(p) for p in pts]).convex_hull if len(pts) >= 3 else Polygon()


def unchecked_floor(rig: Rig, params: BeaconParams = DEFAULT_BEACONS) -> UncheckedFloor:
    """The floor (on the rig's LED plane) that no beacon and no overlap can check."""
    beacons = marker_array(rig.beacons)
    feet = {c.id: _footprint(c.calibration, rig.led_height_m) for c in rig.cameras}
    by_camera: dict[str, float] = {}
    left = []
    for cam in rig.cameras:
        cal = cam.calibration
        w, h = cal.image_size
        seen = 0
        if len(beacons):
            px = project_points(cal, beacons)
            depth = (beacons - (-cal.rotation.T @ np.asarray(cal.tvec))) @ cal.rotation[2]
            seen = int(
                np.sum(
                    (depth > 0)
                    & (px[:, 0] >= 0)
                    & (px[:, 0] < w)
                    & (px[:, 1] >= 0)
                    & (px[:, 1] < h)
                )
            )
        if seen >= params.min_beacons:
            continue
        others = unary_union([f for cid, f in feet.items() if cid != cam.id])
        alone = feet[cam.id].difference(others)
        by_camera[cam.id] = float(alone.area)
        left.append(alone)
    region = unary_union(left) if left else Polygon()
    area = float(region.area)
    return UncheckedFloor(area, by_camera, tuple(region.bounds) if area > 0 else None)
