"""A camera source whose frames must have its calibration's `image_size`.

The localizer maps pixels through the camera's calibration, which holds for images of the size
it was measured at only: a frame of another size (a camera switched to another mode, another
camera on its URL) would give wrong fixes without a word. `SizedSource.read` raises CameraError
on such a frame, so the camera's grabber reports it dead, once, and the localizer skips it.
"""

from __future__ import annotations

from typing import Any

from drivers.camera.frame import Frame
from drivers.camera.source import CameraError, CameraSource


class SizedSource:
    """`source` whose frames are checked to be `size` (width, height px); `whose` names where
    the size comes from (e.g. the camera file)."""

    def __init__(self, source: CameraSource, size: tuple[int, int], whose: str):
        self.source = source
        self.camera_id = source.camera_id
        self.size = (int(size[0]), int(size[1]))
        self.whose = whose
        self.on_demand = bool(getattr(source, "on_demand", False))

    def read(self, timeout_s: float) -> Frame:
        frame = self.source.read(timeout_s)
        h, w = frame.image.shape[:2]
        if (w, h) != self.size:
            raise CameraError(
                f"camera {self.camera_id}: frame {frame.index} is {w}x{h} px, expected "
                f"{self.size[0]}x{self.size[1]} px ({self.whose}); the camera is not used"
            )
        return frame

    def close(self) -> None:
        self.source.close()

    def __getattr__(self, name: str) -> Any:  # the source's other attributes (live, where, ...)
        return getattr(self.source, name)
