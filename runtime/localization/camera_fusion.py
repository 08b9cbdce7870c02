"""Points of several cameras on one LED plane fused into one set: an LED two cameras see is one point.

Each camera's LED points (xy on the plane, noise covariance, calibration scale) are merged with
the points of the cameras before it: closest pairs first, at most one point per camera in each
LED, information (inverse-covariance) weighted. A fused point keeps each camera's share (its
information) for the fix bound (runtime/localization/fix_bound.py).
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
    """LED points on one plane, fused over the cameras `cameras` (m): position `xy` (n, 2, m),
    noise covariance `cov` (n, 2, 2, m^2), each camera's information `info` (n, m, 2, 2, 1/m^2;
    zero where a camera did not see the point: its share of the fused point) and calibration
    scale `cal_scale` (n, m: its calibration error there over its floor.rms_m), the
    contributing (camera, blob) pairs, and `sigma` (n,) the rms of each covariance's axes (m)."""

    cameras: tuple[str, ...]
    xy: np.ndarray
    cov: np.ndarray
    info: np.ndarray
    cal_scale: np.ndarray
    sources: list[list[tuple[str, int]]]

    @functools.cached_property
    def sigma(self) -> np.ndarray:
        return np.sqrt(0.5 * (self.cov[:, 0, 0] + self.cov[:, 1, 1]))

    def shares(self, points: np.ndarray, cameras: np.ndarray) -> np.ndarray:
        """(k, j, 2, 2) cov_i info_ic scale_ic of these points and cameras: fused point i moves
        by shares[i, c] @ d when camera c's calibration is off by d (times floor.rms_m)."""
        share = self.cov[points][:, None] @ self.info[points][:, cameras]
        return share * self.cal_scale[points][:, cameras, None, None]


def fuse_cameras(
    per_camera: Iterable[tuple[str, np.ndarray, np.ndarray, np.ndarray]], merge_m: float
) -> PlanePoints:
    """Points of several cameras on one plane (camera, xy (n, 2), covariance (n, 2, 2),
    calibration scale (n,)), an LED seen by two cameras merged into one (closest pairs first,
    at most one point per camera in each LED, information-weighted mean)."""
    per_camera = list(per_camera)
    cameras = tuple(c[0] for c in per_camera)
    fused_xy = np.zeros((0, 2))  # per fused point, so far
    fused_info = np.zeros((0, 2, 2))
    fused_eta = np.zeros((0, 2))  # sum of info_c xy_c
    members: list[list[tuple[int, int, int]]] = []  # per fused point: (camera, blob, row)
    rows = []  # per camera: (valid blob indices, info, scale)
    for k, (_, xy, cov, scale) in enumerate(per_camera):
        ok = (np.isfinite(xy).all(axis=1) & np.isfinite(cov).all(axis=(1, 2))).nonzero()[0]
        inf = inv2(cov[ok])
        rows.append((ok, inf, scale[ok]))
        if len(ok) == 0:
            continue
        pts = xy[ok]
        eta = np.einsum("nij,nj->ni", inf, pts)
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
                fused_info[b] += inf[a]
                fused_eta[b] += eta[a]
                fused_xy[b] = _solve2(fused_info[b], fused_eta[b])
                members[b].append((k, int(ok[a]), a))
        fused_xy = np.concatenate([fused_xy, pts[new]])
        fused_info = np.concatenate([fused_info, inf[new]])
        fused_eta = np.concatenate([fused_eta, eta[new]])
        members += [[(k, int(ok[a]), a)] for a in new.nonzero()[0].tolist()]
    n, m = len(members), len(cameras)
    info = np.zeros((n, m, 2, 2))
    cal_scale = np.zeros((n, m))
    for i, mem in enumerate(members):
        for k, _, a in mem:
            info[i, k] = rows[k][1][a]
            cal_scale[i, k] = rows[k][2][a]
    sources = [[(cameras[k], b) for k, b, _ in mem] for mem in members]
    return PlanePoints(cameras, fused_xy, inv2(fused_info), info, cal_scale, sources)
