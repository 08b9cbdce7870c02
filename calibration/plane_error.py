"""How far apart two calibrations of one camera put the points of a plane.

`plane_rms_m(file, true, height)`: the rms over the image (a grid of pixels spanning it, edges
included, 20 px inside the border: the edges, where the error is largest, weigh a little more than
in a uniform average, 5-15 % more in the rms) of the distance between where the file and the true
camera back-project a pixel onto the plane z = height. On the LED plane it is the calibration error
a localizer inherits, the figure a camera file states as `floor.rms_m` (runtime/localization/fix_bound.py).
"""

from __future__ import annotations

import numpy as np

from calibration.camera_file import CameraCalibration
from calibration.projection import backproject_to_plane

#: pixel grid (columns, rows) over which the rms is taken, and its distance from the border (px)
GRID = (24, 20)
BORDER_PX = 20.0


def plane_rms_m(cal_file: CameraCalibration, cal_true: CameraCalibration, height_m: float) -> float:
    """The rms (m) over the image of where `cal_file` puts a point of the plane z = `height_m`
    (m) that the camera `cal_true` sees."""
    w, h = cal_file.image_size
    u = np.linspace(BORDER_PX, w - BORDER_PX, GRID[0])
    v = np.linspace(BORDER_PX, h - BORDER_PX, GRID[1])
    px = np.stack(np.meshgrid(u, v), -1).reshape(-1, 2)
    d = backproject_to_plane(cal_file, px, height_m) - backproject_to_plane(cal_true, px, height_m)
    return float(np.sqrt(np.mean(np.sum(d**2, axis=1))))
