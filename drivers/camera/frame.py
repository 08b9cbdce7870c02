"""One camera frame: which camera, when it was grabbed, the grayscale image."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

#: The clock frames are stamped on (seconds): the executive's, or time.monotonic.
Clock = Callable[[], float]


@dataclass(frozen=True)
class Frame:
    """`t_s`: time of the grab on the executive's clock (seconds); `image`: 2-D uint8 or uint16
    grayscale (rows x columns, px); `index`: the camera's frame counter."""

    camera: str
    t_s: float
    image: np.ndarray
    index: int = 0

    @property
    def full_scale(self) -> int:
        """The largest pixel value of the image's type (255 or 65535)."""
        return int(np.iinfo(self.image.dtype).max)
