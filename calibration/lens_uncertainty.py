"""How well a set of board views pins a camera's lens model: the predicted pixel error.

The intrinsics (fx, fy, cx, cy, k1, k2, p1, p2, k3) are fitted together with every view's pose,
so their covariance is that of the whole least-squares problem with the poses marginalised out:
the normal matrix from the Jacobian of every detected corner's projection (`cv2.projectPoints`'
jacobian output), its pose blocks eliminated view by view (a Schur complement), scaled by the
fit's residual variance. Correlations are kept: a focal length that trades against the boards'
distances, or a distortion that trades against the focal length, shows as the large error it is.

The predicted error maps that covariance onto the image: over a grid covering the whole image,
each pixel's ray (by the fitted model) is projected again, and the covariance of where it lands
is taken after the small camera rotation that best absorbs the change over the whole grid (a
tilt of the camera and a shift of the principal point are the same to every pose the camera is
later given, which the floor calibration then solves). `predicted_error_px` is the 95th
percentile over the grid of the one-sigma error (the rms of both axes) of those positions.
"""

from __future__ import annotations

import cv2
import numpy as np

from calibration.camera_file import CameraCalibration
from calibration.projection import undistort_pixels

#: intrinsics in the order of cv2.projectPoints' jacobian columns after rvec (3) and tvec (3)
N_INTRINSICS = 9
#: the grid over the image (points per axis) on which the error is predicted
GRID = (33, 27)
#: the percentile over the grid that `predicted_error_px` states
PERCENTILE = 95.0
#: eigenvalues of the scaled normal matrix are floored at this fraction of the largest
MIN_EIGENVALUE = 1e-14


def intrinsics_covariance(
    cal: CameraCalibration,
    object_points: np.ndarray,
    image_points: list[np.ndarray],
    rvecs,
    tvecs,
) -> np.ndarray:
    """(9, 9) covariance of (fx, fy, cx, cy, k1, k2, p1, p2, k3) of a calibration from views of
    `object_points` (n, 3) detected at `image_points` (per view (n, 2)) with fitted poses."""
    k, d = cal.camera_matrix, np.asarray(cal.dist_coeffs, dtype=float).reshape(-1)[:5]
    normal = np.zeros((N_INTRINSICS, N_INTRINSICS))
    sq, n_obs = 0.0, 0
    obj = np.asarray(object_points, dtype=np.float64).reshape(-1, 3)
    for img, rvec, tvec in zip(image_points, rvecs, tvecs):
        proj, jac = cv2.projectPoints(obj, rvec, tvec, k, d)
        je, ji = jac[:, :6], jac[:, 6 : 6 + N_INTRINSICS]
        r = proj.reshape(-1, 2) - np.asarray(img, dtype=float).reshape(-1, 2)
        sq += float(np.sum(r * r))
        n_obs += r.size
        b = ji.T @ je
        normal += ji.T @ ji - b @ np.linalg.solve(je.T @ je, b.T)
    dof = max(n_obs - N_INTRINSICS - 6 * len(image_points), 1)
    # inverted in scaled units (the intrinsics differ by 10^5 in size), eigenvalues floored so
    # that a direction the views leave free (fronto-parallel boards: focal length against their
    # distance) comes out hugely uncertain, never dropped as a pseudo-inverse would
    scale = 1.0 / np.sqrt(np.maximum(np.diag(normal), 1e-300))
    ev, vec = np.linalg.eigh(normal * scale[:, None] * scale[None, :])
    ev = np.maximum(ev, MIN_EIGENVALUE * max(float(ev.max()), 1e-300))
    inv = (vec / ev) @ vec.T
    return sq / dof * inv * scale[:, None] * scale[None, :]


def predicted_error_field_px(cal: CameraCalibration, cov: np.ndarray) -> np.ndarray:
    """(GRID[1], GRID[0]) one-sigma error (px, rms of both axes) of the lens model over the
    image, after the camera rotation that best absorbs it (see the module's docstring)."""
    w, h = cal.image_size
    u, v = np.meshgrid(np.linspace(0, w - 1, GRID[0]), np.linspace(0, h - 1, GRID[1]))
    px = np.column_stack([u.ravel(), v.ravel()])
    xy = undistort_pixels(cal, px)
    rays = np.column_stack([xy, np.ones(len(xy))])
    d = np.asarray(cal.dist_coeffs, dtype=float).reshape(-1)[:5]
    _, jac = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), cal.camera_matrix, d)
    rot, lens = jac[:, :3], jac[:, 6 : 6 + N_INTRINSICS]
    # what of the lens change over the whole image a small rotation of the camera cannot undo
    m = lens - rot @ np.linalg.lstsq(rot, lens, rcond=None)[0]
    var = np.sum((m @ cov) * m, axis=1).reshape(-1, 2).sum(axis=1)
    return np.sqrt(np.maximum(var, 0.0)).reshape(GRID[1], GRID[0])


def predicted_error_px(cal: CameraCalibration, cov: np.ndarray) -> float:
    """The 95th percentile over the image of the lens model's one-sigma pixel error."""
    return float(np.percentile(predicted_error_field_px(cal, cov), PERCENTILE))
