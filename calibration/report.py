"""The calibration report PNGs. Intrinsics: where the corners fell in the image, each view's rms,
and the lens' distortion field (how far the lens moves each pixel from where a pinhole would put
it). Floor: the IR image with the markers identified, their residuals, the outliers and the
strays."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from calibration.errors import CalibrationError
from calibration.floor import FloorResult
from calibration.images import to_8bit
from calibration.intrinsics import COVERAGE_CELLS, COVERAGE_EDGES, IntrinsicsResult
from calibration.markers import Marker
from calibration.projection import project_points, undistort_pixels
from plans.fields import OutputError, write_atomic_bytes

PANEL = 460
_TOP = 70
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_INK = (30, 30, 30)
_GRID = (200, 200, 200)


def _text(img, s, xy, scale=0.5, color=_INK, thick=1, anchor="left"):
    (w, h), _ = cv2.getTextSize(s, _FONT, scale, thick)
    x, y = xy
    if anchor == "centre":
        x -= w // 2
    elif anchor == "right":
        x -= w
    cv2.putText(img, s, (int(x), int(y)), _FONT, scale, color, thick, cv2.LINE_AA)


def _view_colour(k: int, n: int) -> tuple[int, int, int]:
    hsv = np.uint8([[[int(170 * k / max(n, 1)), 200, 210]]])
    b, g, r = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)[0, 0]
    return int(b), int(g), int(r)


def _frame(img, x0, y0, w, h):
    cv2.rectangle(img, (x0, y0), (x0 + w, y0 + h), _INK, 1, cv2.LINE_AA)


def _image_panel(img, x0, y0, size, scale):
    """Axes of an image-coordinates panel: frame, ticks, labels."""
    w, h = int(size[0] * scale), int(size[1] * scale)
    _frame(img, x0, y0, w, h)
    for f in (0.0, 0.5, 1.0):
        _text(img, f"{int(size[0] * f)}", (x0 + w * f, y0 + h + 16), 0.4, anchor="centre")
        _text(img, f"{int(size[1] * f)}", (x0 - 5, y0 + h * f + 4), 0.4, anchor="right")
    _text(img, "x (px)", (x0 + w / 2, y0 + h + 34), 0.45, anchor="centre")
    _text(img, "y (px)", (x0 - 8, y0 + h / 2 - 18), 0.45, anchor="right")
    return w, h


def render_report(result: IntrinsicsResult) -> np.ndarray:
    """BGR report image."""
    cal = result.calibration
    size = cal.image_size
    scale = (PANEL - 60) / max(size)
    width = 3 * (PANEL + 40) + 40
    panel_h = int(size[1] * scale)
    img = np.full((_TOP + 30 + panel_h + 70 + 18 * len(result.warnings), width, 3), 255, np.uint8)
    k = cal.camera_matrix
    d = cal.dist_coeffs
    _text(
        img,
        f"Intrinsic calibration of {cal.camera}: rms {result.rms_px:.3f} px, "
        f"{len(result.views_used)} views used, {len(result.views_rejected)} rejected "
        f"({cal.intrinsics.get('board', '') if cal.intrinsics else ''}); predicted lens error "
        f"{result.predicted_error_px:.2f} px",
        (30, 30),
        0.7,
        thick=2,
    )
    _text(
        img,
        f"fx {k[0, 0]:.2f}  fy {k[1, 1]:.2f}  cx {k[0, 2]:.2f}  cy {k[1, 2]:.2f} px   "
        f"k1 {d[0]:+.4f}  k2 {d[1]:+.4f}  p1 {d[2]:+.5f}  p2 {d[3]:+.5f}  k3 {d[4]:+.4f}",
        (30, 55),
        0.5,
    )
    x0, y0 = 70, _TOP + 30
    _coverage_panel(img, result, x0, y0, scale)
    _rms_panel(img, result, x0 + PANEL + 40, y0, panel_h)
    _distortion_panel(img, cal, x0 + 2 * (PANEL + 40), y0, scale)
    for line_no, wtext in enumerate(result.warnings):
        yy = y0 + panel_h + 78 + 18 * line_no
        _text(img, "warning: " + wtext[:170], (30, yy), 0.45, (0, 90, 200))
    return img


def _coverage_panel(img, result: IntrinsicsResult, x0: int, y0: int, scale: float) -> None:
    """Where the corners fell, per view, over the cells of the image's outer third."""
    size = result.calibration.image_size
    _text(img, "Coverage: detected corners per view", (x0, y0 - 12), 0.55, thick=1)
    h = int(size[1] * scale)
    pts_all = np.vstack(list(result.points_px.values()))
    edges = COVERAGE_EDGES
    for cx in range(COVERAGE_CELLS):
        for cy in range(COVERAGE_CELLS):
            xa, xb = size[0] * edges[cx], size[0] * edges[cx + 1]
            ya, yb = size[1] * edges[cy], size[1] * edges[cy + 1]
            inside = np.any(
                (pts_all[:, 0] >= xa)
                & (pts_all[:, 0] < xb)
                & (pts_all[:, 1] >= ya)
                & (pts_all[:, 1] < yb)
            )
            p0 = (int(x0 + xa * scale), int(y0 + ya * scale))
            p1 = (int(x0 + xb * scale), int(y0 + yb * scale))
            cv2.rectangle(img, p0, p1, (235, 245, 235) if inside else (210, 210, 255), -1)
            cv2.rectangle(img, p0, p1, _GRID, 1)
    n = len(result.points_px)
    for kk, pts in enumerate(result.points_px.values()):
        col = _view_colour(kk, n)
        for x, y in pts:
            cv2.circle(img, (int(x0 + x * scale), int(y0 + y * scale)), 2, col, -1, cv2.LINE_AA)
    _image_panel(img, x0, y0, size, scale)
    _text(img, "red cell = no corners in that part of the outer third", (x0, y0 + h + 54), 0.42,
          (40, 40, 200))  # fmt: skip


