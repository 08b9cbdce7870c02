"""open_camera on real capture paths: a video written by cv2.VideoWriter, an MJPEG stream over
HTTP on 127.0.0.1 (the simulated cameras' server), frames folders; dead, stalled and missing
cameras give one-line errors within the timeout, never a hang."""

from __future__ import annotations

import itertools
import math
import socket
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from calibration.projection import project_points
from calibration.rig import load_rig
from drivers.camera.frame import Frame
from drivers.camera.frames_folder import FramesWriter
from drivers.camera.source import CameraError, CameraTimeout, open_camera, source_kind
from drivers.sim.ir_camera import IrCameraParams, SimCameraFactory
from drivers.sim.mjpeg_server import MjpegServer
from plans.scene import load_scene

ROOT = Path(__file__).resolve().parents[3]
RIG = load_rig(ROOT / "plans" / "rigs" / "lab.yaml")
SCENE = load_scene(ROOT / "plans" / "scenes" / "lab.yaml")
POSES = ((4.3, 3.2, 0.4), (2.0, 1.8, -1.2), (7.5, 4.6, 2.5))


class StaticWorld:
    def __init__(self, robot_poses, object_pose=(0.0, 0.0, 0.0)):
        self.robot_poses, self.object_pose, self.sim_time_s = tuple(robot_poses), object_pose, 0.0

    def ground_truth(self):
        return self


class CountingClock:
    """A clock that is read only at grabs: 100.00, 100.01, ... (s)."""

    def __init__(self):
        self._n = itertools.count()

    def __call__(self) -> float:
        return 100.0 + 0.01 * next(self._n)


