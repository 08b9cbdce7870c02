"""`micad localize RIG.yaml FRAMES_DIR [--json]` on a frames folder written from rendered frames:
one fix per robot found per frame set, the JSON shape, the table, and bad input as one line with
exit status 2."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from calibration.rig import load_rig
from drivers.camera.frame import Frame
from drivers.camera.frames_folder import FramesWriter
from drivers.sim.ir_camera import IrCameraParams, render_ir_image
from runtime.cli import main

ROOT = Path(__file__).resolve().parents[2]
RIG_PATH = ROOT / "plans" / "rigs" / "lab.yaml"
RIG = load_rig(RIG_PATH)
PARAMS = IrCameraParams(bit_depth=16, stray_reflections=0, seed=2)
#: two frame sets; scout-3 is out of sight in the second (under no camera: off the floor)
SETS = [
    (10.0, {"scout-1": (2.2, 1.8, 0.4), "scout-2": (6.5, 4.2, -1.2), "scout-3": (10.2, 5.8, 2.5)}),
    (10.2, {"scout-1": (2.3, 1.8, 0.5), "scout-2": (6.4, 4.2, -1.1), "scout-3": (30.0, 30.0, 0.0)}),
]


@pytest.fixture(scope="module")
def frames_dir(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("frames")
    rng = np.random.default_rng(0)
    with FramesWriter(folder) as writer:
        for k, (t, poses) in enumerate(SETS):
            for i, cam in enumerate(RIG.cameras):
                image = render_ir_image(cam.calibration, RIG, poses, None, PARAMS, rng)
                writer.write(Frame(cam.id, t + 0.002 * i, image, k))
    return folder


def test_json_lists_one_fix_per_robot_found_per_frame_set(frames_dir, capsys):
    assert main(["localize", str(RIG_PATH), str(frames_dir), "--json"]) == 0
    fixes = json.loads(capsys.readouterr().out)
    assert [(f["robot"], round(f["t_s"], 3)) for f in fixes] == [
        ("scout-1", 10.0),
        ("scout-2", 10.002),
        ("scout-3", 10.004),
        ("scout-1", 10.2),
        ("scout-2", 10.202),
    ]
    keys = {"t_s", "robot", "x_m", "y_m", "heading_rad", "bound_m", "leds", "cameras"}
    truth = {(round(t, 1), rid): pose for t, poses in SETS for rid, pose in poses.items()}
    for f in fixes:
        assert set(f) == keys
        x, y, th = truth[(round(f["t_s"], 1), f["robot"])]
        # the shipped camera files record no floor error: the bound assumes a calibration's
        # typical one, and the cameras here are exactly their files
        assert math.hypot(f["x_m"] - x, f["y_m"] - y) < min(f["bound_m"], 0.001)
        assert abs(f["heading_rad"] - th) < 0.01
        assert f["leds"] == 5 and f["cameras"] and all(c.startswith("cam-") for c in f["cameras"])


def test_the_table_names_every_fix(frames_dir, capsys):
    assert main(["localize", str(RIG_PATH), str(frames_dir)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split()[:3] == ["t_s", "robot", "x_m"]
    assert len(out) == 1 + 5 + 1 and out[-1].startswith("5 fixes of 3 robots")


@pytest.mark.parametrize("what", ["no rig", "no folder", "bad index", "unknown camera"])
def test_bad_rig_or_frames_is_one_line_and_exit_2(what, frames_dir, tmp_path, capsys):
    rig, folder = RIG_PATH, frames_dir
    if what == "no rig":
        rig = tmp_path / "missing.yaml"
    elif what == "no folder":
        folder = tmp_path / "nothing-here"
    elif what == "bad index":
        folder = tmp_path / "bad"
        folder.mkdir()
        (folder / "frames.jsonl").write_text('{"camera": "cam-1", "t_s": "soon"}\n')
    else:
        folder = tmp_path / "other"
        with FramesWriter(folder) as w:
            w.write(Frame("cam-7", 1.0, np.zeros((8, 8), np.uint8)))
    assert main(["localize", str(rig), str(folder), "--json"]) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert out == ""
    assert len(lines) == 1, err
    assert {"no rig": "missing.yaml", "no folder": "nothing-here", "bad index": "frames.jsonl",
            "unknown camera": "cam-7"}[what] in lines[0]  # fmt: skip


def test_a_replay_names_a_camera_that_moved_once(tmp_path, capsys):
    """cam-2 rolled 1 deg after its calibration (the rig's beacons show it): the replay says so
    once, in the line a run prints, and takes no fix from it."""
    from drivers.sim.camera_bump import bumped_calibration

    rng = np.random.default_rng(1)
    with FramesWriter(tmp_path) as writer:
        for k, (t, poses) in enumerate(SETS):
            for i, cam in enumerate(RIG.cameras):
                true = cam.calibration
                if cam.id == "cam-2":
                    true = bumped_calibration(true, math.radians(1.0), 0.0)
                image = render_ir_image(true, RIG, poses, None, PARAMS, rng)
                writer.write(Frame(cam.id, t + 0.002 * i, image, k))
    assert main(["localize", str(RIG_PATH), str(tmp_path), "--json"]) == 0
    out = capsys.readouterr()
    (line,) = out.err.splitlines()
    assert line.startswith("cam-2 moved since its calibration: beacons ")
    assert all("cam-2" not in f["cameras"] for f in json.loads(out.out))


def test_a_replay_of_cameras_where_their_files_say_names_none_moved(frames_dir, capsys):
    assert main(["localize", str(RIG_PATH), str(frames_dir), "--json"]) == 0
    assert "moved" not in capsys.readouterr().err