def _rms_panel(img, result: IntrinsicsResult, x1: int, y0: int, ph: int) -> None:
    """Each view's reprojection rms, used and dropped, with the median."""
    _text(img, "Reprojection rms per view", (x1, y0 - 12), 0.55)
    names = list(result.per_view_rms_px)
    errs = np.array([result.per_view_rms_px[nm] for nm in names])
    pw = PANEL - 60
    top = max(float(errs.max()) * 1.15, 0.1)
    _frame(img, x1, y0, pw, ph)
    for f in (0.0, 0.5, 1.0):
        yy = int(y0 + ph - f * ph)
        cv2.line(img, (x1, yy), (x1 + pw, yy), _GRID, 1)
        _text(img, f"{top * f:.2f}", (x1 - 5, yy + 4), 0.4, anchor="right")
    _text(img, "rms", (x1 - 8, y0 + ph / 4 - 18), 0.45, anchor="right")
    _text(img, "(px)", (x1 - 8, y0 + ph / 4 - 2), 0.45, anchor="right")
    used = set(result.views_used)
    bw = pw / max(len(names), 1)
    for i, (nm, e) in enumerate(zip(names, errs)):
        col = (200, 120, 40) if nm in used else (50, 50, 220)
        xa = int(x1 + i * bw + bw * 0.15)
        xb = int(x1 + (i + 1) * bw - bw * 0.15)
        cv2.rectangle(img, (xa, int(y0 + ph - e / top * ph)), (xb, y0 + ph), col, -1)
        if len(names) <= 30 and i % max(1, len(names) // 10) == 0:
            _text(img, str(i), ((xa + xb) / 2, y0 + ph + 16), 0.4, anchor="centre")
    med = float(np.median([result.per_view_rms_px[nm] for nm in result.views_used]))
    ym = int(y0 + ph - med / top * ph)
    for xx in range(x1, x1 + pw, 10):
        cv2.line(img, (xx, ym), (min(xx + 5, x1 + pw), ym), (0, 140, 0), 1)
    _text(img, "view", (x1 + pw / 2, y0 + ph + 34), 0.45, anchor="centre")
    _text(
        img,
        f"blue: used, red: dropped; green dashes: median {med:.3f} px",
        (x1, y0 + ph + 54),
        0.42,
    )


def _distortion_panel(img, cal, x2: int, y0: int, scale: float) -> None:
    """How far the lens moves each pixel from where a pinhole would put it: colour and arrows."""
    size, k = cal.image_size, cal.camera_matrix
    w, h = int(size[0] * scale), int(size[1] * scale)
    _text(img, "Distortion: displacement from a pinhole (px)", (x2, y0 - 12), 0.55)
    gx, gy = np.meshgrid(np.linspace(0, size[0] - 1, w), np.linspace(0, size[1] - 1, h))
    pix = np.column_stack([gx.ravel(), gy.ravel()])
    ideal = undistort_pixels(cal, pix) @ k[:2, :2].T + k[:2, 2]
    mag = np.linalg.norm(pix - ideal, axis=1).reshape(h, w)
    top_mag = max(float(mag.max()), 1e-6)
    heat = cv2.applyColorMap(np.uint8(np.clip(mag / top_mag * 255, 0, 255)), cv2.COLORMAP_VIRIDIS)
    img[y0 : y0 + h, x2 : x2 + w] = heat
    step = max(1, w // 12)
    arrow_scale = 1.0 if top_mag > 25 else 25.0 / top_mag
    for r in range(step // 2, h, step):
        for c in range(step // 2, w, step):
            j = r * w + c
            a = (int(x2 + ideal[j, 0] * scale), int(y0 + ideal[j, 1] * scale))
            dvec = (pix[j] - ideal[j]) * scale * arrow_scale
            b = (int(a[0] + dvec[0]), int(a[1] + dvec[1]))
            cv2.arrowedLine(img, a, b, (255, 255, 255), 1, cv2.LINE_AA, tipLength=0.25)
    _image_panel(img, x2, y0, size, scale)
    cb_x = x2 + w + 12  # colour bar
    bar = cv2.applyColorMap(
        np.uint8(np.linspace(255, 0, h)).reshape(-1, 1).repeat(12, 1), cv2.COLORMAP_VIRIDIS
    )
    if cb_x + 12 < img.shape[1]:
        img[y0 : y0 + h, cb_x : cb_x + 12] = bar
        _text(img, f"{top_mag:.0f} px", (cb_x + 15, y0 + 10), 0.4)
        _text(img, "0 px", (cb_x + 15, y0 + h), 0.4)
    _text(
        img,
        f"arrows: pinhole -> lens position (x{arrow_scale:.0f}), colour: |displacement|",
        (x2, y0 + h + 54),
        0.42,
    )


#: residual arrows of the floor report are drawn this many times their length
RESIDUAL_SCALE = 20.0
#: the floor report shows a smaller image enlarged to this width (px)
FLOOR_WIDTH_PX = 1280
_GREEN, _RED, _ORANGE = (40, 160, 40), (40, 40, 220), (0, 140, 255)


def render_floor_report(
    result: FloorResult, image: np.ndarray, markers: tuple[Marker, ...]
) -> np.ndarray:
    """BGR picture of a floor calibration over its IR image (enlarged to FLOOR_WIDTH_PX when
    smaller): each identified marker (green circle on its spot, its id and residual, an arrow to
    where the pose puts it, x20), each outlier (red circle where the pose puts it, and why), the
    strays (orange crosses)."""
    cal = result.calibration
    zoom = max(1.0, FLOOR_WIDTH_PX / image.shape[1])
    gray = cv2.normalize(to_8bit(image), None, 0, 200, cv2.NORM_MINMAX)
    gray = cv2.resize(gray, None, fx=zoom, fy=zoom, interpolation=cv2.INTER_LINEAR)
    head = 64
    img = np.full((gray.shape[0] + head, gray.shape[1], 3), 255, np.uint8)
    img[head:] = cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)

    def at(xy) -> tuple[int, int]:
        return int(round(xy[0] * zoom)), int(round(xy[1] * zoom)) + head

    where = {m.id: project_points(cal, np.array([m.xyz_m]))[0] for m in markers}
    used = set(result.spot_of.values())
    taken: list[tuple[int, int, int, int]] = []  # the labels placed so far (x0, y0, x1, y1)
    for i, sp in enumerate(result.spots):
        if i not in used:
            cv2.drawMarker(img, at((sp.x_px, sp.y_px)), _ORANGE, cv2.MARKER_TILTED_CROSS, 16, 2)
    for mid, i in result.spot_of.items():
        spot = np.array([result.spots[i].x_px, result.spots[i].y_px])
        a = at(spot)
        cv2.circle(img, a, 11, _GREEN, 2, cv2.LINE_AA)
        tip = at(spot + (where[mid] - spot) * RESIDUAL_SCALE)
        cv2.arrowedLine(img, a, tip, _RED, 2, cv2.LINE_AA, tipLength=0.3)
        _label(img, f"{mid} {result.residuals_px[mid]:.2f} px", a, _GREEN, taken)
    for mid, why in result.outliers.items():
        p = at(where[mid])
        cv2.circle(img, p, 15, _RED, 2, cv2.LINE_AA)
        _label(img, f"{mid}: {why.split(' within')[0]}", p, _RED, taken)
    _text(
        img,
        floor_title(result),
        (12, 24),
        0.65,
        thick=2,
    )
    _text(
        img,
        f"green: marker on its spot (id, residual; arrow: residual x{RESIDUAL_SCALE:g}); red: "
        f"outlier, where the pose puts it; orange x: stray spot",
        (12, 50),
        0.5,
    )
    return img


def floor_title(result: FloorResult) -> str:
    """The floor report's title line. A re-pose from beacons keeps the larger error the file
    stated before (what the localizer's bound rests on): the title then says both, as the
    terminal does."""
    stated = (result.calibration.floor or {}).get("rms_m")
    kept = f"; the file states {1e3 * stated:.2f} mm" if stated and stated > result.rms_m else ""
    return (
        f"Floor calibration of {result.calibration.camera}: {len(result.markers_used)} markers "
        f"used, {len(result.outliers)} outlier(s), {result.ignored_spots} other spots; rms "
        f"{result.rms_px:.3f} px, {1e3 * result.rms_m:.2f} mm{kept}"
    )


#: where a marker's label goes, in order of preference: (dx, dy) of its text's anchor from the
#: marker, and whether it ends there (to the marker's left) or starts there
_LABEL_PLACES = ((18, -9, False), (-18, -9, True), (18, -27, False), (18, 23, False),
                 (-18, -27, True), (-18, 23, True))  # fmt: skip


def _label(img, s: str, at: tuple[int, int], color, taken: list) -> None:
    """A marker's label beside it: the first place of `_LABEL_PLACES` inside the picture that
    overlaps no label already placed (`taken`, which it joins), else the first inside it (two
    markers side by side must not print their names over each other)."""
    (w, h), _ = cv2.getTextSize(s, _FONT, 0.45, 1)
    boxes = []
    for dx, dy, left in _LABEL_PLACES:
        x0 = at[0] + dx - (w if left else 0)
        box = (x0, at[1] + dy - h, x0 + w, at[1] + dy + 3)
        if box[0] >= 0 and box[2] <= img.shape[1]:
            boxes.append(box)
    free = [b for b in boxes if not any(_overlap(b, t) for t in taken)]
    box = (free or boxes or [(at[0] + 18, at[1] - 9 - h, at[0] + 18 + w, at[1] - 6)])[0]
    taken.append(box)
    _text(img, s, (box[0], box[3] - 3), 0.45, color)


def _overlap(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def save_floor_report(
    result: FloorResult, image: np.ndarray, markers: tuple[Marker, ...], path: str | Path
) -> Path:
    """Write the floor report PNG atomically."""
    return _save_png(render_floor_report(result, image, markers), path)


def save_report(result: IntrinsicsResult, path: str | Path) -> Path:
    """Write the report PNG atomically."""
    return _save_png(render_report(result), path)


def _save_png(picture: np.ndarray, path: str | Path) -> Path:
    path = Path(path)
    ok, buf = cv2.imencode(".png", picture)
    if not ok:
        raise CalibrationError(f"{path}: cannot encode the report PNG")
    try:  # the one atomic writer: a reader sees the old report or the new, with the user's umask
        return write_atomic_bytes(path, buf.tobytes())
    except OutputError as exc:
        raise CalibrationError(f"the report: {exc}") from None
