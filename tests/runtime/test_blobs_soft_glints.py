"""A soft glint on the floor (the simulator's "larger, softer" stray: sigma 2.5-5 px, 1-4 LEDs'
flux) inside a robot's footprint is one blob rejected as too wide for an LED, never a crowd of
LED-like peaks: the LEDs beside it are still found, in the blobs and through the localizer, on
rendered frames of the lab rig."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from drivers.camera.frame import Frame
from drivers.sim.ir_camera import IrCameraModel, IrCameraParams, StrayReflection
from plans.geometry import to_world
from runtime.localization.blobs import detect_blobs
from runtime.localization.led_localizer import localize_frame_set
from tests.tools.exact_rig import exact_led_rig

ROOT = Path(__file__).resolve().parents[2]
RIG = exact_led_rig()
CAM = RIG.cameras[0]
PARAMS = IrCameraParams(bit_depth=8, stray_reflections=0, seed=4)
POSES = {"scout-1": (2.1, 2.0, 0.4), "scout-2": (2.7, 1.6, 2.0), "scout-3": (1.5, 2.5, -1.0)}
#: where on scout-1's footprint the glint lies (robot frame, m): its centre, ~30 px from its
#: LEDs, and between three LEDs, ~12-15 px from them (as in the run that paused)
SPOTS_M = {"centre": (0.0, 0.0), "between": (0.08, 0.03)}


def render(glint: StrayReflection | None, seed: int = 0):
    """cam-1's frame of POSES with `glint` on the floor, and the pixels of the LEDs it shows."""
    model = IrCameraModel(CAM.calibration, RIG, None, PARAMS, strays=[glint] if glint else [])
    image = model.render(POSES, np.random.default_rng(seed))
    leds = model.visible_leds(POSES)
    return image, leds["pixel"][leds["in_image"] & ~leds["hidden"]], model


def glint_at(spot: str, sigma_px: float, flux_leds: float, **streak) -> StrayReflection:
    x, y = to_world(POSES["scout-1"], np.array([SPOTS_M[spot]]))[0]
    flux = PARAMS.led_flux_dn * flux_leds
    return StrayReflection((float(x), float(y), 0.0), flux, sigma_px, **streak)


CASES = [
    (spot, sigma, flux)
    for spot in SPOTS_M
    for sigma, flux in [(3.0, 1.0), (3.0, 4.0), (4.0, 2.5), (5.0, 1.0), (5.0, 4.0)]
]


@pytest.mark.parametrize(("spot", "sigma_px", "flux_leds"), CASES)
def test_a_soft_glint_is_one_rejected_blob_and_the_leds_beside_it_are_found(
    spot, sigma_px, flux_leds
):
    glint = glint_at(spot, sigma_px, flux_leds)
    for seed in range(3):
        image, leds_px, model = render(glint, seed)
        glint_px = model.project(np.array([glint.xyz_m]))[0][0]
        assert np.linalg.norm(leds_px - glint_px, axis=1).min() < 40  # beside the LEDs
        blobs = detect_blobs(image, keep_rejected=True)
        found = np.array([[b.x_px, b.y_px] for b in blobs if b.rejected is None])
        dist = np.linalg.norm(found[:, None] - leds_px[None], axis=2)
        # every LED has its blob, and every accepted blob is an LED
        assert (dist.min(axis=0) < 0.5).all(), dist.min(axis=0)
        assert (dist.min(axis=1) < 0.5).all(), found[dist.min(axis=1) >= 0.5]
        near = [b for b in blobs if math.dist((b.x_px, b.y_px), glint_px) < 1.5 * sigma_px]
        assert near and all(b.rejected for b in near)


@pytest.mark.parametrize(("spot", "sigma_px", "flux_leds"), CASES)
def test_the_localizer_finds_the_robot_with_a_soft_glint_in_its_footprint(
    spot, sigma_px, flux_leds
):
    glint = glint_at(spot, sigma_px, flux_leds)
    clean = localize_frame_set(RIG, {CAM.id: Frame(CAM.id, 1.0, render(None)[0])})
    lit = localize_frame_set(RIG, {CAM.id: Frame(CAM.id, 1.0, render(glint)[0])})
    assert sorted(clean.fixes) == sorted(lit.fixes) == sorted(POSES), lit.refused
    for rid, fix in lit.fixes.items():
        x, y, _ = POSES[rid]
        assert math.hypot(fix.x_m - x, fix.y_m - y) <= fix.bound_m
        assert fix.leds_used == clean.fixes[rid].leds_used


@pytest.mark.parametrize("spot", sorted(SPOTS_M))
@pytest.mark.parametrize(("length_px", "angle_rad"), [(10.0, 0.3), (16.0, 1.2), (24.0, 2.4)])
def test_a_streak_beside_the_leds_is_no_crowd_of_leds_and_the_robot_is_found(
    spot, length_px, angle_rad
):
    # the simulator's third kind of stray: a streak off a shiny edge (1-3 LEDs' flux)
    streak = glint_at(
        spot, 1.5 * PARAMS.psf_sigma_px, 2.0, length_px=length_px, angle_rad=angle_rad
    )
    image, leds_px, model = render(streak)
    blobs = detect_blobs(image, keep_rejected=True)
    found = np.array([[b.x_px, b.y_px] for b in blobs if b.rejected is None])
    dist = np.linalg.norm(found[:, None] - leds_px[None], axis=2)
    assert (dist.min(axis=1) < 0.5).all(), found[dist.min(axis=1) >= 0.5]
    lit = localize_frame_set(RIG, {CAM.id: Frame(CAM.id, 1.0, image)})
    assert sorted(lit.fixes) == sorted(POSES), lit.refused
