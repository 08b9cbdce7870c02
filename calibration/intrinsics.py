"""Intrinsic calibration from views of a board: detect, calibrate (`cv2.calibrateCamera`, OpenCV's
5-coefficient model), drop outlier views, recalibrate, and say what the views lack."""

from __future__ import annotations

import datetime
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from calibration.board_detection import detect_board
from calibration.boards import Board
from calibration.camera_file import CalibrationError, CameraCalibration
from calibration.images import load_gray, to_8bit
from calibration.lens_uncertainty import intrinsics_covariance, predicted_error_px

#: A view is an outlier when its rms exceeds both OUTLIER_FACTOR x the median and the median +
#: OUTLIER_MARGIN_PX (the margin keeps excellent views from being dropped over 0.05 px).
OUTLIER_FACTOR = 3.0
OUTLIER_MARGIN_PX = 0.3
MIN_VIEWS = 3
#: Views should tilt the board at least this much (deg) for the focal length to be well defined.
GOOD_TILT_DEG = 20.0
MIN_TILTED_VIEWS = 3
#: A view tilted less than this (deg) is fronto-parallel; at most this share of them is fine.
FRONTAL_DEG = 10.0
MAX_FRONTAL_SHARE = 0.5
#: The tilted views' tilt directions must spread: the smaller over the larger principal spread.
MIN_TILT_SPREAD = 0.1
#: The image is cut into COVERAGE_CELLS x COVERAGE_CELLS cells at these fractions of its width and
#: height: the eight outer cells are the image's outer third (beyond two thirds of the way from
#: the centre to the edge), where the lens model is least held; every one should hold corners.
COVERAGE_CELLS = 3
COVERAGE_EDGES = (0.0, 1.0 / 6.0, 5.0 / 6.0, 1.0)
#: A calibration whose predicted error (px) exceeds this is refused unless accepted as weak.
MAX_PREDICTED_ERROR_PX = 1.0
_CELL_NAMES = {
    (0, 0): "top-left corner",
    (1, 0): "top edge",
    (2, 0): "top-right corner",
    (0, 1): "left edge",
    (1, 1): "centre",
    (2, 1): "right edge",
    (0, 2): "bottom-left corner",
    (1, 2): "bottom edge",
    (2, 2): "bottom-right corner",
}


@dataclass
class IntrinsicsResult:
    calibration: CameraCalibration
    rms_px: float
    views_used: list[str]
    views_rejected: list[dict]  # [{"file", "why"}]
    per_view_rms_px: dict[str, float]  # every view that reached calibration (dropped ones too)
    points_px: dict[str, np.ndarray]  # detected points per used view
    tilts_deg: dict[str, float]
    warnings: list[str] = field(default_factory=list)
    #: the 95th percentile over the image of the lens model's one-sigma error (px)
    predicted_error_px: float = 0.0
    #: each used view's board normal in the camera frame (for the tilt-variety warning)
    normals: dict[str, np.ndarray] = field(default_factory=dict)


def _calibrate(obj, img_pts, size, flags=0):
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    rms, k, d, rvecs, tvecs, _, _, per_view = cv2.calibrateCameraExtended(
        obj, img_pts, size, None, None, flags=flags, criteria=criteria
    )
    return float(rms), k, d.reshape(-1)[:5], rvecs, tvecs, per_view.reshape(-1)


def _detect_views(files: list[Path], board: Board, progress: Callable[[str], None]):
    """(image size, {file: detected points}, [{file, why}] rejected) of the board views;
    CalibrationError when sizes differ or fewer than MIN_VIEWS show the board."""
    size = None
    first = None
    detections: dict[str, np.ndarray] = {}
    rejected: list[dict] = []
    for n, f in enumerate(files):
        img = load_gray(f)
        shape = (img.shape[1], img.shape[0])
        if size is None:
            size, first = shape, f
        elif shape != size:
            raise CalibrationError(
                f"{f}: image is {shape[0]}x{shape[1]} px but {first} is {size[0]}x{size[1]}; "
                f"expected every view from one camera at one resolution"
            )
        pts, why = detect_board(to_8bit(img), board)
        if pts is None:
            rejected.append({"file": str(f), "why": why})
            progress(f"[{n + 1}/{len(files)}] {f}: rejected: {why}")
        else:
            detections[str(f)] = pts
            progress(f"[{n + 1}/{len(files)}] {f}: {len(pts)} points")
    if len(detections) < MIN_VIEWS:
        reasons = sorted({r["why"] for r in rejected})
        raise CalibrationError(
            f"{files[0] if len(files) == 1 else f'{len(files)} images'}: {len(detections)} "
            f"usable view(s) of {board.spec}, expected at least {MIN_VIEWS} "
            f"({'; '.join(reasons) or 'no views'}); check --board (COLSxROWS counts inner corners)"
        )

    return size, detections, rejected


