"""The simulated IR cameras: LEDs where the true camera projects them (sub-pixel), the right
flux, occlusion by tall obstacles and the object, noise of the stated size, saturation, and
seeded timing faults (dropped and late frames, jitter)."""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from calibration.camera_file import CameraCalibration
from calibration.projection import camera_centre_m, project_points
from calibration.rig import load_rig
from drivers.camera.source import CameraTimeout, open_camera
from drivers.sim.ir_camera import (
    DEFAULT_CALIBRATION_ERROR,
    REFERENCE_DISTANCE_M,
    IrCameraModel,
    IrCameraParams,
    SimCameraFactory,
    StrayReflection,
    perturbed_calibration,
    render_ir_image,
)
from plans.scene import load_scene, scene_from_dict

ROOT = Path(__file__).resolve().parents[2]
RIG = load_rig(ROOT / "plans" / "rigs" / "lab.yaml")
SCENE = load_scene(ROOT / "plans" / "scenes" / "lab.yaml")
#: No noise, no background, no strays: the image is the LEDs' light alone.
CLEAN = IrCameraParams(
    bit_depth=16,
    led_flux_dn=800.0,
    read_noise_dn=0.0,
    background_dn=0.0,
    black_level_dn=0.0,
    electrons_per_dn=1e12,
    stray_reflections=0,
)
POSES = {"scout-1": (4.3, 3.2, 0.4), "scout-2": (2.0, 1.8, -1.2), "scout-3": (7.5, 4.6, 2.5)}


class StaticWorld:
    """A world that stands still: what `SimulatedFleet.ground_truth()` returns, fixed."""

    def __init__(self, robot_poses, object_pose=(0.0, 0.0, 0.0)):
        self.robot_poses = tuple(robot_poses)
        self.object_pose = object_pose
        self.sim_time_s = 0.0

    def ground_truth(self):
        return self


def centroid(image: np.ndarray, u: float, v: float, half: int = 5) -> tuple[float, float]:
    x0, y0 = int(round(u)) - half, int(round(v)) - half
    w = image[y0 : y0 + 2 * half + 1, x0 : x0 + 2 * half + 1].astype(float)
    ys, xs = np.mgrid[y0 : y0 + 2 * half + 1, x0 : x0 + 2 * half + 1]
    return float((w * xs).sum() / w.sum()), float((w * ys).sum() / w.sum())


def test_led_images_are_centred_on_the_true_projection_to_a_hundredth_of_a_pixel():
    cal = RIG.camera("cam-2").calibration
    model = IrCameraModel(cal, RIG, SCENE, CLEAN)
    image = model.render(POSES, np.random.default_rng(0))
    leds = model.visible_leds(POSES)
    seen = np.flatnonzero(leds["in_image"] & ~leds["hidden"])
    assert len(seen) >= 10
    expected = project_points(cal, leds["world_m"][seen])  # the calibration module's projection
    for px, (u, v) in zip(leds["pixel"][seen], expected):
        assert np.hypot(*(px - (u, v))) < 1e-6
        cu, cv = centroid(image, u, v)
        assert math.hypot(cu - u, cv - v) < 0.01, (u, v, cu, cv)


def straight_down_camera(x: float, y: float, height_m: float) -> CameraCalibration:
    k = np.array([[700.0, 0.0, 639.5], [0.0, 700.0, 511.5], [0.0, 0.0, 1.0]])
    r = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
    return CameraCalibration(
        camera="cam-1",
        image_size=(1280, 1024),
        camera_matrix=k,
        dist_coeffs=np.zeros(5),
        rvec=cv2.Rodrigues(r)[0].reshape(3),
        tvec=-r @ np.array([x, y, height_m]),
    )


def test_an_led_straight_below_at_the_reference_distance_gives_the_stated_flux():
    led_h = RIG.pattern("scout-1").height_m
    pose = (5.0, 3.0, 0.0)
    led = RIG.pattern("scout-1").leds_m[0] + np.array(pose[:2])
    cal = straight_down_camera(led[0], led[1], led_h + REFERENCE_DISTANCE_M)
    no_beacons = dataclasses.replace(RIG, beacons=())  # the LEDs' light alone
    model = IrCameraModel(cal, no_beacons, None, CLEAN)
    image = model.render({"scout-1": pose}, np.random.default_rng(0)).astype(float) / 257.0
    u, v = 639.5, 511.5
    window = image[int(v) - 8 : int(v) + 10, int(u) - 8 : int(u) + 10]
    assert window.sum() == pytest.approx(CLEAN.led_flux_dn, rel=2e-3)
    # the further LEDs of the pattern are dimmer: distance squared, emission and field angle
    assert image.sum() < 5 * CLEAN.led_flux_dn


