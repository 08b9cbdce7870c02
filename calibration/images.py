"""Reading the images the calibration tools are given (8- or 16-bit, gray or colour)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from calibration.errors import CalibrationError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")


def expand_images(paths) -> list[Path]:
    """Files as given, folders replaced by the images inside them (sorted by name)."""
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            inside = sorted(q for q in p.iterdir() if q.suffix.lower() in IMAGE_SUFFIXES)
            if not inside:
                raise CalibrationError(
                    f"{p}: no images in this folder (expected {', '.join(IMAGE_SUFFIXES)} files)"
                )
            out += inside
        elif p.exists():
            out.append(p)
        else:
            raise CalibrationError(f"{p}: no such file")
    if not out:
        raise CalibrationError("IMAGES: none given; expected image files or folders")
    return out


def load_gray(path: str | Path) -> np.ndarray:
    """The image as 2-D grayscale, its bit depth kept (uint8 or uint16); CalibrationError if
    it is not a readable image."""
    path = Path(path)
    if not path.is_file():
        raise CalibrationError(f"{path}: no such file")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        raise CalibrationError(f"{path}: cannot read as an image (expected PNG, JPEG, TIFF, ...)")
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY)
    if img.dtype not in (np.uint8, np.uint16):
        raise CalibrationError(f"{path}: {img.dtype} pixels; expected an 8- or 16-bit image")
    return img


def to_8bit(img: np.ndarray) -> np.ndarray:
    """8-bit copy for detectors that need it (16-bit images are scaled by their maximum)."""
    if img.dtype == np.uint8:
        return img
    top = max(int(img.max()), 1)
    return np.clip(img.astype(np.float64) * (255.0 / top), 0, 255).astype(np.uint8)
