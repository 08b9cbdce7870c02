"""Cameras given to a run are checked like files: a frame of another size than its camera's
`image_size` arriving mid-run makes that camera dead (reported once, skipped; the others go
on), and a camera source that cannot be opened (a missing video file, a frames folder of
images of another size) is refused in one line, exit 2, before the run makes its run folder
and before any robot is contacted."""

from __future__ import annotations

import asyncio
import logging
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from test_led_localizer import POSES, RIG, RenderedCamera, render_set

from runtime.cli import main
from runtime.localization.led_localizer import LedLocalizer

ROOT = Path(__file__).resolve().parents[2]


def test_a_frame_of_another_size_mid_run_makes_its_camera_dead_once_and_is_skipped(caplog):
    frames = render_set(POSES)
    cams = {cid: RenderedCamera(cid, f.image, time.monotonic) for cid, f in frames.items()}
    loc = LedLocalizer(RIG, list(cams.values()), fix_timeout_s=2.0, grace_s=0.15)
    try:
        first = asyncio.run(loc.fix("scout-1", time.monotonic()))
        assert first is not None and "cam-1" in loc.latest.views
        cams["cam-1"].image = np.zeros((512, 640), np.uint8)  # the camera switches mode
        with caplog.at_level(logging.WARNING):
            results = []
            for _ in range(3):
                asyncio.run(loc.fix("scout-2", time.monotonic() + 0.1))
                results.append(loc.latest)
        w, h = RIG.camera("cam-1").calibration.image_size
        for result in results:
            assert "cam-1" not in result.views and set(result.views)  # the others go on
            assert f"is 640x512 px, expected {w}x{h} px (image_size of" in result.missing["cam-1"]
        assert results[-1].fixes.get("scout-2") is not None
        reports = [r for r in caplog.records if "640x512" in r.getMessage()]
        assert len([r for r in reports if r.name == "micad.localizer"]) == 1
        assert len([r for r in reports if r.name == "micad.camera"]) == 1
    finally:
        loc.close()
        for c in cams.values():
            c.close()


def real_fleet(tmp: Path) -> Path:
    """Three Scouts at loopback ports nothing listens on: contacting one would fail the run
    with exit 3, so exit 2 says the rig was refused first."""
    fleet = yaml.safe_load((ROOT / "plans/fleets/lab-example.yaml").read_text())
    fleet.pop("rig")
    path = tmp / "fleet.yaml"
    path.write_text(yaml.safe_dump(fleet, sort_keys=False))
    return path


def rig_with_sources(tmp: Path, source: str) -> Path:
    rig = yaml.safe_load((ROOT / "plans/rigs/open.yaml").read_text())
    for cam in rig["cameras"]:
        cam["calibration"] = str(ROOT / "plans/rigs" / cam["calibration"])
        cam["source"] = source
    if "beacons" in rig:
        rig["beacons"] = str(ROOT / "plans/rigs" / rig["beacons"])
    path = tmp / "rig.yaml"
    path.write_text(yaml.safe_dump(rig, sort_keys=False))
    return path


def frames_of_size(tmp: Path, width: int, height: int) -> Path:
    folder = tmp / "recorded"
    for cam in ("cam-1", "cam-2"):
        (folder / cam).mkdir(parents=True)
        cv2.imwrite(str(folder / cam / "000000.png"), np.zeros((height, width), np.uint8))
    (folder / "frames.jsonl").write_text(
        "".join(
            f'{{"camera": "{cam}", "t_s": 1.0, "file": "{cam}/000000.png"}}\n'
            for cam in ("cam-1", "cam-2")
        )
    )
    return folder


@pytest.mark.parametrize("what", ["a missing video file", "frames of another size"])
def test_a_camera_source_that_cannot_be_opened_is_refused_before_the_run_folder(
    what, tmp_path, capsys
):
    if what == "a missing video file":
        source, expected = "missing.mp4", "camera cam-1: source missing.mp4: no such device"
    else:
        source = str(frames_of_size(tmp_path, 640, 512))
        expected = "image is 640x512 px, expected 1280x1024 px (the image_size of"
    rig = rig_with_sources(tmp_path, source)
    runs = tmp_path / "runs"
    argv = ["run", str(ROOT / "plans/examples/open.yaml"), "--fleet", str(real_fleet(tmp_path))]
    status = main([*argv, "--rig", str(rig), "--runs-dir", str(runs)])
    err = capsys.readouterr().err.strip()
    assert status == 2 and "\n" not in err and expected in err, err
    assert not runs.exists() or not any(runs.iterdir())
