"""The floor pose of a camera from surveyed markers: find the markers' spots, identify them from a
rough mount and the survey (stray blobs ignored), solve the pose (`cv2.solvePnPRansac`) and refine
it (`cv2.solvePnPRefineLM`), then judge it by its residuals.

Rough mount (x, y, height, yaw): the camera looks roughly straight down from (x, y, height) m;
yaw (rad) is the direction of the image's +x axis on the floor, counter-clockwise from world +x.
Identification tolerates MOUNT_TOLERANCE (0.3 m, 15 deg; 10 % in height).
"""

from __future__ import annotations

import datetime
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np

from calibration.camera_file import CalibrationError, CameraCalibration
from calibration.markers import Marker, marker_array
from calibration.projection import backproject_to_plane, camera_centre_m, project_points
from calibration.spots import Spot, detect_spots, spot_array

MIN_MARKERS = 4
#: A pose whose reprojection rms (px) or worst residual (px) exceeds these is refused.
MAX_RMS_PX = 1.0
MAX_RESIDUAL_PX = 3.0
#: At most this fraction of the identified markers may be left out as outliers.
MAX_DROPPED_FRACTION = 0.2
#: After the first pose, a spot within this distance (px) of a projected marker is that marker.
ASSOCIATE_PX = 4.0
#: A surveyed marker the pose puts this far (px) inside the image is in view: it must have a spot.
IN_VIEW_MARGIN_PX = 10.0
#: Search of the identification around the rough mount: rotation (deg) and scale (height) range.
MOUNT_TOLERANCE = {"position_m": 0.3, "yaw_deg": 15.0}
_ROT_DEG = np.arange(-20.0, 20.01, 2.0)
_SCALES = np.arange(0.85, 1.151, 0.05)


@dataclass
class FloorResult:
    calibration: CameraCalibration
    markers_used: list[str]
    residuals_px: dict[str, float]
    residuals_m: dict[str, float]
    rms_px: float
    rms_m: float
    spots: list[Spot]
    ignored_spots: int
    #: markers in view left out of the pose, id -> why (far off it, or no spot where it lands)
    outliers: dict[str, str] = field(default_factory=dict)
    #: the spot (index into `spots`) each used marker was identified with
    spot_of: dict[str, int] = field(default_factory=dict)


def mount_pose(cal: CameraCalibration, mount) -> CameraCalibration:
    """`cal` with the pose of a camera looking straight down from mount (x, y, height, yaw)."""
    x, y, height, yaw = (float(v) for v in mount)
    c, s = math.cos(yaw), math.sin(yaw)
    # rows: camera x (image +x on the floor), camera y (image +y), camera z (down)
    r = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])
    t = -r @ np.array([x, y, height])
    return cal.with_pose(cv2.Rodrigues(r)[0].reshape(3), t)


#: A ceiling camera higher than this (m) was given in another unit.
MAX_MOUNT_HEIGHT_M = 20.0


def parse_mount(text: str, source: str = "--mount") -> tuple[float, float, float, float]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 4 or not all(math.isfinite(v) for v in vals) or vals[2] <= 0:
        raise CalibrationError(
            f"{source}: {text!r}: expected X,Y,HEIGHT,YAW (m, m, m > 0, rad), e.g. 2.5,4.0,3.2,1.571"
        )
    if abs(vals[3]) > 2 * math.pi:
        raise CalibrationError(
            f"{source}: {text!r}: yaw {vals[3]:g} rad is more than a turn; is it in degrees? "
            f"(expected radians: {math.radians(vals[3]):.3f})"
        )
    if vals[2] > MAX_MOUNT_HEIGHT_M:
        raise CalibrationError(
            f"{source}: {text!r}: a camera {vals[2]:g} m above the floor; are they centimetres? "
            f"(expected metres: X,Y,HEIGHT {', '.join(f'{v / 100:g}' for v in vals[:3])})"
        )
    return vals  # type: ignore[return-value]


