"""The calibration error's shape over the image keeps the file's figure as its rms over the image."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from calibration.plane_error import BORDER_PX, GRID
from calibration.rig import load_rig
from runtime.localization.calibration_scale import calibration_scale, image_rms

RIG = load_rig(Path(__file__).resolve().parents[2] / "plans" / "rigs" / "lab.yaml")


def _grid(size):
    u = np.linspace(BORDER_PX, size[0] - BORDER_PX, GRID[0])
    v = np.linspace(BORDER_PX, size[1] - BORDER_PX, GRID[1])
    return np.stack(np.meshgrid(u, v), -1).reshape(-1, 2)


def test_the_scale_has_rms_one_over_the_grid_the_files_rms_is_taken_over():
    for cam in RIG.cameras:
        k = calibration_scale(cam.calibration, _grid(cam.calibration.image_size), 1.05, 10.0)
        assert abs(float(np.sqrt(np.mean(k**2))) - 1.0) < 1e-12


def test_the_centre_carries_less_than_the_stated_figure_and_the_corners_more():
    cal = RIG.cameras[0].calibration
    w, h = cal.image_size
    centre, corner = calibration_scale(cal, np.array([[w / 2, h / 2], [5.0, 5.0]]), 1.05, 10.0)
    assert centre == 1.0 / image_rms(cal, 1.05, 10.0) < 1.0 < corner


def test_without_growth_the_scale_is_one_everywhere():
    cal = RIG.cameras[1].calibration
    k = calibration_scale(cal, _grid(cal.image_size), 1.05, 0.0)
    assert np.all(k == 1.0)
