"""FrameGrabber: the first frame after a time, waited for on a condition; simulated cameras are
read only on demand; a stalled or dead camera is reported once and never waited on forever."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from calibration.rig import load_rig
from drivers.camera.frame import Frame
from drivers.camera.frames_folder import FramesWriter
from drivers.camera.grabber import FrameGrabber, clock_offset_s
from drivers.camera.source import CameraTimeout, open_camera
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


class ListedSource:
    """A camera delivering the given frames at once, then stalling (a test source)."""

    camera_id, on_demand = "cam-1", False

    def __init__(self, frames):
        self.frames = list(frames)

    def read(self, timeout_s):
        if self.frames:
            return self.frames.pop(0)
        time.sleep(timeout_s)
        raise CameraTimeout("cam-1: no frame")

    def close(self):
        self.frames = []


PERIOD_S = 1.0 / 15.0


def frames_on_a_clock(late: dict[int, float], n: int = 8):
    """`n` frames of a 15 fps camera (2 ms of stamp jitter), frame k stamped `late[k]` s late."""
    rng = np.random.default_rng(4)
    return [
        Frame("cam-1", 10.0 + k * PERIOD_S + rng.normal(0, 0.002) + late.get(k, 0.0), None, k)
        for k in range(n)
    ]


def test_a_frame_stamped_off_its_cameras_frame_clock_is_not_returned():
    frames = frames_on_a_clock({5: 0.040})  # stamped on arrival, 40 ms after its exposure
    since = frames[4].t_s + 0.01  # the robots stopped after frame 4 and before frame 5's stamp
    with FrameGrabber(ListedSource(frames), read_timeout_s=0.2, period_s=PERIOD_S) as g:
        got = g.frame_after(since, timeout_s=2.0)
        assert got is not None and got.index == 6  # exposed after since: frame 5 was not
        assert g.off_clock == 1
        assert g.frame_after(frames[2].t_s, timeout_s=1.0).index == 2  # on the clock: returned
    # without the camera's period the late frame would have been taken for one after `since`
    with FrameGrabber(ListedSource(frames), read_timeout_s=0.2) as g:
        assert g.frame_after(since, timeout_s=2.0).index == 5


def test_clock_offset_follows_the_majority_of_stamps():
    stamps = [k * PERIOD_S for k in range(7)] + [3 * PERIOD_S + 0.04]
    assert abs(clock_offset_s(stamps[3], stamps, PERIOD_S)) < 1e-9
    # 40 ms late on a 66.7 ms clock: 26.7 ms early for the next tick
    assert clock_offset_s(stamps[-1], stamps, PERIOD_S) == pytest.approx(0.04 - PERIOD_S)


def test_a_camera_whose_clock_jumps_is_trusted_again_once_most_kept_frames_are_on_the_new_one():
    shift = 0.3 * PERIOD_S  # the camera restarted: from frame 8 on its ticks are 20 ms later
    frames = frames_on_a_clock({k: shift for k in range(8, 16)}, n=16)
    with FrameGrabber(ListedSource(frames), keep=8, read_timeout_s=0.2, period_s=PERIOD_S) as g:
        got = g.frame_after(frames[8].t_s, timeout_s=2.0)
        # frames 8-11 are judged against a majority of the old clock; frame 12 is the 5th of 9
        assert got is not None and got.index == 12
        assert g.off_clock == 4
