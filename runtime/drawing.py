"""A small OpenCV canvas for top-down pictures of the world (metres in, PNG out).

World coordinates have y up; image rows grow downwards, so `to_px` flips y. Colours are BGR
tuples of 0..255 (OpenCV order). Points are drawn with sub-pixel precision (fixed-point
`shift`) and anti-aliased lines, so a 1 cm feature at 100 px/m lands where it should.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path

import cv2
import numpy as np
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


class DrawingError(RuntimeError):
    """The picture could not be encoded or written (bad path, unwritable folder)."""

    exit_code = 2


class Canvas:
    """An image covering `bounds_m` = (xmin, ymin, xmax, ymax) at `px_per_m`, plus a margin.

    The image is `height_px` x `width_px` BGR, initialised to `background`. World point
    (xmin, ymax) maps to pixel (margin_px, margin_px) (column, row).
    """

    def __init__(
        self,
        bounds_m: Sequence[float],
        px_per_m: float = 100.0,
        margin_px: int = 20,
        background: Color = WHITE,
    ) -> None:
        xmin, ymin, xmax, ymax = (float(b) for b in bounds_m)
        if not (xmax > xmin and ymax > ymin):
            raise ValueError(
                f"bounds_m must be (xmin, ymin, xmax, ymax) with xmin < xmax, ymin < ymax, got {bounds_m}"
            )
        if not px_per_m > 0:
            raise ValueError(f"px_per_m must be > 0, got {px_per_m}")
        if margin_px < 0:
            raise ValueError(f"margin_px must be >= 0, got {margin_px}")
        self.bounds_m = (xmin, ymin, xmax, ymax)
        self.px_per_m = float(px_per_m)
        self.margin_px = int(margin_px)
        self.width_px = int(math.ceil((xmax - xmin) * self.px_per_m)) + 2 * self.margin_px + 1
        self.height_px = int(math.ceil((ymax - ymin) * self.px_per_m)) + 2 * self.margin_px + 1
        self.image = np.empty((self.height_px, self.width_px, 3), dtype=np.uint8)
        self.image[:] = background

    # --- coordinates -------------------------------------------------------------------
    def to_px(self, pts_m: Iterable[Sequence[float]] | np.ndarray) -> np.ndarray:
        """World points (n, 2) in metres -> pixel (column, row) as floats, pixel centres at integers."""
        p = np.asarray(pts_m, dtype=float).reshape(-1, 2)
        xmin, _, _, ymax = self.bounds_m
        col = self.margin_px + (p[:, 0] - xmin) * self.px_per_m
        row = self.margin_px + (ymax - p[:, 1]) * self.px_per_m
        return np.column_stack([col, row])

    def to_m(self, px: Iterable[Sequence[float]] | np.ndarray) -> np.ndarray:
        """Pixel (column, row) -> world points in metres (the inverse of `to_px`)."""
        q = np.asarray(px, dtype=float).reshape(-1, 2)
        xmin, _, _, ymax = self.bounds_m
        x = xmin + (q[:, 0] - self.margin_px) / self.px_per_m
        y = ymax - (q[:, 1] - self.margin_px) / self.px_per_m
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
        """Write the picture as PNG so a reader sees the old file or the new one, never a torn one."""
        path = Path(path)
        data = self.png_bytes()
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        except OSError as exc:
            raise DrawingError(f"{path}: cannot write ({exc.strerror})") from None
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except OSError as exc:
            Path(tmp).unlink(missing_ok=True)
            raise DrawingError(f"{path}: cannot write ({exc.strerror})") from None
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path
