"""The calibration routine on real rendered images with real OpenCV: intrinsics from board views,
the floor pose from a marker image with strays, and the cross-camera check."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from calibration.board_detection import detect_board
from calibration.boards import parse_board
from calibration.camera_file import CameraCalibration, load_camera, save_camera
from calibration.floor import mount_pose
from calibration.markers import Marker, markers_to_yaml
from calibration.projection import backproject_to_plane, project_points
from drivers.sim.calibration_views import (
    IR_LOOK,
    BoardRenderer,
    board_poses,
    render_marker_image,
    write_png,
)
from plans.fields import write_atomic
from runtime.cli import main

BOARD = "chessboard:7x5:0.05"
K = np.array([[430.0, 0.0, 322.4], [0.0, 430.3, 254.6], [0.0, 0.0, 1.0]])
DIST = np.array([-0.25, 0.07, 3e-4, -2e-4, -0.003])
ROOT = Path(__file__).resolve().parents[2]


def true_camera(cid="cam-1", x=2.0, y=1.5, yaw_deg=20.0) -> CameraCalibration:
    base = CameraCalibration(cid, (640, 512), K, DIST, None, None)
    down = mount_pose(base, (x, y, 3.0, math.radians(yaw_deg)))
    r = cv2.Rodrigues(np.array([0.03, -0.02, 0.0]))[0] @ down.rotation
    return base.with_pose(cv2.Rodrigues(r)[0].reshape(3), -r @ np.array([x, y, 3.0]))


def intrinsics_only(cal: CameraCalibration) -> CameraCalibration:
    return CameraCalibration(
        cal.camera, cal.image_size, cal.camera_matrix, cal.dist_coeffs, None, None
    )


@pytest.fixture(scope="module")
def views(tmp_path_factory):
    folder = tmp_path_factory.mktemp("views")
    cal = true_camera()
    board = parse_board(BOARD)
    rng = np.random.default_rng(7)
    renderer = BoardRenderer(cal, board)
    for k, (rvec, tvec) in enumerate(board_poses(cal, 16, rng, board)):
        write_png(folder / f"view_{k:02d}.png", renderer.render(rvec, tvec, rng))
    return folder


def run_cli(argv, capsys):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_intrinsics_are_recovered_from_rendered_views(views, tmp_path, capsys):
    out_file, report = tmp_path / "cam.yaml", tmp_path / "report.png"
    code, out, err = run_cli(
        [
            "calibrate",
            "intrinsics",
            str(views),
            "--board",
            BOARD,
            "--camera",
            "cam-1",
            "-o",
            str(out_file),
            "--report",
            str(report),
            "--json",
        ],
        capsys,
    )
    assert code == 0, err
    data = json.loads(out)
    assert set(data) == {
        "camera",
        "image_size",
        "camera_matrix",
        "dist_coeffs",
        "rms_px",
        "views_used",
        "views_rejected",
        "predicted_error_px",
        "warnings",
    }
    # a good set (16 tilted views reaching the image's edges) pins the lens
    assert data["predicted_error_px"] <= 0.5 and data["warnings"] == []
    assert data["image_size"] == [640, 512] and data["camera"] == "cam-1"
    k = np.array(data["camera_matrix"])
    assert abs(k[0, 0] / K[0, 0] - 1) < 0.003 and abs(k[1, 1] / K[1, 1] - 1) < 0.003
    assert np.hypot(k[0, 2] - K[0, 2], k[1, 2] - K[1, 2]) < 2.0
    assert abs(data["dist_coeffs"][0] - DIST[0]) < 0.02
    assert data["rms_px"] < 0.3 and data["views_used"] >= 8
    assert all(set(r) == {"file", "why"} for r in data["views_rejected"])
    cal = load_camera(out_file)
    assert not cal.has_pose and cal.intrinsics["views"] == data["views_used"]
    assert cal.intrinsics["predicted_error_px"] == round(data["predicted_error_px"], 4)
    assert cal.intrinsics["warnings"] == []
    picture = cv2.imread(str(report))
    assert picture is not None and picture.shape[1] > 1000
    assert "calibrating from" in err  # progress on stderr


def test_views_without_a_board_exit_2_with_one_line_and_write_nothing(tmp_path, capsys):
    rng = np.random.default_rng(1)
    for k in range(3):
        write_png(tmp_path / f"empty_{k}.png", rng.integers(0, 255, (512, 640), dtype=np.uint8))
    out_file = tmp_path / "cam.yaml"
    code, out, err = run_cli(
        [
            "calibrate",
            "intrinsics",
            str(tmp_path),
            "--board",
            BOARD,
            "--camera",
            "c",
            "-o",
            str(out_file),
        ],
        capsys,
    )
    last = err.strip().splitlines()[-1]
    assert code == 2 and last.startswith("micad: error: ") and "0 usable view(s)" in last
    assert "no 7x5 chessboard found" in last
    assert not out_file.exists() and out == ""


def test_mixed_size_or_unreadable_images_exit_2(views, tmp_path, capsys):
    small = tmp_path / "small.png"
    write_png(small, np.zeros((100, 120), np.uint8))
    first = sorted(views.iterdir())[0]
    code, _, err = run_cli(
        [
            "calibrate",
            "intrinsics",
            str(first),
            str(small),
            "--board",
            BOARD,
            "--camera",
            "c",
            "-o",
            str(tmp_path / "c.yaml"),
        ],
        capsys,
    )
    assert code == 2 and "120x100 px" in err and "one resolution" in err
    junk = tmp_path / "junk.png"
    junk.write_text("not a picture")
    code, _, err = run_cli(
        [
            "calibrate",
            "intrinsics",
            str(junk),
            "--board",
            BOARD,
            "--camera",
            "c",
            "-o",
            str(tmp_path / "c.yaml"),
        ],
        capsys,
    )
    assert code == 2 and "cannot read as an image" in err
    assert not (tmp_path / "c.yaml").exists()


def test_light_on_dark_circle_grid_is_found_where_it_was_rendered():
    cal = true_camera()
    board = parse_board("acircles:4x11:0.02")
    rng = np.random.default_rng(3)
    renderer = BoardRenderer(cal, board)
    rvec, tvec = board_poses(cal, 1, rng, board)[0]
    image = renderer.render(rvec, tvec, rng, IR_LOOK)
    assert image.mean() < 60  # light dots on a dark board
    pts, why = detect_board(image, board)
    assert why is None
    truth, _ = cv2.projectPoints(
        board.object_points().astype(float), rvec, tvec, cal.camera_matrix, cal.dist_coeffs
    )
    err = np.linalg.norm(pts - truth.reshape(-1, 2), axis=1)
    assert err.max() < 0.5


def grid_markers(x0, x1, y0, y1, step, rng, prefix="m"):
    pts = [(x, y) for y in np.arange(y0, y1, step) for x in np.arange(x0, x1, step)]
    return tuple(
        Marker(
            f"{prefix}{k:02d}",
            (round(x + rng.uniform(-0.05, 0.05), 4), round(y + rng.uniform(-0.05, 0.05), 4), 0.0),
        )
        for k, (x, y) in enumerate(pts)
    )


def floor_error_mm(true: CameraCalibration, est: CameraCalibration, z: float) -> float:
    w, h = true.image_size
    u, v = np.meshgrid(np.linspace(0, w - 1, 15), np.linspace(0, h - 1, 12))
    px = np.column_stack([u.ravel(), v.ravel()])
    return float(
        np.max(
            np.linalg.norm(
                backproject_to_plane(true, px, z) - backproject_to_plane(est, px, z), axis=1
            )
        )
        * 1000
    )


def test_floor_pose_is_recovered_from_a_marker_image_with_strays(tmp_path, capsys):
    true = true_camera()
    rng = np.random.default_rng(5)
    markers = grid_markers(0.0, 4.2, -0.3, 3.4, 0.7, rng)
    image = render_marker_image(true, np.array([m.xyz_m for m in markers]), rng)
    write_png(tmp_path / "floor.png", image)
    write_atomic(tmp_path / "markers.yaml", markers_to_yaml(markers))
    save_camera(intrinsics_only(true), tmp_path / "cam.yaml")
    code, out, err = run_cli(
        [
            "calibrate",
            "floor",
            str(tmp_path / "cam.yaml"),
            "--markers",
            str(tmp_path / "markers.yaml"),
            "--image",
            str(tmp_path / "floor.png"),
            "--mount",
            "2.25,1.3,3.2,0.55",
            "-o",
            str(tmp_path / "out.yaml"),
            "--json",
        ],
        capsys,
    )
    assert code == 0, err
    data = json.loads(out)
    assert set(data) == {
        "camera",
        "rvec",
        "tvec",
        "rms_px",
        "rms_m",
        "stated_rms_m",
        "markers_used",
        "residuals_m",
        "outliers",
        "report",
    }
    assert len(data["markers_used"]) >= 10 and set(data["residuals_m"]) == set(data["markers_used"])
    assert data["rms_px"] < 0.2 and data["rms_m"] < 0.002
    est = load_camera(tmp_path / "out.yaml", require_pose=True)
    assert est.floor["markers"] == len(data["markers_used"])
    assert est.floor["outliers"] == len(data["outliers"]) <= 1
    assert "predicted_error_px" in err  # an old intrinsics file is used, with a warning
    picture = cv2.imread(data["report"])
    assert data["report"] == str(tmp_path / "out.floor.png") and picture.shape[1] == 1280
    assert floor_error_mm(true, est, 0.0) < 2.0 and floor_error_mm(true, est, 0.45) < 2.0
    assert not load_camera(tmp_path / "cam.yaml").has_pose  # -o leaves the input alone


def test_a_camera_that_moved_is_re_posed_from_the_rigs_beacons(tmp_path, capsys):
    """cam-2 of the lab rig rolled 1 deg and tilted 0.5 deg after its calibration: `calibrate
    floor --beacons RIG` finds it again from one image of the rig's floor beacons, and keeps the
    file's stated error (its few beacons cannot measure the lens over the whole image)."""
    from calibration.rig import load_rig
    from drivers.sim.camera_bump import bumped_calibration

    rig_path = ROOT / "plans" / "rigs" / "lab.yaml"
    cam = load_rig(rig_path).camera("cam-2")
    moved = bumped_calibration(cam.calibration, math.radians(1.0), math.radians(0.5))
    beacons = np.array([m.xyz_m for m in load_rig(rig_path).beacons])
    write_png(tmp_path / "cam-2.png", render_marker_image(moved, beacons, np.random.default_rng(3)))
    assert floor_error_mm(moved, cam.calibration, 0.45) > 20.0  # what the files would give
    args = [
        "calibrate",
        "floor",
        str(cam.calibration_path),
        "--beacons",
        str(rig_path),
        "--image",
        str(tmp_path / "cam-2.png"),
        "-o",
        str(tmp_path / "cam-2.yaml"),
        "--json",
    ]
    code, out, err = run_cli(args, capsys)
    assert code == 0, err
    data = json.loads(out)
    est = load_camera(tmp_path / "cam-2.yaml", require_pose=True)
    assert floor_error_mm(moved, est, 0.45) < 1.0 and floor_error_mm(moved, est, 0.0) < 1.0
    stated = cam.calibration.floor["rms_m"]
    assert data["rms_m"] < stated == data["stated_rms_m"] == est.floor["rms_m"]
    assert len(data["markers_used"]) >= 7 and not data["outliers"]


