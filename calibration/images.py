"""Reading images (8- or 16-bit, gray or colour) as 2-D grayscale: the calibration tools' views
and the frames of a frames folder.

Every image is read through `plans.fields.read_bounded` (a regular file of at most
`MAX_FILE_BYTES["image"]`) and sized from its header (calibration/image_header.py) before it is
decoded: more than `MAX_IMAGE_PIXELS`, or not the size its camera's `image_size` says, is
refused in one line without allocating the image.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from calibration.errors import CalibrationError
from calibration.image_header import MAX_IMAGE_PIXELS, ImageHeaderError, read_header
from plans.fields import DataFileError, read_bounded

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
            out.append(p)  # read (and refused if it is not a regular file) by load_gray
        else:
            raise CalibrationError(f"{p}: no such file")
    if not out:
        raise CalibrationError("IMAGES: none given; expected image files or folders")
    return out


def load_gray(
    path: str | Path,
    *,
    expected_size: tuple[int, int] | None = None,
    error: type[DataFileError] = CalibrationError,
    whose: str = "the camera's image_size",
) -> np.ndarray:
    """The image at `path` as 2-D grayscale, its bit depth kept (uint8 or uint16). `error` (one
    line naming the file) when it is not a readable image, has more than MAX_IMAGE_PIXELS, or is
    not `expected_size` (width, height px; `whose` says where that size comes from)."""
    data = read_bounded(path, "image", error)
    return decode_gray(data, str(path), expected_size=expected_size, error=error, whose=whose)


def decode_gray(
    data: bytes,
    source: str,
    *,
    expected_size: tuple[int, int] | None = None,
    error: type[DataFileError] = CalibrationError,
    whose: str = "the camera's image_size",
) -> np.ndarray:
    """`load_gray` of an image file's bytes; `source` names it in messages."""
    try:
        header = read_header(data)
    except ImageHeaderError as exc:
        raise error(f"{source}: cannot read as an image ({exc})") from None
    size = (header.width_px, header.height_px)
    check_image_size(size, source, expected_size=expected_size, error=error, whose=whose)
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        raise error(f"{source}: cannot read as an image (a damaged {header.format} file)")
    if (img.shape[1], img.shape[0]) != size:  # a header that lies is not the image it says
        raise error(
            f"{source}: the {header.format} header says {size[0]}x{size[1]} px, the image is "
            f"{img.shape[1]}x{img.shape[0]} px"
        )
    if img.ndim == 3:
        if img.shape[2] == 1:
            img = img[:, :, 0]
        else:
            code = cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY
            img = cv2.cvtColor(img, code)
    if img.dtype not in (np.uint8, np.uint16):
        raise error(f"{source}: {img.dtype} pixels; expected an 8- or 16-bit image")
    return img


#: Bytes read to size an image without reading all of it (a JPEG's frame header may follow
#: EXIF and ICC segments of up to 64 KB each; such a file is then read whole).
HEADER_BYTES = 1 << 16


def image_file_size(
    path: str | Path, error: type[DataFileError] = CalibrationError
) -> tuple[int, int]:
    """(width, height) px of the image file at `path`, from its header; `error` in one line
    when it is not an image file read here."""
    try:
        header = read_header(read_bounded(path, "image", error, head=HEADER_BYTES))
    except ImageHeaderError:
        try:
            header = read_header(read_bounded(path, "image", error))
        except ImageHeaderError as exc:
            raise error(f"{path}: cannot read as an image ({exc})") from None
    return header.width_px, header.height_px


def check_image_size(
    size: tuple[int, int],
    source: str,
    *,
    expected_size: tuple[int, int] | None = None,
    error: type[DataFileError] = CalibrationError,
    whose: str = "the camera's image_size",
) -> None:
    """Refuse an image of `size` (width, height px) beyond MAX_IMAGE_PIXELS or, given, other
    than `expected_size`: one line naming `source`."""
    w, h = (int(v) for v in size)
    if expected_size is not None and (w, h) != tuple(expected_size):
        ew, eh = expected_size
        raise error(f"{source}: image is {w}x{h} px, expected {ew}x{eh} px ({whose})")
    if w * h > MAX_IMAGE_PIXELS or w < 1 or h < 1:
        raise error(
            f"{source}: image is {w}x{h} px, expected 1 to {MAX_IMAGE_PIXELS / 1e6:g} million "
            f"pixels (calibration.image_header.MAX_IMAGE_PIXELS)"
        )


def to_8bit(img: np.ndarray) -> np.ndarray:
    """8-bit copy for detectors that need it (16-bit images are scaled by their maximum)."""
    if img.dtype == np.uint8:
        return img
    top = max(int(img.max()), 1)
    return np.clip(img.astype(np.float64) * (255.0 / top), 0, 255).astype(np.uint8)
