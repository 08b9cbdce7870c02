"""The simulated cameras' MJPEG server under many readers: one render per camera shared by all
its readers, at most `max_readers` served (503 beyond), a reader that stops reading dropped
without holding the others back, memory bounded whatever the crowd."""

from __future__ import annotations

import os
import threading
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from calibration.rig import load_rig
from drivers.camera.source import open_camera
from drivers.sim.ir_camera import IrCameraParams, SimCameraFactory
from drivers.sim.mjpeg_server import CONTROLLER_PLACES, MjpegServer
from plans.scene import load_scene
from runtime.cli import main
from tests.tools.mjpeg_readers import ReaderCrowd

ROOT = Path(__file__).resolve().parents[3]
RIG = load_rig(ROOT / "plans" / "rigs" / "lab.yaml")
SCENE = load_scene(ROOT / "plans" / "scenes" / "lab.yaml")
POSES = ((4.3, 3.2, 0.4), (2.0, 1.8, -1.2), (7.5, 4.6, 2.5))
#: A served reader may miss this share of its camera's frames (a handler thread descheduled on a
#: loaded machine); a reader rendering its own copy, or held back by others, misses far more.
MISSED_SHARE = 0.1


class StaticWorld:
    def __init__(self, robot_poses, object_pose=(0.0, 0.0, 0.0)):
        self.robot_poses, self.object_pose, self.sim_time_s = tuple(robot_poses), object_pose, 0.0

    def ground_truth(self):
        return self


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def make_server(**kwargs) -> MjpegServer:
    factory = SimCameraFactory(StaticWorld(POSES), RIG, SCENE, IrCameraParams(), seed=2)
    return MjpegServer(factory, **kwargs).start()


def contiguous_share(frames: list[int]) -> float:
    """The share of the camera's frames from a reader's first to its last that it received."""
    return len(frames) / (frames[-1] - frames[0] + 1)


def test_two_hundred_readers_at_once_get_the_cap_served_and_the_rest_503():
    cap = 8
    server = make_server(max_readers=cap)
    before_mb, threads_before = rss_mb(), threading.active_count()
    try:
        crowd = ReaderCrowd(server.host, server.port)
        crowd.add("cam-1", 200)
        with crowd:
            assert crowd.wait(lambda c: c.answered() == 200, timeout_s=60)
            assert crowd.answered(200) == cap
            assert crowd.answered(503) == 200 - cap
            # the served readers keep receiving: 45 frames each (3 s of the camera's 15 fps)
            assert crowd.wait(lambda c: all(len(r.frames) >= 45 for r in c.served()), timeout_s=60)
            served = crowd.served()
            assert len(served) == cap
            broadcast = server.broadcasts["cam-1"]
            with crowd.cond:
                shares = [contiguous_share(r.frames) for r in served]
            assert min(shares) >= 1 - MISSED_SHARE, shares
            # one render for all: the camera published about as many frames as each reader got
            assert broadcast.published <= max(len(r.frames) for r in served) + 10
            assert broadcast.readers == cap and broadcast.refused == 200 - cap
            # bounded: one handler thread per served reader, one frame kept per camera
            assert threading.active_count() <= threads_before + cap + 4
            assert rss_mb() - before_mb < 150
    finally:
        server.close()


