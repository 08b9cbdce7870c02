"""Do the cameras of a rig agree? Markers seen by two cameras at once must back-project to the
same floor point; the disagreement per camera pair (m) says how far apart the localizer's fixes
from the two cameras will be."""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calibration.errors import CalibrationError
from calibration.images import IMAGE_SUFFIXES, load_gray
from calibration.markers import Marker, marker_array
from calibration.projection import backproject_to_plane, project_points
from calibration.rig import Rig
from calibration.spots import detect_spots, spot_array

#: A camera pair fails when the rms disagreement of its shared markers exceeds this (m).
CHECK_THRESHOLD_M = 0.005
#: Spots of two cameras closer than this on the floor (m) are taken to be the same marker.
MATCH_GATE_M = 0.05
#: With a survey, a spot within this distance (px) of a projected marker is that marker.
IDENTIFY_PX = 15.0


@dataclass
class PairCheck:
    cameras: tuple[str, str]
    markers: int
    rms_m: float | None
    max_m: float | None
    ok: bool


@dataclass
class CheckResult:
    pairs: list[PairCheck]
    threshold_m: float
    survey_rms_m: dict[str, float]  # camera -> rms distance to the survey (with --markers)

    @property
    def ok(self) -> bool:
        return all(p.ok for p in self.pairs)


def camera_image(folder: Path, camera_id: str) -> Path:
    for suffix in IMAGE_SUFFIXES:
        p = folder / f"{camera_id}{suffix}"
        if p.is_file():
            return p
    raise CalibrationError(
        f"{folder}: no image of camera {camera_id!r} (expected {camera_id}.png, one image per "
        f"camera taken at the same time)"
    )


def check_rig(
    rig: Rig,
    folder: str | Path,
    markers: tuple[Marker, ...] | None = None,
    *,
    threshold_m: float = CHECK_THRESHOLD_M,
    progress=lambda s: None,
) -> CheckResult:
    folder = Path(folder)
    if not folder.is_dir():
        raise CalibrationError(f"{folder}: not a folder; expected one image per camera (<id>.png)")
    floor_pts: dict[str, dict] = {}  # camera -> {key: (x, y)}
    survey: dict[str, float] = {}
    xyz = marker_array(markers) if markers else None
    for cam in rig.cameras:
        path = camera_image(folder, cam.id)
        spots = spot_array(detect_spots(load_gray(path)))
        cal = cam.calibration
        found: dict = {}
        if xyz is not None:
            proj = project_points(cal, xyz)
            errs = []
            for a in range(len(xyz)):
                if len(spots) == 0:
                    break
                d = np.linalg.norm(spots - proj[a], axis=1)
                i = int(np.argmin(d))
                if d[i] <= IDENTIFY_PX:
                    p = backproject_to_plane(cal, spots[i][None], float(xyz[a, 2]))[0]
                    found[markers[a].id] = p
                    errs.append(np.linalg.norm(p - xyz[a, :2]))
            if errs:
                survey[cam.id] = float(np.sqrt(np.mean(np.square(errs))))
        else:
            for i, p in enumerate(backproject_to_plane(cal, spots, 0.0)):
                if np.all(np.isfinite(p)):
                    found[i] = p
        floor_pts[cam.id] = found
        progress(f"{path}: {len(spots)} spots, {len(found)} on the floor")

    pairs = []
    for a, b in itertools.combinations([c.id for c in rig.cameras], 2):
        pa, pb = floor_pts[a], floor_pts[b]
        if xyz is not None:
            shared = [np.linalg.norm(pa[k] - pb[k]) for k in pa if k in pb]
        else:
            shared = _mutual_matches(np.array(list(pa.values())), np.array(list(pb.values())))
        if not shared:
            pairs.append(PairCheck((a, b), 0, None, None, True))
            continue
        d = np.asarray(shared)
        if xyz is None and len(d) >= 4:
            # without a survey a stray next to a marker can pass for it: keep matches that
            # agree with the pair's typical disagreement
            d = d[d <= max(3 * float(np.median(d)), 0.002)]
        rms = float(np.sqrt(np.mean(d**2)))
        pairs.append(PairCheck((a, b), len(d), rms, float(d.max()), rms <= threshold_m))
    if not any(p.markers for p in pairs):
        raise CalibrationError(
            f"{folder}: no marker is seen by two cameras; expected markers in the cameras' "
            f"overlaps (and images taken at the same time)"
        )
    return CheckResult(pairs, threshold_m, survey)


def _mutual_matches(pa: np.ndarray, pb: np.ndarray) -> list[float]:
    if len(pa) == 0 or len(pb) == 0:
        return []
    d = np.linalg.norm(pa.reshape(-1, 1, 2) - pb.reshape(1, -1, 2), axis=2)
    out = []
    for i in range(len(pa)):
        j = int(np.argmin(d[i]))
        if d[i, j] <= MATCH_GATE_M and int(np.argmin(d[:, j])) == i:
            out.append(float(d[i, j]))
    return out
