"""`micad cameras preview|record` and `micad sim --cameras`: real frames from simulated cameras
through the same paths as real ones; bad rigs and cameras are one line with exit status 2."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from calibration.rig import load_rig
from drivers.camera.frames_folder import frame_sets, load_frame, read_frames_index
from drivers.camera.source import open_camera
from runtime.cli import main
from runtime.commands.cameras import FRAME_BORDER_PX
from runtime.localization.blobs import detect_blobs

ROOT = Path(__file__).resolve().parents[3]
RIG = ROOT / "plans" / "rigs" / "lab.yaml"
SCENE = ROOT / "plans" / "scenes" / "lab.yaml"


def test_preview_writes_a_marked_frame_per_camera_and_the_rig_map(tmp_path, capsys):
    out = tmp_path / "preview"
    assert main(["cameras", "preview", str(RIG), "--scene", str(SCENE), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    for cam in ("cam-1", "cam-2", "cam-3"):
        img = cv2.imread(str(out / f"{cam}.png"))
        left, top, right, bottom = FRAME_BORDER_PX  # the frame inside a border with pixel axes
        assert img is not None and img.shape[1] == 1280 + left + right
        assert img.shape[0] > 1024 + top + bottom  # + the band
        assert f"{cam}: 1280x1024 uint8" in text
    # the three robots stand at the lab's starts, all under cam-1: 15 LEDs
    line = next(x for x in text.splitlines() if x.startswith("cam-1:"))
    assert int(line.split(", ")[1].split()[0]) >= 15
    rig_map = cv2.imread(str(out / "rig-map.png"))
    assert rig_map is not None and rig_map.shape[0] > 800 and rig_map.shape[1] > 1400


def test_record_writes_a_frames_folder_of_all_cameras_in_frame_sets(tmp_path, capsys):
    out = tmp_path / "frames"
    code = main(
        ["cameras", "record", str(RIG), "--scene", str(SCENE), "--seconds", "2", "-o", str(out)]
    )
    assert code == 0
    entries = read_frames_index(out)
    cams = {e["camera"] for e in entries}
    assert cams == {"cam-1", "cam-2", "cam-3"}
    assert all(sum(e["camera"] == c for e in entries) >= 2 for c in cams)
    sets = frame_sets(entries, 1.0 / 15.0)
    assert any(len(s) == 3 for s in sets)  # the cameras share a trigger
    image = load_frame(out, entries[0]).image
    assert image.shape == (1024, 1280)
    cam1 = [e for e in entries if e["camera"] == "cam-1"][0]
    assert len(detect_blobs(load_frame(out, cam1).image)) >= 15
    assert "cam-1:" in capsys.readouterr().out


def _rig_copy(tmp_path: Path, edit) -> Path:
    shutil.copytree(RIG.parent / "lab", tmp_path / "lab")
    data = yaml.safe_load(RIG.read_text())
    edit(data)
    path = tmp_path / "rig.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _no_calibration(d):
    d["cameras"][1]["calibration"] = "lab/nope.yaml"


def _dead_camera(d):
    d["cameras"][0]["source"] = "http://127.0.0.1:9/cam-1.mjpg"  # discard port: refused


def _missing_video(d):
    d["cameras"][2]["source"] = "recordings/missing.avi"


@pytest.mark.parametrize(
    "edit,expected",
    [
        (_no_calibration, "cameras[1].calibration: calibration file lab/nope.yaml not found"),
        (_dead_camera, "camera cam-1 (http://127.0.0.1:9/cam-1.mjpg): cannot be opened"),
        (_missing_video, "camera cam-3: source recordings/missing.avi: no such device"),
    ],
    ids=["missing-calibration", "camera-cannot-be-opened", "no-such-video"],
)
def test_bad_rigs_and_cameras_are_one_line_with_exit_2(tmp_path, capsys, edit, expected):
    rig = _rig_copy(tmp_path, edit)
    code = main(["cameras", "preview", str(rig), "--scene", str(SCENE), "-o", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2
    assert expected in err and err.count("\n") == 1, err


def test_sim_cameras_without_a_world_say_how_to_get_one(tmp_path, capsys):
    code = main(["cameras", "record", str(RIG), "--seconds", "1", "-o", str(tmp_path / "f")])
    err = capsys.readouterr().err
    assert code == 2 and "need a simulated world" in err and err.count("\n") == 1
    (tmp_path / "broken.yaml").write_text("format: micad-rig/1\ncameras: [\n")
    assert main(["cameras", "preview", str(tmp_path / "broken.yaml")]) == 2
    assert "not valid YAML" in capsys.readouterr().err


def test_micad_sim_serves_each_camera_as_an_mjpeg_stream_that_opencv_opens(tmp_path):
    served_rig = tmp_path / "served" / "rig.yaml"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "runtime.cli",
            "sim",
            str(SCENE),
            "--cameras",
            str(RIG),
            "--base-port",
            "0",
            "--camera-port",
            "0",
            "--write-rig",
            str(served_rig),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    try:
        urls = {}
        for line in proc.stdout:
            if line.startswith("cam-"):
                cam, url = line.split()[:2]
                urls[cam] = url
            if line.startswith("scene "):
                break
        assert sorted(urls) == ["cam-1", "cam-2", "cam-3"]
        # the rig written for `micad run --rig` names the streams, with the key to the places
        # kept for the run (one key for the server, never printed), and the same calibrations
        served, shipped = load_rig(served_rig), load_rig(RIG)
        keyed = {c.id: c.source.partition("?key=") for c in served.cameras}
        assert {cid: url for cid, (url, _, _) in keyed.items()} == urls
        keys = {key for _, _, key in keyed.values()}
        assert len(keys) == 1 and len(keys.pop()) >= 20
        for a, b in zip(served.cameras, shipped.cameras):
            assert a.calibration_path.parent == served_rig.parent
            assert np.allclose(a.calibration.camera_matrix, b.calibration.camera_matrix)
            assert np.allclose(a.calibration.tvec, b.calibration.tvec)
            assert a.mount == b.mount and a.settings == b.settings
        assert all(u.startswith("http://127.0.0.1:") and u.endswith(".mjpg") for u in urls.values())
        cam = open_camera(urls["cam-1"], "cam-1")
        try:
            frames = [cam.read(3.0) for _ in range(3)]
        finally:
            cam.close()
        assert frames[2].t_s > frames[1].t_s > frames[0].t_s
        assert len(detect_blobs(frames[-1].image)) >= 15  # the three robots at their starts
    finally:
        proc.terminate()
        proc.wait(10)