def test_a_rig_without_beacons_cannot_re_pose_a_camera(tmp_path, capsys):
    from calibration.rig import load_rig

    rig_path = ROOT / "plans" / "rigs" / "lab.yaml"
    bare = tmp_path / "rig.yaml"
    bare.write_text(
        "".join(
            line
            for line in rig_path.read_text().splitlines(keepends=True)
            if not line.startswith("beacons:")
        ).replace("lab/", f"{rig_path.parent}/lab/")
    )
    cam = load_rig(rig_path).camera("cam-1")
    write_png(tmp_path / "x.png", np.zeros((1024, 1280), np.uint8))
    code, _, err = run_cli(
        [
            "calibrate",
            "floor",
            str(cam.calibration_path),
            "--beacons",
            str(bare),
            "--image",
            str(tmp_path / "x.png"),
        ],
        capsys,
    )
    assert code == 2 and "names no floor beacons" in err and err.count("\n") == 1


def test_fewer_than_four_identified_markers_are_refused(tmp_path, capsys):
    true = true_camera()
    rng = np.random.default_rng(6)
    markers = (
        Marker("a", (1.8, 1.3, 0.0)),
        Marker("b", (2.4, 1.5, 0.0)),
        Marker("c", (2.0, 2.0, 0.0)),
    )
    write_png(
        tmp_path / "floor.png", render_marker_image(true, np.array([m.xyz_m for m in markers]), rng)
    )
    write_atomic(tmp_path / "markers.yaml", markers_to_yaml(markers))
    save_camera(intrinsics_only(true), tmp_path / "cam.yaml")
    before = (tmp_path / "cam.yaml").read_text()
    code, _, err = run_cli(
        [
            "calibrate",
            "floor",
            str(tmp_path / "cam.yaml"),
            "--markers",
            str(tmp_path / "markers.yaml"),
            "--image",
            str(tmp_path / "floor.png"),
            "--mount",
            "2.0,1.5,3.0,0.35",
        ],
        capsys,
    )
    last = err.strip().splitlines()[-1]
    assert code == 2 and "expected at least 4" in last
    assert (tmp_path / "cam.yaml").read_text() == before


