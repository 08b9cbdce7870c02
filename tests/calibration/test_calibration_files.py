"""Camera, rig and markers files: round trips, and every wrong file gives one line naming the
file, the key path and what was expected, with the right exception type."""

from __future__ import annotations

import numpy as np
import pytest

from calibration.camera_file import (
    CalibrationError,
    CameraCalibration,
    camera_to_yaml,
    load_camera,
    save_camera,
)
from calibration.led_patterns import LedPattern, PatternError, check_patterns
from calibration.markers import load_markers, markers_to_yaml
from calibration.projection import (
    backproject_to_plane,
    footprint_on_plane,
    project_points,
    undistort_pixels,
)
from calibration.rig import RigError, load_rig
from plans.fields import DataFileError
from runtime.cli import exit_status

CAM = """format: micad-camera/1
camera: cam-1
image_size: [640, 512]
camera_matrix: [[430.0, 0, 321.5], [0, 430.5, 254.2], [0, 0, 1]]
dist_coeffs: [-0.25, 0.07, 0.0003, -0.0002, -0.003]
rvec: [3.1, 0.05, 0.02]
tvec: [0.1, 0.2, 3.0]
"""


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_camera_file_round_trips_bit_for_bit(tmp_path):
    cal = load_camera(write(tmp_path, "c.yaml", CAM), require_pose=True)
    cal = CameraCalibration(
        cal.camera,
        cal.image_size,
        cal.camera_matrix * [[1 / 3], [1 / 3], [1]],
        cal.dist_coeffs,
        cal.rvec,
        cal.tvec,
        intrinsics={
            "rms_px": 0.04,
            "views": 12,
            "board": "chessboard:9x6:0.06",
            "date": "2025-01-02",
        },
    )
    save_camera(cal, tmp_path / "out.yaml")
    back = load_camera(tmp_path / "out.yaml")
    assert np.array_equal(back.camera_matrix, cal.camera_matrix)
    assert np.array_equal(back.dist_coeffs, cal.dist_coeffs)
    assert np.array_equal(back.rvec, cal.rvec) and np.array_equal(back.tvec, cal.tvec)
    assert back.intrinsics == cal.intrinsics
    assert camera_to_yaml(back) == camera_to_yaml(cal)


def test_intrinsics_only_file_is_valid_but_not_for_the_localizer(tmp_path):
    text = "\n".join(line for line in CAM.splitlines() if not line.startswith(("rvec", "tvec")))
    p = write(tmp_path, "c.yaml", text)
    assert not load_camera(p).has_pose
    with pytest.raises(CalibrationError, match=r"c\.yaml: rvec: missing"):
        load_camera(p, require_pose=True)


BAD_CAMERAS = [
    ("format: micad-camera/1\n", r"camera: missing required key"),
    (CAM.replace("micad-camera/1", "micad-camera/2"), r"format: expected 'micad-camera/1'"),
    (CAM.replace("[640, 512]", "[640]"), r"image_size: expected a list of 2 items"),
    (CAM.replace("[640, 512]", "[640, -5]"), r"image_size\[1\]: expected an integer >= 1"),
    (CAM.replace("[0, 0, 1]]", "[0, 0, 2]]"), r"camera_matrix: expected \[\[fx, s, cx\]"),
    (CAM.replace("[0, 430.5, 254.2]", "[0, 430.5]"), r"camera_matrix\[1\]: expected a list of 3"),
    (CAM.replace("321.5", "900.0"), r"camera_matrix: expected the principal point inside"),
    (CAM.replace("-0.003]", "]"), r"dist_coeffs: expected a list of 5 items"),
    (CAM.replace("0.0003", "fast"), r"dist_coeffs\[2\]: expected a number"),
    (CAM.replace("tvec: [0.1, 0.2, 3.0]\n", ""), r"tvec: missing; expected rvec and tvec together"),
    (CAM + "colour: red\n", r"colour: unknown key"),
    (CAM + "intrinsics: {rms_px: -1}\n", r"intrinsics\.rms_px: expected a number >= 0"),
    ("camera: [\n", r"line \d+ column \d+: not valid YAML"),
]