def calibrate_intrinsics(
    files: list[Path],
    board: Board,
    camera_id: str,
    *,
    progress: Callable[[str], None] = lambda s: None,
) -> IntrinsicsResult:
    """Calibrate one camera from board views; CalibrationError (one line) when unreadable or
    mixed-size images are given or too few views show the board."""
    size, detections, rejected = _detect_views(files, board, progress)
    obj = board.object_points()
    names = list(detections)
    per_view_all: dict[str, float] = {}
    while True:
        progress(f"calibrating from {len(names)} views")
        rms, k, d, rvecs, tvecs, per_view = _calibrate(
            [obj] * len(names), [detections[n].reshape(-1, 1, 2) for n in names], size
        )
        per_view_all.update({n: float(e) for n, e in zip(names, per_view)})
        med = float(np.median(per_view))
        limit = max(OUTLIER_FACTOR * med, med + OUTLIER_MARGIN_PX)
        bad = [n for n, e in zip(names, per_view) if e > limit]
        if not bad or len(names) - len(bad) < MIN_VIEWS:
            break
        for n in bad:
            why = f"outlier: rms {per_view_all[n]:.2f} px, median {med:.2f} px"
            rejected.append({"file": n, "why": why})
            progress(f"{n}: dropped ({why})")
        names = [n for n in names if n not in bad]

    normals = {n: cv2.Rodrigues(rv)[0][:, 2] for n, rv in zip(names, rvecs)}
    tilts = {n: math.degrees(math.acos(min(1.0, abs(float(v[2]))))) for n, v in normals.items()}
    cal = CameraCalibration(
        camera=camera_id,
        image_size=(int(size[0]), int(size[1])),
        camera_matrix=np.asarray(k, dtype=float),
        dist_coeffs=np.asarray(d, dtype=float),
        rvec=None,
        tvec=None,
        intrinsics={
            "rms_px": round(rms, 4),
            "views": len(names),
            "board": board.spec,
            "date": datetime.date.today().isoformat(),
        },
    )
    points = {n: detections[n] for n in names}
    cov = intrinsics_covariance(cal, obj, [points[n] for n in names], rvecs, tvecs)
    result = IntrinsicsResult(
        calibration=cal,
        rms_px=rms,
        views_used=names,
        views_rejected=rejected,
        per_view_rms_px=per_view_all,
        points_px=points,
        tilts_deg=tilts,
        predicted_error_px=predicted_error_px(cal, cov),
        normals=normals,
    )
    result.warnings = coverage_warnings(result)
    cal.intrinsics["predicted_error_px"] = round(result.predicted_error_px, 4)
    cal.intrinsics["warnings"] = list(result.warnings)
    return result


def missing_cells(result: IntrinsicsResult) -> list[str]:
    """Names of the cells of the image's outer third that no corner of the used views falls in."""
    w, h = result.calibration.image_size
    pts = np.vstack(list(result.points_px.values()))
    cx = np.clip(np.searchsorted(COVERAGE_EDGES, pts[:, 0] / w, side="right") - 1, 0, 2)
    cy = np.clip(np.searchsorted(COVERAGE_EDGES, pts[:, 1] / h, side="right") - 1, 0, 2)
    hit = {(int(a), int(b)) for a, b in zip(cx, cy)}
    return [name for cell, name in _CELL_NAMES.items() if cell not in hit and cell != (1, 1)]


def coverage_warnings(result: IntrinsicsResult) -> list[str]:
    """What the used views lack: corners in the image's outer third, tilted views, tilts in more
    than one direction, views that are not fronto-parallel, a lens model that folds back."""
    out = []
    missing = missing_cells(result)
    if missing:
        out.append(
            "views do not reach the image's outer third: no corners in the "
            + ", ".join(missing)
            + " (add views with the board there; the lens model is extrapolated)"
        )
    tilts = result.tilts_deg
    tilted = [n for n, t in tilts.items() if t >= GOOD_TILT_DEG]
    if len(tilted) < MIN_TILTED_VIEWS:
        out.append(
            f"views tilt too little: {len(tilted)} view(s) tilted >= {GOOD_TILT_DEG:g} deg, "
            f"expected >= {MIN_TILTED_VIEWS} (tilt the board 20-50 deg; frontal views leave the "
            f"focal length uncertain)"
        )
    elif result.normals:
        d = np.array([result.normals[n][:2] for n in tilted])
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        ev = np.linalg.eigvalsh(np.vstack([d, -d]).T @ np.vstack([d, -d]))
        if ev[0] < MIN_TILT_SPREAD * ev[1]:
            out.append(
                "views tilt one way only: every tilted view turns the board about the same "
                "axis (tilt it about the other image axis too)"
            )
    frontal = sum(t < FRONTAL_DEG for t in tilts.values())
    if frontal > MAX_FRONTAL_SHARE * len(tilts):
        out.append(
            f"views are mostly fronto-parallel: {frontal} of {len(tilts)} tilted less than "
            f"{FRONTAL_DEG:g} deg (the focal length trades against the board's distance)"
        )
    fold = lens_fold_px(result.calibration)
    if fold is not None:
        out.append(
            f"the fitted lens model folds back {fold:.0f} px from the centre, inside the image "
            f"(distortion poorly constrained: add views near the image corners)"
        )
    return out


def views_to_add(result: IntrinsicsResult) -> str:
    """Which views a weak set needs, in a few words."""
    wants = []
    missing = missing_cells(result)
    if missing:
        wants.append("boards reaching the " + ", ".join(missing))
    if any("tilt" in w or "fronto" in w for w in result.warnings):
        wants.append("boards tilted 20-50 deg about both image axes")
    if not wants:
        wants.append("more views, tilted 20-50 deg, with the board in every corner of the image")
    return "; ".join(wants)


def lens_fold_px(cal: CameraCalibration) -> float | None:
    """Distance (px) from the principal point where the fitted radial distortion stops being
    monotonic, when that lies inside the image; else None."""
    k1, k2, _, _, k3 = cal.dist_coeffs
    w, h = cal.image_size
    k = cal.camera_matrix
    corner = max(math.hypot(x - k[0, 2], y - k[1, 2]) for x in (0, w) for y in (0, h)) / min(
        k[0, 0], k[1, 1]
    )
    r = np.linspace(0, 3, 3001)
    rd = r * (1 + k1 * r**2 + k2 * r**4 + k3 * r**6)
    dec = np.nonzero(np.diff(rd) <= 0)[0]
    if len(dec) and rd[dec[0]] < corner:
        return float(rd[dec[0]] * min(k[0, 0], k[1, 1]))
    return None
