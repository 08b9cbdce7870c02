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

import bisect
import functools
import itertools
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from runtime.localization.point_distances import distance_table


def inv2(a: np.ndarray) -> np.ndarray:
    """Inverses of (..., 2, 2) matrices (closed form: many small ones)."""
    det = a[..., 0, 0] * a[..., 1, 1] - a[..., 0, 1] * a[..., 1, 0]
    # the adjugate [[d, -b], [-c, a]]: the matrix turned half round, transposed, signs flipped
    adj = np.swapaxes(a[..., ::-1, ::-1], -1, -2) * _ADJ_SIGNS
    return adj / det[..., None, None]


_ADJ_SIGNS = np.array([[1.0, -1.0], [-1.0, 1.0]])
_EYE = np.eye(2)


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
    if not per_camera:
        return _plane_points(cameras, np.zeros((0, 2)), np.zeros((0, 2, 2)), [], _Rows.empty())
    # every camera's valid points in one table (numpy's cost is per call, not per point)
    rows = _Rows.of(per_camera)
    whole, eta = rows.whole, rows.eta
    # per fused point (the first n of them so far; never more than the rows): position, sum of
    # M_c, sum of M_c xy_c
    fused_xy, fused_w, fused_eta = np.empty_like(rows.xy), np.empty_like(whole), np.empty_like(eta)
    n = 0
    members: list[list[tuple[int, int, int]]] = []  # per fused point: (camera, blob, row)
    for k, (lo, hi) in enumerate(rows.spans):
        if hi == lo:
            continue
        new = [True] * (hi - lo)
        if n:
            d = distance_table(
                rows.xy[lo:hi, 0], rows.xy[lo:hi, 1], fused_xy[:n, 0], fused_xy[:n, 1]
            )
            close_a, close_b = np.nonzero(d < merge_m)
            order = np.argsort(d[close_a, close_b]).tolist()
            close_a, close_b = close_a.tolist(), close_b.tolist()
            taken: set[int] = set()
            for j in order:
                a, b = close_a[j], close_b[j]
                if not new[a] or b in taken or any(c == k for c, _, _ in members[b]):
                    continue
                new[a] = False
                taken.add(b)
                fused_w[b] += whole[lo + a]
                fused_eta[b] += eta[lo + a]
                fused_xy[b] = _solve2(fused_w[b], fused_eta[b])
                members[b].append((k, rows.blob[lo + a], lo + a))
        if all(new):
            fresh, fresh_rows = slice(lo, hi), range(lo, hi)
        else:
            fresh_rows = [lo + a for a, is_new in enumerate(new) if is_new]
            fresh = np.array(fresh_rows, dtype=np.intp)
        m = len(fresh_rows)
        fused_xy[n : n + m] = rows.xy[fresh]
        fused_w[n : n + m] = whole[fresh]
        fused_eta[n : n + m] = eta[fresh]
        n += m
        members += [[(k, rows.blob[g], g)] for g in fresh_rows]
    return _plane_points(cameras, fused_xy[:n], fused_w[:n], members, rows)


@dataclass(frozen=True)
class _Rows:
    """The valid points of all cameras, one camera after the other (camera k's rows are
    `spans[k]`): blob index, xy, whole information M (the inverse of the noise and half the
    calibration variance), M xy, noise covariance and calibration scale."""

    spans: list[tuple[int, int]]
    blob: list[int]
    xy: np.ndarray
    whole: np.ndarray
    eta: np.ndarray
    cov: np.ndarray
    scale: np.ndarray

    @staticmethod
    def of(per_camera) -> _Rows:
        xy = np.concatenate([c[1] for c in per_camera])
        cov = np.concatenate([c[2] for c in per_camera])
        scale = np.concatenate([c[3] for c in per_camera])
        sizes = [len(c[1]) for c in per_camera]
        rms = np.repeat(np.array([float(c[4]) for c in per_camera]), sizes)
        ok = (np.isfinite(xy).all(axis=1) & np.isfinite(cov).all(axis=(1, 2))).nonzero()[0]
        starts = list(itertools.accumulate(sizes, initial=0))
        # each camera's valid rows, and their blob indices within that camera
        ok_l = ok.tolist()
        ends = [bisect.bisect_left(ok_l, s) for s in starts]
        spans = list(zip(ends[:-1], ends[1:]))
        blob = [g - start for start, (lo, hi) in zip(starts, spans) for g in ok_l[lo:hi]]
        xy, cov, scale, rms = xy[ok], cov[ok], scale[ok], rms[ok]
        cal_var = 0.5 * np.square(rms * scale)
        whole = inv2(cov + cal_var[:, None, None] * _EYE)
        eta = np.einsum("nij,nj->ni", whole, xy)
        return _Rows(spans, blob, xy, whole, eta, cov, scale)

    @staticmethod
    def empty() -> _Rows:
        z = np.zeros((0, 2, 2))
        return _Rows([], [], np.zeros((0, 2)), z, np.zeros((0, 2)), z, np.zeros(0))


def _plane_points(cameras, xy, total, members, rows: _Rows) -> PlanePoints:
    """Each fused point's camera weights W_c = total^-1 M_c and noise covariance sum W N W^T
    (a point one camera alone saw: W = I, its own covariance, exactly)."""
    n, m = len(members), len(cameras)
    weight = np.zeros((n, m, 2, 2))
    cal_scale = np.zeros((n, m))
    # (fused point, camera, row) of every member, those of one-camera points apart
    single = [(i, mem[0][0], mem[0][2]) for i, mem in enumerate(members) if len(mem) == 1]
    multi = [(i, k, g) for i, mem in enumerate(members) if len(mem) > 1 for k, _, g in mem]
    cov = np.zeros((n, 2, 2))
    if single:
        i, k, g = (np.array(c) for c in zip(*single))
        cal_scale[i, k] = rows.scale[g]
        weight[i, k] = _EYE
        cov[i] = rows.cov[g]
    if multi:
        i, k, g = (np.array(c) for c in zip(*multi))
        cal_scale[i, k] = rows.scale[g]
        w = inv2(total[i]) @ rows.whole[g]
        weight[i, k] = w
        # in member order, as a sum from zero: each point's terms added one after the other
        np.add.at(cov, i, w @ rows.cov[g] @ w.transpose(0, 2, 1))
    sources = [[(cameras[k], b) for k, b, _ in mem] for mem in members]
    return PlanePoints(cameras, xy, cov, weight, cal_scale, sources)
