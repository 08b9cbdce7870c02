"""Blob detection on rendered IR images: sub-pixel centroids of LED spots in 8- and 16-bit
images, saturated spots kept and flagged, touching spots split, glints and streaks rejected; the
centroid noise each blob reports is what repeated frames show; the image noise is measured
without the background's falloff; a frame set's images give the blobs each gives alone."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from calibration.projection import project_points
from calibration.rig import load_rig
from drivers.sim.ir_camera import IrCameraModel, IrCameraParams, StrayReflection, add_spot
from plans.geometry import to_world
from runtime.localization.blobs import Blob, background_level, detect_blobs, detect_blobs_in

ROOT = Path(__file__).resolve().parents[2]
# the LEDs alone: the shipped rig's floor beacons are lit spots of their own
RIG = dataclasses.replace(load_rig(ROOT / "plans" / "rigs" / "lab.yaml"), beacons=())
CAM = RIG.cameras[0].calibration
POSES = {"scout-1": (2.0, 1.9, 0.4), "scout-2": (2.6, 2.5, -1.2), "scout-3": (1.3, 2.6, 2.5)}


def true_pixels(poses) -> np.ndarray:
    pts = []
    for rid, pose in poses.items():
        p = RIG.pattern(rid)
        xy = to_world(pose, p.leds_m)
        pts.append(np.column_stack([xy, np.full(len(xy), p.height_m)]))
    return project_points(CAM, np.vstack(pts))


def render(params: IrCameraParams, poses=POSES, strays=()) -> np.ndarray:
    model = IrCameraModel(CAM, RIG, None, params, strays)
    return model.render(poses, np.random.default_rng(1))


def nearest(blobs: list[Blob], px: np.ndarray) -> tuple[np.ndarray, list[Blob]]:
    b = np.array([[q.x_px, q.y_px] for q in blobs])
    d = np.linalg.norm(px[:, None, :] - b[None, :, :], axis=2)
    return d.min(axis=1), [blobs[i] for i in d.argmin(axis=1)]


@pytest.mark.parametrize("bits", [8, 16])
def test_led_centroids_are_sub_pixel_in_8_and_16_bit_images(bits):
    img = render(IrCameraParams(bit_depth=bits, stray_reflections=0))
    assert img.dtype == (np.uint8 if bits == 8 else np.uint16)
    truth = true_pixels(POSES)
    blobs = detect_blobs(img)
    assert len(blobs) == len(truth)  # one blob per LED, nothing else
    err, _ = nearest(blobs, truth)
    assert float(np.sqrt(np.mean(err**2))) < 0.06
    assert err.max() < 0.15


def test_saturated_spots_are_flagged_and_still_centred():
    img = render(IrCameraParams(bit_depth=8, gain=6.0, stray_reflections=0))
    truth = true_pixels(POSES)
    err, found = nearest(detect_blobs(img), truth)
    assert all(b.saturated for b in found)
    assert (img == 255).sum() > 3 * len(truth)  # really clipped, several pixels per spot
    assert err.max() < 0.15


def test_two_touching_spots_are_split_into_two_leds():
    img = np.full((60, 60), 8.0)
    for u, v in ((27.3, 30.1), (31.9, 30.8)):  # 4.7 px apart: one component at the threshold
        add_spot(img, u, v, 1500.0, 1.0)
    blobs = detect_blobs(np.clip(np.rint(img), 0, 255).astype(np.uint8))
    assert len(blobs) == 2 and all(b.merged for b in blobs)
    err, _ = nearest(blobs, np.array([[27.3, 30.1], [31.9, 30.8]]))
    assert err.max() < 0.1


def test_glints_and_streaks_are_rejected_and_led_like_strays_kept():
    x, y = 1.2, 1.2  # bare floor in the camera's view, away from the robots
    strays = [
        StrayReflection((x, y, 0.0), 6000.0, 3.5),  # a large soft glint
        StrayReflection((x + 0.6, y, 0.0), 5000.0, 1.4, length_px=18.0, angle_rad=0.7),  # a streak
        StrayReflection((x, y + 0.6, 0.0), 1500.0, 0.95),  # looks like an LED
    ]
    img = render(IrCameraParams(bit_depth=8, stray_reflections=0), strays=strays)
    kept = detect_blobs(img)
    everything = detect_blobs(img, keep_rejected=True)
    stray_px = project_points(CAM, np.array([s.xyz_m for s in strays]))
    d_kept, _ = nearest(kept, stray_px)
    assert d_kept[0] > 5 and d_kept[1] > 5  # glint and streak are not LEDs
    assert d_kept[2] < 0.2  # an LED-like reflection is an LED as far as an image can tell
    d_all, why = nearest(everything, stray_px[:2])
    assert all(b.rejected for b in why) and d_all.max() < 12
    err, _ = nearest(kept, true_pixels(POSES))
    assert err.max() < 0.15  # the robots' LEDs are all still there


def test_a_dark_image_has_no_blobs_and_bad_images_are_refused():
    assert detect_blobs(np.full((64, 64), 12, np.uint8)) == []
    with pytest.raises(ValueError, match="2-D"):
        detect_blobs(np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(ValueError, match="uint8 or uint16"):
        detect_blobs(np.zeros((4, 4), np.float32))


def test_params_change_the_detector_not_the_defaults():
    img = render(IrCameraParams(bit_depth=16, stray_reflections=0))
    strict = dataclasses.replace(
        detect_blobs.__defaults__[0], snr_threshold=1e9, min_contrast_8bit=250.0
    )
    assert detect_blobs(img, strict) == []
    assert len(detect_blobs(img)) == len(true_pixels(POSES))
    assert math.isfinite(detect_blobs(img)[0].sigma_px)


@pytest.mark.parametrize("bits", [8, 16])
def test_each_blob_reports_the_centroid_noise_that_repeated_frames_show(bits):
    """The background's noise and the LED's own shot noise: scatter over 40 frames against the
    blobs' sigma_xy_px (a dim robot far out, a bright one near the image centre)."""
    model = IrCameraModel(CAM, RIG, None, IrCameraParams(bit_depth=bits, stray_reflections=0), ())
    poses = {"scout-1": (3.5, 3.0, 1.0), "scout-2": (0.6, 0.4, 2.0)}
    truth = true_pixels(poses)
    rng = np.random.default_rng(7)
    errors, predicted = [], []
    for _ in range(40):
        err, found = nearest(detect_blobs(model.render(poses, rng)), truth)
        assert err.max() < 0.3
        b = np.array([[q.x_px, q.y_px] for q in found])
        errors.append(b)
        predicted.append([q.sigma_xy_px for q in found])
    scatter = np.array(errors).std(axis=0).mean(axis=1)  # per LED, per axis
    ratio = scatter / np.array(predicted).mean(axis=0)
    assert 0.75 < float(np.median(ratio)) < 1.25 and ratio.max() < 1.6


