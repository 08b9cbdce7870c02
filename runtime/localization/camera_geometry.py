"""A calibrated camera's numbers as arrays, computed once per calibration (not per frame).

The localizer projects and back-projects through every camera several times per frame set;
reading a `CameraCalibration` costs a Rodrigues rotation and array conversions each time.
`geometry(cal)` holds them, keyed by the calibration object itself (a new rig, a new entry),
and `project(cal, points)` is `calibration.projection.project_points` through them (the same
pixels).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calibration.camera_file import CameraCalibration
from calibration.projection import camera_centre_m
from runtime.localization.per_object import PerObject


@dataclass(frozen=True)
class CameraGeometry:
    """One camera's calibration as the localizer uses it (px, m)."""

    k: np.ndarray  # (3, 3) camera matrix
    k_inv: np.ndarray  # inverse of the camera matrix's 2 x 2 part (px -> normalized)
    dist: np.ndarray  # (5,) distortion
    rotation: np.ndarray  # world -> camera
    centre_m: np.ndarray  # (3,) optical centre, world
    f_px: float  # mean focal length
    rvec: np.ndarray  # (3, 1)
    tvec: np.ndarray  # (3, 1)
    size: tuple[int, int]  # (width, height) px


_GEOMETRY: PerObject[CameraGeometry] = PerObject()


def geometry(cal: CameraCalibration) -> CameraGeometry:
    """The arrays of a calibration with a pose (computed at its first use)."""
    return _GEOMETRY.get(cal, lambda: _geometry(cal))


def _geometry(cal: CameraCalibration) -> CameraGeometry:
    k = np.asarray(cal.camera_matrix, dtype=np.float64)
    return CameraGeometry(
        k=k,
        k_inv=np.linalg.inv(k[:2, :2]),
        dist=np.asarray(cal.dist_coeffs, dtype=np.float64),
        rotation=np.asarray(cal.rotation, dtype=np.float64),
        centre_m=camera_centre_m(cal),
        f_px=0.5 * float(k[0, 0] + k[1, 1]),
        rvec=np.asarray(cal.rvec, dtype=float).reshape(3, 1),
        tvec=np.asarray(cal.tvec, dtype=float).reshape(3, 1),
        size=(int(cal.image_size[0]), int(cal.image_size[1])),
    )


def project(cal: CameraCalibration, points_world: np.ndarray) -> np.ndarray:
    """(n, 3) world points (m) -> (n, 2) pixels, distortion applied (as `project_points`)."""
    pts = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0:
        return np.zeros((0, 2))
    g = geometry(cal)
    return cv2.projectPoints(pts, g.rvec, g.tvec, g.k, g.dist)[0].reshape(-1, 2)
