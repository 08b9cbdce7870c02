"""A camera replayed from a frames folder (`cameras record`, or a run's `frames/`).

Frames of the one camera are delivered in time order with the times they were recorded with
(the localizer re-runs on the recorded timeline), as fast as they are read; the end of the
recording is a CameraError.
"""

from __future__ import annotations

from pathlib import Path

from drivers.camera.errors import CameraError
from drivers.camera.frame import Frame
from drivers.camera.frames_folder import FramesError, load_frame, read_frames_index


class FolderSource:
    """Camera `camera_id`'s frames of the frames folder `folder`."""

    def __init__(self, folder: Path, camera_id: str):
        self.camera_id = camera_id
        self.folder = Path(folder)
        self.where = f"camera {camera_id} (frames folder {self.folder})"
        try:
            entries = read_frames_index(self.folder)
        except FramesError as exc:
            raise CameraError(f"camera {camera_id}: {exc}") from None
        mine = [e for e in entries if e["camera"] == camera_id]
        if not mine:
            found = sorted({e["camera"] for e in entries})
            raise CameraError(
                f"{self.where}: no frames of this camera (it holds {found or 'none'})"
            )
        self.entries = sorted(mine, key=lambda e: e["t_s"])
        self._next = 0
        self._closed = False

    def __len__(self) -> int:
        return len(self.entries)

    def read(self, timeout_s: float) -> Frame:
        if self._closed:
            raise CameraError(f"{self.where}: closed")
        if self._next >= len(self.entries):
            raise CameraError(
                f"{self.where}: end of the recording after {len(self.entries)} frames"
            )
        entry = self.entries[self._next]
        self._next += 1
        try:
            return load_frame(self.folder, entry)
        except FramesError as exc:
            raise CameraError(f"camera {self.camera_id}: {exc}") from None

    def close(self) -> None:
        self._closed = True
