"""Camera calibration against the truth the simulator used.

A wide-angle camera with strong barrel distortion (1280x1024 px, k1 = -0.28, ~85 deg horizontal
field of view) is rendered by drivers/sim/calibration_views.py: 20 board views per trial, and one
image of surveyed floor markers (with stray reflections) from 3.2 m. The routine
(`calibration.intrinsics`, `calibration.floor`) sees only the images; every figure compares its
result with the TRUE camera:

* focal length error (%), principal point error (px), rms (px);
* lens model error: pixels of a grid over the whole image are turned into rays by the true model
  and projected by the fitted one; the worst distance (px);
* time to calibrate 20 views (detection + cv2.calibrateCamera), median of the trials;
* floor pose: pixels of a grid are back-projected by the true and by the fitted camera onto the
  floor (z = 0) and onto the LED plane (z = 0.45 m); rms and max distance (mm).

Weak view sets, as an operator might take them, are calibrated too (the same trials): boards
held fronto-parallel (within 5 deg of square to the camera), and boards only in the middle 55 % of
the image. For every set the routine's own `predicted_error_px` (calibration/lens_uncertainty.py)
is printed beside the true lens model error it predicts, with its warnings and whether
`micad calibrate intrinsics` would refuse it (predicted error > 1 px) and what `calibrate floor`
then makes of the lens.

Run: .venv/bin/python benchmarks/calibration_accuracy.py [--trials N]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from scipy.optimize import least_squares

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from calibration.boards import parse_board  # noqa: E402
from calibration.camera_file import CalibrationError, CameraCalibration  # noqa: E402
from calibration.floor import calibrate_floor, mount_pose  # noqa: E402
from calibration.intrinsics import MAX_PREDICTED_ERROR_PX, calibrate_intrinsics  # noqa: E402
from calibration.projection import (  # noqa: E402
    backproject_to_plane,
    distort_normalized,
    undistort_pixels,
)
from drivers.sim.calibration_views import (  # noqa: E402
    BoardRenderer,
    board_poses,
    place_markers,
    render_marker_image,
    write_png,
)

BOARD = "chessboard:9x6:0.06"
LED_PLANE_M = 0.45
TARGETS = {
    "focal_pct": 0.3,
    "pp_px": 2.0,
    "lens_px": 0.5,
    "rms_px": 0.3,
    "floor_rms_mm": 2.0,
    "floor_max_mm": 5.0,
    "led_rms_mm": 3.0,
    "time_s": 10.0,
}


def true_camera() -> CameraCalibration:
    k = np.array([[850.0, 0.0, 643.7], [0.0, 850.6, 507.2], [0.0, 0.0, 1.0]])
    dist = np.array([-0.28, 0.08, 4e-4, -3e-4, -0.004])
    base = CameraCalibration("bench", (1280, 1024), k, dist, None, None)
    # 3.2 m above (4.0, 3.0), image +x along 25 deg, tilted ~3 deg off straight down
    down = mount_pose(base, (4.0, 3.0, 3.2, math.radians(25)))
    r = cv2.Rodrigues(np.array([0.04, -0.03, 0.01]))[0] @ down.rotation
    return base.with_pose(cv2.Rodrigues(r)[0].reshape(3), -r @ np.array([4.0, 3.0, 3.2]))


def pixel_grid(cal: CameraCalibration, n: int = 41) -> np.ndarray:
    w, h = cal.image_size
    u, v = np.meshgrid(np.linspace(0, w - 1, n), np.linspace(0, h - 1, n))
    return np.column_stack([u.ravel(), v.ravel()])


def lens_error_px(true: CameraCalibration, fit: CameraCalibration) -> tuple[float, float]:
    """Worst distance (px) over the image between where the true and the fitted model put the
    same ray: as is, and after the small camera rotation that best aligns the two models (a
    principal point offset and a tilt of the camera are the same thing to every pose the camera
    is later given, so the pose absorbs it; the principal point has its own figure)."""
    g = pixel_grid(true)
    xy = undistort_pixels(true, g)
    rays = np.column_stack([xy, np.ones(len(xy))])
    k = fit.camera_matrix

    def project(rvec):
        r = cv2.Rodrigues(np.asarray(rvec, dtype=float).reshape(3, 1))[0]
        c = rays @ r.T
        return distort_normalized(c[:, :2] / c[:, 2:], fit.dist_coeffs) @ k[:2, :2].T + k[:2, 2]

    raw = float(np.linalg.norm(project(np.zeros(3)) - g, axis=1).max())
    sol = least_squares(lambda rv: (project(rv) - g).ravel(), np.zeros(3))
    aligned = float(np.linalg.norm(project(sol.x) - g, axis=1).max())
    return raw, aligned


def plane_error_mm(
    true: CameraCalibration, fit: CameraCalibration, z: float
) -> tuple[float, float]:
    g = pixel_grid(true)
    a, b = backproject_to_plane(true, g, z), backproject_to_plane(fit, g, z)
    e = np.linalg.norm(a - b, axis=1) * 1000
    e = e[np.isfinite(e)]
    return float(np.sqrt(np.mean(e**2))), float(e.max())


#: the view sets: good (tilted, reaching the image's edges) and two weak ones
VIEW_SETS = {
    "good": {},
    "fronto-parallel": {"tilt_deg": (0.0, 5.0), "frontal": True},
    "middle 55 %": {"fill": (0.3, 0.45), "region": 0.55},
}


def trial(seed: int, views: int, kind: str = "good") -> dict:
    true = true_camera()
    board = parse_board(BOARD)
    rng = np.random.default_rng(seed)
    renderer = BoardRenderer(true, board)
    with tempfile.TemporaryDirectory() as tmp:
        files = []
        poses = board_poses(true, views, rng, board, **VIEW_SETS[kind])
        for k, (rvec, tvec) in enumerate(poses):
            p = Path(tmp) / f"view_{k:02d}.png"
            write_png(p, renderer.render(rvec, tvec, rng))
            files.append(p)
        t0 = time.perf_counter()
        res = calibrate_intrinsics(files, board, "bench")
        elapsed = time.perf_counter() - t0
    fit = res.calibration
    lens_raw, lens_aligned = lens_error_px(true, fit)
    k, kt = fit.camera_matrix, true.camera_matrix
    focal = max(abs(k[0, 0] / kt[0, 0] - 1), abs(k[1, 1] / kt[1, 1] - 1)) * 100
    pp = float(np.hypot(k[0, 2] - kt[0, 2], k[1, 2] - kt[1, 2]))

    markers = place_markers([true], rng, None)
    xyz = np.array([m.xyz_m for m in markers])
    image = render_marker_image(true, xyz, rng)
    rough = (4.0 + 0.2, 3.0 - 0.15, 3.2 + 0.1, math.radians(25 + 10))
    out = {
        "predicted_px": res.predicted_error_px,
        "warnings": res.warnings,
        "floor_refused": None,
    }
    try:
        floor = calibrate_floor(fit, image, markers, mount=rough)
    except CalibrationError as exc:
        return out | {"focal_pct": focal, "lens_px": lens_aligned, "lens_raw_px": lens_raw,
                      "rms_px": res.rms_px, "floor_refused": str(exc)}  # fmt: skip
    est = floor.calibration
    f_rms, f_max = plane_error_mm(true, est, 0.0)
    l_rms, l_max = plane_error_mm(true, est, LED_PLANE_M)
    return out | {
        "focal_pct": focal,
        "pp_px": pp,
        "lens_raw_px": lens_raw,
        "lens_px": lens_aligned,
        "rms_px": res.rms_px,
        "time_s": elapsed,
        "views_used": len(res.views_used),
        "views_rejected": len(res.views_rejected),
        "markers": len(floor.markers_used),
        "outliers": len(floor.outliers),
        "floor_rms_mm": f_rms,
        "floor_max_mm": f_max,
        "led_rms_mm": l_rms,
        "led_max_mm": l_max,
    }


def field_of_view_deg(cal: CameraCalibration) -> tuple[float, float]:
    w, h = cal.image_size
    k = cal.camera_matrix
    edges = np.array([[-0.5, k[1, 2]], [w - 0.5, k[1, 2]], [k[0, 2], -0.5], [k[0, 2], h - 0.5]])
    xy = undistort_pixels(cal, edges)
    hfov = math.degrees(math.atan(-xy[0, 0]) + math.atan(xy[1, 0]))
    vfov = math.degrees(math.atan(-xy[2, 1]) + math.atan(xy[3, 1]))
    return hfov, vfov


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=3, help="independent renders (seeds)")
    ap.add_argument("--views", type=int, default=20)
    args = ap.parse_args()
    cal = true_camera()
    hfov, vfov = field_of_view_deg(cal)
    print(
        f"camera 1280x1024 px, fx {cal.camera_matrix[0, 0]:.1f} px, k1 {cal.dist_coeffs[0]}, "
        f"field of view {hfov:.1f} x {vfov:.1f} deg; board {BOARD}, {args.views} views per trial"
    )
    rows = []
    for seed in range(args.trials):
        r = trial(seed, args.views)
        rows.append(r)
        print(
            f"seed {seed}: focal {r['focal_pct']:.4f} %  pp {r['pp_px']:.3f} px  lens {r['lens_px']:.3f} px (raw {r['lens_raw_px']:.3f})  "
            f"rms {r['rms_px']:.3f} px  views {r['views_used']} (+{r['views_rejected']} rejected)  "
            f"{r['time_s']:.2f} s | floor {r['floor_rms_mm']:.2f} mm rms {r['floor_max_mm']:.2f} max  "
            f"LED plane {r['led_rms_mm']:.2f} mm rms {r['led_max_mm']:.2f} max ({r['markers']} markers)",
            flush=True,
        )
    print("\nfigure (worst over trials; time: median)         value    target")
    ok = True
    for key, label in [
        ("focal_pct", "focal length error (%)"),
        ("pp_px", "principal point error (px)"),
        ("lens_px", "lens model error, max over image (px) [1]"),
        ("rms_px", "reprojection rms (px)"),
        ("floor_rms_mm", "floor back-projection rms (mm)"),
        ("floor_max_mm", "floor back-projection max (mm)"),
        ("led_rms_mm", "LED plane back-projection rms (mm)"),
        ("time_s", f"time to calibrate {args.views} views (s)"),
    ]:
        values = [r[key] for r in rows]
        v = statistics.median(values) if key == "time_s" else max(values)
        good = v <= TARGETS[key]
        ok &= good
        print(f"  {label:<44} {v:8.3f}  <= {TARGETS[key]:g}  {'ok' if good else 'MISSED'}")
    print(f"  {'LED plane back-projection max (mm)':<44} {max(r['led_max_mm'] for r in rows):8.3f}")
    raw = max(r["lens_raw_px"] for r in rows)
    print(f"  {'lens model error without alignment (px) [1]':<44} {raw:8.3f}")
    print(
        "[1] worst pixel over the whole image, corners included, after the best small camera "
        "rotation\n    between fitted and true model; without it the figure also holds the "
        "principal point error"
    )
    weak_sets(rows, args)
    return 0 if ok else 1


def weak_sets(good: list[dict], args) -> None:
    """predicted_error_px beside the true lens error, for the good and the weak view sets."""
    print(
        f"\npredicted vs true lens model error ({args.views} views per set; refused: predicted "
        f"> {MAX_PREDICTED_ERROR_PX:g} px)"
    )
    print(
        f"  {'set':<16} {'seed':>4} {'predicted':>10} {'true [1]':>10} {'raw':>10} {'focal %':>8}"
        f"  verdict; what calibrate floor makes of it"
    )
    for kind in VIEW_SETS:
        for seed in range(args.trials):
            r = good[seed] if kind == "good" else trial(seed, args.views, kind)
            verdict = "refused" if r["predicted_px"] > MAX_PREDICTED_ERROR_PX else "accepted"
            if r["floor_refused"]:
                floor = "refused: " + r["floor_refused"].split(": ", 1)[1][:90]
            else:
                floor = (
                    f"LED plane {r['led_rms_mm']:.1f} mm rms, {r['led_max_mm']:.1f} max, "
                    f"{r['outliers']} outliers"
                )
            print(
                f"  {kind:<16} {seed:>4} {r['predicted_px']:10.3f} {r['lens_px']:10.3f} "
                f"{r['lens_raw_px']:10.3f} {r['focal_pct']:8.3f}  {verdict}; {floor}",
                flush=True,
            )
            for w in r["warnings"]:
                print(f"  {'':<16} warning: {w[:110]}")


if __name__ == "__main__":
    sys.exit(main())
