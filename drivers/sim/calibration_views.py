"""What a simulated camera sees during calibration: a board held at many poses, and the floor
markers.

Everything is rendered through the TRUE camera (pinhole + OpenCV distortion) by inverse mapping:
every output pixel is undistorted to a ray, the ray is intersected with the board plane and the
board is sampled there. Pixels that straddle an edge are supersampled (`SUPERSAMPLE` x
`SUPERSAMPLE` sub-pixels through the local Jacobian of the pixel -> board map), so edges land
where they should to a small fraction of a pixel; then a lens blur, vignetting, gain, shot and
read noise and 8-bit quantisation. Floor markers (IR LEDs, retro-reflectors) are Gaussian PSF
spots integrated exactly over each pixel, plus a few stray reflections.

`render_calibration_set` writes a whole no-hardware calibration session for a rig (see
docs/calibration.md); `micad cameras render SCENE RIG --calibration-set -o DIR` calls it.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from scipy.special import erf
from shapely.geometry import Point, Polygon

from calibration.boards import CIRCLE_RADIUS_FRACTION, Board, parse_board
from calibration.camera_file import CameraCalibration
from calibration.markers import Marker, markers_to_yaml
from calibration.projection import footprint_on_plane, project_points, undistort_pixels
from calibration.rig import Rig, load_rig, rig_to_yaml
from plans.fields import write_atomic
from plans.scene import Scene, load_scene

#: Sub-pixels per axis for pixels on an edge of the board pattern.
SUPERSAMPLE = 8
#: Markers must appear this far (px) inside the image to count as seen.
MARKER_MARGIN_PX = 20.0


@dataclass(frozen=True)
class BoardLook:
    """Reflectances / radiances (0..1) of the rendered scene and the camera's response."""

    dark: float = 0.06  # black squares (chessboard) or the circles (acircles, printed)
    light: float = 0.88  # white squares / paper
    background: float = 0.35  # the room behind the board
    blur_sigma_px: float = 0.6  # lens + sensor blur
    vignetting: float = 0.25  # brightness loss in the image corners (fraction)
    gain: float = 1.0
    read_noise: float = 1.5  # DN (8-bit) rms
    shot_noise: float = 2.0  # DN rms at full scale (255 DN), grows as sqrt(signal)
    ir: bool = False  # light-on-dark: backlit / retro-reflective dots on a dark board


IR_LOOK = BoardLook(dark=0.92, light=0.07, background=0.03, vignetting=0.3)