def make_check_rig(tmp_path, cams):
    lines = [
        "format: micad-rig/1",
        "led_height_m: 0.45",
        "robots:",
        "  - {id: scout-1, leds: [[0.117, -0.02], [-0.075, 0.09], [0.034, 0.13], [-0.004, -0.159], [0.136, 0.084]]}",
        "cameras:",
    ]
    for cal in cams:
        save_camera(cal, tmp_path / f"{cal.camera}.yaml")
        lines.append(f"  - {{id: {cal.camera}, calibration: {cal.camera}.yaml, source: sim}}")
    write_atomic(tmp_path / "rig.yaml", "\n".join(lines) + "\n")
    return tmp_path / "rig.yaml"


def test_check_passes_on_true_poses_and_fails_on_a_perturbed_camera(tmp_path, capsys):
    a, b = true_camera("cam-1", 2.0, 1.5), true_camera("cam-2", 4.2, 1.6, yaw_deg=-10)
    rng = np.random.default_rng(8)
    markers = grid_markers(-0.5, 6.5, -0.5, 3.5, 0.7, rng)
    xyz = np.array([m.xyz_m for m in markers])
    images = tmp_path / "images"
    for cal in (a, b):
        write_png(images / f"{cal.camera}.png", render_marker_image(cal, xyz, rng))
    write_atomic(tmp_path / "markers.yaml", markers_to_yaml(markers))
    rig = make_check_rig(tmp_path, [a, b])
    code, out, err = run_cli(
        ["calibrate", "check", str(rig), "--images", str(images), "--json"], capsys
    )
    assert code == 0, err
    data = json.loads(out)
    assert data["ok"] and data["threshold_m"] == 0.005
    (pair,) = data["pairs"]
    assert pair["cameras"] == ["cam-1", "cam-2"] and pair["markers"] >= 4 and pair["rms_m"] < 0.002

    bumped = b.with_pose(b.rvec, b.tvec + np.array([0.02, 0.0, 0.0]))
    rig = make_check_rig(tmp_path, [a, bumped])
    code, out, _ = run_cli(
        [
            "calibrate",
            "check",
            str(rig),
            "--images",
            str(images),
            "--markers",
            str(tmp_path / "markers.yaml"),
        ],
        capsys,
    )
    assert code == 1 and "DISAGREE" in out
    assert project_points(bumped, xyz[:1]).shape == (1, 2)


