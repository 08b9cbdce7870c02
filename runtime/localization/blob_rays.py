"""A camera's blobs as rays: undistorted once per frame, then onto the LED planes and the floor.

Every blob of a camera is undistorted (cv2.undistortPoints to convergence) and its calibration
scale taken (runtime/localization/calibration_scale.py) once per frame: the beacon check
(runtime/localization/beacons.py) and the LED points (`rig_rows`, `rig_plane_points`: all
cameras as one table; `camera_rows`, `plane_points`: one camera's) take their rows of that.
Undistortion is per point, so a row is the same whichever blobs it came with.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calibration.camera_file import CameraCalibration
from runtime.localization.calibration_scale import calibration_scale
from runtime.localization.camera_geometry import geometry

#: cv2.undistortPoints run to convergence: its default 5 iterations stop short (~0.5 px) in the
#: corners of a wide-angle lens; 50 reach 1e-12 px, at a twentieth of the cost of a numpy Newton.
#: A point stops once it reprojects within 1e-11 px (most well before 50: a third less work).
UNDISTORT = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-11)


@dataclass(frozen=True)
class UndistortedBlobs:
    """All of one camera's blobs of a frame (one row each): x, y (px) and centroid sigma (px)
    (`rows`, n x 3), their ideal normalized image coordinates (`norm`, n x 2) and the
    calibration scale there (`cal_scale`, n: the calibration error's rms over floor.rms_m)."""

    rows: np.ndarray
    norm: np.ndarray
    cal_scale: np.ndarray


def undistorted_blobs(
    cal: CameraCalibration, rows: np.ndarray, corner_start: float, corner_slope: float
) -> UndistortedBlobs:
    """`UndistortedBlobs` of blobs given as rows (n, 3: x, y, sigma; px); `corner_start` and
    `corner_slope` shape the calibration scale (calibration_scale.py)."""
    g = geometry(cal)
    px = rows[:, :2]
    xy = cv2.undistortPoints(px.reshape(-1, 1, 2), g.k, g.dist, criteria=UNDISTORT)[:, 0]
    return UndistortedBlobs(rows, xy, calibration_scale(cal, px, corner_start, corner_slope))


@dataclass(frozen=True)
class CameraBlobs:
    """One camera's blobs as the plane projection needs them (one row per blob): the world
    directions of the rays through the centroids (n, 3), d (ideal normalized image coordinates)
    / d pixel (n, 2, 2: the inverse of the lens distortion's Jacobian, through the camera
    matrix), the centroid variance (n,: px^2 per axis, the floor added) and the calibration
    scale there (n,: the calibration error's rms over the file's floor.rms_m)."""

    rays: np.ndarray
    d_norm_d_px: np.ndarray
    var_px: np.ndarray
    cal_scale: np.ndarray


def camera_rows(
    cal: CameraCalibration, blobs: UndistortedBlobs, index: np.ndarray, floor_px: float
) -> CameraBlobs:
    """`CameraBlobs` of the blobs at `index` (into `blobs`); `floor_px` the centroid error
    floor (px) added in quadrature to each blob's sigma. One camera's `rig_rows`."""
    return rig_rows({cal.camera: cal}, {cal.camera: blobs}, {cal.camera: index}, floor_px).seen


def undistortion_jacobian(x, y, k1, k2, p1, p2, k3) -> np.ndarray:
    """(n, 2, 2) d ideal / d distorted normalized image point at ideal points (x, y) (n,), for
    OpenCV's 5-coefficient distortion (scalars, or one value per point)."""
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    dradial = k1 + r2 * (2 * k2 + 3 * k3 * r2)  # d radial / d r2
    # d distorted / d ideal (normalized): [[a, b], [b, d]], inverted in closed form
    a = radial + 2 * x * x * dradial + 2 * p1 * y + 6 * p2 * x
    b = 2 * x * y * dradial + 2 * p1 * x + 2 * p2 * y
    d = radial + 2 * y * y * dradial + 6 * p1 * y + 2 * p2 * x
    inv_jac = np.empty((len(x), 2, 2))
    inv_jac[:, 0, 0] = d
    inv_jac[:, 1, 1] = a
    inv_jac[:, 0, 1] = inv_jac[:, 1, 0] = -b
    inv_jac /= (a * d - b * b)[:, None, None]
    return inv_jac


def rays(x: np.ndarray, y: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """(n, 3) world directions R^T (x, y, 1) of ideal normalized image points."""
    d = np.ones((len(x), 3))
    d[:, 0] = x
    d[:, 1] = y
    return d @ rotation


def plane_points(
    cal: CameraCalibration, seen: CameraBlobs, height_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Blob centroids on the plane z = height_m (n, 2; NaN where a ray misses it) and their
    noise covariance (n, 2, 2) in m^2: the centroid noise through the Jacobian of the pixel ->
    plane map at each blob (lens distortion and the obliquity of the line of sight included).
    One camera's `rig_plane_points`."""
    g, n = geometry(cal), len(seen.rays)
    rows = RigBlobs(
        (cal.camera,),
        ((0, n),),
        seen,
        np.repeat(g.centre_m[None], n, axis=0),
        np.repeat(g.rotation[None, :2], n, axis=0),
    )
    return rig_plane_points(rows, height_m)


def floor_xy(cal: CameraCalibration, blobs: UndistortedBlobs, index, z_m: float) -> list:
    """Where the calibration puts the blobs at `index` on the plane z = z_m: (x, y) per blob
    (m). Plain floats: a camera sees a handful of beacons."""
    g = geometry(cal)
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = g.rotation.tolist()
    cx, cy, cz = g.centre_m.tolist()
    out = []
    for x, y in blobs.norm[index].tolist():
        # the ray R^T (x, y, 1)
        dx, dy, dz = x * r00 + y * r10 + r20, x * r01 + y * r11 + r21, x * r02 + y * r12 + r22
        s = (z_m - cz) / dz
        out.append((cx + s * dx, cy + s * dy))
    return out


@dataclass(frozen=True)
class RigBlobs:
    """The LED blobs of several cameras as one table, camera `cameras[k]`'s rows
    `spans[k]` (numpy's cost is per call, not per row): their `CameraBlobs`, and per row its
    camera's optical centre (n, 3; m) and the first two rows of its rotation (n, 2, 3)."""

    cameras: tuple[str, ...]
    spans: tuple[tuple[int, int], ...]
    seen: CameraBlobs
    centre_m: np.ndarray
    axes: np.ndarray


def rig_rows(
    cals: dict[str, CameraCalibration],
    blobs: dict[str, UndistortedBlobs],
    index: dict[str, np.ndarray],
    floor_px: float,
) -> RigBlobs:
    """`CameraBlobs` of the blobs at `index[c]` (into `blobs[c]`) of each camera c of `index`, in
    one table (the cameras' numbers repeated per row); `floor_px` the centroid error floor (px)
    added in quadrature to each blob's sigma."""
    ids = tuple(index)
    geo = [geometry(cals[c]) for c in ids]
    sizes = [len(index[c]) for c in ids]
    ends = np.cumsum([0] + sizes).tolist()
    xy = np.concatenate([blobs[c].norm[index[c]] for c in ids])
    x, y = xy[:, 0], xy[:, 1]
    dist = np.repeat(np.array([g.dist for g in geo]), sizes, axis=0).T  # per row: its camera's
    inv_jac = undistortion_jacobian(x, y, *dist)
    k_inv = np.repeat(np.array([g.k_inv for g in geo]), sizes, axis=0)
    seen = CameraBlobs(
        rays=np.concatenate(
            [rays(x[lo:hi], y[lo:hi], g.rotation) for g, lo, hi in zip(geo, ends, ends[1:])]
        ),
        d_norm_d_px=inv_jac @ k_inv,
        var_px=np.concatenate([blobs[c].rows[index[c], 2] for c in ids]) ** 2 + floor_px**2,
        cal_scale=np.concatenate([blobs[c].cal_scale[index[c]] for c in ids]),
    )
    centre = np.repeat(np.array([g.centre_m for g in geo]), sizes, axis=0)
    axes = np.repeat(np.array([g.rotation[:2] for g in geo]), sizes, axis=0)
    return RigBlobs(ids, tuple(zip(ends, ends[1:])), seen, centre, axes)


def rig_plane_points(rows: RigBlobs, height_m: float) -> tuple[np.ndarray, np.ndarray]:
    """`plane_points` of every row of `rows` on the plane z = height_m: (n, 2) m, (n, 2, 2) m^2
    (each row through its own camera's centre and axes)."""
    c = rows.centre_m
    dirs = rows.seen.rays
    rz = dirs[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (height_m - c[:, 2]) / rz
        s = np.where(s > 0, s, np.nan)
        xy = c[:, :2] + s[:, None] * dirs[:, :2]
        e = rows.axes  # per row: its camera's e_x, e_y
        d_plane = s[:, None, None] * (
            e[:, :, :2] - (e[:, :, 2] / rz[:, None])[:, :, None] * dirs[:, None, :2]
        ).transpose(0, 2, 1)
    jac = d_plane @ rows.seen.d_norm_d_px
    return xy, rows.seen.var_px[:, None, None] * (jac @ jac.transpose(0, 2, 1))