def identify_markers(
    rough: CameraCalibration, spots_px: np.ndarray, markers: tuple[Marker, ...]
) -> list[tuple[int, int]]:
    """(marker index, spot index) pairs: the rigid-plus-scale correction of the rough pose's floor
    picture of the spots that puts most spots on surveyed markers (the others are strays)."""
    if len(spots_px) == 0:
        return []
    q = backproject_to_plane(rough, spots_px, 0.0)
    ok = np.all(np.isfinite(q), axis=1)
    idx = np.nonzero(ok)[0]
    q = q[ok]
    m_xy = marker_array(markers)[:, :2]
    c = camera_centre_m(rough)[:2]
    reach = float(np.max(np.linalg.norm(q - c, axis=1))) * 1.2 + 0.6 if len(q) else 0.0
    near = np.nonzero(np.linalg.norm(m_xy - c, axis=1) <= reach)[0]
    if len(q) == 0 or len(near) == 0:
        return []
    mk = m_xy[near]
    if len(m_xy) > 1:
        d = np.linalg.norm(m_xy[:, None] - m_xy[None], axis=2) + np.eye(len(m_xy)) * 1e9
        spacing = float(np.median(d.min(axis=1)))
    else:
        spacing = 1.0
    gate = min(0.15, 0.35 * spacing)
    reach_t = MOUNT_TOLERANCE["position_m"] * 1.5
    best = (-1.0, None)
    for rot in np.radians(_ROT_DEG):
        cr, sr = math.cos(rot), math.sin(rot)
        rmat = np.array([[cr, -sr], [sr, cr]])
        for scale in _SCALES:
            qq = c + scale * (q - c) @ rmat.T
            diff = mk[None, :, :] - qq[:, None, :]  # (n, m, 2) candidate translations
            cand = diff[np.linalg.norm(diff, axis=2) <= reach_t]
            if len(cand) == 0:
                continue
            moved = qq[None, :, None, :] + cand[:, None, None, :]  # (T, n, 1, 2)
            dist = np.linalg.norm(moved - mk[None, None, :, :], axis=3)  # (T, n, m)
            nearest = dist.min(axis=2)
            inl = nearest <= gate
            score = inl.sum(axis=1) - 0.5 * np.where(inl, nearest / gate, 0).sum(axis=1) / len(q)
            k = int(np.argmax(score))
            if score[k] > best[0]:
                best = (float(score[k]), (rmat, scale, cand[k]))
    if best[1] is None:
        return []
    rmat, scale, t = best[1]
    qq = c + scale * (q - c) @ rmat.T + t
    dist = np.linalg.norm(qq[:, None] - mk[None], axis=2)
    pairs = []
    for i in range(len(qq)):
        a = int(np.argmin(dist[i]))
        if dist[i, a] <= gate and int(np.argmin(dist[:, a])) == i:
            pairs.append((int(near[a]), int(idx[i])))
    return pairs


def _associate(
    cal: CameraCalibration, spots_px: np.ndarray, xyz: np.ndarray
) -> list[tuple[int, int]]:
    """Mutual nearest (marker, spot) pairs within ASSOCIATE_PX of the projected markers."""
    proj = project_points(cal, xyz)
    d = np.linalg.norm(proj[:, None] - spots_px[None], axis=2)
    pairs = []
    for a in range(len(xyz)):
        i = int(np.argmin(d[a]))
        if d[a, i] <= ASSOCIATE_PX and int(np.argmin(d[:, i])) == a:
            pairs.append((a, i))
    return pairs


def _solve(
    cal: CameraCalibration, obj: np.ndarray, img: np.ndarray, guess: CameraCalibration | None
):
    k, dist = cal.camera_matrix, cal.dist_coeffs
    if guess is not None and guess.has_pose:
        rvec = np.asarray(guess.rvec, dtype=float).reshape(3, 1).copy()
        tvec = np.asarray(guess.tvec, dtype=float).reshape(3, 1).copy()
        ok, rvec, tvec = cv2.solvePnP(obj, img, k, dist, rvec, tvec, True, cv2.SOLVEPNP_ITERATIVE)
    else:
        ok, rvec, tvec = cv2.solvePnP(obj, img, k, dist, flags=cv2.SOLVEPNP_SQPNP)
    if not ok:
        return None
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-12)
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, k, dist, rvec, tvec, criteria)
    return cal.with_pose(rvec, tvec)


