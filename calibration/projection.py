"""Geometry of a calibrated camera: world points to pixels and pixels back to planes.

Conventions (OpenCV's): X_cam = R(rvec) X_world + tvec; the camera looks along +z_cam, image
+x = columns, +y = rows; pixels are px with (0, 0) the centre of the top-left pixel. World
coordinates are metres, z up. Distortion is OpenCV's 5-coefficient model (k1 k2 p1 p2 k3).
"""

from __future__ import annotations

import cv2
import numpy as np

from calibration.camera_file import CameraCalibration

#: Newton iterations of the distortion inversion; 2-3 reach 1e-12 from cv2's start, 8 is headroom.
_NEWTON_STEPS = 8


def project_points(cal: CameraCalibration, points_world: np.ndarray) -> np.ndarray:
    """(n, 3) world points (m) -> (n, 2) pixels (px), distortion applied."""
    cal.require_pose()
    pts = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0:
        return np.zeros((0, 2))
    px, _ = cv2.projectPoints(
        pts,
        np.asarray(cal.rvec, dtype=float).reshape(3, 1),
        np.asarray(cal.tvec, dtype=float).reshape(3, 1),
        np.asarray(cal.camera_matrix, dtype=float),
        np.asarray(cal.dist_coeffs, dtype=float),
    )
    return px.reshape(-1, 2)


def distort_normalized(xy: np.ndarray, dist_coeffs: np.ndarray) -> np.ndarray:
    """(n, 2) ideal normalized coordinates -> distorted normalized coordinates (OpenCV model)."""
    k1, k2, p1, p2, k3 = np.asarray(dist_coeffs, dtype=float).reshape(5)
    x, y = xy[..., 0], xy[..., 1]
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.stack([xd, yd], axis=-1)


def undistort_normalized(xy_d: np.ndarray, dist_coeffs: np.ndarray) -> np.ndarray:
    """Invert `distort_normalized` by Newton's method (exact to ~1e-12, also where the lens
    distorts strongly: cv2.undistortPoints' fixed-point iteration stops short in the corners of
    a wide-angle lens)."""
    k1, k2, p1, p2, k3 = np.asarray(dist_coeffs, dtype=float).reshape(5)
    target = np.asarray(xy_d, dtype=float)
    xy = target.copy()
    for _ in range(_NEWTON_STEPS):
        x, y = xy[..., 0], xy[..., 1]
        r2 = x * x + y * y
        radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        dradial = k1 + r2 * (2 * k2 + 3 * k3 * r2)  # d radial / d r2
        fx = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x) - target[..., 0]
        fy = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y - target[..., 1]
        a = radial + 2 * x * x * dradial + 2 * p1 * y + 6 * p2 * x  # d xd / dx
        b = 2 * x * y * dradial + 2 * p1 * x + 2 * p2 * y  # d xd / dy (= d yd / dx)
        d = radial + 2 * y * y * dradial + 6 * p1 * y + 2 * p2 * x  # d yd / dy
        det = a * d - b * b
        xy = np.stack([x - (d * fx - b * fy) / det, y - (a * fy - b * fx) / det], axis=-1)
    return xy


def undistort_pixels(cal: CameraCalibration, pixels: np.ndarray) -> np.ndarray:
    """(n, 2) pixels (px) -> (n, 2) ideal normalized image coordinates (x/z, y/z)."""
    px = np.asarray(pixels, dtype=float).reshape(-1, 2)
    k = np.asarray(cal.camera_matrix, dtype=float)
    yd = (px[:, 1] - k[1, 2]) / k[1, 1]
    xd = (px[:, 0] - k[0, 2] - k[0, 1] * yd) / k[0, 0]
    return undistort_normalized(np.stack([xd, yd], axis=-1), cal.dist_coeffs)


def camera_centre_m(cal: CameraCalibration) -> np.ndarray:
    """(3,) the camera's optical centre in world coordinates (m)."""
    return -cal.rotation.T @ np.asarray(cal.tvec, dtype=float).reshape(3)


def pixel_rays(cal: CameraCalibration, pixels: np.ndarray) -> np.ndarray:
    """(n, 3) world directions (not normalized) of the rays through `pixels`."""
    xy = undistort_pixels(cal, pixels)
    rays_cam = np.column_stack([xy, np.ones(len(xy))])
    return rays_cam @ cal.rotation  # rows: R^T d


def backproject_to_plane(
    cal: CameraCalibration, pixels: np.ndarray, plane_z_m: float
) -> np.ndarray:
    """(n, 2) pixels -> (n, 2) world x, y (m) where their rays meet the plane z = plane_z_m; NaN
    for rays parallel to the plane or meeting it behind the camera."""
    rays = pixel_rays(cal, pixels)
    c = camera_centre_m(cal)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (plane_z_m - c[2]) / rays[:, 2]
    s = np.where(s > 0, s, np.nan)
    return c[:2] + s[:, None] * rays[:, :2]


def image_border_px(cal: CameraCalibration, samples: int = 16) -> np.ndarray:
    """(4 * samples, 2) pixels along the image border, clockwise from the top-left corner."""
    w, h = cal.image_size
    t = np.linspace(0.0, 1.0, samples, endpoint=False)
    x0, y0, x1, y1 = -0.5, -0.5, w - 0.5, h - 0.5  # outer edges of the border pixels
    top = np.column_stack([x0 + t * (x1 - x0), np.full_like(t, y0)])
    right = np.column_stack([np.full_like(t, x1), y0 + t * (y1 - y0)])
    bottom = np.column_stack([x1 - t * (x1 - x0), np.full_like(t, y1)])
    left = np.column_stack([np.full_like(t, x0), y1 - t * (y1 - y0)])
    return np.vstack([top, right, bottom, left])


def footprint_on_plane(cal: CameraCalibration, plane_z_m: float, samples: int = 16) -> np.ndarray:
    """(k, 2) polygon (m) of the image border on the plane z = plane_z_m; border rays that miss
    the plane (above the horizon) are left out."""
    pts = backproject_to_plane(cal, image_border_px(cal, samples), plane_z_m)
    return pts[np.all(np.isfinite(pts), axis=1)]