def square_video(path: Path, n: int = 12) -> list[float]:
    """A video of a bright square moving right; returns the square's centre column per frame."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 15.0, (160, 120))
    assert writer.isOpened()
    centres = []
    for i in range(n):
        img = np.full((120, 160, 3), 20, np.uint8)
        x = 10 + 8 * i
        img[50:60, x : x + 10] = (255, 255, 255)
        writer.write(img)
        centres.append(x + 4.5)
    writer.release()
    return centres


def bright_centroid_x(image: np.ndarray) -> float:
    w = np.clip(image.astype(float) - 128.0, 0.0, None)
    return float((w.sum(axis=0) * np.arange(image.shape[1])).sum() / w.sum())


def test_a_video_file_is_read_frame_by_frame_in_gray_and_stamped_at_grab(tmp_path):
    video = tmp_path / "squares.avi"
    centres = square_video(video)
    cam = open_camera(
        str(video), "cam-1", clock=CountingClock(), settings={"fps": 15, "latency_s": 0.5}
    )
    frames = []
    with pytest.raises(CameraError, match=r"cam-1 .*end of the video after 12 frames"):
        while True:
            frames.append(cam.read(2.0))
    cam.close()
    assert len(frames) == 12
    assert [f.index for f in frames] == list(range(12))
    assert all(f.image.ndim == 2 and f.image.dtype == np.uint8 for f in frames)
    assert all(b.t_s > a.t_s >= 99.5 for a, b in zip(frames, frames[1:]))
    assert frames[0].t_s < 100.0  # the latency setting moved the stamps back
    for f, c in zip(frames, centres):
        assert bright_centroid_x(f.image) == pytest.approx(c, abs=0.5)


def test_missing_sources_and_bad_settings_are_one_line_camera_errors(tmp_path):
    with pytest.raises(CameraError, match="no such device, video file or frames folder"):
        open_camera("nothing.avi", "cam-1", base_dir=tmp_path)
    with pytest.raises(CameraError, match="source 'sim' needs a simulated world"):
        open_camera("sim", "cam-1")
    video = tmp_path / "v.avi"
    square_video(video, 3)
    with pytest.raises(CameraError, match=r"settings\.zoom: unknown"):
        open_camera("v.avi", "cam-1", base_dir=tmp_path, settings={"zoom": 2})
    (tmp_path / "junk.avi").write_bytes(b"\x00" * 100)
    with pytest.raises(CameraError) as err:
        open_camera(str(tmp_path / "junk.avi"), "cam-9")
    assert "cam-9" in str(err.value) and "cannot be opened" in str(err.value)
    assert "\n" not in str(err.value)
    assert source_kind("0") == ("device", 0)
    assert source_kind("rtsp://10.0.0.7/stream")[0] == "url"


def test_a_frames_folder_replays_one_camera_in_time_order(tmp_path):
    with FramesWriter(tmp_path) as w:
        for t, cam in ((2.0, "cam-1"), (1.0, "cam-1"), (1.5, "cam-2"), (3.0, "cam-1")):
            w.write(Frame(cam, t, np.full((8, 8), int(t * 10), np.uint8), int(t * 10)))
    cam = open_camera(str(tmp_path), "cam-1")
    got = [cam.read(0.1) for _ in range(3)]
    assert [f.t_s for f in got] == [1.0, 2.0, 3.0]
    assert [int(f.image[0, 0]) for f in got] == [10, 20, 30]
    with pytest.raises(CameraError, match="end of the recording"):
        cam.read(0.1)
    with pytest.raises(CameraError, match="no frames of this camera"):
        open_camera(str(tmp_path), "cam-7")


@pytest.fixture
def server():
    factory = SimCameraFactory(StaticWorld(POSES), RIG, SCENE, IrCameraParams(), seed=2)
    srv = MjpegServer(factory).start()
    yield srv
    srv.close()


def test_an_mjpeg_stream_on_loopback_delivers_stamped_frames_of_the_simulated_camera(server):
    cam = open_camera(server.url("cam-2"), "cam-2", clock=time.monotonic)
    try:
        frames = [cam.read(2.0) for _ in range(8)]
    finally:
        cam.close()
    assert all(f.image.shape == (1024, 1280) and f.image.dtype == np.uint8 for f in frames)
    dt = np.diff([f.t_s for f in frames])
    assert np.all(dt > 0)
    # never faster than the rig's 15 fps (a loaded machine may render slower)
    assert np.median(dt) > (1 / 15) * 0.65
    # The LEDs are where the simulation's true camera projects them (JPEG costs a little).
    true = server.factory.true_calibration("cam-2")
    model = server.factory.models["cam-2"]
    leds = model.visible_leds(server.factory.poses(server.factory.truth()))
    pts = leds["world_m"][leds["in_image"] & ~leds["hidden"]]
    assert len(pts) >= 5
    img = np.mean([f.image.astype(float) for f in frames], axis=0)
    for u, v in project_points(true, pts):
        x0, y0 = int(round(u)) - 5, int(round(v)) - 5
        w = np.clip(img[y0 : y0 + 11, x0 : x0 + 11] - 12.0, 0.0, None)
        ys, xs = np.mgrid[y0 : y0 + 11, x0 : x0 + 11]
        cu, cv = (w * xs).sum() / w.sum(), (w * ys).sum() / w.sum()
        assert math.hypot(cu - u, cv - v) < 0.3


def test_a_stream_whose_server_goes_away_is_reopened_once_a_server_is_back(server):
    cam = open_camera(server.url("cam-1"), "cam-1", open_timeout_s=2.0)
    try:
        before = cam.read(2.0)
        port = server.port
        server.close()
        # reads time out (a stall, not a dead camera) while the stream is being reopened
        with pytest.raises(CameraTimeout, match="the stream ended after .* reopening it"):
            for _ in range(100):
                cam.read(1.0)
        assert cam.lost is not None and cam.reopened == 0
        again = MjpegServer(server.factory, port=port).start()
        try:
            frames = []
            for _ in range(30):  # reopening waits 0.25 s, 0.5 s, ... between tries
                try:
                    frames.append(cam.read(1.0))
                except CameraTimeout:
                    continue
                if len(frames) == 5:
                    break
            assert len(frames) == 5
            assert cam.reopened == 1 and cam.lost is None
            assert frames[0].index > before.index and frames[0].t_s > before.t_s
            assert all(f.image.shape == (1024, 1280) for f in frames)
        finally:
            again.close()
    finally:
        cam.close()
    with pytest.raises(CameraError, match="cannot be opened"):  # never opened: an error at once
        open_camera(server.url("cam-1"), "cam-1", open_timeout_s=1.0)


def test_a_stalled_stream_times_out_instead_of_hanging():
    """A server that sends a few frames and then nothing, keeping the connection open."""
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen()
    port = listener.getsockname()[1]
    jpeg = cv2.imencode(".jpg", np.zeros((64, 64), np.uint8))[1].tobytes()
    release = threading.Event()

    def serve():
        conn, _ = listener.accept()
        conn.recv(4096)
        conn.sendall(
            b"HTTP/1.0 200 OK\r\nContent-Type: multipart/x-mixed-replace; boundary=b\r\n\r\n"
        )
        part = b"--b\r\nContent-Type: image/jpeg\r\nContent-Length: %d\r\n\r\n" % len(jpeg)
        for _ in range(20):
            conn.sendall(part + jpeg + b"\r\n")
        release.wait(30.0)
        conn.close()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        cam = open_camera(f"http://127.0.0.1:{port}/cam.mjpg", "cam-x", open_timeout_s=3.0)
        n = 0
        start = time.monotonic()
        with pytest.raises(CameraTimeout, match=r"cam-x .*no frame within 0.5 s"):
            while True:
                cam.read(0.5)
                n += 1
        assert time.monotonic() - start < 0.5 + 0.5 * n + 1.0
        assert n >= 1
        cam.close()
    finally:
        release.set()
        thread.join(5.0)
        listener.close()
