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


def seen(shift_px: np.ndarray, keep: int):
    """cam-1's first `keep` beacons as blobs where the calibration puts them, shifted."""
    cam = RIG.cameras[0]
    xyz = np.array([b.xyz_m for b in RIG.beacons], dtype=float)
    px = project_points(cam.calibration, xyz)
    w, h = cam.calibration.image_size
    inside = (px[:, 0] > 20) & (px[:, 0] < w - 20) & (px[:, 1] > 20) & (px[:, 1] < h - 20)
    blobs = px[inside][:keep] + shift_px
    return cam, blobs, xyz


@pytest.mark.parametrize("keep,moved", [(2, False), (3, True), (5, True)])
def test_a_common_shift_of_the_matched_beacons_is_a_move_only_from_three_on(keep, moved):
    cam, blobs, xyz = seen(np.array([40.0, 25.0]), keep)
    assert len(blobs) == keep
    check = check_beacons(
        cam.id,
        cam.calibration,
        blobs,
        np.full(len(blobs), 0.1),
        xyz,
        0.001,
        lambda p: 1.0 + 0 * p[:, 0],
    )
    assert len(check.blob_indices) == keep  # matched all the same (never taken for LEDs)
    assert check.ratio > 4 and check.moved is moved


def test_beacons_where_the_calibration_puts_them_are_no_move():
    cam, blobs, xyz = seen(np.zeros(2), 5)
    check = check_beacons(
        cam.id,
        cam.calibration,
        blobs,
        np.full(len(blobs), 0.1),
        xyz,
        0.001,
        lambda p: 1.0 + 0 * p[:, 0],
    )
    assert len(check.blob_indices) == 5 and not check.moved and check.ratio < 1
