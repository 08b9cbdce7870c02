"""A run keeps only the pixels its localizer read (the background sample, the windows around
bright spots; the rest 0): `micad localize` replaying them gives the very fixes of the whole
frames (to 1e-9 m), with LED-like strays, soft glints and streaks in view, 8- and 16-bit, at a
small part of the bytes."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from calibration.rig import load_rig
from drivers.camera.frame import Frame
from drivers.camera.frames_folder import FramesWriter, read_frames_index
from drivers.sim.ir_camera import IrCameraModel, IrCameraParams, StrayReflection
from runtime.cli import main
from runtime.localization.blobs import pixels_read

ROOT = Path(__file__).resolve().parents[2]
RIG_PATH = ROOT / "plans" / "rigs" / "lab.yaml"
RIG = load_rig(RIG_PATH)
SETS = [
    (10.0, {"scout-1": (2.2, 1.8, 0.4), "scout-2": (6.5, 4.2, -1.2), "scout-3": (4.2, 3.8, 2.5)}),
    (10.2, {"scout-1": (2.3, 1.8, 0.5), "scout-2": (6.4, 4.2, -1.1), "scout-3": (4.4, 3.7, 2.4)}),
]
#: beside each robot: an LED-like stray, a soft glint, a streak (floor, world m)
STRAYS = [
    StrayReflection((2.35, 1.85, 0.0), 1500.0, 1.0),
    StrayReflection((2.25, 1.75, 0.0), 6000.0, 4.0),
    StrayReflection((6.3, 4.3, 0.0), 4000.0, 1.3, length_px=16.0, angle_rad=0.7),
    StrayReflection((4.3, 3.9, 0.0), 3000.0, 3.0),
]


def write_folders(tmp_path: Path, bit_depth: int) -> tuple[Path, Path]:
    """The same rendered frame sets as whole frames and as the pixels the localizer reads."""
    params = IrCameraParams(bit_depth=bit_depth, stray_reflections=0)
    models = [IrCameraModel(c.calibration, RIG, None, params, STRAYS) for c in RIG.cameras]
    whole, read = tmp_path / "whole", tmp_path / "read"
    rng = np.random.default_rng(bit_depth)
    with FramesWriter(whole) as w_all, FramesWriter(read) as w_read:
        for k, (t, poses) in enumerate(SETS):
            images = [m.render(poses, rng) for m in models]
            for i, (cam, image, mask) in enumerate(zip(RIG.cameras, images, pixels_read(images))):
                frame = Frame(cam.id, t + 0.002 * i, image, k)
                w_all.write(frame, frame_set=k)
                w_read.write(frame, frame_set=k, pixels=mask)
    return whole, read


def localize(folder: Path, capsys) -> list[dict]:
    assert main(["localize", str(RIG_PATH), str(folder), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def folder_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*.png"))


@pytest.mark.parametrize("bit_depth", [8, 16])
def test_replaying_the_read_pixels_gives_the_fixes_of_the_whole_frames(tmp_path, capsys, bit_depth):
    whole, read = write_folders(tmp_path, bit_depth)
    a, b = localize(whole, capsys), localize(read, capsys)
    assert len(a) >= 5 and [(f["robot"], f["t_s"]) for f in a] == [
        (f["robot"], f["t_s"]) for f in b
    ]
    for fa, fb in zip(a, b):
        assert math.hypot(fa["x_m"] - fb["x_m"], fa["y_m"] - fb["y_m"]) <= 1e-9
        assert abs(fa["heading_rad"] - fb["heading_rad"]) <= 1e-9
        assert fa["bound_m"] == pytest.approx(fb["bound_m"], abs=1e-12)
        assert fa["leds"] == fb["leds"] and fa["cameras"] == fb["cameras"]
    assert all(e.get("pixels") == "read" for e in read_frames_index(read))
    assert "pixels" not in read_frames_index(whole)[0]
    assert folder_bytes(read) * 8 < folder_bytes(whole)