@pytest.mark.parametrize("text,message", BAD_CAMERAS)
def test_a_wrong_camera_file_gives_one_line_naming_file_and_key(tmp_path, text, message):
    p = write(tmp_path, "bad.yaml", text)
    with pytest.raises(CalibrationError) as info:
        load_camera(p)
    msg = str(info.value)
    assert isinstance(info.value, DataFileError) and exit_status(info.value) == 2
    assert "\n" not in msg and msg.startswith(str(p))
    assert __import__("re").search(message, msg), msg


MARKERS = """format: micad-markers/1
markers:
  - {id: m01, xyz: [1.0, 2.0]}
  - {id: m02, xyz: [1.5, 2.0, 0.1]}
"""


def test_markers_default_to_the_floor_and_round_trip(tmp_path):
    ms = load_markers(write(tmp_path, "m.yaml", MARKERS))
    assert [m.xyz_m for m in ms] == [(1.0, 2.0, 0.0), (1.5, 2.0, 0.1)]
    again = load_markers(write(tmp_path, "m2.yaml", markers_to_yaml(ms)))
    assert again == ms


@pytest.mark.parametrize(
    "text,message",
    [
        (MARKERS.replace("m02", "m01"), r"markers\[1\]\.id: marker id 'm01' is used twice"),
        (
            MARKERS.replace("[1.0, 2.0]", "[1.0]"),
            r"markers\[0\]\.xyz: expected \[x, y\] or \[x, y, z\]",
        ),
        (MARKERS.replace("xyz: [1.0, 2.0]", "pos: [1, 2]"), r"markers\[0\]\.pos: unknown key"),
        ("format: micad-markers/1\nmarkers: []\n", r"markers: expected at least 1 items"),
    ],
)
def test_a_wrong_markers_file_gives_one_line(tmp_path, text, message):
    p = write(tmp_path, "m.yaml", text)
    with pytest.raises(CalibrationError, match=message) as info:
        load_markers(p)
    assert str(info.value).startswith(str(p)) and "\n" not in str(info.value)


RIG = """format: micad-rig/1
led_height_m: 0.45
robots:
  - {id: scout-1, leds: [[0.117, -0.02], [-0.075, 0.09], [0.034, 0.13], [-0.004, -0.159], [0.136, 0.084]]}
  - {id: scout-2, leds: [[0.009, -0.104], [-0.046, 0.07], [-0.107, 0.03], [0.138, -0.039], [-0.117, -0.041]], height_m: 0.5}
cameras:
  - id: cam-1
    calibration: cams/cam-1.yaml
    source: 0
    mount: [2.0, 1.5, 3.0, 0.3]
    settings: {fps: 15}
"""


def rig_dir(tmp_path, text=RIG):
    (tmp_path / "cams").mkdir(exist_ok=True)
    write(tmp_path / "cams", "cam-1.yaml", CAM)
    return write(tmp_path, "rig.yaml", text)


def test_rig_loads_cameras_relative_to_the_rig_file(tmp_path):
    rig = load_rig(rig_dir(tmp_path))
    assert rig.camera("cam-1").source == "0" and rig.camera("cam-1").mount == (2.0, 1.5, 3.0, 0.3)
    assert rig.pattern("scout-2").height_m == 0.5 and rig.pattern("scout-1").height_m == 0.45
    assert rig.camera("cam-1").calibration.has_pose


