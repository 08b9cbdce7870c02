"""The canvas draws world geometry (metres, y up) where it belongs and writes real PNG files."""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest
from shapely.geometry import Point, box

from runtime.records.drawing import BLACK, RED, WHITE, Canvas, DrawingError


def pixel_at(img: np.ndarray, canvas: Canvas, x_m: float, y_m: float) -> tuple[int, ...]:
    col, row = np.round(canvas.to_px([(x_m, y_m)])[0]).astype(int)
    return tuple(int(v) for v in img[row, col])


def test_filled_polygon_read_back_from_png_covers_its_inside_only(tmp_path):
    canvas = Canvas(bounds_m=(0.0, 0.0, 4.0, 3.0), px_per_m=50, margin_px=10)
    # A triangle in the lower-left: right angle at (0.5, 0.5).
    canvas.polygon([(0.5, 0.5), (2.5, 0.5), (0.5, 2.5)], RED, fill=True)
    out = canvas.save_png(tmp_path / "tri.png")
    img = cv2.imread(str(out), cv2.IMREAD_COLOR)
    assert img is not None and img.shape == (canvas.height_px, canvas.width_px, 3)
    assert pixel_at(img, canvas, 1.0, 1.0) == RED  # inside
    assert pixel_at(img, canvas, 0.7, 2.0) == RED  # inside, near the top vertex
    assert pixel_at(img, canvas, 2.0, 2.0) == WHITE  # beyond the hypotenuse
    assert pixel_at(img, canvas, 3.5, 0.7) == WHITE  # right of the triangle
    assert pixel_at(img, canvas, 1.0, 0.3) == WHITE  # below it: y is up, not down


def test_y_axis_points_up_and_margin_is_kept():
    canvas = Canvas(bounds_m=(-1.0, 2.0, 1.0, 3.0), px_per_m=100, margin_px=7)
    np.testing.assert_allclose(canvas.to_px([(-1.0, 3.0)]), [[7, 7]])  # top-left corner
    np.testing.assert_allclose(canvas.to_px([(1.0, 2.0)]), [[207, 107]])  # bottom-right
    assert (canvas.width_px, canvas.height_px) == (215, 115)
    pts = np.array([[0.3, 2.2], [-0.9, 2.95]])
    np.testing.assert_allclose(canvas.to_m(canvas.to_px(pts)), pts)


def test_circle_radius_is_in_metres():
    canvas = Canvas(bounds_m=(0, 0, 2, 2), px_per_m=100, margin_px=0)
    canvas.circle((1.0, 1.0), 0.5, BLACK, fill=True)
    assert pixel_at(canvas.image, canvas, 1.45, 1.0) == BLACK
    assert pixel_at(canvas.image, canvas, 1.0, 0.55) == BLACK
    assert pixel_at(canvas.image, canvas, 1.55, 1.0) == WHITE
    assert pixel_at(canvas.image, canvas, 1.4, 1.4) == WHITE  # 0.566 m from centre


def test_shape_fill_leaves_holes_empty():
    canvas = Canvas(bounds_m=(0, 0, 2, 2), px_per_m=100, margin_px=0)
    ring = box(0.2, 0.2, 1.8, 1.8).difference(Point(1, 1).buffer(0.4))
    canvas.shape(ring, RED, fill=True)
    assert pixel_at(canvas.image, canvas, 0.4, 0.4) == RED
    assert pixel_at(canvas.image, canvas, 1.0, 1.0) == WHITE


def test_translucent_fill_blends_with_background():
    canvas = Canvas(bounds_m=(0, 0, 1, 1), px_per_m=100, margin_px=0)
    canvas.polygon([(0, 0), (1, 0), (1, 1), (0, 1)], BLACK, fill=True, alpha=0.5)
    b, g, r = pixel_at(canvas.image, canvas, 0.5, 0.5)
    assert 120 <= b <= 135 and b == g == r


def test_lines_arrows_points_and_text_change_pixels_near_them():
    canvas = Canvas(bounds_m=(0, 0, 3, 1), px_per_m=100, margin_px=5)
    canvas.polyline([(0.1, 0.5), (0.9, 0.5)], BLACK, 3)
    canvas.arrow((1.1, 0.5), (1.9, 0.5), BLACK, 3)
    canvas.point((2.2, 0.5), BLACK, 4)
    canvas.text((2.4, 0.4), "k=3", BLACK)
    img = canvas.image
    assert pixel_at(img, canvas, 0.5, 0.5) == BLACK
    assert pixel_at(img, canvas, 1.5, 0.5) == BLACK
    assert pixel_at(img, canvas, 2.2, 0.5) == BLACK
    assert pixel_at(img, canvas, 0.5, 0.8) == WHITE
    col0, _ = canvas.to_px([(2.4, 0.4)])[0].astype(int)
    assert (img[:, col0:] < 128).any()  # the label was drawn


def test_save_png_replaces_the_file_atomically_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "sub" / "pic.png"
    Canvas((0, 0, 1, 1), px_per_m=10).save_png(target)
    first = target.read_bytes()
    canvas = Canvas((0, 0, 1, 1), px_per_m=10)
    canvas.polygon([(0, 0), (1, 0), (1, 1)], RED, fill=True)
    canvas.save_png(target)
    assert target.read_bytes() != first
    assert os.listdir(target.parent) == ["pic.png"]


def test_save_png_into_a_file_instead_of_a_folder_raises_drawing_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(DrawingError, match="cannot write"):
        Canvas((0, 0, 1, 1)).save_png(blocker / "pic.png")


@pytest.mark.parametrize("bounds", [(0, 0, 0, 1), (1, 0, 0, 1), (0, 2, 1, 1)])
def test_empty_bounds_are_rejected(bounds):
    with pytest.raises(ValueError):
        Canvas(bounds)
