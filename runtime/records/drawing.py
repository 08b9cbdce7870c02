"""A small OpenCV canvas for top-down pictures of the world (metres in, PNG out).

World coordinates have y up; image rows grow downwards, so `to_px` flips y. Colours are BGR
tuples of 0..255 (OpenCV order). Points are drawn with sub-pixel precision (fixed-point
`shift`) and anti-aliased lines, so a 1 cm feature at 100 px/m lands where it should.

A picture a person can read: `title` writes inside the image (top margin), `axes` puts ticks
and labels in metres along the left and bottom edges, `legend` lists what the colours mean in
a margin (not over the drawing; `legend_width_px` says how wide) and `notes` adds wrapped text
below it. Names go beside what they name: `label_beside` puts a label off a disc, on the side
away from a given point and off the labels placed before it; `polygon_label` names a polygon
inside it when it fits, else above it. Every label stays inside the picture. Margins may differ
per side (left, top, right, bottom), so each of these has room. Robots have the same colour
(`ROBOT_COLORS`, by fleet index, from runtime/records/palette.py) in every picture and in the
rerun views. A canvas larger than `MAX_SIDE_PX` a side or `MAX_PIXELS` in all is refused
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
from runtime.records import palette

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
#: Robots' colours by fleet index (BGR): a robot has the same colour in every picture we draw.
ROBOT_COLORS: tuple[Color, ...] = tuple(palette.bgr(c) for c in palette.ROBOTS)
#: The other things every picture draws (BGR, from the same palette).
PATH_COLOR: Color = palette.bgr(palette.PATH)
OBJECT_COLOR: Color = palette.bgr(palette.OBJECT)
OBSTACLE_COLOR: Color = palette.bgr(palette.OBSTACLE)
TRUTH_COLOR: Color = palette.bgr(palette.TRUTH)
PROBLEM_COLOR: Color = palette.bgr(palette.PROBLEM)
BLOB_COLOR: Color = palette.bgr(palette.BLOB)
#: Text scale of legends and notes, and the legend's swatch and line geometry (px).
LEGEND_SCALE = 0.45
_SWATCH_PX, _SWATCH_GAP_PX, _LEGEND_PAD_PX, _LEGEND_ROW_PX = 18, 8, 12, 22
#: Spots for a label are compared by the share of them already drawn on, in steps of this
#: (a thin line across a label covers about 1 %).
LABEL_INK_STEP = 0.005

#: Largest picture side (px) and area (px) a canvas may have (50 Mpx of BGR is 150 MB).
MAX_SIDE_PX = 20000
MAX_PIXELS = 50_000_000
FONT = cv2.FONT_HERSHEY_SIMPLEX


class DrawingError(RuntimeError):
    """The picture could not be encoded or written (bad path, unwritable folder)."""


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
        self._label_boxes: list[tuple[float, float, float, float]] = []  # labels placed (px)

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
        self,
        xy_px: Sequence[float],
        label: str,
        color: Color = BLACK,
        scale: float = 0.45,
        *,
        halo: bool = False,
    ) -> None:
        """`label` with its lower-left corner at pixel (column, row); with `halo`, on a white
        outline so it stays readable over lines it crosses."""
        origin = (int(round(xy_px[0])), int(round(xy_px[1])))
        strokes = ([(WHITE, 4)] if halo else []) + [(color, 1)]  # (colour, thickness px)
        for c, thickness in strokes:
            cv2.putText(self.image, label, origin, FONT, scale, c, thickness, cv2.LINE_AA)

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

    def legend(self, entries: Sequence[tuple[str, Color, str]], scale: float = LEGEND_SCALE) -> int:
        """Entries (label, colour, kind) listed top down in the right margin, beside the drawing
        rather than over it; returns the pixel row below the last entry. Kinds: "disc" (a ring),
        "line", "dashed", "fill", "arrow", "dot", "cross", "square". The right margin should be
        at least `legend_width_px(entries)` wide."""
        right = self.margins_px[2]
        col = self.width_px - right + _LEGEND_PAD_PX
        row = self.top_px + 4
        for label, color, kind in entries:
            (w, h), _ = cv2.getTextSize(label, FONT, scale, 1)
            cy = row + 9
            self._swatch(kind, color, col, cy)
            self.text_px((col + _SWATCH_PX + _SWATCH_GAP_PX, cy + h / 2), label, BLACK, scale)
            row += max(_LEGEND_ROW_PX, h + 10)
        return row

    def _swatch(self, kind: str, color: Color, col: int, cy: int) -> None:
        img, s = self.image, _SWATCH_PX
        if kind == "disc":
            cv2.circle(img, (col + s // 2, cy), 8, color, 2, cv2.LINE_AA)
        elif kind == "fill":
            cv2.rectangle(img, (col, cy - 7), (col + s, cy + 7), color, -1)
        elif kind == "arrow":
            cv2.arrowedLine(img, (col, cy), (col + s, cy), color, 2, cv2.LINE_AA, 0, 0.4)
        elif kind == "dot":
            cv2.circle(img, (col + s // 2, cy), 4, color, -1, cv2.LINE_AA)
        elif kind in ("cross", "plus", "square"):
            self.marker_px((col + s / 2, cy), color, kind)
        elif kind == "dashed":
            for x0 in range(col, col + s, 8):
                cv2.line(img, (x0, cy), (min(x0 + 4, col + s), cy), color, 2, cv2.LINE_AA)
        else:
            cv2.line(img, (col, cy), (col + s, cy), color, 2, cv2.LINE_AA)

    def notes(
        self,
        lines: Sequence[tuple[str, Color]],
        box_px: Sequence[float],
        scale: float = LEGEND_SCALE,
    ) -> int:
        """Text lines in the box (left, top, width) in pixels, each wrapped to its width, from
        its top down and none past the picture's bottom (the last line shown says how many were
        left out); returns the row below the last line. `notes_height_px` says how tall."""
        left, top, width = (float(v) for v in box_px)
        step = _note_row_px(scale)
        rows = _wrapped(lines, int(width), scale)
        room = max(0, int((self.height_px - 6 - top) // step))
        if len(rows) > room and room > 0:
            rows = rows[: room - 1] + [(f"... ({len(rows) - room + 1} more lines)", GREY)]
        row = top
        for text, color in rows[:room]:
            row += step
            self.text_px((left, row), text, color, scale)
        return int(row)

    def label_beside(
        self,
        at_m: Sequence[float],
        radius_m: float,
        away_from_m: Sequence[float],
        label: str,
        color: Color,
        scale: float = 0.5,
    ) -> tuple[float, float, float, float]:
        """`label` beside the disc of `radius_m` at `at_m`, on the side away from `away_from_m`
        (so it covers neither the disc nor what lies towards that point), kept inside the
        drawing area (not in the legend margin, not past the picture's edges) and off the labels
        placed before it (it turns round the disc until it finds room). Returns its box
        (left, top, right, bottom) in pixels."""
        away = np.asarray(at_m, float) - np.asarray(away_from_m, float)
        base = math.atan2(away[1], away[0]) if float(np.hypot(*away)) > 1e-9 else -math.pi / 2
        w, h = self.text_size_px(label, scale)
        col, row = self.to_px([at_m])[0]
        reach = radius_m * self.px_per_m + 6
        left, top, right, bottom = self.margins_px
        area = (left, top, self.width_px - right, self.height_px - bottom)
        boxes = []
        for turn_deg in (0, 35, -35, 70, -70, 110, -110, 145, -145, 180):
            a = base + math.radians(turn_deg)
            d = np.array([math.cos(a), -math.sin(a)])  # pixel direction (rows grow downwards)
            # the box's centre: its nearest side `reach` from the disc centre along d
            extent = abs(d[0]) * w / 2 + abs(d[1]) * h / 2
            cx, cy = col + d[0] * (reach + extent), row + d[1] * (reach + extent)
            x = min(max(4.0, cx - w / 2), self.width_px - right - w - 4.0)
            y = min(max(h + 4.0, cy + h / 2), self.height_px - 4.0)
            box = (x - 2, y - h - 2, x + w + 2, y + 4)
            inside = (
                area[0] <= box[0] and box[2] <= area[2] and area[1] <= box[1] and box[3] <= area[3]
            )
            free = not any(_overlap(box, other) for other in self._label_boxes)
            busy = int(self._ink(box) / LABEL_INK_STEP)  # how much it would cover, coarsely
            boxes.append((not free, not inside, busy, len(boxes), box))
            if free and inside and not busy:
                break
        # off other labels, inside the drawing, over the least drawn; the nearest turn of those
        box = min(boxes)[-1]
        x, y = box[0] + 2, box[3] - 4
        self._label_boxes.append(box)
        self.text_px((x, y), label, color, scale, halo=True)
        return box

    def _ink(self, box: Sequence[float]) -> float:
        """The share of the box's pixels (left, top, right, bottom) already drawn on."""
        x0, y0 = max(0, int(box[0])), max(0, int(box[1]))
        x1, y1 = min(self.width_px, int(box[2]) + 1), min(self.height_px, int(box[3]) + 1)
        if x1 <= x0 or y1 <= y0:
            return 1.0
        return float(np.mean(np.any(self.image[y0:y1, x0:x1] < 235, axis=2)))

    def polygon_label(
        self,
        vertices_m,
        label: str,
        color: Color = (50, 50, 50),
        scale: float = 0.4,
    ) -> None:
        """`label` naming a polygon: centred on it when it fits inside, else beside it (above,
        below, right or left, on a halo: the first of these inside the drawing area and off the
        labels placed before), never in the margins."""
        pts = np.asarray(vertices_m, dtype=float).reshape(-1, 2)
        w, h = self.text_size_px(label, scale)
        (x0, y0), (x1, y1) = pts.min(axis=0), pts.max(axis=0)
        (c0, r0), (c1, r1) = self.to_px([(x0, y1), (x1, y0)])  # pixel box: top-left, bottom-right
        cc, rc = (c0 + c1) / 2, (r0 + r1) / 2
        inside = w + 4 <= c1 - c0 and h + 4 <= r1 - r0
        spots = (
            [(cc, rc)]
            if inside
            else [
                (cc, r0 - 4 - h / 2),  # above
                (cc, r1 + 4 + h / 2 + 2),  # below
                (c1 + 4 + w / 2, rc),  # right
                (c0 - 4 - w / 2, rc),  # left
            ]
        )
        left, top, right, bottom = self.margins_px
        boxes = []
        for col, row in spots:
            box = (col - w / 2 - 2, row - h / 2 - 2, col + w / 2 + 2, row + h / 2 + 4)
            within = (
                left <= box[0]
                and box[2] <= self.width_px - right
                and top <= box[1]
                and box[3] <= self.height_px - bottom
            )
            free = not any(_overlap(box, other) for other in self._label_boxes)
            boxes.append((not within, not free, len(boxes), col, row))
            if within and free:
                break
        _, _, _, col, row = min(boxes)
        col = min(max(left + 2 + w / 2, col), self.width_px - right - 2 - w / 2)
        row = min(max(top + 2 + h / 2, row), self.height_px - bottom - 4 - h / 2)
        self._label_boxes.append(
            (col - w / 2 - 2, row - h / 2 - 2, col + w / 2 + 2, row + h / 2 + 4)
        )
        self.text_px((col - w / 2, row + h / 2), label, color, scale, halo=not inside)

    def marker_px(self, xy_px: Sequence[float], color: Color, kind: str, size_px: int = 6) -> None:
        """A mark of fixed pixel size at pixel (column, row): "cross" (x), "plus" or "square"."""
        c, r = int(round(xy_px[0])), int(round(xy_px[1]))
        s = int(size_px)
        if kind == "cross":
            cv2.line(self.image, (c - s, r - s), (c + s, r + s), color, 2, cv2.LINE_AA)
            cv2.line(self.image, (c - s, r + s), (c + s, r - s), color, 2, cv2.LINE_AA)
        elif kind == "plus":
            cv2.line(self.image, (c - s, r), (c + s, r), color, 2, cv2.LINE_AA)
            cv2.line(self.image, (c, r - s), (c, r + s), color, 2, cv2.LINE_AA)
        elif kind == "square":
            cv2.rectangle(self.image, (c - s, r - s), (c + s, r + s), color, -1)
        else:
            raise ValueError(f"marker kind {kind!r}: expected cross, plus or square")

    def marker(self, p_m: Sequence[float], color: Color, kind: str, size_px: int = 6) -> None:
        """`marker_px` at world point `p_m`."""
        self.marker_px(self.to_px([p_m])[0], color, kind, size_px)

    def dashed_polyline(
        self, pts_m, color: Color, thickness: int = 1, dash_px: float = 8.0
    ) -> None:
        """A chain of segments through `pts_m` drawn as dashes `dash_px` long with gaps as long
        (the pattern runs on across vertices)."""
        pts = self.to_px(pts_m)
        on, left = True, float(dash_px)
        for a, b in zip(pts, pts[1:]):
            length = float(np.hypot(*(b - a)))
            pos = 0.0
            while pos < length:
                run = min(left, length - pos)
                if on:
                    p0 = a + (b - a) * (pos / length)
                    p1 = a + (b - a) * ((pos + run) / length)
                    q0 = np.round(p0 * _SCALE).astype(int)
                    q1 = np.round(p1 * _SCALE).astype(int)
                    cv2.line(
                        self.image,
                        tuple(q0),
                        tuple(q1),
                        color,
                        int(thickness),
                        cv2.LINE_AA,
                        SHIFT_BITS,
                    )
                pos += run
                left -= run
                if left <= 1e-9:
                    on, left = not on, float(dash_px)

    def text_size_px(self, label: str, scale: float = 0.45) -> tuple[int, int]:
        (w, h), _ = cv2.getTextSize(label, FONT, scale, 1)
        return w, h


def _overlap(a: Sequence[float], b: Sequence[float]) -> bool:
    """Boxes (left, top, right, bottom) that share some area."""
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def legend_width_px(entries: Sequence[tuple[str, Color, str]], scale: float = LEGEND_SCALE) -> int:
    """The right margin (px) a legend of `entries` needs: swatch, gap, longest label, padding."""
    widest = max(
        (cv2.getTextSize(label, FONT, scale, 1)[0][0] for label, _, _ in entries), default=0
    )
    return 2 * _LEGEND_PAD_PX + _SWATCH_PX + _SWATCH_GAP_PX + widest


def notes_height_px(
    lines: Sequence[tuple[str, Color]], width_px: int, scale: float = LEGEND_SCALE
) -> int:
    """How tall (px) `Canvas.notes` writes `lines` wrapped to `width_px`."""
    return len(_wrapped(lines, width_px, scale)) * _note_row_px(scale) + 8


def _note_row_px(scale: float) -> int:
    return cv2.getTextSize("Ag", FONT, scale, 1)[0][1] + 8


def _wrapped(lines: Sequence[tuple[str, Color]], width_px: int, scale: float):
    return [(part, color) for text, color in lines for part in wrap_text(text, width_px, scale)]


def wrap_text(text: str, width_px: int, scale: float = LEGEND_SCALE) -> list[str]:
    """`text` broken at spaces into lines at most `width_px` wide (a word longer than that is
    cut, so no line runs past the width)."""
    lines: list[str] = []
    line = ""
    for word in text.split():
        candidate = f"{line} {word}" if line else word
        if cv2.getTextSize(candidate, FONT, scale, 1)[0][0] <= width_px:
            line = candidate
            continue
        if line:
            lines.append(line)
        while cv2.getTextSize(word, FONT, scale, 1)[0][0] > width_px and len(word) > 1:
            cut = len(word)
            while cut > 1 and cv2.getTextSize(word[:cut], FONT, scale, 1)[0][0] > width_px:
                cut -= 1
            lines.append(word[:cut])
            word = word[cut:]
        line = word
    if line:
        lines.append(line)
    return lines or [""]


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
