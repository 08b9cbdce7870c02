"""`micad calibrate intrinsics|floor|check`: the camera calibration routine (docs/calibration.md).

Progress goes to stderr, results to stdout (`--json`: one JSON object). Bad input: one line and
exit 2, nothing written; `check` exits 1 when two cameras disagree past the threshold.
"""

from __future__ import annotations

import argparse
import json
import sys

from runtime import arguments


def _progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "calibrate",
        help="calibrate cameras: intrinsics from board views, floor pose from markers, rig check",
        description="The camera calibration routine: `intrinsics` (lens and focal length from "
        "views of a board), `floor` (where the camera hangs, from surveyed floor markers), "
        "`check` (do overlapping cameras agree). See docs/calibration.md.",
    )
    sub = p.add_subparsers(dest="calibrate_command", metavar="STEP")

    pi = sub.add_parser("intrinsics", help="camera matrix and distortion from board views")
    pi.add_argument("images", nargs="+", metavar="IMAGES", help="board views (files or folders)")
    pi.add_argument(
        "--board",
        required=True,
        help="chessboard:COLSxROWS:SQUARE_M (inner corners) or acircles:COLSxROWS:SPACING_M",
    )
    pi.add_argument("--camera", required=True, metavar="ID", help="camera id written to the file")
    pi.add_argument(
        "-o", "--output", required=True, metavar="CAM.yaml", help="camera file to write"
    )
    pi.add_argument("--report", metavar="PNG", help="also draw coverage, per-view rms, distortion")
    pi.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    pi.add_argument(
        "--accept-weak",
        action="store_true",
        help="write the file even when the predicted error exceeds 1 px (the views cannot pin "
        "the lens)",
    )
    pi.set_defaults(handler=run_intrinsics)

    pf = sub.add_parser("floor", help="camera pose from an image of surveyed floor markers")
    pf.add_argument("camera_file", metavar="CAM.yaml", help="camera file with intrinsics")
    survey = pf.add_mutually_exclusive_group(required=True)
    survey.add_argument("--markers", metavar="MARKERS.yaml", help="micad-markers/1 survey")
    survey.add_argument(
        "--beacons",
        metavar="RIG.yaml",
        help="re-pose a camera that moved from the rig's floor beacons (its `beacons:` survey); "
        "the camera file's stated error is kept when larger than the beacons' residuals",
    )
    pf.add_argument("--image", required=True, metavar="IMG", help="IR image of the markers")
    pf.add_argument(
        "--mount",
        metavar="X,Y,H,YAW",
        help="rough mounting (m, m, m, rad; +-0.3 m, +-15 deg): the rig's cameras[].mount; "
        "default: the pose already in CAM.yaml",
    )
    pf.add_argument("-o", "--output", metavar="OUT.yaml", help="write here (default: CAM.yaml)")
    pf.add_argument(
        "--report",
        metavar="PNG",
        help="the report picture: markers identified, strays, residuals (default: OUT.yaml's "
        "name with .floor.png)",
    )
    pf.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    pf.add_argument(
        "--accept-weak",
        action="store_true",
        help="use intrinsics whose predicted error exceeds 1 px",
    )
    pf.set_defaults(handler=run_floor)

    pc = sub.add_parser("check", help="do overlapping cameras see the markers at the same place")
    pc.add_argument("rig", metavar="RIG.yaml", help="micad-rig/1 file (cameras with poses)")
    pc.add_argument(
        "--images", required=True, metavar="DIR", help="one image per camera: DIR/<id>.png"
    )
    pc.add_argument("--markers", metavar="MARKERS.yaml", help="survey: identify markers by id")
    pc.add_argument(
        "--threshold-mm",
        type=arguments.within("--threshold-mm"),
        default=None,
        help="fail past this rms disagreement per camera pair (default: the routine's "
        "threshold, calibration/check.py CHECK_THRESHOLD_M, 5 mm)",
    )
    pc.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    pc.set_defaults(handler=run_check)


