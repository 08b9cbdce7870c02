"""The size of an image read from its file's first bytes, before anything is decoded.

A decoder allocates what the header says: a 30000 x 30000 PNG of a few KB asks for 2.7 GB. So
every image the program reads (a frame, a calibration view) is sized from its header first, and
refused beyond `MAX_IMAGE_PIXELS` or when it is not its camera's `image_size`. PNG, JPEG, BMP,
TIFF and PGM/PPM (the calibration tools' suffixes) are read; anything else is not an image here.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass

#: The most pixels an image may have (40 Mpx: a 16-bit RGBA decode of it is 320 MB; the lab's
#: cameras have 1.3 Mpx).
MAX_IMAGE_PIXELS = 40_000_000

_PNG = b"\x89PNG\r\n\x1a\n"
#: JPEG start-of-frame markers (baseline, progressive, lossless, arithmetic): not DHT C4, JPG
#: C8, DAC CC.
_JPEG_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}
_PNM = re.compile(rb"P[25]((?:\s+|#[^\n]*\n)+)(\d+)((?:\s+|#[^\n]*\n)+)(\d+)")


class ImageHeaderError(ValueError):
    """The bytes are not an image header this module reads (the message says what was found)."""


@dataclass(frozen=True)
class ImageHeader:
    format: str  # "PNG", "JPEG", "BMP", "TIFF", "PNM"
    width_px: int
    height_px: int

    @property
    def pixels(self) -> int:
        return self.width_px * self.height_px


def read_header(data: bytes) -> ImageHeader:
    """The format and size of the image whose file starts with `data`; ImageHeaderError when
    it is none of the formats read here or its header is cut short."""
    if data.startswith(_PNG):
        return _png(data)
    if data.startswith(b"\xff\xd8"):
        return _jpeg(data)
    if data.startswith(b"BM"):
        return _bmp(data)
    if data[:4] in (b"II*\x00", b"MM\x00*"):
        return _tiff(data)
    if data[:2] in (b"P2", b"P5", b"P3", b"P6"):
        m = _PNM.match(b"P5" + data[2:64])
        if m:
            return ImageHeader("PNM", int(m.group(2)), int(m.group(4)))
    raise ImageHeaderError("not a PNG, JPEG, BMP, TIFF or PGM/PPM image")


def _png(data: bytes) -> ImageHeader:
    if len(data) < 24 or data[12:16] != b"IHDR":
        raise ImageHeaderError("a PNG without its IHDR header")
    width, height = struct.unpack(">II", data[16:24])
    return ImageHeader("PNG", width, height)


def _jpeg(data: bytes) -> ImageHeader:
    i = 2
    while i + 4 <= len(data):
        if data[i] != 0xFF:
            raise ImageHeaderError(f"a JPEG with no marker at byte {i}")
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in (0x01, *range(0xD0, 0xD8)):  # markers without a length
            i += 2
            continue
        (length,) = struct.unpack(">H", data[i + 2 : i + 4])
        if marker in _JPEG_SOF:
            if i + 9 > len(data):
                break
            height, width = struct.unpack(">HH", data[i + 5 : i + 9])
            return ImageHeader("JPEG", width, height)
        if marker == 0xDA or length < 2:  # image data before any frame header
            break
        i += 2 + length
    raise ImageHeaderError("a JPEG without a frame header (SOF)")


def _bmp(data: bytes) -> ImageHeader:
    if len(data) < 26:
        raise ImageHeaderError("a BMP header cut short")
    (size,) = struct.unpack("<I", data[14:18])
    if size == 12:  # OS/2 BITMAPCOREHEADER
        width, height = struct.unpack("<HH", data[18:22])
    else:
        width, height = struct.unpack("<ii", data[18:26])
    return ImageHeader("BMP", abs(width), abs(height))


def _tiff(data: bytes) -> ImageHeader:
    order = "<" if data[:2] == b"II" else ">"
    try:
        (ifd,) = struct.unpack(order + "I", data[4:8])
        (count,) = struct.unpack(order + "H", data[ifd : ifd + 2])
        size: dict[int, int] = {}
        for k in range(count):
            e = ifd + 2 + 12 * k
            tag, kind = struct.unpack(order + "HH", data[e : e + 4])
            if tag in (256, 257):  # ImageWidth, ImageLength: SHORT (3) or LONG (4)
                fmt = "H" if kind == 3 else "I"
                size[tag] = struct.unpack(order + fmt, data[e + 8 : e + 8 + struct.calcsize(fmt)])[
                    0
                ]
    except struct.error:
        raise ImageHeaderError("a TIFF header cut short") from None
    if 256 not in size or 257 not in size:
        raise ImageHeaderError("a TIFF without its width and length tags")
    return ImageHeader("TIFF", size[256], size[257])