def test_the_image_noise_is_measured_without_the_background_falloff():
    rng = np.random.default_rng(2)
    h, w = 1024, 1280
    yy, xx = np.mgrid[0:h, 0:w]
    falloff = 40.0 * np.exp(-((xx - 640.0) ** 2 + (yy - 512.0) ** 2) / (2 * 500.0**2))
    for sigma, scale, dtype in ((1.7, 1.0, np.uint8), (1.7, 257.0, np.uint16)):
        img = (falloff + 10.0 + rng.normal(0.0, sigma, (h, w))) * scale
        bg, noise = background_level(np.rint(img).astype(dtype))
        assert noise / scale == pytest.approx(sigma, rel=0.08)  # 8-bit rounding adds 1/12 count^2
        assert 10.0 * scale < bg < 50.0 * scale


def test_a_frame_set_gives_the_blobs_each_of_its_images_gives_alone():
    images = [
        render(IrCameraParams(bit_depth=8, stray_reflections=0)),
        np.full((64, 64), 12, np.uint8),
        render(IrCameraParams(bit_depth=16, seed=3)),
    ]
    together = detect_blobs_in(images, keep_rejected=True)
    assert together == [detect_blobs(i, keep_rejected=True) for i in images]
    assert len(together[0]) >= len(true_pixels(POSES)) and together[1] == []


def test_an_mjpeg_frame_shows_every_led_and_its_noise_is_not_hidden_by_the_smoothing():
    img = render(IrCameraParams(bit_depth=8, stray_reflections=0))
    ok, data = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90])  # as `micad sim` serves
    jpeg = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE)
    _, raw_noise = background_level(img)
    _, jpeg_noise = background_level(jpeg)
    assert jpeg_noise > 0.7 * raw_noise  # adjacent-pixel differences see a third less
    err, _ = nearest(detect_blobs(jpeg), true_pixels(POSES))
    assert len(err) == len(true_pixels(POSES)) and err.max() < 0.3


def test_the_batch_shape_test_passes_exactly_the_spots_the_one_by_one_test_passes():
    """`_shape_fine` (numpy, all spots at once) against `_shape_problem` (Python floats) on every
    threshold of the defaults, one float32 step either side of it, and NaN: what it passes has
    no problem, and it passes all of those unless a value is NaN (such a spot is asked why; an
    elongation of NaN passes `_shape_problem`'s `>`)."""
    from runtime.localization.blobs import DEFAULT_PARAMS as P
    from runtime.localization.blobs import _shape_fine, _shape_problem

    def around(*edges):
        out = [math.nan, 1.0]
        for e in edges:
            e32 = np.float32(e)
            out += [e, float(e32), float(np.nextafter(e32, np.float32(-np.inf)))]
            out += [float(np.nextafter(e32, np.float32(np.inf)))]
        return out

    grid = np.array(
        np.meshgrid(
            [0, 1, 2, P.max_area_px, P.max_area_px + 1],
            around(P.min_sigma_px, P.max_sigma_px),
            around(P.max_elongation),
            around(P.min_peak_ratio, P.max_peak_ratio),
            indexing="ij",
        )
    ).reshape(4, -1)
    area = grid[0].astype(np.int64)
    for dtype in (np.float32, np.float64):
        values = [np.asarray(grid[k], dtype) for k in (1, 2, 3)]
        fine = _shape_fine(P, area, *values).tolist()
        one_by_one = [
            _shape_problem(P, a, s, e, r) is None
            for a, s, e, r in zip(area.tolist(), *(v.tolist() for v in values))
        ]
        nan = np.isnan(np.stack(values)).any(axis=0).tolist()
        assert all(ok for f, ok in zip(fine, one_by_one) if f)
        assert [f for f, n in zip(fine, nan) if not n] == [
            ok for ok, n in zip(one_by_one, nan) if not n
        ]
        assert 0 < sum(fine) < len(fine) - sum(nan)
