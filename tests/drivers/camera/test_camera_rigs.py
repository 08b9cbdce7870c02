"""The shipped simulated rigs (plans/rigs/): valid, the fleet's robot ids, every robot target of
the example plan seen whole by some camera at the LED height, and the cameras' footprints
overlapping where the robots cross from one camera to the next."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import Polygon

from calibration.projection import footprint_on_plane, project_points
from calibration.rig import load_rig
from plans.plan import load_plan
from runtime.config import default_fleet

ROOT = Path(__file__).resolve().parents[3]
SCENES = ("lab", "open", "corridor")
#: An LED this close to the image border (px) would be a clipped blob.
BORDER_PX = 6.0


def pattern_circle(rig, robot_id, samples=24):
    """Where the robot's LEDs can be at any heading: a circle of its farthest LED's radius."""
    p = rig.pattern(robot_id)
    r = float(np.max(np.linalg.norm(p.leds_m, axis=1)))
    a = np.linspace(0, 2 * np.pi, samples, endpoint=False)
    return np.column_stack([r * np.cos(a), r * np.sin(a)]), p.height_m


def sees_whole(cal, centre_xy, circle, height_m) -> bool:
    pts = np.column_stack([circle + centre_xy, np.full(len(circle), height_m)])
    px = project_points(cal, pts)
    w, h = cal.image_size
    return bool(
        np.all((px[:, 0] >= BORDER_PX - 0.5) & (px[:, 0] <= w - 0.5 - BORDER_PX))
        and np.all((px[:, 1] >= BORDER_PX - 0.5) & (px[:, 1] <= h - 0.5 - BORDER_PX))
    )


@pytest.mark.parametrize("scene", SCENES)
def test_every_robot_target_is_seen_whole_by_a_camera_and_handovers_lie_in_overlaps(scene):
    rig = load_rig(ROOT / "plans" / "rigs" / f"{scene}.yaml")
    plan = load_plan(ROOT / "plans" / "examples" / f"{scene}.yaml")
    ids = [r.id for r in default_fleet().robots]
    assert [p.robot_id for p in rig.patterns] == ids
    for i, rid in enumerate(ids):
        circle, height = pattern_circle(rig, rid)
        seen_by = [
            {c.id for c in rig.cameras if sees_whole(c.calibration, step.robots[i], circle, height)}
            for step in plan.steps
        ]
        for k, cams in enumerate(seen_by):
            assert cams, f"{scene}: step {k}: {rid} at {plan.steps[k].robots[i]} seen by no camera"
        for k in range(len(seen_by) - 1):
            assert seen_by[k] & seen_by[k + 1], (
                f"{scene}: {rid} moves from step {k} to {k + 1} between cameras "
                f"{sorted(seen_by[k])} and {sorted(seen_by[k + 1])} that share no view"
            )


@pytest.mark.parametrize("scene", SCENES)
def test_consecutive_cameras_overlap_on_the_led_plane(scene):
    rig = load_rig(ROOT / "plans" / "rigs" / f"{scene}.yaml")
    feet = [Polygon(footprint_on_plane(c.calibration, rig.led_height_m)) for c in rig.cameras]
    for a, b in zip(feet, feet[1:]):
        assert a.is_valid and b.is_valid
        assert a.intersection(b).area > 2.0  # m^2: room for a whole robot and its moves
    assert all(5.0 < f.bounds[2] - f.bounds[0] + f.bounds[3] - f.bounds[1] for f in feet)
