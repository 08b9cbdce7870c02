"""Where in the image a camera's calibration error is: its rms at a pixel over the file's figure.

A camera file states one figure for its calibration error on the LED plane, `floor.rms_m`: the
rms over the image (calibration/plane_error.py: a pixel grid spanning it, edges included). The
error is not even over the image. The lens model is held least in the corners, and a floor
calibration's points thin out there. So its rms at image radius r (px from the principal point,
over half the image width) is taken as proportional to

    k(r) = 1 + slope x max(0, r - start),

scaled so that k's rms over that same pixel grid is 1. The file's figure is then what the model
gives over the image, as the file means it: the centre carries a little less than the figure
and the corners more. Without the scaling the corners' excess is counted twice, once in the
file's figure, which it already raised, and again by k (about 10 % on the lab's lenses: bounds
about 8 % wider than the stated error calls for).

Fitted to the simulated calibration error (drivers/sim/ir_camera.py): rms 1.2, 1.6, 2.1, 2.7,
3.3 x the centre's at r = 1.075 .. 1.275, even inside r = 1.05 (runtime/localization/
fix_bound.py).
"""

from __future__ import annotations

import numpy as np

from calibration.camera_file import CameraCalibration
from calibration.plane_error import BORDER_PX, GRID
from runtime.localization.per_object import PerObject


def corner_growth(r: np.ndarray, start: float, slope: float) -> np.ndarray:
    """k(r) before scaling: 1 inside image radius `start`, growing by `slope` per unit beyond."""
    return 1.0 + slope * np.maximum(r - start, 0.0)


def image_radius(cal: CameraCalibration, px: np.ndarray) -> np.ndarray:
    """(n,) the image radius of pixels (n, 2): distance from the principal point (px) over half
    the image width."""
    k = cal.camera_matrix
    return np.hypot(px[:, 0] - k[0][2], px[:, 1] - k[1][2]) / (0.5 * cal.image_size[0])


_IMAGE_RMS: PerObject[float] = PerObject()


def image_rms(cal: CameraCalibration, start: float, slope: float) -> float:
    """k's rms over the pixel grid the file's `floor.rms_m` is an rms over (computed once per
    calibration)."""
    return _IMAGE_RMS.get(cal, lambda: _image_rms(cal, start, slope), float(start), float(slope))


def _image_rms(cal: CameraCalibration, start: float, slope: float) -> float:
    w, h = cal.image_size
    u = np.linspace(BORDER_PX, w - BORDER_PX, GRID[0])
    v = np.linspace(BORDER_PX, h - BORDER_PX, GRID[1])
    grid = np.stack(np.meshgrid(u, v), -1).reshape(-1, 2)
    k = corner_growth(image_radius(cal, grid), start, slope)
    return float(np.sqrt(np.mean(k * k)))


def calibration_scale(
    cal: CameraCalibration, px: np.ndarray, start: float, slope: float
) -> np.ndarray:
    """(n,) the calibration error's rms at pixels (n, 2) over the file's floor.rms_m."""
    px = np.asarray(px, dtype=float).reshape(-1, 2)
    return corner_growth(image_radius(cal, px), start, slope) / image_rms(cal, start, slope)
