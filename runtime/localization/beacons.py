"""Floor beacons: always-lit markers at surveyed positions that check each camera's pose.

A rig may name beacons (`beacons: FILE`, micad-markers/1). In every frame set each camera's
blobs are matched to where its calibration projects the beacons it should see, and where the
calibration puts the matched spots on the floor is compared with where they were surveyed:

1. every beacon inside the image takes the nearest blob within `search_px` (a camera rolled by
   3 deg moves its image corners by ~40 px);
2. the matches must move together: a similarity of the image (a roll turns it about the
   principal point, a tilt shifts it) is fitted to them and a match off it by more than
   `inlier_px` (or a quarter of its own displacement) is dropped, worst first (a robot's LED
   that happened to lie near a beacon's spot), so that a moved camera's beacons are still found;
3. each match's floor offset over its stated error there (the camera's `floor.rms_m` times its
   corner scale, with the spot's own noise and `floor_m` in quadrature): their median over `k`
   says the camera moved (a roll or tilt moves most beacons; one spot pulled by a reflection
   beside it moves one), from `min_beacons_moved` matches on (two prove nothing: any two spots
   fit a similarity).

The matched blobs are beacons and are never taken for robots' LEDs
(runtime/localization/led_localizer.py drops them before the LED planes). The verdict is a
`BeaconCheck`; runtime/localization/camera_health.py keeps the moved cameras.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from calibration.camera_file import CameraCalibration
from calibration.projection import backproject_to_plane, camera_centre_m, project_points
from runtime.localization.camera_geometry import geometry
from runtime.localization.per_object import PerObject
from runtime.localization.point_distances import distance_table


@dataclass(frozen=True)
class BeaconParams:
    """How beacons are matched and judged (px, m)."""

    #: a beacon takes the nearest blob this close to where the calibration projects it
    search_px: float = 64.0
    #: a match farther than this (and a quarter of its displacement) from the matches' common
    #: image motion is not the beacon
    inlier_px: float = 3.0
    #: beacons this close to the image border are not expected to be seen whole
    border_px: float = 8.0
    #: a camera whose beacons are off by more than k times their stated error (the median over
    #: its beacons) moved; at 4 a calibration error of the stated size passes with P < 1e-6
    k: float = 4.0
    #: an offset below this is never a move (m: what the survey of a beacon may be off by)
    floor_m: float = 0.0005
    #: least beacons matched for a verdict
    min_beacons: int = 2
    #: least beacons matched for a "moved" verdict: two spots always fit a similarity, so two
    #: robot LEDs near two hidden beacons' spots (the object pushed over the others) could say a
    #: still camera moved 15 cm; from three on the matches must move together
    min_beacons_moved: int = 3


DEFAULT_BEACONS = BeaconParams()


@dataclass(frozen=True)
class BeaconCheck:
    """One camera's beacons in one frame: `expected` inside its image, `blob_indices` the blobs
    matched to them (never robots' LEDs), `offset_m` the median of their floor offsets,
    `stated_m` the median of their stated errors, `ratio` the median of offset / stated per
    beacon, `moved`."""

    camera: str
    expected: int
    blob_indices: tuple[int, ...]
    offset_m: float
    stated_m: float
    ratio: float
    moved: bool

    @property
    def matched(self) -> int:
        return len(self.blob_indices)

    def describe(self) -> str:
        return (
            f"beacons {self.offset_m * 1000:.1f} mm off (stated {self.stated_m * 1000:.1f} mm, "
            f"{self.matched} of {self.expected} seen)"
        )


def _similarity_inliers(src: list, dst: list, p: BeaconParams) -> list[int]:
    """Indices of the matches (src -> dst pixels, lists of (x, y)) that one similarity of the
    image takes within tolerance, dropping the worst while one is off (complex least squares
    z' = a z + b, in closed form: a from the centred points, b through the centroids). Plain
    floats: a camera sees a handful of beacons."""
    keep = list(range(len(src)))
    # each match's tolerance: inlier_px, or a quarter of its displacement
    tols = [max(p.inlier_px, 0.25 * math.hypot(b[0] - a[0], b[1] - a[1])) for a, b in zip(src, dst)]
    while len(keep) >= 3:
        n = len(keep)
        pairs = [(src[k], dst[k]) for k in keep]
        # each sum in one pass, added up in order (as sum() does)
        sx = sy = dx = dy = 0.0
        for (ax, ay), (bx, by) in pairs:
            sx, sy, dx, dy = sx + ax, sy + ay, dx + bx, dy + by
        sx, sy, dx, dy = sx / n, sy / n, dx / n, dy / n
        centred = [(ax - sx, ay - sy, bx - dx, by - dy) for (ax, ay), (bx, by) in pairs]
        m00 = m01 = m10 = m11 = norm2 = 0.0
        for a0, a1, b0, b1 in centred:
            m00 += a0 * b0
            m01 += a0 * b1
            m10 += a1 * b0
            m11 += a1 * b1
            norm2 += a0 * a0 + a1 * a1
        ar, ai = (m00 + m11) / norm2, (m01 - m10) / norm2  # z' - c' = (ar + i ai)(z - c)
        worst, worst_ratio, worst_ok = 0, -math.inf, True
        for i, ((a0, a1, b0, b1), k) in enumerate(zip(centred, keep)):
            res = math.hypot(a0 * ar - a1 * ai - b0, a0 * ai + a1 * ar - b1)
            tol = tols[k]
            if res / tol > worst_ratio:
                worst, worst_ratio, worst_ok = i, res / tol, res <= tol
        if worst_ok:
            return keep
        del keep[worst]
    # two matches: a roll or tilt keeps their distance; one: only where it is expected
    if len(keep) == 2:
        d_src = math.dist(src[keep[0]], src[keep[1]])
        d_dst = math.dist(dst[keep[0]], dst[keep[1]])
        if abs(d_dst - d_src) <= p.inlier_px:
            return keep
    return [
        k for k in keep if math.hypot(dst[k][0] - src[k][0], dst[k][1] - src[k][1]) <= p.inlier_px
    ]


_EXPECTED: PerObject[tuple] = PerObject()


def _expected(cal: CameraCalibration, beacons_xyz: np.ndarray, border_px: float):
    """Where the calibration projects the beacons inside the image (their x and their y, px;
    and as a list of (x, y)), which beacons those are, and every beacon's depth over the focal
    length (m per px) and surveyed position (lists): the same for every frame of a camera, so
    computed once per calibration."""
    return _EXPECTED.get(
        cal, lambda: _project(cal, beacons_xyz, border_px), beacons_xyz.tobytes(), border_px
    )


def _project(cal: CameraCalibration, beacons_xyz: np.ndarray, border_px: float):
    w, h = cal.image_size
    pred = project_points(cal, beacons_xyz)
    depth = (beacons_xyz - camera_centre_m(cal)) @ cal.rotation[2]
    b = border_px
    inside = (
        (depth > 0)
        & (pred[:, 0] >= b)
        & (pred[:, 0] <= w - 1 - b)
        & (pred[:, 1] >= b)
        & (pred[:, 1] <= h - 1 - b)
    )
    m_per_px = depth / geometry(cal).f_px
    which = inside.nonzero()[0]
    seen = pred[which]
    cols = (seen[:, 0].copy(), seen[:, 1].copy())
    return cols, seen.tolist(), which.tolist(), m_per_px.tolist(), beacons_xyz.tolist()


def check_beacons(
    camera: str,
    cal: CameraCalibration,
    blob_px: np.ndarray,
    blob_sigma_px: np.ndarray,
    beacons_xyz: np.ndarray,
    stated_rms_m: float,
    scale: Callable[[list[int]], np.ndarray],
    params: BeaconParams = DEFAULT_BEACONS,
    to_plane: Callable[[list[int], float], np.ndarray] | None = None,
) -> BeaconCheck:
    """The beacon check of one camera's frame: its blobs (n, 2 px; centroid sigma px), the
    rig's beacons (m, 3; m), the camera's stated calibration rms (m) and `scale(blobs)` its
    corner scale at the blobs of those indices (runtime/localization/calibration_scale.py);
    `to_plane(blobs, z)` where the calibration puts the blobs of those indices on the plane z
    ((x, y) per blob, m; default calibration.projection.backproject_to_plane). By index: the localizer has
    undistorted and scaled all of a camera's blobs once, for its LED points too."""
    p = params
    if len(beacons_xyz) == 0:
        return BeaconCheck(camera, 0, (), 0.0, 0.0, 0.0, False)
    pred, pred_l, which, m_per_px, surveyed = _expected(cal, beacons_xyz, p.border_px)
    expected = len(which)
    if expected == 0 or len(blob_px) == 0:
        return BeaconCheck(camera, expected, (), 0.0, 0.0, 0.0, False)
    d = distance_table(pred[0], pred[1], blob_px[:, 0], blob_px[:, 1])
    nearest = d.argmin(axis=1).tolist()
    dmin = d.min(axis=1).tolist()  # the value argmin points at
    # a blob is one beacon at most: the closer one keeps it (the first of equals)
    claim: dict[int, int] = {}
    for i, (j, dist) in enumerate(zip(nearest, dmin)):
        if dist <= p.search_px and (j not in claim or dist < dmin[claim[j]]):
            claim[j] = i
    ok = sorted(claim.values())
    blob_l = blob_px[[nearest[i] for i in ok]].tolist()
    inl = _similarity_inliers([pred_l[i] for i in ok], blob_l, p)
    beacon = [which[ok[i]] for i in inl]
    blob = [nearest[ok[i]] for i in inl]
    if len(beacon) < p.min_beacons:
        return BeaconCheck(camera, expected, tuple(blob), 0.0, 0.0, 0.0, False)
    # the arithmetic per beacon in plain floats (a handful), as numpy's elementwise would
    offsets = [0.0] * len(beacon)
    heights: dict[float, list[int]] = {}  # the beacons at each height (usually all on the floor)
    for i, b in enumerate(beacon):
        heights.setdefault(surveyed[b][2], []).append(i)
    for z_m, at in heights.items():
        here = [blob[i] for i in at]
        if to_plane is not None:
            floor = to_plane(here, z_m)
        else:
            floor = backproject_to_plane(cal, blob_px[here], z_m).tolist()
        for i, (fx, fy) in zip(at, floor):
            sx, sy, _ = surveyed[beacon[i]]
            dx, dy = fx - sx, fy - sy
            offsets[i] = math.sqrt(dx * dx + dy * dy)
    sigma = np.asarray(blob_sigma_px, float)[blob].tolist()
    stated = []
    for sg, b, sc in zip(sigma, beacon, scale(blob).tolist()):
        noise = sg * m_per_px[b] * math.sqrt(2.0)
        cal_m = stated_rms_m * sc
        stated.append(math.sqrt(cal_m * cal_m + noise * noise + p.floor_m**2))
    ratios = [o / st for o, st in zip(offsets, stated)]
    ratio, offset, stated_m = _medians([ratios, offsets, stated])
    moved = ratio > p.k and len(beacon) >= p.min_beacons_moved
    return BeaconCheck(camera, expected, tuple(blob), offset, stated_m, ratio, moved)


def _medians(rows: list[list[float]]) -> list[float]:
    """The median of each row (lists of floats): statistics.median, the same arithmetic as
    np.median without its per-call cost; numpy's own answer where a row holds NaN."""
    return [
        float(np.median(row)) if any(map(math.isnan, row)) else statistics.median(row)
        for row in rows
    ]