def test_the_controllers_readers_get_in_while_a_crowd_holds_every_open_place():
    """A run opens its cameras (and reopens a dropped one) through the URLs with the server's
    key: places kept beyond the cap. A wrong key, or no key, is one of the crowd."""
    cap = 3
    server = make_server(max_readers=cap)
    try:
        crowd = ReaderCrowd(server.host, server.port)
        crowd.add("cam-1", cap + 5)
        with crowd:
            assert crowd.wait(lambda c: c.answered() == cap + 5, timeout_s=60)
            assert crowd.answered(200) == cap
            kept = crowd.add("cam-1", CONTROLLER_PLACES - 1, query=f"key={server.key}")
            (wrong,) = crowd.add("cam-1", query="key=" + "x" * len(server.key))
            assert crowd.wait(lambda c: c.answered() == cap + 5 + CONTROLLER_PLACES, timeout_s=60)
            assert [r.status for r in kept] == [200] * (CONTROLLER_PLACES - 1)
            assert wrong.status == 503
            # the last kept place, as the run takes it: OpenCV through open_camera
            source = open_camera(server.controller_url("cam-1"), "cam-1", open_timeout_s=10.0)
            try:
                assert source.read(timeout_s=10.0).image.shape == (1024, 1280)
                # every place taken, kept ones too: the next keyed reader is refused like any
                # other (asked while the source holds its place, not after it lets it go)
                (late,) = crowd.add("cam-1", query=f"key={server.key}")
                assert crowd.wait(lambda c: late.status is not None, timeout_s=60)
                assert late.status == 503
            finally:
                source.close()
            assert crowd.wait(lambda c: all(len(r.frames) >= 5 for r in kept), timeout_s=60)
        index = urllib.request.urlopen(f"http://{server.host}:{server.port}/", timeout=10)
        assert server.key not in index.read().decode()  # the key is for the rig file alone
    finally:
        server.close()


def test_a_reader_that_stops_reading_is_dropped_and_the_others_keep_the_cameras_rate():
    server = make_server(max_readers=3, slow_reader_s=0.5)
    try:
        crowd = ReaderCrowd(server.host, server.port)
        (steady,) = crowd.add("cam-2", 1)
        (stuck,) = crowd.add("cam-2", 1, reads=False)
        with crowd:
            assert crowd.wait(lambda c: stuck.status == 200 and len(steady.frames) > 0, 30)
            assert crowd.wait(lambda c: server.dropped_slow == 1, timeout_s=60)
            assert server.broadcasts["cam-2"].readers == 1  # its place is free again
            n = len(steady.frames)
            assert crowd.wait(lambda c: len(steady.frames) >= n + 30, timeout_s=60)
            with crowd.cond:
                assert contiguous_share(steady.frames) >= 1 - MISSED_SHARE
            assert not steady.closed
    finally:
        server.close()


def test_a_single_frame_beyond_the_cap_is_503_and_the_index_counts_the_readers():
    server = make_server(max_readers=1)
    try:
        crowd = ReaderCrowd(server.host, server.port)
        (reader,) = crowd.add("cam-3", 1)
        with crowd:
            assert crowd.wait(lambda c: len(reader.frames) > 0, timeout_s=30)
            with pytest.raises(urllib.error.HTTPError) as refused:
                urllib.request.urlopen(f"http://{server.host}:{server.port}/cam-3.jpg", timeout=10)
            assert refused.value.code == 503
            assert refused.value.headers["Retry-After"]
            assert b"at most 1 readers" in refused.value.read()
            index = urllib.request.urlopen(server.url("cam-3").rsplit("/", 1)[0] + "/", timeout=10)
            lines = index.read().decode().splitlines()
            assert any(line.startswith("cam-3 ") and line.endswith("readers 1/1") for line in lines)
            jpg = urllib.request.urlopen(server.url("cam-1").replace(".mjpg", ".jpg"), timeout=10)
            assert jpg.read(2) == b"\xff\xd8"  # another camera's place is its own
    finally:
        server.close()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--camera-readers", "0"], "--camera-readers: expected readers in [1, 1000], got 0"),
        (["--camera-readers", "5000"], "--camera-readers: expected readers in [1, 1000], got 5000"),
    ],
)
def test_camera_readers_out_of_range_is_a_usage_error(args, message, capsys):
    scene, rig = str(ROOT / "plans/scenes/lab.yaml"), str(ROOT / "plans/rigs/lab.yaml")
    try:
        code = main(["sim", scene, "--cameras", rig, *args])
    except SystemExit as exc:  # argparse refuses the value itself
        code = exc.code
    assert code == 2
    assert message in capsys.readouterr().err


def test_camera_readers_without_cameras_is_a_usage_error(capsys):
    assert main(["sim", str(ROOT / "plans/scenes/lab.yaml"), "--camera-readers", "4"]) == 2
    assert "--camera-readers needs --cameras" in capsys.readouterr().err