def weak_views(folder, kind: str):
    """A calibration set that cannot pin the lens: fronto-parallel boards only (within 5 deg of
    square to the camera), or boards only in the middle 55 % of the image."""
    cal = true_camera()
    board = parse_board(BOARD)
    rng = np.random.default_rng(11)
    renderer = BoardRenderer(cal, board)
    if kind == "frontal":
        poses = board_poses(cal, 16, rng, board, tilt_deg=(0.0, 5.0), frontal=True)
    else:
        poses = board_poses(cal, 16, rng, board, fill=(0.3, 0.45), region=0.55)
    for k, (rvec, tvec) in enumerate(poses):
        write_png(folder / f"view_{k:02d}.png", renderer.render(rvec, tvec, rng))
    return folder


def intrinsics_cli(views, out_file, *extra):
    return ["calibrate", "intrinsics", str(views), "--board", BOARD, "--camera", "cam-1", "-o",
            str(out_file), *extra]  # fmt: skip


@pytest.mark.parametrize(
    "kind, warning",
    [("frontal", "fronto-parallel"), ("middle", "outer third")],
)
def test_a_weak_view_set_is_refused_naming_the_views_to_add(kind, warning, tmp_path, capsys):
    (tmp_path / "views").mkdir()
    views = weak_views(tmp_path / "views", kind)
    out_file = tmp_path / "cam.yaml"
    code, _, err = run_cli(intrinsics_cli(views, out_file), capsys)
    last = err.strip().splitlines()[-1]
    assert code == 1 and not out_file.exists()
    assert last.startswith("refused: the views predict a lens error of") and "add boards" in last
    assert warning in err
    code, out, err = run_cli(intrinsics_cli(views, out_file, "--accept-weak", "--json"), capsys)
    data = json.loads(out)
    assert code == 0 and data["predicted_error_px"] > 1.0
    assert any(warning in w for w in data["warnings"])
    cal = load_camera(out_file)
    assert cal.intrinsics["predicted_error_px"] > 1.0 and cal.intrinsics["warnings"]