@pytest.mark.parametrize(
    "edit,message",
    [
        (
            ("cams/cam-1.yaml", "cams/none.yaml"),
            r"cameras\[0\]\.calibration: calibration file cams/none\.yaml not found",
        ),
        (
            ("id: cam-1", "id: cam-9"),
            r"cameras\[0\]\.calibration: cams/cam-1\.yaml is the calibration of camera 'cam-1', expected 'cam-9'",
        ),
        (
            ("[2.0, 1.5, 3.0, 0.3]", "[2.0, 1.5, -3.0, 0.3]"),
            r"cameras\[0\]\.mount\[2\]: expected a mounting height > 0 m",
        ),
        (("led_height_m: 0.45", "led_height_m: 0"), r"led_height_m: expected a number > 0"),
        (("id: scout-2", "id: scout-1"), r"robots\[1\]\.id: robot id 'scout-1' is used twice"),
        (
            ("{fps: 15}", "{fps: [1]}"),
            r"cameras\[0\]\.settings\.fps: expected a number or a string",
        ),
        (
            ("{fps: 15}", "{fps: fast}"),
            r"cameras\[0\]\.settings\.fps: expected a frame rate > 0 \(1/s\), got 'fast'",
        ),
    ],
)
def test_a_wrong_rig_gives_one_line_naming_rig_file_and_key(tmp_path, edit, message):
    p = rig_dir(tmp_path, RIG.replace(*edit))
    with pytest.raises(RigError, match=message) as info:
        load_rig(p)
    assert str(info.value).startswith(str(p)) and "\n" not in str(info.value)


def test_rig_refuses_an_intrinsics_only_camera_when_the_pose_is_required(tmp_path):
    p = rig_dir(tmp_path)
    text = "\n".join(line for line in CAM.splitlines() if not line.startswith(("rvec", "tvec")))
    write(tmp_path / "cams", "cam-1.yaml", text)
    with pytest.raises(CalibrationError, match=r"cam-1\.yaml: rvec: missing"):
        load_rig(p)
    assert not load_rig(p, require_pose=False).camera("cam-1").calibration.has_pose


def pattern(rid, leds):
    return LedPattern(rid, np.asarray(leds, dtype=float), 0.45)


def test_a_symmetric_pattern_is_refused_as_giving_no_heading():
    square = pattern("a", [[0.1, 0], [0, 0.1], [-0.1, 0], [0, -0.1]])
    with pytest.raises(
        PatternError, match=r"robots\[0\]\.leds: .*rotated by 90 deg .*cannot give a heading"
    ):
        check_patterns([square], source="r.yaml")


def test_an_equilateral_led_triple_is_refused_as_ambiguous_in_heading():
    leds = [[0.1, 0.0], [-0.05, 0.0866], [-0.05, -0.0866], [0.02, 0.15]]
    with pytest.raises(PatternError, match=r"rotated by 120 deg .*two headings"):
        check_patterns([pattern("a", leds)], source="r.yaml")


def test_two_robots_sharing_a_congruent_led_triple_are_refused_naming_both():
    a = [[0.117, -0.02], [-0.075, 0.09], [0.034, 0.13], [-0.004, -0.159]]
    # b holds a's first three LEDs moved and turned by 40 deg (plus 3 mm), then its own
    c, s = np.cos(0.7), np.sin(0.7)
    moved = (np.array(a[:3]) @ np.array([[c, s], [-s, c]])) + [0.003, 0.0]
    b = [*moved.tolist(), [0.14, -0.13]]
    with pytest.raises(
        PatternError,
        match=r"robots\[1\]\.leds: LEDs \[0, 1, 2\] of 'b' match LEDs \[0, 1, 2\] of 'a'",
    ):
        check_patterns([pattern("a", a), pattern("b", b)], source="r.yaml")


def test_projection_round_trips_through_strong_distortion(tmp_path):
    cal = load_camera(write(tmp_path, "c.yaml", CAM))
    pts = np.random.default_rng(0).uniform([-1.5, -1.2, 0.0], [1.5, 1.6, 0.0], (200, 3))
    px = project_points(cal, pts)
    assert np.abs(backproject_to_plane(cal, px, 0.0) - pts[:, :2]).max() < 1e-9
    # the inversion stays exact where cv2.undistortPoints' default iteration does not
    corner = np.array([[0.0, 0.0], [639.0, 511.0]])
    xy = undistort_pixels(cal, corner)
    back = project_points(
        cal.with_pose(np.zeros(3), np.zeros(3)), np.column_stack([xy, np.ones(2)])
    )
    assert np.abs(back - corner).max() < 1e-8
    foot = footprint_on_plane(cal, 0.0)
    assert len(foot) == 64 and np.all(np.isfinite(foot))
