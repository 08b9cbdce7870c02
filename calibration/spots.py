"""Bright spots in an IR image (floor markers, LEDs): sub-pixel intensity-weighted centroids."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

#: A spot must rise this many noise sigmas above the background.
DETECT_SIGMAS = 8.0
#: Spots larger than this (px) are not point markers (lamps, windows, big reflections).
MAX_AREA_PX = 2000
#: Spots reaching this close (px) to the image border are left out.
BORDER_PX = 2


@dataclass(frozen=True)
class Spot:
    x_px: float
    y_px: float
    flux: float  # background-subtracted sum (DN)
    area_px: int  # pixels above the threshold
    peak: float  # brightest pixel above the background (DN)


def background_and_noise(image: np.ndarray) -> tuple[float, float]:
    """Median background and a robust noise sigma (median absolute deviation), DN."""
    sample = image[::2, ::2].astype(np.float64)
    med = float(np.median(sample))
    mad = float(np.median(np.abs(sample - med)))
    return med, max(1.4826 * mad, 0.5)


def detect_spots(image: np.ndarray, *, sigmas: float = DETECT_SIGMAS) -> list[Spot]:
    """Spots brighter than background + sigmas * noise; centroid over the spot's pixels grown by
    2 px, weighted by intensity above the background (unbiased for a symmetric PSF)."""
    img = image.astype(np.float64)
    bg, noise = background_and_noise(image)
    mask = (img > bg + sigmas * noise).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    h, w = img.shape
    spots = []
    for k in range(1, n):
        x, y, bw, bh, area = stats[k]
        if area > MAX_AREA_PX:
            continue
        if x < BORDER_PX or y < BORDER_PX or x + bw > w - BORDER_PX or y + bh > h - BORDER_PX:
            continue  # cut by the image border: its centroid would be pulled inwards
        x0, y0 = max(0, x - 3), max(0, y - 3)
        x1, y1 = min(w, x + bw + 3), min(h, y + bh + 3)
        own = (labels[y0:y1, x0:x1] == k).astype(np.uint8)
        grown = cv2.dilate(own, np.ones((5, 5), np.uint8)).astype(bool)
        others = (labels[y0:y1, x0:x1] != 0) & (labels[y0:y1, x0:x1] != k)
        weights = np.where(grown & ~others, np.clip(img[y0:y1, x0:x1] - bg, 0, None), 0.0)
        total = float(weights.sum())
        if total <= 0:
            continue
        rows, cols = np.mgrid[y0:y1, x0:x1]
        spots.append(
            Spot(
                x_px=float((weights * cols).sum() / total),
                y_px=float((weights * rows).sum() / total),
                flux=total,
                area_px=int(area),
                peak=float(weights.max()),
            )
        )
    return spots


def spot_array(spots) -> np.ndarray:
    return np.array([(s.x_px, s.y_px) for s in spots], dtype=float).reshape(-1, 2)
