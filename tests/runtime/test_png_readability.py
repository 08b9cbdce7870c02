"""Every picture the program writes can be read: a title inside the image, a legend or captions
beside the drawing, nothing drawn in the outer margin (so nothing is cut at the edge), a sane
size; and names go beside what they name (the label helpers of runtime/records/drawing.py)."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from calibration.camera_file import CameraCalibration
from calibration.intrinsics import IntrinsicsResult
from calibration.report import render_report
from calibration.rig import load_rig
from plans.plan import load_plan
from runtime.commands.cameras import FRAME_BORDER_PX, draw_frame, draw_rig_map
from runtime.commands.show import render_plan
from runtime.config import default_fleet
from runtime.execution.preflight import preflight
from runtime.records.drawing import BLACK, BLOB_COLOR, MAX_PIXELS, MAX_SIDE_PX, RED, Canvas
from runtime.records.placement_picture import draw_placements

ROOT = Path(__file__).resolve().parents[2]
LAB = load_plan(ROOT / "plans" / "examples" / "lab.yaml")
EDGE_PX = 4


def ink(img: np.ndarray, background=(255, 255, 255), tol: int = 40) -> np.ndarray:
    """Pixels that differ from the background colour (anything drawn)."""
    return np.any(np.abs(img.astype(int) - np.array(background)) > tol, axis=2)


def assert_readable(img: np.ndarray, title_rows: tuple[int, int], legend_cols: tuple[int, int]):
    drawn = ink(img)
    h, w = drawn.shape
    assert drawn[title_rows[0] : title_rows[1], :].any(), "no title in the top band"
    assert drawn[:, legend_cols[0] : legend_cols[1]].any(), "no legend beside the drawing"
    for side in (drawn[:EDGE_PX], drawn[-EDGE_PX:], drawn[:, :EDGE_PX], drawn[:, -EDGE_PX:]):
        assert not side.any(), "something is drawn in the outer margin (cut at the edge)"
    assert 400 <= min(h, w) and max(h, w) <= MAX_SIDE_PX and h * w <= MAX_PIXELS


def assert_canvas_readable(canvas: Canvas) -> None:
    """A world picture: title above the drawing (clear of it), legend right of it, axes."""
    left, top, right, bottom = canvas.margins_px
    w, h = canvas.width_px, canvas.height_px
    assert_readable(canvas.image, (EDGE_PX, top - 6), (w - right + 6, w - EDGE_PX))
    drawn = ink(canvas.image)
    # the title ends above the drawing: nothing in the rows just above its top edge
    assert not drawn[top - 6 : top - 2, left + 2 : w - right - 2].any(), (
        "title runs into the drawing"
    )
    # axes in metres: tick labels below and left of the drawing
    assert drawn[h - bottom + 4 : h - EDGE_PX, left:].any()
    assert drawn[top:, EDGE_PX : left - 2].any()


def test_show_picture_of_the_lab_plan_is_readable():
    canvas, _ = render_plan(LAB)
    assert_canvas_readable(canvas)


def test_micads_picture_is_readable():
    from plans.micad import compute_micads
    from runtime.commands.micads import draw_micads

    scene = LAB.scene
    assert_canvas_readable(
        draw_micads(scene, compute_micads(scene.object.array(), scene.robot_radius_m))
    )


def test_fleet_check_placement_picture_is_readable():
    assert_canvas_readable(draw_placements(LAB, preflight(default_fleet(), LAB)))


def test_rig_map_of_cameras_preview_is_readable():
    rig = load_rig(ROOT / "plans" / "rigs" / "lab.yaml")
    img = draw_rig_map(rig, LAB.scene, LAB, title="rig lab.yaml")
    assert_readable(img, (4, 56), (img.shape[1] - 300, img.shape[1]))


def test_camera_preview_frame_keeps_a_blob_at_its_edge_whole_with_pixel_axes():
    image = np.full((512, 640), 20, np.uint8)
    edge_blob = SimpleNamespace(x_px=1.0, y_px=510.0, sigma_px=1.5, rejected=None)
    far_blob = SimpleNamespace(x_px=635.0, y_px=3.0, sigma_px=1.5, rejected="elongated (2 > 1.6)")
    frame = SimpleNamespace(image=image, camera="cam-1", index=3, t_s=1.25)
    img = draw_frame(frame, [edge_blob, far_blob])
    left, top, right, bottom = FRAME_BORDER_PX
    band = img.shape[0] - (512 + top + bottom)  # the title band above the framed image
    assert band > 20 and ink(img[:band], background=(30, 30, 30)).any()  # its text
    below = img[band:]
    # the blob at the bottom-left corner: its circle reaches into the border, whole
    r = max(10, int(round(3 * 1.5)) + 6)
    cx, cy = left + 1, top + 510
    ring = np.array(
        [[cx + r * math.cos(a), cy + r * math.sin(a)] for a in np.linspace(0, 6.28, 64)]
    )
    assert all(0 <= x < below.shape[1] and 0 <= y < below.shape[0] for x, y in ring)
    blob = np.all(np.abs(below.astype(int) - BLOB_COLOR) < 60, axis=2)
    assert blob[cy + r - 3 : cy + r + 3, cx - 3 : cx + 3].any()  # the ring's bottom, in the border
    # pixel axes in the border, and nothing at the picture's edge
    drawn = ink(below)
    assert drawn[top + 512 + 4 : -EDGE_PX, left:].any() and drawn[top:, EDGE_PX : left - 4].any()
    for side in (drawn[-EDGE_PX:], drawn[:, :EDGE_PX], drawn[:, -EDGE_PX:]):
        assert not side.any()


def test_calibration_report_is_readable():
    k = np.array([[430.0, 0.0, 322.0], [0.0, 430.0, 255.0], [0.0, 0.0, 1.0]])
    cal = CameraCalibration(
        "cam-1", (640, 512), k, np.array([-0.25, 0.07, 3e-4, -2e-4, -0.003]), None, None
    )
    rng = np.random.default_rng(3)
    views = [f"view_{i:02d}.png" for i in range(8)]
    points = {}
    for v in views:  # a 9 x 6 grid of corners somewhere in the image per view
        gx, gy = np.meshgrid(np.arange(9) * 22.0, np.arange(6) * 22.0)
        x0, y0 = rng.uniform(20, 400), rng.uniform(20, 350)
        points[v] = np.column_stack([gx.ravel() + x0, gy.ravel() + y0]).astype(np.float32)
    result = IntrinsicsResult(
        calibration=cal,
        rms_px=0.05,
        views_used=views,
        views_rejected=[],
        per_view_rms_px={v: 0.03 + 0.01 * i for i, v in enumerate(views)},
        points_px=points,
        tilts_deg={v: 20.0 + i for i, v in enumerate(views)},
        warnings=["coverage: no corners in 2 of 9 cells " + "(move the board there) " * 3],
    )
    img = render_report(result)
    assert_readable(img, (4, 40), (img.shape[1] // 3, img.shape[1]))


# -- labels beside what they name -----------------------------------------------------------
def _box_hits_disc(box, centre_px, radius_px) -> bool:
    x = min(max(centre_px[0], box[0]), box[2])
    y = min(max(centre_px[1], box[1]), box[3])
    return math.hypot(x - centre_px[0], y - centre_px[1]) < radius_px


@pytest.mark.parametrize("away", [(-1.0, 0.0), (0.0, 1.0), (0.7, 0.7), (0.3, -0.9)])
def test_a_label_beside_a_disc_covers_neither_the_disc_nor_the_side_it_is_kept_from(away):
    canvas = Canvas((0, 0, 4, 3), px_per_m=100, margin_px=(60, 50, 200, 50))
    at = np.array([2.0, 1.5])
    box = canvas.label_beside(at, 0.2, at + np.array(away), "scout-1", RED)
    centre = canvas.to_px([at])[0]
    assert not _box_hits_disc(box, centre, 0.2 * 100)
    label_centre = np.array([(box[0] + box[2]) / 2, (box[1] + box[3]) / 2]) - centre
    towards = np.array([away[0], -away[1]])  # pixel rows grow downwards
    assert float(label_centre @ towards) < 0  # on the far side from the point it avoids


def test_labels_at_the_same_place_do_not_cover_each_other_and_stay_in_the_drawing():
    canvas = Canvas((0, 0, 4, 3), px_per_m=100, margin_px=(60, 50, 200, 50))
    boxes = [
        canvas.label_beside((0.05, 0.05), 0.1, (1.0, 1.0), name, BLACK)
        for name in ("scout-1", "scout-2: paused at step 4", "scout-3")
    ]
    for i, a in enumerate(boxes):
        assert (
            a[0] >= 0 and a[1] >= 0 and a[2] <= canvas.width_px - 200 and a[3] <= canvas.height_px
        )
        for b in boxes[i + 1 :]:
            assert not (a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]), (a, b)