def _box(name, x0, y0, x1, y1, height_m):
    return {
        "name": name,
        "vertices": [[x0, y0], [x1, y0], [x1, y1], [x0, y1]],
        "height_m": height_m,
    }


def test_a_tall_obstacle_hides_the_leds_behind_it_from_one_camera_only():
    where = np.array(POSES["scout-1"][:2])
    c1 = camera_centre_m(RIG.camera("cam-1").calibration)
    c2 = camera_centre_m(RIG.camera("cam-2").calibration)
    to_c1 = (c1[:2] - where) / np.linalg.norm(c1[:2] - where)
    assert np.dot(to_c1, c2[:2] - where) < 0  # the cameras look from opposite sides
    wall_centre = where + 0.6 * to_c1
    data = copy.deepcopy(yaml.safe_load((ROOT / "plans/scenes/lab.yaml").read_text()))
    x, y = wall_centre
    data["obstacles"] = [_box("screen", x - 0.3, y - 0.3, x + 0.3, y + 0.3, 2.0)]
    walled = scene_from_dict(data, "walled.yaml")
    poses = {"scout-1": POSES["scout-1"]}
    for cam, hidden in (("cam-1", True), ("cam-2", False)):
        cal = RIG.camera(cam).calibration
        model = IrCameraModel(cal, RIG, walled, CLEAN)
        leds = model.visible_leds(poses)
        assert leds["in_image"].all()
        assert leds["hidden"].all() == hidden and leds["hidden"].any() == hidden
        image = model.render(poses, np.random.default_rng(0))
        bright = [image[int(round(v)), int(round(u))] for u, v in leds["pixel"]]
        assert (max(bright) == 0) if hidden else (min(bright) > 1000)
        # the same wall only 0.3 m tall is below the LED plane and hides nothing
        low = dataclasses.replace(
            walled,
            obstacles=(dataclasses.replace(walled.obstacles[0], height_m=0.3),),
        )
        assert not IrCameraModel(cal, RIG, low, CLEAN).visible_leds(poses)["hidden"].any()


def test_the_object_hides_leds_only_when_it_is_taller_than_the_led_plane():
    rid = "scout-1"
    pose = POSES[rid]
    cal = RIG.camera("cam-1").calibration
    c = camera_centre_m(cal)
    toward = (c[:2] - np.array(pose[:2])) / np.linalg.norm(c[:2] - np.array(pose[:2]))
    object_pose = (*(np.array(pose[:2]) + 0.75 * toward), 0.0)
    for height, hides in ((None, False), (0.4, False), (1.2, True)):
        data = yaml.safe_load((ROOT / "plans/scenes/lab.yaml").read_text())
        data["obstacles"] = []
        if height is not None:
            data["object"]["height_m"] = height
        scene = scene_from_dict(data, "tall-object.yaml")
        leds = IrCameraModel(cal, RIG, scene, CLEAN).visible_leds({rid: pose}, object_pose)
        assert leds["hidden"].any() == hides


def test_background_noise_has_the_stated_mean_and_spread():
    p = IrCameraParams(stray_reflections=0)
    cal = RIG.camera("cam-1").calibration
    model = IrCameraModel(cal, RIG, None, p)
    image = model.render({}, np.random.default_rng(3)).astype(float)
    centre = image[412:612, 540:740]  # on axis the lens' falloff is ~1
    signal = p.background_dn
    sigma = math.sqrt(signal * p.gain / p.electrons_per_dn + p.read_noise_dn**2 + 1 / 12)
    assert centre.mean() == pytest.approx(p.black_level_dn + signal, abs=0.3)
    assert centre.std() == pytest.approx(sigma, rel=0.1)
    # the corners get less light through the lens
    assert image[:60, :60].mean() < centre.mean() - 1.0


def test_renders_are_seeded_and_saturate_at_full_scale():
    cal = RIG.camera("cam-2").calibration
    model = IrCameraModel(cal, RIG, SCENE, IrCameraParams())
    a = model.render(POSES, np.random.default_rng(7))
    b = model.render(POSES, np.random.default_rng(7))
    c = model.render(POSES, np.random.default_rng(8))
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    hot = IrCameraParams(led_flux_dn=20000.0, stray_reflections=0)
    for bits, top in ((8, 255), (16, 65535)):
        img = IrCameraModel(cal, RIG, SCENE, dataclasses.replace(hot, bit_depth=bits)).render(
            POSES, np.random.default_rng(0)
        )
        assert img.dtype == (np.uint8 if bits == 8 else np.uint16)
        assert img.max() == top
        assert (img == top).sum() >= 10 * 3  # a saturated plateau on every LED


