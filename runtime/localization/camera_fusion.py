"""Points of several cameras on one LED plane fused into one set: an LED two cameras see is one point.

Each camera's LED points (xy on the plane, noise covariance N, calibration scale k) are merged
with the points of the cameras before it: closest pairs first, at most one point per camera in
each LED. The mean is weighted by each camera's whole error at the point, its noise and its
calibration (M_c = (N_c + (rho_c k_c)^2 / 2 I)^-1, rho_c its floor.rms_m): the calibration error
is the larger part (a camera's pose is off by a millimetre, its centroids by a tenth), so
weighing by noise alone would follow the sharper image, not the better camera, and keep most of
its calibration error. A fused point keeps each camera's weight W_c = (sum M)^-1 M_c (the point
moves by W_c d when camera c is off by d: its share for the fix bound,
runtime/localization/fix_bound.py) and its noise covariance sum W_c N_c W_c^T.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np


def inv2(a: np.ndarray) -> np.ndarray:
    """Inverses of (..., 2, 2) matrices (closed form: many small ones)."""
    det = a[..., 0, 0] * a[..., 1, 1] - a[..., 0, 1] * a[..., 1, 0]
    # the adjugate [[d, -b], [-c, a]]: the matrix turned half round, transposed, signs flipped
    adj = np.swapaxes(a[..., ::-1, ::-1], -1, -2) * _ADJ_SIGNS
    return adj / det[..., None, None]


_ADJ_SIGNS = np.array([[1.0, -1.0], [-1.0, 1.0]])


def _solve2(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """x with a x = b for one 2 x 2 matrix (Cramer's rule: a tenth of np.linalg.solve's cost)."""
    (a00, a01), (a10, a11) = a.tolist()
    b0, b1 = b.tolist()
    det = a00 * a11 - a01 * a10
    return (a11 * b0 - a01 * b1) / det, (a00 * b1 - a10 * b0) / det


@dataclass
class PlanePoints:
    """LED points on one plane, fused over the cameras `cameras` (m): position `xy` (n, 2),
    noise covariance `cov` (n, 2, 2, m^2), each camera's weight `weight` (n, m, 2, 2; zero
    where a camera did not see the point, I where it alone did) and calibration scale
    `cal_scale` (n, m: its calibration error there over its floor.rms_m), the contributing
    (camera, blob) pairs, and `sigma` (n,) the rms of each covariance's axes (m)."""

    cameras: tuple[str, ...]
    xy: np.ndarray
    cov: np.ndarray
    weight: np.ndarray
    cal_scale: np.ndarray
    sources: list[list[tuple[str, int]]]

    @functools.cached_property
    def sigma(self) -> np.ndarray:
        return np.sqrt(0.5 * (self.cov[:, 0, 0] + self.cov[:, 1, 1]))

    def used(self, points: np.ndarray) -> np.ndarray:
        """Indices of the cameras that saw any of these points."""
        return np.any(self.weight[points, :, 0, 0] != 0, axis=0).nonzero()[0]

    def shares(self, points: np.ndarray, cameras: np.ndarray) -> np.ndarray:
        """(k, j, 2, 2) weight_ic scale_ic of these points and cameras: fused point i moves
        by shares[i, c] @ d when camera c's calibration is off by d (times floor.rms_m)."""
        share = self.weight[points][:, cameras]
        return share * self.cal_scale[points][:, cameras, None, None]


def fuse_cameras(
    per_camera: Iterable[tuple[str, np.ndarray, np.ndarray, np.ndarray, float]], merge_m: float
) -> PlanePoints:
    """Points of several cameras on one plane (camera, xy (n, 2), noise covariance (n, 2, 2),
    calibration scale (n,), floor.rms_m), an LED seen by two cameras merged into one (closest
    pairs first, at most one point per camera in each LED, weighted by each camera's noise and
    calibration error there)."""
    per_camera = list(per_camera)
    cameras = tuple(c[0] for c in per_camera)
    fused_xy = np.zeros((0, 2))  # per fused point, so far
    fused_w = np.zeros((0, 2, 2))  # sum of M_c
    fused_eta = np.zeros((0, 2))  # sum of M_c xy_c
    members: list[list[tuple[int, int, int]]] = []  # per fused point: (camera, blob, row)
    rows = []  # per camera: (valid blob indices, M, noise covariance, scale)
    for k, (_, xy, cov, scale, rms_m) in enumerate(per_camera):
        ok = (np.isfinite(xy).all(axis=1) & np.isfinite(cov).all(axis=(1, 2))).nonzero()[0]
        cal_var = 0.5 * np.square(float(rms_m) * scale[ok])
        whole = inv2(cov[ok] + cal_var[:, None, None] * np.eye(2))
        rows.append((ok, whole, cov[ok], scale[ok]))
        if len(ok) == 0:
            continue
        pts = xy[ok]
        eta = np.einsum("nij,nj->ni", whole, pts)
        new = np.ones(len(ok), dtype=bool)
        if len(fused_xy):
            gap = pts[:, None, :] - fused_xy[None, :, :]
            d = np.sqrt((gap * gap).sum(axis=2))  # np.linalg.norm's arithmetic
            pairs = np.argwhere(d < merge_m)
            taken: set[int] = set()
            for j in np.argsort(d[pairs[:, 0], pairs[:, 1]]):
                a, b = (int(v) for v in pairs[j])
                if not new[a] or b in taken or any(c == k for c, _, _ in members[b]):
                    continue
                new[a] = False
                taken.add(b)
                fused_w[b] += whole[a]
                fused_eta[b] += eta[a]
                fused_xy[b] = _solve2(fused_w[b], fused_eta[b])
                members[b].append((k, int(ok[a]), a))
        fused_xy = np.concatenate([fused_xy, pts[new]])
        fused_w = np.concatenate([fused_w, whole[new]])
        fused_eta = np.concatenate([fused_eta, eta[new]])
        members += [[(k, int(ok[a]), a)] for a in new.nonzero()[0].tolist()]
    return _plane_points(cameras, fused_xy, fused_w, members, rows)


def _plane_points(cameras, xy, total, members, rows) -> PlanePoints:
    """Each fused point's camera weights W_c = total^-1 M_c and noise covariance sum W N W^T
    (a point one camera alone saw: W = I, its own covariance, exactly)."""
    n, m = len(members), len(cameras)
    weight = np.zeros((n, m, 2, 2))
    cov = np.zeros((n, 2, 2))
    cal_scale = np.zeros((n, m))
    inv_total = inv2(total) if n else total
    for i, mem in enumerate(members):
        if len(mem) == 1:
            k, _, a = mem[0]
            weight[i, k] = np.eye(2)
            cov[i] = rows[k][2][a]
            cal_scale[i, k] = rows[k][3][a]
            continue
        for k, _, a in mem:
            w = inv_total[i] @ rows[k][1][a]
            weight[i, k] = w
            cov[i] += w @ rows[k][2][a] @ w.T
            cal_scale[i, k] = rows[k][3][a]
    sources = [[(cameras[k], b) for k, b, _ in mem] for mem in members]
    return PlanePoints(cameras, xy, cov, weight, cal_scale, sources)
