"""A small OpenCV canvas for top-down pictures of the world (metres in, PNG out).

World coordinates have y up; image rows grow downwards, so `to_px` flips y. Colours are BGR
tuples of 0..255 (OpenCV order). Points are drawn with sub-pixel precision (fixed-point
`shift`) and anti-aliased lines, so a 1 cm feature at 100 px/m lands where it should.

A picture a person can read: `title` writes inside the image (top margin), `axes` puts ticks
and labels in metres along the left and bottom edges, `legend` lists what the colours mean in
a margin (not over the drawing). Margins may differ per side (left, top, right, bottom), so each
of these has room. A canvas larger than `MAX_SIDE_PX` a side or `MAX_PIXELS` in all is refused
(`DrawingError`, exit 2) before anything is allocated: `--px-per-m 100000` would need terabytes.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from plans.fields import OutputError, write_atomic_bytes

if TYPE_CHECKING:
    from shapely.geometry.base import BaseGeometry

Color = tuple[int, int, int]

#: Fractional bits of the fixed-point pixel coordinates handed to OpenCV.
SHIFT_BITS = 4
_SCALE = 1 << SHIFT_BITS

WHITE: Color = (255, 255, 255)
BLACK: Color = (0, 0, 0)
GREY: Color = (150, 150, 150)
RED: Color = (40, 40, 220)
GREEN: Color = (60, 170, 60)
BLUE: Color = (200, 110, 30)
ORANGE: Color = (30, 140, 250)

#: Largest picture side (px) and area (px) a canvas may have (50 Mpx of BGR is 150 MB).
MAX_SIDE_PX = 20000
MAX_PIXELS = 50_000_000
FONT = cv2.FONT_HERSHEY_SIMPLEX


class DrawingError(RuntimeError):
    """The picture could not be encoded or written (bad path, unwritable folder)."""

    exit_code = 2


def picture_size_px(
    bounds_m: Sequence[float], px_per_m: float, margins_px: Sequence[int]
) -> tuple[int, int]:
    """(width_px, height_px) of a canvas over `bounds_m` at `px_per_m` with (l, t, r, b) margins."""
    xmin, ymin, xmax, ymax = (float(b) for b in bounds_m)
    left, top, right, bottom = margins_px
    width = int(math.ceil((xmax - xmin) * px_per_m)) + left + right + 1
    height = int(math.ceil((ymax - ymin) * px_per_m)) + top + bottom + 1
    return width, height


def check_picture_size(width_px: int, height_px: int, px_per_m: float, scale: str) -> None:
    """`DrawingError` naming the scale option `scale` when the picture would be absurdly large."""
    if width_px > MAX_SIDE_PX or height_px > MAX_SIDE_PX or width_px * height_px > MAX_PIXELS:
        raise DrawingError(
            f"{scale} {px_per_m:g}: the picture would be {width_px} x {height_px} px; expected "
            f"at most {MAX_SIDE_PX} px a side and {MAX_PIXELS // 1_000_000} Mpx in all "
            f"(a smaller {scale})"
        )


def _margins(margin_px: int | Sequence[int]) -> tuple[int, int, int, int]:
    values = (margin_px,) * 4 if isinstance(margin_px, (int, np.integer)) else tuple(margin_px)
    if len(values) != 4 or any(int(v) < 0 for v in values):
        raise ValueError(f"margin_px must be >= 0 (or four of them: l, t, r, b), got {margin_px}")
    return tuple(int(v) for v in values)  # type: ignore[return-value]


class Canvas:
    """An image covering `bounds_m` = (xmin, ymin, xmax, ymax) at `px_per_m`, plus margins.

    The image is `height_px` x `width_px` BGR, initialised to `background`. `margin_px` is one
    margin for every side or (left, top, right, bottom); world point (xmin, ymax) maps to pixel
    (left, top) (column, row). `scale` names the scale in the too-large message (an option).
    """

    def __init__(
        self,
        bounds_m: Sequence[float],
        px_per_m: float = 100.0,
        margin_px: int | Sequence[int] = 20,
        background: Color = WHITE,
        *,
        scale: str = "px_per_m",
    ) -> None:
        xmin, ymin, xmax, ymax = (float(b) for b in bounds_m)
        if not (xmax > xmin and ymax > ymin):
            raise ValueError(
                f"bounds_m must be (xmin, ymin, xmax, ymax) with xmin < xmax, ymin < ymax, got {bounds_m}"
            )
        if not px_per_m > 0:
            raise ValueError(f"px_per_m must be > 0, got {px_per_m}")
        self.margins_px = _margins(margin_px)
        self.bounds_m = (xmin, ymin, xmax, ymax)
        self.px_per_m = float(px_per_m)
        self.margin_px, self.top_px = self.margins_px[0], self.margins_px[1]
        self.width_px, self.height_px = picture_size_px(
            self.bounds_m, self.px_per_m, self.margins_px
        )
        check_picture_size(self.width_px, self.height_px, self.px_per_m, scale)
        self.image = np.empty((self.height_px, self.width_px, 3), dtype=np.uint8)
        self.image[:] = background

    # --- coordinates -------------------------------------------------------------------
    def to_px(self, pts_m: Iterable[Sequence[float]] | np.ndarray) -> np.ndarray:
        """World points (n, 2) in metres -> pixel (column, row) as floats, pixel centres at integers."""
        p = np.asarray(pts_m, dtype=float).reshape(-1, 2)
        xmin, _, _, ymax = self.bounds_m
        col = self.margin_px + (p[:, 0] - xmin) * self.px_per_m
        row = self.top_px + (ymax - p[:, 1]) * self.px_per_m
        return np.column_stack([col, row])

    def to_m(self, px: Iterable[Sequence[float]] | np.ndarray) -> np.ndarray:
        """Pixel (column, row) -> world points in metres (the inverse of `to_px`)."""
        q = np.asarray(px, dtype=float).reshape(-1, 2)
        xmin, _, _, ymax = self.bounds_m
        x = xmin + (q[:, 0] - self.margin_px) / self.px_per_m
        y = ymax - (q[:, 1] - self.top_px) / self.px_per_m
        return np.column_stack([x, y])

    def _fixed(self, pts_m) -> np.ndarray:
        return np.round(self.to_px(pts_m) * _SCALE).astype(np.int32)

    def _radius_fixed(self, radius_m: float) -> int:
        return max(0, int(round(radius_m * self.px_per_m * _SCALE)))

    def _target(self, alpha: float) -> np.ndarray:
        return self.image if alpha >= 1.0 else self.image.copy()

    def _blend(self, layer: np.ndarray, alpha: float) -> None:
        if layer is not self.image:
            cv2.addWeighted(layer, alpha, self.image, 1.0 - alpha, 0.0, dst=self.image)

    # --- primitives ----------------------------------------------------------------------
    def polygon(
        self, pts_m, color: Color, thickness: int = 1, *, fill: bool = False, alpha: float = 1.0
    ) -> None:
        """A closed polygon: outline of `thickness` px, or filled when `fill` (blended by `alpha`)."""
        pts = self._fixed(pts_m)
        if len(pts) < 2:
            return
        layer = self._target(alpha)
        if fill:
            cv2.fillPoly(layer, [pts], color, cv2.LINE_AA, SHIFT_BITS)
        else:
            cv2.polylines(layer, [pts], True, color, int(thickness), cv2.LINE_AA, SHIFT_BITS)
        self._blend(layer, alpha)

    def polyline(self, pts_m, color: Color, thickness: int = 1, *, closed: bool = False) -> None:
        """An open (or `closed`) chain of segments through `pts_m`."""
        pts = self._fixed(pts_m)
        if len(pts) >= 2:
            cv2.polylines(self.image, [pts], closed, color, int(thickness), cv2.LINE_AA, SHIFT_BITS)

    def circle(
        self,
        center_m: Sequence[float],
        radius_m: float,
        color: Color,
        thickness: int = 1,
        *,
        fill: bool = False,
        alpha: float = 1.0,
    ) -> None:
        """A circle of world radius `radius_m` (outline, or filled when `fill`)."""
        c = self._fixed([center_m])[0]
        layer = self._target(alpha)
        cv2.circle(
            layer,
            (int(c[0]), int(c[1])),
            self._radius_fixed(radius_m),
            color,
            -1 if fill else int(thickness),
            cv2.LINE_AA,
            SHIFT_BITS,
        )
        self._blend(layer, alpha)

    def point(self, p_m: Sequence[float], color: Color, radius_px: float = 3.0) -> None:
        """A dot of fixed pixel size (independent of the scale)."""
        c = self._fixed([p_m])[0]
        cv2.circle(
            self.image,
            (int(c[0]), int(c[1])),
            int(round(radius_px * _SCALE)),
            color,
            -1,
            cv2.LINE_AA,
            SHIFT_BITS,
        )

    def text(
        self,
        p_m: Sequence[float],
        label: str,
        color: Color = BLACK,
        scale: float = 0.45,
        thickness: int = 1,
        *,
        center: bool = False,
    ) -> None:
        """`label` with its lower-left corner at world point `p_m` (or centred on it)."""
        c = np.round(self.to_px([p_m])[0]).astype(int)
        if center:
            (w, h), _ = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, scale, int(thickness))
            c = c + np.array([-w // 2, h // 2])
        cv2.putText(
            self.image,
            label,
            (int(c[0]), int(c[1])),
            cv2.FONT_HERSHEY_SIMPLEX,
            scale,
            color,
            int(thickness),
            cv2.LINE_AA,
        )

    def arrow(
        self,
        start_m: Sequence[float],
        end_m: Sequence[float],
        color: Color,
        thickness: int = 1,
        tip_fraction: float = 0.25,
    ) -> None:
        """An arrow from `start_m` to `end_m`; the head is `tip_fraction` of its length."""
        a, b = self._fixed([start_m, end_m])
        cv2.arrowedLine(
            self.image,
            (int(a[0]), int(a[1])),
            (int(b[0]), int(b[1])),
            color,
            int(thickness),
            cv2.LINE_AA,
            SHIFT_BITS,
            tip_fraction,
        )

    def shape(
        self,
        geom: BaseGeometry,
        color: Color,
        thickness: int = 1,
        *,
        fill: bool = False,
        alpha: float = 1.0,
    ) -> None:
        """A shapely geometry: polygons (holes kept when filled), lines and points, or collections."""
        if geom.is_empty:
            return
        kind = geom.geom_type
        if kind == "Polygon":
            rings = [self._fixed(geom.exterior.coords)] + [
                self._fixed(i.coords) for i in geom.interiors
            ]
            layer = self._target(alpha)
            if fill:
                cv2.fillPoly(
                    layer, rings, color, cv2.LINE_AA, SHIFT_BITS
                )  # even-odd: holes stay empty
            else:
                cv2.polylines(layer, rings, True, color, int(thickness), cv2.LINE_AA, SHIFT_BITS)
            self._blend(layer, alpha)
        elif kind in ("LineString", "LinearRing"):
            self.polyline(geom.coords, color, thickness, closed=kind == "LinearRing")
        elif kind == "Point":
            self.point(geom.coords[0], color, max(1.0, float(thickness)))
        elif hasattr(geom, "geoms"):
            for g in geom.geoms:
                self.shape(g, color, thickness, fill=fill, alpha=alpha)
        else:  # pragma: no cover - shapely has no other kinds
            raise TypeError(f"cannot draw geometry of type {kind}")

    # --- output --------------------------------------------------------------------------
    def png_bytes(self) -> bytes:
        ok, buf = cv2.imencode(".png", self.image)
        if not ok:
            raise DrawingError("OpenCV could not encode the picture as PNG")
        return buf.tobytes()

    def save_png(self, path: str | os.PathLike) -> Path:
        """Write the picture as PNG so a reader sees the old file or the new one, never a torn
        one (with the user's umask, like any file we write)."""
        data = self.png_bytes()
        try:
            return write_atomic_bytes(path, data)
        except OutputError as exc:
            raise DrawingError(str(exc)) from None

    # --- reading aids: title, axes, legend ------------------------------------------------
    def text_px(
        self, xy_px: Sequence[float], label: str, color: Color = BLACK, scale: float = 0.45
    ) -> None:
        """`label` with its lower-left corner at pixel (column, row)."""
        cv2.putText(
            self.image,
            label,
            (int(round(xy_px[0])), int(round(xy_px[1]))),
            FONT,
            scale,
            color,
            1,
            cv2.LINE_AA,
        )

    def title(self, label: str, scale: float = 0.6) -> None:
        """`label` centred in the top margin, shrunk until it fits the picture's width."""
        (w, h), _ = cv2.getTextSize(label, FONT, scale, 1)
        while w > self.width_px - 8 and scale > 0.25:
            scale *= 0.9
            (w, h), _ = cv2.getTextSize(label, FONT, scale, 1)
        row = max(h + 2, (self.top_px + h) // 2)
        self.text_px(((self.width_px - w) / 2, row), label, BLACK, scale)

    def axes(self, step_m: float | None = None, color: Color = (90, 90, 90)) -> None:
        """Ticks every `step_m` (a 1-2-5 step near 1/8 of the larger side when None) along the
        bottom and left edges of the world bounds, labelled in metres, and "x (m)", "y (m)"."""
        xmin, ymin, xmax, ymax = self.bounds_m
        if step_m is None:
            step_m = nice_step((max(xmax - xmin, ymax - ymin)) / 8.0)
        scale = 0.4
        _, row0 = self.to_px([(xmin, ymin)])[0]
        col0, _ = self.to_px([(xmin, ymin)])[0]
        for x in _ticks(xmin, xmax, step_m):
            col, _ = self.to_px([(x, ymin)])[0]
            cv2.line(self.image, (int(col), int(row0)), (int(col), int(row0) + 5), color, 1)
            label = f"{x:g}"
            (w, h), _ = cv2.getTextSize(label, FONT, scale, 1)
            self.text_px((col - w / 2, row0 + 8 + h), label, color, scale)
        for y in _ticks(ymin, ymax, step_m):
            _, row = self.to_px([(xmin, y)])[0]
            cv2.line(self.image, (int(col0) - 5, int(row)), (int(col0), int(row)), color, 1)
            label = f"{y:g}"
            (w, h), _ = cv2.getTextSize(label, FONT, scale, 1)
            self.text_px((col0 - 8 - w, row + h / 2), label, color, scale)
        (w, h), _ = cv2.getTextSize("x (m)", FONT, scale, 1)
        col1, _ = self.to_px([(xmax, ymin)])[0]
        self.text_px((col1 - w, row0 + 2 * h + 16), "x (m)", color, scale)
        _, row1 = self.to_px([(xmin, ymax)])[0]
        self.text_px((max(2, col0 - 8 - w), row1 - 8), "y (m)", color, scale)

    def legend(self, entries: Sequence[tuple[str, Color, str]], scale: float = 0.45) -> None:
        """Entries (label, colour, kind: "disc", "line", "fill" or "arrow") listed top down in
        the right margin, beside the drawing rather than over it."""
        right = self.margins_px[2]
        col = self.width_px - right + 12
        row = self.top_px + 4
        for label, color, kind in entries:
            (w, h), _ = cv2.getTextSize(label, FONT, scale, 1)
            cy = row + 9
            if kind == "disc":
                cv2.circle(self.image, (col + 9, cy), 8, color, 2, cv2.LINE_AA)
            elif kind == "fill":
                cv2.rectangle(self.image, (col, cy - 7), (col + 18, cy + 7), color, -1)
            elif kind == "arrow":
                cv2.arrowedLine(
                    self.image, (col, cy), (col + 18, cy), color, 2, cv2.LINE_AA, 0, 0.4
                )
            else:
                cv2.line(self.image, (col, cy), (col + 18, cy), color, 2, cv2.LINE_AA)
            self.text_px((col + 26, cy + h / 2), label, BLACK, scale)
            row += max(22, h + 10)

    def text_size_px(self, label: str, scale: float = 0.45) -> tuple[int, int]:
        (w, h), _ = cv2.getTextSize(label, FONT, scale, 1)
        return w, h


def nice_step(rough: float) -> float:
    """The 1, 2 or 5 times a power of ten nearest above `rough` (> 0): tick spacing in metres."""
    power = 10.0 ** math.floor(math.log10(rough))
    for k in (1.0, 2.0, 5.0, 10.0):
        if k * power >= rough:
            return k * power
    return 10.0 * power  # pragma: no cover - the loop always returns


def _ticks(lo: float, hi: float, step: float) -> list[float]:
    first = math.ceil(lo / step - 1e-9)
    last = math.floor(hi / step + 1e-9)
    return [round(k * step, 9) for k in range(first, last + 1)]
