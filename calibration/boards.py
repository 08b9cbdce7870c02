"""Calibration boards: the `--board` spec and the boards' object points (OpenCV's layouts).

* ``chessboard:COLSxROWS:SQUARE_M``: COLSxROWS inner corners (OpenCV's pattern size), squares of
  SQUARE_M metres; corner (i, j) (row i, column j) at (j * square, i * square, 0).
* ``acircles:COLSxROWS:SPACING_M``: OpenCV's asymmetric circle grid, COLS circles per row and ROWS
  rows; circle (i, j) at ((2 j + i % 2) * spacing, i * spacing, 0), as OpenCV's calibration sample
  lays it out (neighbouring circles of one row are 2 * spacing apart).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from calibration.errors import CalibrationError

BOARD_KINDS = ("chessboard", "acircles")
_SPEC = re.compile(r"^(?P<kind>[a-z]+):(?P<cols>\d+)x(?P<rows>\d+):(?P<size>[0-9.eE+-]+)$")
#: Circle radius of a rendered / printed acircles board, as a fraction of the spacing.
CIRCLE_RADIUS_FRACTION = 0.4


@dataclass(frozen=True)
class Board:
    kind: str  # "chessboard" or "acircles"
    cols: int  # inner corners (chessboard) or circles per row (acircles)
    rows: int
    size_m: float  # square side (chessboard) or grid spacing (acircles), metres

    @property
    def spec(self) -> str:
        return f"{self.kind}:{self.cols}x{self.rows}:{self.size_m:g}"

    @property
    def pattern_size(self) -> tuple[int, int]:
        """OpenCV's patternSize (points per row, rows)."""
        return (self.cols, self.rows)

    @property
    def point_count(self) -> int:
        return self.cols * self.rows

    def object_points(self) -> np.ndarray:
        """(n, 3) float32 board points (m) in OpenCV's detection order (row by row)."""
        i, j = np.mgrid[0 : self.rows, 0 : self.cols]
        i, j = i.ravel(), j.ravel()
        if self.kind == "chessboard":
            x, y = j * self.size_m, i * self.size_m
        else:
            x, y = (2 * j + i % 2) * self.size_m, i * self.size_m
        return np.column_stack([x, y, np.zeros_like(x, dtype=float)]).astype(np.float32)

    def paper_m(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the printed sheet in board coordinates (m): the pattern
        plus the white border detectors need."""
        s = self.size_m
        if self.kind == "chessboard":
            return (-2 * s, -2 * s, (self.cols + 1) * s, (self.rows + 1) * s)
        pts = self.object_points()
        m = 1.5 * s
        return (-m, -m, float(pts[:, 0].max()) + m, float(pts[:, 1].max()) + m)


def parse_board(spec: str, source: str = "--board") -> Board:
    """Parse `chessboard:9x6:0.025` / `acircles:4x11:0.02`; CalibrationError otherwise."""
    m = _SPEC.match(spec.strip()) if isinstance(spec, str) else None
    expected = "expected chessboard:COLSxROWS:SQUARE_M or acircles:COLSxROWS:SPACING_M"
    if not m:
        raise CalibrationError(f"{source}: {spec!r}: {expected}, e.g. chessboard:9x6:0.025")
    kind, cols, rows = m["kind"], int(m["cols"]), int(m["rows"])
    if kind not in BOARD_KINDS:
        raise CalibrationError(f"{source}: {spec!r}: unknown board {kind!r}; {expected}")
    try:
        size = float(m["size"])
    except ValueError:
        raise CalibrationError(f"{source}: {spec!r}: {expected}") from None
    if not (size > 0 and size < 1.0):
        raise CalibrationError(
            f"{source}: {spec!r}: expected a square size / spacing in metres (0 < size < 1), got {size}"
        )
    if cols < 3 or rows < 3:
        raise CalibrationError(
            f"{source}: {spec!r}: expected at least 3x3 points, got {cols}x{rows}"
        )
    return Board(kind, cols, rows, size)