def floor_case(tmp_path, *, leave_out: int = 0, predicted: float | None = None):
    """A floor calibration's inputs: the intrinsics file (with `predicted` as its predicted
    error), the survey, and an IR image in which `leave_out` surveyed markers in view are dark."""
    true = true_camera()
    rng = np.random.default_rng(5)
    markers = grid_markers(0.0, 4.2, -0.3, 3.4, 0.7, rng)
    px = project_points(true, np.array([m.xyz_m for m in markers]))
    inside = [k for k, p in enumerate(px) if 12 <= p[0] <= 627 and 12 <= p[1] <= 499]
    dark = set(inside[:: max(1, len(inside) // max(leave_out, 1))][:leave_out])
    lit = np.array([m.xyz_m for k, m in enumerate(markers) if k not in dark])
    write_png(tmp_path / "floor.png", render_marker_image(true, lit, rng))
    write_atomic(tmp_path / "markers.yaml", markers_to_yaml(markers))
    cal = intrinsics_only(true)
    if predicted is not None:
        cal = dataclasses.replace(cal, intrinsics={"rms_px": 0.1, "predicted_error_px": predicted})
    save_camera(cal, tmp_path / "cam.yaml")
    argv = ["calibrate", "floor", str(tmp_path / "cam.yaml"), "--markers",
            str(tmp_path / "markers.yaml"), "--image", str(tmp_path / "floor.png"), "--mount",
            "2.25,1.3,3.2,0.55", "-o", str(tmp_path / "out.yaml")]  # fmt: skip
    return argv, [markers[k].id for k in sorted(dark)], len(inside)


def test_floor_counts_every_surveyed_marker_without_its_spot_as_an_outlier(tmp_path, capsys):
    argv, dark, _ = floor_case(tmp_path, leave_out=1, predicted=0.2)
    code, out, err = run_cli([*argv, "--json"], capsys)
    assert code == 0, err
    data = json.loads(out)
    assert dark[0] in data["outliers"] and "no spot" in data["outliers"][dark[0]]
    assert dark[0] not in data["markers_used"]
    assert load_camera(tmp_path / "out.yaml").floor["outliers"] == len(data["outliers"])


def test_floor_refuses_a_pose_when_many_markers_in_view_have_no_spot(tmp_path, capsys):
    argv, dark, in_view = floor_case(tmp_path, leave_out=9, predicted=0.2)
    assert len(dark) / in_view > 0.2
    code, _, err = run_cli(argv, capsys)
    last = err.strip().splitlines()[-1]
    assert code == 2 and "outliers" in last and all(mid in last for mid in dark)
    assert not (tmp_path / "out.yaml").exists()


def test_floor_refuses_weak_intrinsics_unless_accepted(tmp_path, capsys):
    argv, _, _ = floor_case(tmp_path, predicted=2.5)
    code, _, err = run_cli(argv, capsys)
    assert code == 1 and "predicted_error_px 2.5 px" in err.strip().splitlines()[-1]
    assert not (tmp_path / "out.yaml").exists()
    code, _, err = run_cli([*argv, "--accept-weak"], capsys)
    assert code == 0, err
    assert load_camera(tmp_path / "out.yaml").intrinsics["predicted_error_px"] == 2.5
