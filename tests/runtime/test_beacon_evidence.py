"""A camera is found moved by its beacons only on evidence that can tell a move from chance:
two matched spots fit any shift of the image (a robot's LEDs near two beacons the object hides
would say a still camera moved 15 cm), three or more must move together."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from calibration.projection import project_points
from calibration.rig import load_rig
from runtime.localization.beacons import check_beacons

ROOT = Path(__file__).resolve().parents[2]
RIG = load_rig(ROOT / "plans" / "rigs" / "lab.yaml")


def check_shifted(shift_px: np.ndarray, keep: int):
    """cam-1's beacon check when its first `keep` beacons in view show as blobs where its
    calibration puts them, shifted by `shift_px` (the others hidden); the blobs too."""
    cam = RIG.cameras[0]
    xyz = np.array([b.xyz_m for b in RIG.beacons], dtype=float)
    px = project_points(cam.calibration, xyz)
    w, h = cam.calibration.image_size
    inside = (px[:, 0] > 20) & (px[:, 0] < w - 20) & (px[:, 1] > 20) & (px[:, 1] < h - 20)
    blobs = px[inside][:keep] + shift_px
    sigma_px = np.full(len(blobs), 0.1)
    corner_scale = lambda q: np.ones(len(q))  # noqa: E731 - a stated error of 1 mm everywhere
    return check_beacons(cam.id, cam.calibration, blobs, sigma_px, xyz, 0.001, corner_scale), blobs


@pytest.mark.parametrize("keep,moved", [(2, False), (3, True), (5, True)])
def test_a_common_shift_of_the_matched_beacons_is_a_move_only_from_three_on(keep, moved):
    check, blobs = check_shifted(np.array([40.0, 25.0]), keep)
    assert len(blobs) == keep
    assert len(check.blob_indices) == keep  # matched all the same (never taken for LEDs)
    assert check.ratio > 4 and check.moved is moved


def test_beacons_where_the_calibration_puts_them_are_no_move():
    check, _ = check_shifted(np.zeros(2), 5)
    assert len(check.blob_indices) == 5 and not check.moved and check.ratio < 1