def test_the_true_camera_differs_from_its_file_by_a_small_seeded_error():
    cal = RIG.camera("cam-1").calibration
    shifts, angles = [], []
    for seed in range(20):
        true = perturbed_calibration(cal, DEFAULT_CALIBRATION_ERROR, np.random.default_rng(seed))
        shifts.append(np.linalg.norm(camera_centre_m(true) - camera_centre_m(cal)))
        turn = true.rotation @ cal.rotation.T
        angles.append(math.degrees(np.linalg.norm(cv2.Rodrigues(turn)[0])))
        assert true.camera_matrix[0, 0] == pytest.approx(cal.camera_matrix[0, 0], rel=0.003)
    assert 0.0003 < np.median(shifts) < 0.004
    assert 0.02 < np.median(angles) < 0.2
    exact = SimCameraFactory(StaticWorld([]), RIG, SCENE, calibration_error=None)
    assert exact.true_calibration("cam-1") is cal
    again = SimCameraFactory(StaticWorld([]), RIG, SCENE, seed=4)
    other = SimCameraFactory(StaticWorld([]), RIG, SCENE, seed=5)
    same = SimCameraFactory(StaticWorld([]), RIG, SCENE, seed=4)
    assert np.array_equal(again.true_calibration("cam-2").tvec, same.true_calibration("cam-2").tvec)
    assert not np.array_equal(
        again.true_calibration("cam-2").tvec, other.true_calibration("cam-2").tvec
    )


def test_stray_reflections_are_static_and_placed_where_asked():
    cal = RIG.camera("cam-1").calibration
    spot = StrayReflection((2.0, 2.0, 0.0), flux_dn=1500.0, sigma_px=1.0)
    factory = SimCameraFactory(
        StaticWorld([]), RIG, SCENE, CLEAN, calibration_error=None, strays=[spot]
    )
    cam = factory.open("cam-1", time.monotonic)
    ((u, v),) = project_points(cal, np.array([spot.xyz_m]))
    frames = [cam.read(1.0) for _ in range(2)]
    for f in frames:
        cu, cv = centroid(f.image, u, v)
        assert math.hypot(cu - u, cv - v) < 0.01
    assert np.array_equal(frames[0].image, frames[1].image)  # no noise in CLEAN: the same spot
    seeded = SimCameraFactory(StaticWorld([]), RIG, SCENE, IrCameraParams(stray_reflections=9))
    seen = sum(len(m.strays_seen) for m in seeded.models.values())
    assert 0 < seen <= 27


class FastClock:
    """Ten seconds of camera time per wall second."""

    def __call__(self) -> float:
        return time.monotonic() * 10.0


def test_frames_come_at_the_camera_rate_with_seeded_drops_late_frames_and_jitter():
    p = IrCameraParams(drop_prob=0.25, late_prob=0.25, late_s=0.03, jitter_s=0.001)
    world = StaticWorld([POSES[r] for r in ("scout-1", "scout-2", "scout-3")])
    factory = SimCameraFactory(world, RIG, SCENE, p, seed=11)
    cam = open_camera("sim", "cam-2", clock=FastClock(), sim=factory)
    frames = [cam.read(1.0) for _ in range(160)]
    period = 1.0 / 15.0  # the rig's settings.fps
    t = np.array([f.t_s for f in frames]) - cam.phase_s
    offset_s = (t + period / 2) % period - period / 2  # from the nearest frame tick
    late = np.abs(offset_s - p.late_s) < 0.006
    on_time = np.abs(offset_s) < 0.006
    assert np.all(late | on_time)
    assert 0.12 < late.mean() < 0.38
    assert 0.12 < cam.dropped / (cam.dropped + len(frames)) < 0.38
    assert np.std(offset_s[on_time]) == pytest.approx(p.jitter_s, rel=0.4)
    assert all(b.index == a.index + 1 for a, b in zip(frames, frames[1:]))
    assert cam.last_truth is world


def test_a_camera_whose_clock_stands_still_times_out():
    factory = SimCameraFactory(StaticWorld([]), RIG, SCENE)
    cam = factory.open("cam-1", lambda: 100.0)
    start = time.monotonic()
    with pytest.raises(CameraTimeout, match="cam-1"):
        cam.read(0.2)
    assert time.monotonic() - start < 0.6


def test_the_functional_render_matches_the_model():
    cal = RIG.camera("cam-3").calibration
    img = render_ir_image(cal, RIG, POSES, SCENE, CLEAN, np.random.default_rng(0))
    ref = IrCameraModel(cal, RIG, SCENE, CLEAN).render(POSES, np.random.default_rng(0))
    assert np.array_equal(img, ref)
