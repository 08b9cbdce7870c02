"""Image sizes read from the file's header (calibration/image_header.py) are the sizes OpenCV
decodes, for every format the tools read; a header cut short or of another format is refused;
and `image_file_size` reads only the head of a file unless the frame header lies further in."""

from __future__ import annotations

import struct

import cv2
import numpy as np
import pytest

from calibration.errors import CalibrationError
from calibration.image_header import ImageHeaderError, read_header
from calibration.images import HEADER_BYTES, image_file_size, load_gray

IMAGES = [
    (".png", np.uint8, 1, []),
    (".png", np.uint16, 3, []),
    (".jpg", np.uint8, 1, []),
    (".jpg", np.uint8, 3, [cv2.IMWRITE_JPEG_PROGRESSIVE, 1]),
    (".bmp", np.uint8, 3, []),
    (".tif", np.uint16, 1, []),
    (".tif", np.uint8, 3, []),
    (".pgm", np.uint8, 1, []),
    (".ppm", np.uint8, 3, []),
]


@pytest.mark.parametrize("ext,dtype,channels,flags", IMAGES, ids=[f"{i[0]}-{i[2]}" for i in IMAGES])
def test_the_header_size_is_the_decoded_size(ext, dtype, channels, flags):
    shape = (37, 53) if channels == 1 else (37, 53, channels)
    ok, buf = cv2.imencode(ext, np.full(shape, 7, dtype), flags)
    assert ok
    header = read_header(buf.tobytes())
    decoded = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    assert (header.width_px, header.height_px) == (decoded.shape[1], decoded.shape[0]) == (53, 37)


@pytest.mark.parametrize("ext", [".png", ".jpg", ".bmp", ".tif"])
def test_a_header_cut_short_or_of_another_format_is_refused(ext):
    ok, buf = cv2.imencode(ext, np.zeros((8, 8), np.uint8))
    with pytest.raises(ImageHeaderError):
        read_header(buf.tobytes()[:12])
    with pytest.raises(ImageHeaderError, match="not a PNG, JPEG"):
        read_header(b"GIF89a" + buf.tobytes())


def test_a_jpeg_frame_header_behind_large_segments_is_found_in_the_whole_file(tmp_path):
    ok, buf = cv2.imencode(".jpg", np.zeros((30, 40), np.uint8))
    data = buf.tobytes()
    app = b"\xff\xe1" + struct.pack(">H", 65535) + b"\0" * 65533  # two EXIF-sized segments
    path = tmp_path / "big-exif.jpg"
    path.write_bytes(data[:2] + app + app + data[2:])
    assert path.stat().st_size > HEADER_BYTES
    assert image_file_size(path) == (40, 30)
    assert load_gray(path, expected_size=(40, 30)).shape == (30, 40)
    with pytest.raises(CalibrationError, match=r"image is 40x30 px, expected 64x48 px \(the cam"):
        load_gray(path, expected_size=(64, 48))