def calibrate_floor(
    cal: CameraCalibration,
    image: np.ndarray,
    markers: tuple[Marker, ...],
    *,
    mount=None,
    source: str = "<image>",
    progress: Callable[[str], None] = lambda s: None,
) -> FloorResult:
    """Pose of `cal` (intrinsics kept) from an image of surveyed markers; CalibrationError when
    fewer than MIN_MARKERS are identified, too many markers in view are outliers (far off the
    pose, or with no spot where the pose puts them) or the residuals say the pose is wrong."""
    if mount is not None:
        rough = mount_pose(cal, mount)
    elif cal.has_pose:
        rough = cal  # re-calibration: the old pose is the rough guess
    else:
        raise CalibrationError(
            f"{cal.source}: rvec: no pose to start from; give --mount X,Y,HEIGHT,YAW (the rig's "
            f"cameras[].mount)"
        )
    spots = detect_spots(image)
    spots_px = spot_array(spots)
    progress(f"{source}: {len(spots)} bright spots")
    fit = _Fit(cal, markers, marker_array(markers), spots_px, source)
    pairs = identify_markers(rough, spots_px, markers)
    progress(f"{source}: {len(pairs)} spots identified from the rough mount")
    est, pairs = fit.first_pose(pairs)
    est, pairs, outliers = fit.drop_far(est, pairs)
    if outliers:
        progress(f"{source}: left out {', '.join(outliers)} (residual > {MAX_RESIDUAL_PX:g} px)")
    for mid in fit.unassociated(est, pairs):
        outliers[mid] = f"no spot within {ASSOCIATE_PX:g} px of where the pose puts it"
    in_view = len(pairs) + len(outliers)
    if len(outliers) > MAX_DROPPED_FRACTION * in_view:
        raise CalibrationError(
            f"{source}: pose refused: {len(outliers)} of the {in_view} markers in view are "
            f"outliers ({', '.join(outliers)}), expected at most {MAX_DROPPED_FRACTION:.0%} "
            f"(wrong intrinsics, a mis-surveyed marker, or markers not lit)"
        )
    return fit.judged(est, pairs, outliers, spots)


