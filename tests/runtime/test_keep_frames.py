"""Which frame sets a run keeps on disk (`micad run --keep-frames all|fixes|none`), the run that
the disk cannot hold refused before it starts, and frames given up (said once) when the disk runs
low while the recording goes on: real frame sets of the lab rig through the real localizer."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from calibration.rig import load_rig
from drivers.camera.frame import Frame
from drivers.camera.frames_folder import read_frames_index
from drivers.sim.ir_camera import IrCameraModel, IrCameraParams
from plans.plan import load_plan
from runtime.arguments import UsageError
from runtime.localization.led_localizer import localize_frame_set
from runtime.records import camera_views
from runtime.records.camera_views import CameraViewLog, check_free_disk, frames_need_bytes
from runtime.records.recorder import Recorder

ROOT = Path(__file__).resolve().parents[2]
RIG = load_rig(ROOT / "plans" / "rigs" / "lab.yaml")
CAM = RIG.cameras[0]
POSES = {"scout-1": (2.1, 2.0, 0.4), "scout-2": (2.7, 1.6, 2.0), "scout-3": (1.5, 2.5, -1.0)}


def frame_set(t_s: float, poses):
    """The localizer's result on cam-1's frame of `poses` (no robot: a set without a fix)."""
    model = IrCameraModel(CAM.calibration, RIG, None, IrCameraParams(stray_reflections=0))
    image = model.render(poses, np.random.default_rng(int(t_s)))
    return localize_frame_set(RIG, {CAM.id: Frame(CAM.id, t_s, image)})


def record(tmp_path: Path, keep: str, results) -> tuple[CameraViewLog, Path]:
    recorder = Recorder(tmp_path / "recording.rrd", run_name="t", robot_ids=sorted(POSES))
    views = CameraViewLog(recorder, tmp_path / "frames", keep)
    for r in results:
        views(r)
    views.close()
    recorder.close()
    return views, tmp_path / "frames"


@pytest.fixture(scope="module")
def results():
    with_fix, without = frame_set(1.0, POSES), frame_set(2.0, {})
    assert sorted(with_fix.fixes) == sorted(POSES) and not without.fixes
    return [with_fix, without]


@pytest.mark.parametrize(("keep", "sets"), [("all", [1.0, 2.0]), ("fixes", [1.0]), ("none", [])])
def test_keep_frames_writes_the_chosen_sets_and_records_every_set(tmp_path, results, keep, sets):
    views, frames = record(tmp_path, keep, results)
    assert views.recorded == 2  # the recording has every set, whatever is kept on disk
    if not sets:
        assert not frames.exists()
        return
    kept = sorted(e["set"] / 1e6 for e in read_frames_index(frames))
    assert kept == sets


def test_frames_stop_once_when_the_disk_runs_low_and_the_recording_goes_on(
    tmp_path, results, monkeypatch, caplog
):
    free = shutil.disk_usage(tmp_path).free
    monkeypatch.setattr(camera_views, "LOW_DISK_BYTES", free + 10**12)
    views, frames = record(tmp_path, "all", results + results)
    assert views.disk_low and views.recorded == 4
    assert not frames.exists()
    said = [r for r in caplog.records if "disk low" in r.getMessage()]
    assert len(said) == 1
    assert (tmp_path / "recording.rrd").stat().st_size > 0


def test_a_run_the_disk_cannot_hold_is_refused_naming_what_it_needs(tmp_path, monkeypatch):
    plan = load_plan(ROOT / "plans" / "examples" / "lab.yaml")
    check_free_disk(tmp_path / "runs", plan, RIG, "all")  # this disk holds it
    free = shutil.disk_usage(tmp_path).free
    monkeypatch.setattr(camera_views, "LOW_DISK_BYTES", free)
    with pytest.raises(UsageError, match=r"MB free, but this run needs about .* --keep-frames"):
        check_free_disk(tmp_path / "runs", plan, RIG, "all")


def test_keeping_no_frames_needs_less_disk():
    sizes = [(1280, 1024)] * 3
    assert frames_need_bytes(30, sizes, "none") < frames_need_bytes(30, sizes, "all")
