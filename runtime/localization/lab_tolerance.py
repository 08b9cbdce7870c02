"""What the lab varies and no residual shows: LED height, robot lean, motion within a frame set.

Each enters a fix's bound as the largest shift it can cause (added to the statistical bound of
runtime/localization/fix_bound.py: the errors are bounded, not random):

* **LED height.** An LED `dh` above its stated plane is seen along a ray that meets the stated
  plane `dh tan(a)` farther from the camera's nadir (a: the ray's angle from the vertical, up
  to ~50 deg in the corners of the lab's lenses), so the fix moves by up to
  `led_height_tolerance_m x tan(a)`; the largest over the fix's cameras and LEDs.
* **Lean.** A robot leaning by `phi` (a bump under a wheel, a worn caster) carries its LED plate
  sideways by `height_m x sin(phi)` (its floor position is what the fix gives) and lifts LEDs at
  radius r from its centre by up to `r sin(phi)`, which the viewing angle turns into
  `r sin(phi) tan(a)` more.
* **Time spread.** The frames of a fused fix may have been exposed `spread` seconds apart; a robot
  moving at up to `speed_m_s` has moved `speed_m_s x spread` between them.

The tolerances are the rig's (`led_height_tolerance_m`, `lean_tolerance_rad`, per robot:
calibration/rig.py; defaults from what a Scout's LED mount can do: calibration/led_patterns.py).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from calibration.led_patterns import LedPattern
from runtime.localization.per_object import PerObject


def tan_view(centre_m: np.ndarray, points_xy: Sequence[Sequence[float]], height_m: float) -> float:
    """The largest tan of the angle from the vertical at which a camera at `centre_m` (3,)
    sees points (n, 2; a list of (x, y) or an array) of the plane z = `height_m`. Plain floats:
    a fix has a few points and cameras."""
    cx, cy, cz = np.asarray(centre_m, dtype=float)[:3].tolist()
    far = 0.0  # as numpy's max(initial=0.0): a NaN stays
    for px, py in points_xy:
        dx, dy = px - cx, py - cy
        h = math.sqrt(dx * dx + dy * dy)
        if h > far or h != h:
            far = h
    return far / max(cz - height_m, 1e-6)


def tolerance_m(
    pattern: LedPattern, points_xy: np.ndarray, camera_centres_m: Sequence[np.ndarray]
) -> float:
    """The largest shift (m) of a fix of `pattern` whose LED points (n, 2) the cameras at
    `camera_centres_m` saw, from the LED height and lean the pattern's tolerances allow."""
    pts = np.asarray(points_xy, float).reshape(-1, 2).tolist()
    views = [tan_view(c, pts, pattern.height_m) for c in camera_centres_m]
    t = max(views, default=0.0)
    reach = _reach_m(pattern)
    lean = math.sin(pattern.lean_tolerance_rad)
    return pattern.height_tolerance_m * t + pattern.height_m * lean + reach * lean * t


_REACH: PerObject[float] = PerObject()


def _reach_m(pattern: LedPattern) -> float:
    """The pattern's outermost LED's distance from the robot's centre (m), once per pattern."""
    return _REACH.get(pattern, lambda: _reach_of(np.asarray(pattern.leds_m, float)))


def _reach_of(leds: np.ndarray) -> float:
    return float(np.sqrt((leds * leds).sum(axis=1)).max(initial=0.0))


def motion_m(frame_times_s: Sequence[float], speed_m_s: float) -> float:
    """How far a robot at up to `speed_m_s` moves between the frames of a fused fix (m)."""
    if len(frame_times_s) < 2:
        return 0.0
    return speed_m_s * (max(frame_times_s) - min(frame_times_s))


def worst_tolerance_m(rig) -> float:
    """The largest shift (m) the rig's LED height and lean tolerances can add to a fix's bound
    anywhere in its cameras' images (at their corners): what a margin derived from the rig
    (`micad plan --rig`) has to allow for them."""
    from calibration.projection import camera_centre_m, footprint_on_plane

    out = 0.0
    for cam in rig.cameras:
        if not cam.calibration.has_pose:
            continue
        centre = camera_centre_m(cam.calibration)
        for p in rig.patterns:
            corners = footprint_on_plane(cam.calibration, p.height_m)
            out = max(out, tolerance_m(p, corners, [centre]))
    return out