class BoardRenderer:
    """Renders views of one board through one true camera (the per-pixel rays are computed once)."""

    def __init__(self, cal: CameraCalibration, board: Board):
        self.cal, self.board = cal, board
        w, h = cal.image_size
        u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
        xy = undistort_pixels(cal, np.column_stack([u.ravel(), v.ravel()]))
        self._xn = xy[:, 0].reshape(h, w)
        self._yn = xy[:, 1].reshape(h, w)
        self._vignette = self._vignetting_field()

    def _vignetting_field(self) -> np.ndarray:
        r2 = self._xn**2 + self._yn**2
        return 1.0 / (1.0 + r2) ** 2  # cos^4 of the field angle

    def board_coords(self, rvec, tvec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Board-plane coordinates (m) seen by every pixel centre, and where the ray meets the
        plane in front of the camera."""
        r = cv2.Rodrigues(np.asarray(rvec, dtype=float).reshape(3, 1))[0]
        t = np.asarray(tvec, dtype=float).reshape(3)
        o = -r.T @ t  # camera centre in board coordinates
        # ray direction in board coordinates: R^T (xn, yn, 1)
        dx = r[0, 0] * self._xn + r[1, 0] * self._yn + r[2, 0]
        dy = r[0, 1] * self._xn + r[1, 1] * self._yn + r[2, 1]
        dz = r[0, 2] * self._xn + r[1, 2] * self._yn + r[2, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            s = -o[2] / dz
        valid = s > 0
        s = np.where(valid, s, 0.0)
        return o[0] + s * dx, o[1] + s * dy, valid

    def radiance(
        self, bx: np.ndarray, by: np.ndarray, valid: np.ndarray, look: BoardLook
    ) -> np.ndarray:
        """Scene radiance (0..1) at board coordinates (m)."""
        b = self.board
        x0, y0, x1, y1 = b.paper_m()
        on_paper = valid & (bx >= x0) & (bx < x1) & (by >= y0) & (by < y1)
        out = np.full(bx.shape, look.background)
        if b.kind == "chessboard":
            s = b.size_m
            a, c = np.floor(bx / s), np.floor(by / s)
            in_squares = (a >= -1) & (a <= b.cols - 1) & (c >= -1) & (c <= b.rows - 1)
            black = in_squares & ((a + c) % 2 == 0)
            out = np.where(on_paper, np.where(black, look.dark, look.light), out)
        else:
            s = b.size_m
            radius = CIRCLE_RADIUS_FRACTION * s
            # nearest grid point: rows at y = i s, row i has x = (2 j + i % 2) s
            i = np.clip(np.round(by / s), 0, b.rows - 1)
            inside = np.zeros(bx.shape, dtype=bool)
            for di in (-1, 0, 1):  # the nearest circle may be in a neighbouring row
                ii = np.clip(i + di, 0, b.rows - 1)
                off = ii % 2
                j = np.clip(np.round((bx / s - off) / 2), 0, b.cols - 1)
                cx, cy = (2 * j + off) * s, ii * s
                inside |= (bx - cx) ** 2 + (by - cy) ** 2 <= radius**2
            out = np.where(on_paper, np.where(inside, look.dark, look.light), out)
        return out

    def render(
        self, rvec, tvec, rng: np.random.Generator, look: BoardLook = BoardLook()
    ) -> np.ndarray:
        """One 8-bit view of the board at pose (rvec, tvec) (board -> camera, m)."""
        bx, by, valid = self.board_coords(rvec, tvec)
        img = self.radiance(bx, by, valid, look)
        # pixels whose neighbourhood is not uniform straddle an edge: integrate them properly
        kernel = np.ones((3, 3), np.uint8)
        f32 = img.astype(np.float32)
        mixed = (cv2.dilate(f32, kernel) - cv2.erode(f32, kernel)) > 1e-6
        rows, cols = np.nonzero(mixed)
        if len(rows):
            gxu, gxv = np.gradient(bx, axis=1), np.gradient(bx, axis=0)
            gyu, gyv = np.gradient(by, axis=1), np.gradient(by, axis=0)
            k = SUPERSAMPLE
            offs = (np.arange(k) + 0.5) / k - 0.5
            du, dv = (a.ravel() for a in np.meshgrid(offs, offs))
            sel = (rows, cols)
            sx = bx[sel][:, None] + gxu[sel][:, None] * du + gxv[sel][:, None] * dv
            sy = by[sel][:, None] + gyu[sel][:, None] * du + gyv[sel][:, None] * dv
            sv = np.broadcast_to(valid[sel][:, None], sx.shape)
            img[sel] = self.radiance(sx, sy, sv, look).mean(axis=1)
        if look.blur_sigma_px > 0:
            img = cv2.GaussianBlur(img, (0, 0), look.blur_sigma_px)
        img = img * (1 - look.vignetting + look.vignetting * self._vignette) * look.gain
        dn = 255.0 * img
        var = look.read_noise**2 + look.shot_noise**2 * np.clip(dn, 0, None) / 255.0
        dn = dn + rng.normal(0.0, 1.0, dn.shape) * np.sqrt(var)
        return np.clip(np.round(dn), 0, 255).astype(np.uint8)


def max_valid_radius(dist_coeffs) -> float:
    """Largest ideal normalized radius up to which the distortion is monotonic (beyond it the
    model folds back and the lens could not have formed that image)."""
    k1, k2, _, _, k3 = np.asarray(dist_coeffs, dtype=float).reshape(5)
    r = np.linspace(0.0, 4.0, 4001)
    r2 = r * r
    deriv = 1 + 3 * k1 * r2 + 5 * k2 * r2**2 + 7 * k3 * r2**3
    bad = np.nonzero(deriv <= 0.05)[0]
    return float(r[bad[0]]) if len(bad) else 4.0


def _inside_image(cal: CameraCalibration, px: np.ndarray, margin: float) -> bool:
    w, h = cal.image_size
    return bool(
        np.all(px[:, 0] >= margin)
        and np.all(px[:, 0] <= w - 1 - margin)
        and np.all(px[:, 1] >= margin)
        and np.all(px[:, 1] <= h - 1 - margin)
    )


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    return cv2.Rodrigues((np.asarray(axis, dtype=float) * angle).reshape(3, 1))[0]


def board_poses(
    cal: CameraCalibration,
    n: int,
    rng: np.random.Generator,
    board: Board | str = "chessboard:9x6:0.06",
    *,
    fill: tuple[float, float] = (0.4, 0.6),
    tilt_deg: tuple[float, float] = (20.0, 50.0),
    region: float = 1.0,
    frontal: bool = False,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """n board poses (rvec, tvec; board -> camera, m) whose views cover the image: board centres
    cycle over the corners, edges and centre of the image, the board spans `fill` of the image
    width, tilted by `tilt_deg` about a random axis in its plane; every pose keeps the whole
    sheet inside the image. The tilt is measured from the line of sight to the board, or with
    `frontal` from the image plane (a board held square to the camera).

    Weak sets, as an operator might take them: `region` < 1 keeps every sheet inside that
    fraction of the image's width and height about its centre (boards never near the edges);
    `frontal` with `tilt_deg=(0, 0)` gives fronto-parallel views only."""
    board = parse_board(board) if isinstance(board, str) else board
    w, h = cal.image_size
    k = cal.camera_matrix
    fx = float(k[0, 0])
    x0, y0, x1, y1 = board.paper_m()
    edge = np.linspace(0, 1, 12)
    outline = np.vstack(
        [
            np.column_stack([x0 + edge * (x1 - x0), np.full_like(edge, y0)]),
            np.column_stack([np.full_like(edge, x1), y0 + edge * (y1 - y0)]),
            np.column_stack([x1 - edge * (x1 - x0), np.full_like(edge, y1)]),
            np.column_stack([np.full_like(edge, x0), y1 - edge * (y1 - y0)]),
        ]
    )
    outline = np.column_stack([outline, np.zeros(len(outline))])
    centre_b = np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0])
    r_max = 0.9 * max_valid_radius(cal.dist_coeffs)
    # image corners get smaller boards pushed right into them: the lens model is least
    # constrained there (distortion grows fastest)
    anchors = [(fx_, fy_) for fy_ in (0.04, 0.5, 0.96) for fx_ in (0.04, 0.5, 0.96)]
    anchors += [(fx_, fy_) for fy_ in (0.04, 0.96) for fx_ in (0.04, 0.96)]  # corners twice
    anchors = [(0.5 + (a - 0.5) * region, 0.5 + (b - 0.5) * region) for a, b in anchors]
    order: list[tuple[float, float]] = []
    while len(order) < n:
        order += [anchors[i] for i in rng.permutation(len(anchors))]
    poses = []
    for ax, ay in order[:n]:
        for attempt in range(200):
            pull = max(0.0, 1.0 - 0.04 * attempt)  # move the anchor towards the centre on failure
            tx = 0.5 + (ax - 0.5) * pull + rng.uniform(-0.04, 0.04)
            ty = 0.5 + (ay - 0.5) * pull + rng.uniform(-0.04, 0.04)
            corner = ax != 0.5 and ay != 0.5
            frac = rng.uniform(*fill) * (0.55 if corner else 1.0)
            frac *= 1.0 - 0.3 * min(1.0, attempt / 100)
            depth = fx * (x1 - x0) / (frac * w)
            ray = undistort_pixels(cal, np.array([[tx * (w - 1), ty * (h - 1)]]))[0]
            centre_c = np.array([ray[0], ray[1], 1.0]) * depth
            tilt = math.radians(rng.uniform(*tilt_deg))
            phi = rng.uniform(0, 2 * math.pi)
            spin = math.radians(rng.uniform(-8, 8) if corner else rng.uniform(-25, 25))
            # face the line of sight first, so that the tilt is relative to it: a board in an
            # image corner is never seen at grazing incidence
            sight = centre_c / np.linalg.norm(centre_c)
            axis = np.cross([0.0, 0.0, 1.0], sight) * (0.0 if frontal else 1.0)
            face = _rotation(
                axis / max(np.linalg.norm(axis), 1e-12), math.asin(min(1.0, np.linalg.norm(axis)))
            )
            r = (
                face
                @ _rotation(np.array([math.cos(phi), math.sin(phi), 0.0]), tilt)
                @ _rotation(np.array([0.0, 0.0, 1.0]), spin)
            )
            t = centre_c - r @ centre_b
            cam_pts = outline @ r.T + t
            if np.any(cam_pts[:, 2] < 0.05):
                continue
            if np.any(np.hypot(cam_pts[:, 0], cam_pts[:, 1]) / cam_pts[:, 2] > r_max):
                continue
            rvec = cv2.Rodrigues(r)[0].reshape(3)
            px, _ = cv2.projectPoints(outline, rvec, t, k, cal.dist_coeffs)
            px = px.reshape(-1, 2)
            if _inside_image(cal, px, 2.0) and np.all(
                np.abs(px - [(w - 1) / 2, (h - 1) / 2]) <= [region * w / 2, region * h / 2]
            ):
                poses.append((rvec, t))
                break
        else:
            raise ValueError(f"no board pose fits camera {cal.camera!r} near anchor {(ax, ay)}")
    return poses


@dataclass(frozen=True)
class MarkerLook:
    psf_sigma_px: float = 1.3
    peak_dn: float = 190.0  # peak of a marker spot (8-bit)
    background_dn: float = 6.0
    read_noise: float = 1.5
    strays: int = 4  # stray reflections / unrelated IR sources
    stray_peak_dn: tuple[float, float] = (60.0, 220.0)


def add_spot(img: np.ndarray, x: float, y: float, sigma: float, peak: float) -> None:
    """Add a Gaussian spot centred at (x, y) px, integrated exactly over each pixel's area."""
    h, w = img.shape
    rad = int(math.ceil(5 * sigma)) + 1
    c0, c1 = max(0, int(x) - rad), min(w, int(x) + rad + 2)
    r0, r1 = max(0, int(y) - rad), min(h, int(y) + rad + 2)
    if c0 >= c1 or r0 >= r1:
        return
    s = sigma * math.sqrt(2)
    cols = np.arange(c0, c1, dtype=float)
    rows = np.arange(r0, r1, dtype=float)
    gx = 0.5 * (erf((cols + 0.5 - x) / s) - erf((cols - 0.5 - x) / s))
    gy = 0.5 * (erf((rows + 0.5 - y) / s) - erf((rows - 0.5 - y) / s))
    total = peak * 2 * math.pi * sigma**2  # flux of a spot of that peak
    img[r0:r1, c0:c1] += total * np.outer(gy, gx)


def render_marker_image(
    cal: CameraCalibration,
    markers_xyz_m: np.ndarray,
    rng: np.random.Generator,
    look: MarkerLook = MarkerLook(),
) -> np.ndarray:
    """8-bit IR image of point markers at world positions (m) through the true camera `cal`."""
    w, h = cal.image_size
    img = np.full((h, w), look.background_dn, dtype=float)
    pts = np.asarray(markers_xyz_m, dtype=float).reshape(-1, 3)
    if len(pts):
        cam = pts @ cal.rotation.T + np.asarray(cal.tvec).reshape(3)
        px = project_points(cal, pts)
        r_max = max_valid_radius(cal.dist_coeffs)
        for (x, y), pc in zip(px, cam):
            if pc[2] <= 0 or math.hypot(pc[0], pc[1]) / pc[2] > r_max:
                continue
            if -10 <= x <= w + 10 and -10 <= y <= h + 10:
                add_spot(img, x, y, look.psf_sigma_px, look.peak_dn * rng.uniform(0.85, 1.1))
    for _ in range(look.strays):  # reflections: spots, some elongated, of random brightness
        x, y = rng.uniform(30, w - 30), rng.uniform(30, h - 30)
        peak = rng.uniform(*look.stray_peak_dn)
        for _ in range(int(rng.integers(1, 4))):
            add_spot(img, x, y, look.psf_sigma_px * rng.uniform(1.0, 3.0), peak / 2)
            x, y = x + rng.normal(0, 3), y + rng.normal(0, 3)
    img += rng.normal(0.0, look.read_noise, img.shape) + rng.normal(0.0, 1.0, img.shape) * np.sqrt(
        np.clip(img - look.background_dn, 0, None) * 0.05
    )
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def write_png(path: Path, image: np.ndarray) -> None:
    """Write a PNG atomically (temp file + os.replace)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    ok, buf = cv2.imencode(".png", image)
    if not ok:
        raise OSError(f"{path}: cannot encode PNG")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(buf.tobytes())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def place_markers(
    cals: list[CameraCalibration],
    rng: np.random.Generator,
    scene: Scene | None = None,
    *,
    per_camera: int = 8,
    shared: int = 4,
) -> tuple[Marker, ...]:
    """Floor markers (z = 0) on a jittered grid, as coarse as allows every camera to see
    `per_camera` of them and every overlapping camera pair to share `shared`; none under an
    obstacle or outside the workspace."""
    feet = [Polygon(footprint_on_plane(c, 0.0, 16)) for c in cals]
    region = feet[0]
    for f in feet[1:]:
        region = region.union(f)
    xmin, ymin, xmax, ymax = region.bounds
    blocked = []
    if scene is not None:
        wx0, wy0, wx1, wy1 = scene.workspace
        xmin, ymin, xmax, ymax = max(xmin, wx0), max(ymin, wy0), min(xmax, wx1), min(ymax, wy1)
        blocked = [Polygon(o.vertices).buffer(0.08) for o in scene.obstacles]
    best: tuple[Marker, ...] = ()
    for spacing in np.arange(1.0, 0.14, -0.05):
        gx = np.arange(xmin + spacing / 2, xmax, spacing)
        gy = np.arange(ymin + spacing / 2, ymax, spacing)
        pts = np.array([(x, y) for y in gy for x in gx]).reshape(-1, 2)
        pts = pts + rng.uniform(-0.15, 0.15, pts.shape) * spacing
        keep = [not any(b.contains(Point(p)) for b in blocked) for p in pts]
        pts = pts[np.array(keep, dtype=bool)] if len(pts) else pts
        xyz = np.column_stack([pts, np.zeros(len(pts))])
        seen = [_seen(c, xyz) for c in cals]
        ok = all(s.sum() >= per_camera for s in seen)
        for i in range(len(cals)):
            for j in range(i + 1, len(cals)):
                overlap = feet[i].intersection(feet[j]).area
                if overlap > 0.5 * spacing**2 and (seen[i] & seen[j]).sum() < shared:
                    ok = False
        used = np.any(seen, axis=0) if seen else np.zeros(len(xyz), bool)
        best = tuple(
            Marker(f"m{k + 1:02d}", (round(float(p[0]), 4), round(float(p[1]), 4), 0.0))
            for k, p in enumerate(xyz[used])
        )
        if ok:
            return best
    return best


def _seen(cal: CameraCalibration, xyz: np.ndarray) -> np.ndarray:
    if len(xyz) == 0:
        return np.zeros(0, dtype=bool)
    w, h = cal.image_size
    cam = xyz @ cal.rotation.T + np.asarray(cal.tvec).reshape(3)
    px = project_points(cal, xyz)
    m = MARKER_MARGIN_PX
    front = cam[:, 2] > 0
    radius_ok = np.hypot(cam[:, 0], cam[:, 1]) / np.where(front, cam[:, 2], 1) < max_valid_radius(
        cal.dist_coeffs
    )
    return (
        front
        & radius_ok
        & (px[:, 0] >= m)
        & (px[:, 0] <= w - 1 - m)
        & (px[:, 1] >= m)
        & (px[:, 1] <= h - 1 - m)
    )


@dataclass(frozen=True)
class CalibrationSet:
    """What `render_calibration_set` wrote."""

    out_dir: Path
    board: str
    markers_file: Path
    truth_file: Path
    board_views: dict[str, list[Path]] = field(default_factory=dict)  # camera id -> PNGs
    floor_images: dict[str, Path] = field(default_factory=dict)  # camera id -> PNG
    markers_seen: dict[str, int] = field(default_factory=dict)  # camera id -> markers in view

    def __str__(self) -> str:
        lines = [f"calibration set in {self.out_dir} (board {self.board})"]
        for cid, views in self.board_views.items():
            lines.append(
                f"  {cid}: {len(views)} board views in {views[0].parent}, floor image "
                f"{self.floor_images[cid]} ({self.markers_seen[cid]} markers in view)"
            )
        lines.append(f"  markers: {self.markers_file}")
        lines.append(f"  truth (for benchmarks/tests only): {self.truth_file}")
        return "\n".join(lines)


def render_calibration_set(
    scene: Scene | str | Path | None,
    rig: Rig | str | Path,
    out_dir: str | Path,
    *,
    seed: int = 0,
    views: int = 20,
    board: str = "chessboard:9x6:0.06",
    ir_look: bool = False,
    true_cameras: dict[str, CameraCalibration] | None = None,
) -> CalibrationSet:
    """Render a no-hardware calibration session for every camera of `rig` (the rig's calibration
    files are the TRUE cameras):

    out_dir/boards/<camera>/view_NN.png   board views (for `micad calibrate intrinsics`)
    out_dir/floor/<camera>.png            floor-marker image (for `calibrate floor` / `check`)
    out_dir/markers.yaml                  the survey (micad-markers/1)
    out_dir/truth.yaml                    the true cameras and board poses (benchmarks, tests)
    out_dir/rig.yaml                      the rig, its cameras' files to be out_dir/<camera>.yaml
                                          (what `calibrate intrinsics/floor -o` then write)

    `true_cameras` (camera id -> calibration with pose) overrides the rig's files as the truth,
    for a simulator whose cameras differ from their nominal files.
    """
    if isinstance(scene, (str, Path)):
        scene = load_scene(scene)
    if isinstance(rig, (str, Path)):
        rig = load_rig(rig, require_pose=True)
    out = Path(out_dir)
    b = parse_board(board)
    rng = np.random.default_rng(seed)
    true_cameras = true_cameras or {}
    cals = [true_cameras.get(c.id, c.calibration) for c in rig.cameras]
    markers = place_markers(cals, rng, scene)
    xyz = np.array([m.xyz_m for m in markers], dtype=float).reshape(-1, 3)
    look = IR_LOOK if ir_look else BoardLook()
    views_out: dict[str, list[Path]] = {}
    floors: dict[str, Path] = {}
    seen: dict[str, int] = {}
    truth = [
        "# The true cameras the simulator rendered with: for benchmarks and tests, never for",
        "# calibration (world -> camera: X_cam = R(rvec) X_world + tvec; board poses board -> camera).",
        f"board: {b.spec!r}",
        f"seed: {seed}",
        "cameras:",
    ]
    for cal in cals:
        renderer = BoardRenderer(cal, b)
        poses = board_poses(cal, views, rng, b)
        paths = []
        for k, (rvec, tvec) in enumerate(poses):
            p = out / "boards" / cal.camera / f"view_{k:02d}.png"
            write_png(p, renderer.render(rvec, tvec, rng, look))
            paths.append(p)
        views_out[cal.camera] = paths
        floors[cal.camera] = out / "floor" / f"{cal.camera}.png"
        write_png(floors[cal.camera], render_marker_image(cal, xyz, rng))
        seen[cal.camera] = int(_seen(cal, xyz).sum())
        truth += [
            f"  {cal.camera}:",
            f"    image_size: {list(cal.image_size)}",
            f"    camera_matrix: {np.asarray(cal.camera_matrix).tolist()}",
            f"    dist_coeffs: {np.asarray(cal.dist_coeffs).tolist()}",
            f"    rvec: {np.asarray(cal.rvec).tolist()}",
            f"    tvec: {np.asarray(cal.tvec).tolist()}",
            "    board_poses:",
        ]
        truth += [
            f"      - {{rvec: {np.asarray(r).tolist()}, tvec: {np.asarray(t).tolist()}}}"
            for r, t in poses
        ]
    markers_file = out / "markers.yaml"
    write_atomic(markers_file, markers_to_yaml(markers))
    truth_file = out / "truth.yaml"
    write_atomic(truth_file, "\n".join(truth) + "\n")
    write_atomic(
        out / "rig.yaml",
        "# the rig with the cameras this calibration session makes (micad calibrate ... -o)\n"
        + rig_to_yaml(rig, {c.id: f"{c.id}.yaml" for c in rig.cameras}),
    )
    return CalibrationSet(out, b.spec, markers_file, truth_file, views_out, floors, seen)
