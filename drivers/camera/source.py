"""Camera sources behind one function, like pyserial's `serial_for_url`:

    cam = open_camera("http://127.0.0.1:8081/cam-1.mjpg", "cam-1", clock=executive.clock)
    frame = cam.read(timeout_s=1.0)      # the next frame, stamped on `clock` at grab

`source` is what a rig's `source:` says:
- "sim": a simulated IR camera; needs `sim=` (a `drivers.sim.ir_camera.SimCameraFactory`);
- a device index ("0") or path ("/dev/video0"), a URL (RTSP, HTTP MJPEG as IP cameras serve)
  or a video file: OpenCV `cv2.VideoCapture` (`drivers.camera.video_source`);
- a frames folder (has `frames.jsonl`): replayed in time order (`drivers.camera.folder_source`).
Relative paths are relative to `base_dir` (the rig file's folder).

Every read is bounded: no frame within `timeout_s` raises `CameraTimeout` (a stall, or a live
stream being reopened after it ended); a camera that cannot be opened, or a recording that has
ended, raises `CameraError`, one line naming the camera and its source.
"""

from __future__ import annotations

import re
import time
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from drivers.camera.errors import CameraError, CameraTimeout
from drivers.camera.frame import Clock, Frame

__all__ = ["CameraError", "CameraSource", "CameraTimeout", "Clock", "open_camera", "source_kind"]

_DEVICE_INDEX = re.compile(r"^\d+$")


@runtime_checkable
class CameraSource(Protocol):
    camera_id: str

    def read(self, timeout_s: float) -> Frame:
        """The next frame (blocking at most `timeout_s`); CameraTimeout / CameraError."""
        ...

    def close(self) -> None: ...


def source_kind(source: str, base_dir: Path | None = None) -> tuple[str, str | int | Path]:
    """("sim" | "device" | "url" | "folder" | "video", what to open) for a rig's `source`."""
    if source == "sim":
        return "sim", source
    if _DEVICE_INDEX.match(source):
        return "device", int(source)
    if "://" in source:
        return "url", source
    path = Path(source).expanduser()
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    if path.is_dir():
        return "folder", path
    if str(path).startswith("/dev/"):
        return "device", path
    return "video", path


def open_camera(
    source: str,
    camera_id: str,
    *,
    clock: Clock = time.monotonic,
    settings: dict[str, Any] | None = None,
    base_dir: Path | None = None,
    sim: Any = None,
    open_timeout_s: float = 5.0,
) -> CameraSource:
    """Open `source` as camera `camera_id`; frames are stamped on `clock` (seconds).

    `settings` (fps, exposure_us, gain, width, height, ...) are applied through CAP_PROP_* where
    the source supports them (see `video_source.SETTINGS`); `open_timeout_s` bounds opening a
    URL. Raises CameraError (one line) when the camera cannot be opened."""
    if not isinstance(source, str) or not source:
        raise CameraError(f"camera {camera_id}: expected a source string, got {source!r}")
    kind, target = source_kind(source, base_dir)
    if kind == "sim":
        if sim is None:
            raise CameraError(
                f"camera {camera_id}: source 'sim' needs a simulated world (run `micad sim "
                f"SCENE --cameras RIG.yaml` and use the http URL it prints, or give --scene)"
            )
        return sim.open(camera_id, clock)
    if kind == "folder":
        from drivers.camera.folder_source import FolderSource

        return FolderSource(Path(target), camera_id)
    from drivers.camera.video_source import VideoSource

    if kind == "video" and not Path(target).is_file():
        raise CameraError(
            f"camera {camera_id}: source {source}: no such device, video file or frames folder"
        )
    return VideoSource.open(
        target,
        camera_id,
        kind=kind,
        clock=clock,
        settings=settings or {},
        open_timeout_s=open_timeout_s,
        description=source,
    )
