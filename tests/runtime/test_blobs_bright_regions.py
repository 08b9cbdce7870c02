"""A large bright region (sunlight on the floor) blinds only itself: the LEDs 20 px or more from
it are still found, in the blobs and through the localizer, on rendered frames of the lab rig."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from calibration.projection import backproject_to_plane
from drivers.camera.frame import Frame
from drivers.sim.ir_camera import IrCameraModel, IrCameraParams
from drivers.sim.sunlit_patch import add_sunlit_patch, distance_to_rect_px
from runtime.localization.blobs import detect_blobs
from runtime.localization.led_localizer import localize_frame_set
from tests.tools.exact_rig import exact_led_rig

ROOT = Path(__file__).resolve().parents[2]
RIG = exact_led_rig()
CAM = RIG.cameras[0]
PARAMS = IrCameraParams(bit_depth=8, stray_reflections=0, seed=4)
#: the issue's patch: 240 x 160 px in the middle of cam-1's image
PATCH = (520, 432, 240, 160)
#: robots around the patch: their image centres this far (px) from its left, top and right edges
CENTRES_PX = {
    "scout-1": (PATCH[0] - 62, 512),
    "scout-2": (640, PATCH[1] - 62),
    "scout-3": (842, 512),
}


def poses_around_patch() -> dict[str, tuple[float, float, float]]:
    height = RIG.pattern("scout-1").height_m
    poses = {}
    for k, (rid, px) in enumerate(CENTRES_PX.items()):
        x, y = backproject_to_plane(CAM.calibration, np.array([px], float), height)[0]
        poses[rid] = (float(x), float(y), 0.7 * k)
    return poses


def render(poses, level: float | None, seed: int = 0):
    """cam-1's frame of `poses`, with the patch at `level` counts (None: no patch), and the
    pixels of the LEDs it shows."""
    model = IrCameraModel(CAM.calibration, RIG, None, PARAMS)
    rng = np.random.default_rng(seed)
    image = model.render(poses, rng)
    if level is not None:
        image = add_sunlit_patch(image, PATCH, level, np.random.default_rng(seed + 1))
    leds = model.visible_leds(poses)
    return image, leds["pixel"][leds["in_image"] & ~leds["hidden"]]


@pytest.mark.parametrize("level", [90.0, 400.0], ids=["bright", "saturated"])
def test_leds_20_px_or_more_from_a_sunlit_patch_are_found(level):
    poses = poses_around_patch()
    image, leds_px = render(poses, level)
    gap = distance_to_rect_px(leds_px, PATCH)
    assert gap.min() >= 20 and gap.min() < 40  # the LEDs are near the patch, not far off
    blobs = detect_blobs(image, keep_rejected=True)
    found = np.array([[b.x_px, b.y_px] for b in blobs if b.rejected is None])
    # every LED has its blob, and nothing inside the patch is taken for an LED
    dist = np.linalg.norm(found[:, None] - leds_px[None], axis=2)
    assert (dist.min(axis=0) < 0.5).all(), dist.min(axis=0)
    assert len(found) == len(leds_px)
    patch_blobs = [
        b for b in blobs if distance_to_rect_px(np.array([[b.x_px, b.y_px]]), PATCH)[0] == 0
    ]
    assert patch_blobs and all(b.rejected for b in patch_blobs)


def test_the_localizer_finds_every_robot_beside_a_sunlit_patch_as_without_it():
    poses = poses_around_patch()
    clean = localize_frame_set(RIG, {CAM.id: Frame(CAM.id, 1.0, render(poses, None)[0])})
    lit = localize_frame_set(RIG, {CAM.id: Frame(CAM.id, 1.0, render(poses, 400.0)[0])})
    assert sorted(clean.fixes) == sorted(lit.fixes) == sorted(poses)
    for rid, fix in lit.fixes.items():
        x, y, _ = poses[rid]
        assert math.hypot(fix.x_m - x, fix.y_m - y) <= fix.bound_m
        assert fix.leds_used == clean.fixes[rid].leds_used