def run_intrinsics(args: argparse.Namespace) -> int:
    from calibration.boards import parse_board
    from calibration.camera_file import save_camera
    from calibration.images import expand_images
    from calibration.intrinsics import MAX_PREDICTED_ERROR_PX, calibrate_intrinsics, views_to_add

    board = parse_board(args.board)
    files = expand_images(args.images)
    res = calibrate_intrinsics(files, board, args.camera, progress=_progress)
    for w in res.warnings:
        _progress(f"warning: {w}")
    weak = res.predicted_error_px > MAX_PREDICTED_ERROR_PX
    if weak and not args.accept_weak:
        _progress(
            f"refused: the views predict a lens error of {res.predicted_error_px:.2f} px (95th "
            f"percentile over the image), expected <= {MAX_PREDICTED_ERROR_PX:g} px; add "
            f"{views_to_add(res)} (or --accept-weak); {args.output} not written"
        )
        return 1
    save_camera(res.calibration, args.output)
    if args.report:
        from calibration.report import save_report

        save_report(res, args.report)
    cal = res.calibration
    if args.json:
        print(
            json.dumps(
                {
                    "camera": cal.camera,
                    "image_size": list(cal.image_size),
                    "camera_matrix": cal.camera_matrix.tolist(),
                    "dist_coeffs": cal.dist_coeffs.tolist(),
                    "rms_px": res.rms_px,
                    "views_used": len(res.views_used),
                    "views_rejected": res.views_rejected,
                    "predicted_error_px": res.predicted_error_px,
                    "warnings": res.warnings,
                }
            )
        )
        return 0
    k, d = cal.camera_matrix, cal.dist_coeffs
    print(f"camera {cal.camera}: {cal.image_size[0]}x{cal.image_size[1]} px, board {board.spec}")
    print(f"  fx {k[0, 0]:.3f}  fy {k[1, 1]:.3f}  cx {k[0, 2]:.3f}  cy {k[1, 2]:.3f}  (px)")
    print(f"  k1 {d[0]:+.5f}  k2 {d[1]:+.5f}  p1 {d[2]:+.6f}  p2 {d[3]:+.6f}  k3 {d[4]:+.5f}")
    print(f"  rms {res.rms_px:.3f} px over {len(res.views_used)} views")
    print(
        f"  predicted lens error {res.predicted_error_px:.3f} px (95th percentile over the image)"
        + ("  WEAK, accepted" if weak else "")
    )
    for r in res.views_rejected:
        print(f"  rejected {r['file']}: {r['why']}")
    for w in res.warnings:
        print(f"  warning: {w}")
    print(f"wrote {args.output}" + (f" and {args.report}" if args.report else ""))
    return 0


def run_floor(args: argparse.Namespace) -> int:
    from pathlib import Path

    from calibration.camera_file import load_camera, save_camera
    from calibration.floor import calibrate_floor, parse_mount
    from calibration.images import load_gray
    from calibration.intrinsics import MAX_PREDICTED_ERROR_PX
    from calibration.markers import load_markers
    from calibration.report import save_floor_report

    cal = load_camera(args.camera_file)
    markers = load_markers(args.markers) if args.markers else _rig_beacons(args.beacons)
    mount = parse_mount(args.mount) if args.mount else None
    # sized from its header, before it is decoded
    image = load_gray(
        args.image, expected_size=cal.image_size, whose=f"the size in {args.camera_file}"
    )
    # every input read and checked first: a bad one is the only line said
    predicted = (cal.intrinsics or {}).get("predicted_error_px")
    if predicted is None:
        _progress(
            f"warning: {args.camera_file}: intrinsics: no predicted_error_px (calibrated before "
            f"the lens error was predicted); used as it is"
        )
    elif predicted > MAX_PREDICTED_ERROR_PX and not args.accept_weak:
        _progress(
            f"refused: {args.camera_file}: intrinsics: predicted_error_px {predicted:g} px, "
            f"expected <= {MAX_PREDICTED_ERROR_PX:g} px (recalibrate the intrinsics with the "
            f"views its warnings name, or --accept-weak)"
        )
        return 1
    res = calibrate_floor(cal, image, markers, mount=mount, source=args.image, progress=_progress)
    if args.beacons:
        res = _kept_stated_error(res, cal)
    out = args.output or args.camera_file
    save_camera(res.calibration, out)
    report = args.report or str(Path(out).with_suffix(".floor.png"))
    save_floor_report(res, image, markers, report)
    c = res.calibration
    if args.json:
        print(
            json.dumps(
                {
                    "camera": c.camera,
                    "rvec": c.rvec.tolist(),
                    "tvec": c.tvec.tolist(),
                    "rms_px": res.rms_px,
                    "rms_m": res.rms_m,
                    "stated_rms_m": c.floor["rms_m"],
                    "markers_used": res.markers_used,
                    "residuals_m": res.residuals_m,
                    "outliers": res.outliers,
                    "report": report,
                }
            )
        )
        return 0
    print(
        f"camera {c.camera}: pose from {len(res.markers_used)} markers, {len(res.outliers)} "
        f"outlier(s) ({res.ignored_spots} other spots ignored)"
    )
    print(f"  rvec {c.rvec.round(6).tolist()}  tvec {c.tvec.round(4).tolist()} m")
    print(f"  {'marker':<10} {'px':>7} {'mm':>7}")
    for mid in res.markers_used:
        print(f"  {mid:<10} {res.residuals_px[mid]:7.3f} {res.residuals_m[mid] * 1000:7.2f}")
    for mid, why in res.outliers.items():
        print(f"  {mid:<10} outlier: {why}")
    print(
        f"  rms {res.rms_px:.3f} px, {res.rms_m * 1000:.2f} mm; the file states "
        f"{c.floor['rms_m'] * 1000:.2f} mm"
    )
    print(f"wrote {out} and {report}")
    return 0


