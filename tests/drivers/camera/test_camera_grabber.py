"""FrameGrabber: the first frame after a time, waited for on a condition; simulated cameras are
read only on demand; a stalled or dead camera is reported once and never waited on forever."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from calibration.rig import load_rig
from drivers.camera.frame import Frame
from drivers.camera.frames_folder import FramesWriter
from drivers.camera.grabber import FrameGrabber
from drivers.camera.source import open_camera
from drivers.sim.ir_camera import SimCameraFactory

ROOT = Path(__file__).resolve().parents[3]
RIG = load_rig(ROOT / "plans" / "rigs" / "lab.yaml")


class StaticWorld:
    robot_poses, object_pose, sim_time_s = ((4.3, 3.2, 0.4),), (0.0, 0.0, 0.0), 0.0

    def ground_truth(self):
        return self


class SwitchClock:
    """Wall time while running; stands still (a camera that stopped delivering) otherwise."""

    def __init__(self):
        self.running = False
        self.stopped_at = time.monotonic()

    def __call__(self) -> float:
        return time.monotonic() if self.running else self.stopped_at


def test_a_simulated_camera_is_rendered_only_while_someone_waits_for_a_frame():
    cam = SimCameraFactory(StaticWorld(), RIG, None).open("cam-1", time.monotonic)
    with FrameGrabber(cam, read_timeout_s=1.0) as grabber:
        assert grabber.on_demand and grabber.frames_read == 0
        since = time.monotonic()
        frame = grabber.frame_after(since, timeout_s=1.0)
        assert frame is not None and frame.t_s >= since and frame.camera == "cam-1"
        assert frame.t_s - since < 1.0 / 15.0 + 0.02  # the next tick of a 15 fps camera
        read = grabber.frames_read
        assert read <= 2
        later = grabber.frame_after(frame.t_s + 0.001, timeout_s=1.0)
        assert later is not None and later.index > frame.index
        assert grabber.failed is None


def test_a_dead_camera_is_reported_once_and_not_waited_on(tmp_path):
    with FramesWriter(tmp_path) as w:
        for i in range(6):
            w.write(Frame("cam-1", float(i), np.full((4, 4), i, np.uint8), i))
    reports = []
    grabber = FrameGrabber(open_camera(str(tmp_path), "cam-1"), keep=3, on_failed=reports.append)
    with grabber:
        start = time.monotonic()
        assert grabber.frame_after(99.0, timeout_s=5.0) is None  # returns as the camera dies
        assert time.monotonic() - start < 2.0
        assert grabber.dead and "end of the recording" in grabber.failed
        assert len(reports) == 1 and reports[0] == grabber.failed
        kept = grabber.frame_after(3.5, timeout_s=0.1)
        assert kept is not None and kept.t_s == 4.0  # the last 3 frames are kept
        assert grabber.frame_after(0.0, timeout_s=0.1).t_s == 3.0


def test_a_stalled_camera_is_reported_once_and_recovers():
    clock = SwitchClock()
    cam = SimCameraFactory(StaticWorld(), RIG, None).open("cam-2", clock)
    reports = []
    with FrameGrabber(cam, read_timeout_s=0.1, on_failed=reports.append) as grabber:
        start = time.monotonic()
        assert grabber.frame_after(0.0, timeout_s=0.45) is None
        assert time.monotonic() - start < 0.7
        assert "no frame within 0.1 s (stalled)" in grabber.failed
        assert len(reports) == 1  # several timeouts, one report
        assert not grabber.dead
        clock.running = True
        frame = grabber.frame_after(0.0, timeout_s=2.0)
        assert frame is not None
        assert grabber.failed is None
