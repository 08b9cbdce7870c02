"""Sunlight on the floor, as an IR camera sees it: a large bright patch with a soft edge.

Sunlight through a window puts a patch of light on the floor far larger than any LED's spot;
through the camera's IR filter it is a plateau some tens of counts above the floor, or clipped at
the full scale, its edge blurred by the window frame's penumbra, with its own shot noise. The
localizer must reject the patch and still find the LEDs beside it.
"""

from __future__ import annotations

import cv2
import numpy as np

#: the penumbra's width (Gaussian sigma, px) at the patch's edge
EDGE_SIGMA_PX = 2.0


def add_sunlit_patch(
    image: np.ndarray,
    rect: tuple[int, int, int, int],
    level: float,
    rng: np.random.Generator,
    *,
    shot_var_per_count: float = 0.25,
) -> np.ndarray:
    """`image` (uint8 or uint16) with a patch of `level` counts over the rect (x, y, w, h) px
    added, soft-edged, with shot noise of variance `shot_var_per_count` per count; clipped at
    the dtype's full scale (a `level` past it saturates the patch). A new array."""
    x, y, w, h = (int(v) for v in rect)
    top = float(np.iinfo(image.dtype).max)
    plateau = np.zeros(image.shape, np.float32)
    plateau[max(y, 0) : y + h, max(x, 0) : x + w] = 1.0
    light = cv2.GaussianBlur(plateau, (0, 0), EDGE_SIGMA_PX) * np.float32(level)
    light += np.sqrt(light * shot_var_per_count) * rng.standard_normal(image.shape).astype(
        np.float32
    )
    out = np.clip(image.astype(np.float32) + light, 0.0, top)
    return np.rint(out).astype(image.dtype)


def distance_to_rect_px(points_px: np.ndarray, rect: tuple[int, int, int, int]) -> np.ndarray:
    """(n,) distance (px) of each point (n, 2) from the rect (x, y, w, h); 0 inside it."""
    x, y, w, h = rect
    dx = np.maximum(np.maximum(x - points_px[:, 0], points_px[:, 0] - (x + w - 1)), 0.0)
    dy = np.maximum(np.maximum(y - points_px[:, 1], points_px[:, 1] - (y + h - 1)), 0.0)
    return np.hypot(dx, dy)