def _rig_beacons(rig_path: str):
    """The floor beacons of the rig at `rig_path` (CalibrationError when it names none)."""
    from calibration.errors import CalibrationError
    from calibration.rig import load_rig

    rig = load_rig(rig_path, require_pose=False)
    if not rig.beacons:
        raise CalibrationError(
            f"{rig_path}: beacons: the rig names no floor beacons (expected `beacons: FILE`, "
            "micad-markers/1); give the survey with --markers instead"
        )
    return rig.beacons


def _kept_stated_error(res, before):
    """A re-pose from beacons: the pose is new, but a camera's few beacons cannot measure what
    the lens adds over the whole image, so the stated error (floor.rms_m, which the localizer's
    bound rests on) is the larger of the beacons' residuals and the file's figure before."""
    import dataclasses

    stated = (before.floor or {}).get("rms_m")
    if stated is None or stated <= res.rms_m:
        return res
    _progress(
        f"kept the stated error {stated * 1000:.2f} mm of {before.source} (the beacons' "
        f"residuals: {res.rms_m * 1000:.2f} mm)"
    )
    floor = {**(res.calibration.floor or {}), "rms_m": stated}
    return dataclasses.replace(res, calibration=dataclasses.replace(res.calibration, floor=floor))


def run_check(args: argparse.Namespace) -> int:
    from calibration.camera_file import CalibrationError
    from calibration.check import check_rig
    from calibration.markers import load_markers
    from calibration.rig import load_rig

    rig = load_rig(args.rig, require_pose=True)
    markers = load_markers(args.markers) if args.markers else None
    from calibration.check import CHECK_THRESHOLD_M

    if args.threshold_mm is None:
        args.threshold_mm = CHECK_THRESHOLD_M * 1000
    if not args.threshold_mm > 0:
        raise CalibrationError(f"--threshold-mm: expected a number > 0, got {args.threshold_mm}")
    res = check_rig(
        rig, args.images, markers, threshold_m=args.threshold_mm / 1000, progress=_progress
    )
    if args.json:
        print(
            json.dumps(
                {
                    "ok": res.ok,
                    "threshold_m": res.threshold_m,
                    "pairs": [
                        {
                            "cameras": list(p.cameras),
                            "markers": p.markers,
                            "rms_m": p.rms_m,
                            "max_m": p.max_m,
                            "ok": p.ok,
                        }
                        for p in res.pairs
                    ],
                    "survey_rms_m": res.survey_rms_m,
                }
            )
        )
    else:
        print(
            f"rig {args.rig}: {len(rig.cameras)} cameras, threshold {res.threshold_m * 1000:g} mm rms"
        )
        for p in res.pairs:
            pair = f"{p.cameras[0]} / {p.cameras[1]}"
            if not p.markers:
                print(f"  {pair:<24} no shared markers")
                continue
            verdict = "ok" if p.ok else "DISAGREE"
            print(
                f"  {pair:<24} {p.markers:3d} shared markers  rms {p.rms_m * 1000:6.2f} mm  "
                f"max {p.max_m * 1000:6.2f} mm  {verdict}"
            )
        for cid, e in res.survey_rms_m.items():
            print(f"  {cid} vs survey: rms {e * 1000:.2f} mm")
        print("ok" if res.ok else "FAILED: recalibrate the floor pose of the cameras that disagree")
    return 0 if res.ok else 1