@dataclass
class _Fit:
    """The pieces of one floor calibration: intrinsics, survey, spots, and where they came from."""

    cal: CameraCalibration
    markers: tuple[Marker, ...]
    xyz: np.ndarray
    spots_px: np.ndarray
    source: str

    def refuse_few(self, found: list[tuple[int, int]]):
        ids = ", ".join(self.markers[a].id for a, _ in found) or "none"
        raise CalibrationError(
            f"{self.source}: {len(found)} marker(s) identified ({ids}), expected at least "
            f"{MIN_MARKERS}: check --mount (within 0.3 m and 15 deg), the survey and that the "
            f"markers are lit"
        )

    def points(self, pairs):
        return self.xyz[[a for a, _ in pairs]], self.spots_px[[i for _, i in pairs]]

    def first_pose(self, pairs):
        """The pose from the identified pairs (RANSAC, refined), then re-associated with every
        marker in view, a few times."""
        if len(pairs) < MIN_MARKERS:
            self.refuse_few(pairs)
        obj, img = self.points(pairs)
        k, d = self.cal.camera_matrix, self.cal.dist_coeffs
        ok, rvec, tvec, inliers = cv2.solvePnPRansac(
            obj, img, k, d, reprojectionError=12.0, iterationsCount=500, flags=cv2.SOLVEPNP_SQPNP
        )
        if not ok or inliers is None or len(inliers) < MIN_MARKERS:
            self.refuse_few(pairs if inliers is None else [pairs[j] for j in inliers.ravel()])
        keep = inliers.ravel()
        est = _solve(self.cal, obj[keep], img[keep], self.cal.with_pose(rvec, tvec))
        for _ in range(3):  # with a good pose every marker in view finds its spot
            if est is None:
                break
            pairs = _associate(est, self.spots_px, self.xyz)
            if len(pairs) < MIN_MARKERS:
                self.refuse_few(pairs)
            est = _solve(self.cal, *self.points(pairs), est)
        if est is None:
            raise CalibrationError(
                f"{self.source}: solvePnP found no pose for {len(pairs)} markers"
            )
        return est, pairs

    def drop_far(self, est, pairs):
        """A stray reflection merged with a marker's spot pulls its centroid: leave out the few
        markers far off the others' pose (at most MAX_DROPPED_FRACTION), refitting each time."""
        dropped: dict[str, str] = {}
        for _ in range(len(pairs)):
            obj, img = self.points(pairs)
            res = np.linalg.norm(project_points(est, obj) - img, axis=1)
            worst = int(np.argmax(res))
            if res[worst] <= MAX_RESIDUAL_PX or len(dropped) + 1 > MAX_DROPPED_FRACTION * len(
                pairs
            ):
                break
            dropped[self.markers[pairs[worst][0]].id] = f"residual {res[worst]:.1f} px"
            pairs = pairs[:worst] + pairs[worst + 1 :]
            if len(pairs) < MIN_MARKERS:
                self.refuse_few(pairs)
            est = _solve(self.cal, *self.points(pairs), est)
        return est, pairs, dropped

    def unassociated(self, est: CameraCalibration, pairs) -> list[str]:
        """Ids of the surveyed markers the pose puts inside the image (IN_VIEW_MARGIN_PX in) that
        have no spot: outliers too, never silently ignored."""
        used = {a for a, _ in pairs}
        w, h = est.image_size
        cam = self.xyz @ est.rotation.T + np.asarray(est.tvec).reshape(3)
        px = project_points(est, self.xyz)
        m = IN_VIEW_MARGIN_PX
        seen = (cam[:, 2] > 0) & np.all((px >= m) & (px <= [w - 1 - m, h - 1 - m]), axis=1)
        return [self.markers[a].id for a in np.flatnonzero(seen) if a not in used]

    def judged(self, est, pairs, outliers: dict[str, str], spots) -> FloorResult:
        """The result with its residuals; CalibrationError when they say the pose is wrong."""
        obj, img = self.points(pairs)
        res_px = np.linalg.norm(project_points(est, obj) - img, axis=1)
        res_m = np.array(
            [
                np.linalg.norm(backproject_to_plane(est, p[None], float(z))[0] - q[:2])
                for p, z, q in zip(img, obj[:, 2], obj)
            ]
        )
        ids = [self.markers[a].id for a, _ in pairs]
        rms_px = float(np.sqrt(np.mean(res_px**2)))
        rms_m = float(np.sqrt(np.mean(res_m**2)))
        worst = int(np.argmax(res_px))
        if rms_px > MAX_RMS_PX or res_px[worst] > MAX_RESIDUAL_PX:
            raise CalibrationError(
                f"{self.source}: pose refused: reprojection rms {rms_px:.2f} px, worst "
                f"{res_px[worst]:.2f} px at {ids[worst]}; expected rms <= {MAX_RMS_PX:g} px and "
                f"every residual <= {MAX_RESIDUAL_PX:g} px (a marker misidentified or "
                f"mis-surveyed, or wrong intrinsics)"
            )
        floor = {
            "rms_px": round(rms_px, 4),
            "rms_m": round(rms_m, 6),
            "markers": len(ids),
            "outliers": len(outliers),
            "date": datetime.date.today().isoformat(),
        }
        return FloorResult(
            calibration=est.with_pose(est.rvec, est.tvec, floor),
            markers_used=ids,
            residuals_px=dict(zip(ids, map(float, res_px))),
            residuals_m=dict(zip(ids, map(float, res_m))),
            rms_px=rms_px,
            rms_m=rms_m,
            spots=spots,
            ignored_spots=len(spots) - len(ids),
            outliers=outliers,
            spot_of={self.markers[a].id: int(i) for a, i in pairs},
        )
