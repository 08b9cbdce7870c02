"""A real browser on `--serve-web`: headless Chromium (software WebGL) opens the printed URL while
a simulated closed-loop run streams into it, and later the finished run through
`micad review RUN --serve-web`; each screenshot must show the run: the three robots' colours
(runtime/records/palette.py) inside the floor map where the recording puts the robots, and the
camera panels with a camera frame and its blobs.

Slow (a real-time run, a browser rendering in software): two screenshots in all. Skipped, with
the reason, where Chromium is not installed (.ci/run installs Debian's `chromium`). Set
MICAD_SCREENSHOTS=DIR to keep the screenshots.
"""

from __future__ import annotations

import math
import os
import shutil
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from test_run_cli import wait_for_steps
from test_web_viewer import OPEN_PLAN, ROOT, Served, assert_nothing_left

if str(ROOT) not in sys.path:  # for tests.tools
    sys.path.insert(0, str(ROOT))

from plans.plan import load_plan  # noqa: E402
from runtime.records import palette  # noqa: E402
from runtime.records.review import read_rows  # noqa: E402
from tests.tools.browser import Chromium, chromium_binary  # noqa: E402

pytestmark = pytest.mark.skipif(
    chromium_binary() is None,
    reason="no chromium on PATH (Debian: apt-get install chromium; .ci/run installs it)",
)

SIZE = (1280, 800)
#: A robot's body on screen must be at least this share of the disc its radius makes there.
MIN_BODY_SHARE = 0.4
#: How far (m) a robot on screen may be from where the recording has it at the step shown.
PLACE_TOLERANCE_M = 0.12
#: Longest wait (s) for the browser to draw a recording served from a file.
REVIEW_DRAW_S = 180.0
REVIEW_SHOTS = 3
LIVE_SHOTS = 2


def floor_box(rgb: np.ndarray) -> tuple[int, int, int, int]:
    """(left, top, right, bottom) px of the workspace outline (palette.WORKSPACE), the longest
    lines of that grey in the picture."""
    grey = np.abs(rgb.astype(int) - np.array(palette.WORKSPACE)).max(axis=2) < 20
    rows, cols = grey.sum(axis=1), grey.sum(axis=0)
    r = np.flatnonzero(rows > 0.6 * rows.max())
    c = np.flatnonzero(cols > 0.6 * cols.max())
    assert len(r) >= 2 and len(c) >= 2 and rows.max() > 100, "no workspace outline on screen"
    return int(c.min()), int(r.min()), int(c.max()), int(r.max())


def robot_places(rgb: np.ndarray, box, workspace, radius_m: float) -> dict[int, tuple]:
    """Fleet index -> (x_m, y_m) of the largest blob of that robot's colour inside the floor
    box, as big as a body at least, mapped through the box (rerun's 2D view: y down)."""
    left, top, right, bottom = box
    x0, y0, x1, y1 = workspace
    px_per_m = (right - left) / (x1 - x0)
    hsv = cv2.cvtColor(np.ascontiguousarray(rgb[:, :, ::-1]), cv2.COLOR_BGR2HSV).astype(int)
    inside = np.zeros(rgb.shape[:2], bool)
    inside[top + 3 : bottom - 2, left + 3 : right - 2] = True
    found = {}
    for i, color in enumerate(palette.ROBOTS):
        hue = int(cv2.cvtColor(np.uint8([[color[::-1]]]), cv2.COLOR_BGR2HSV)[0, 0, 0])
        mask = inside & (np.abs(hsv[:, :, 0] - hue) < 8) & (hsv[:, :, 1] > 100)
        mask &= hsv[:, :, 2] > 60
        n, _, stats, centres = cv2.connectedComponentsWithStats(mask.astype(np.uint8))
        if n < 2:
            continue
        k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        if stats[k, cv2.CC_STAT_AREA] < MIN_BODY_SHARE * math.pi * (radius_m * px_per_m) ** 2:
            continue
        cx, cy = centres[k]
        found[i] = (x0 + (cx - left) / px_per_m, y0 + (cy - top) / px_per_m)
    return found


def believed_by_step(rows, ids) -> dict[int, dict[int, np.ndarray]]:
    """step -> fleet index -> (n, 2) believed positions logged during that step."""
    out: dict[int, dict[int, list]] = {}
    for i, rid in enumerate(ids):
        for r in rows:
            if r.entity == f"world/robots/{rid}/believed" and "x_m" in r.values:
                out.setdefault(int(r.step or 0), {}).setdefault(i, []).append(
                    (r.values["x_m"], r.values["y_m"])
                )
    return {s: {i: np.array(p) for i, p in d.items()} for s, d in out.items()}


def steps_shown(places, by_step) -> list[int]:
    """The steps at which every robot on screen is within PLACE_TOLERANCE_M of a position the
    recording has for it then."""
    ok = []
    for step, tracks in sorted(by_step.items()):
        if all(
            i in tracks and np.hypot(*(tracks[i] - np.array(p)).T).min() <= PLACE_TOLERANCE_M
            for i, p in places.items()
        ):
            ok.append(step)
    return ok


def camera_frame_shown(rgb: np.ndarray, box) -> bool:
    """A camera frame (mostly dark IR image) with bright blobs (palette.BLOB) below the floor
    map, where the blueprint puts the camera panels."""
    below = rgb[box[3] + 20 :, : box[2] + 40].astype(int)
    dark = (below.max(axis=2) < 35).sum()
    blobs = (np.abs(below - np.array(palette.BLOB)).max(axis=2) < 40).sum()
    return dark > 4000 and blobs >= 3


def keep(png: bytes, tmp_path: Path, name: str) -> np.ndarray:
    path = tmp_path / name
    path.write_bytes(png)
    if os.environ.get("MICAD_SCREENSHOTS"):
        shutil.copy(path, Path(os.environ["MICAD_SCREENSHOTS"]) / name)
    bgr = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    assert bgr is not None and bgr.shape[1] == SIZE[0]  # the height is the window's less its frame
    return bgr[:, :, ::-1]


def test_the_browser_shows_the_run_live_and_after_the_grasp(tmp_path):
    plan = load_plan(OPEN_PLAN)
    ids = ("scout-1", "scout-2", "scout-3")
    runs = tmp_path / "runs"
    served: list[Served] = []
    try:
        with Chromium(tmp_path / "profile", size=SIZE) as browser:
            served.append(Served("run", str(OPEN_PLAN), "--speed", "1", "--runs-dir", str(runs)))
            run = served[-1]
            url = run.wait_line("view: ").removeprefix("view: ")
            page = browser.open(url)
            run_dir = wait_for_steps(runs, len(plan.steps) // 3, run.proc, timeout_s=300)
            for _ in range(LIVE_SHOTS):  # while the run goes on (the viewer may lag it)
                mid = keep(page.screenshot(), tmp_path, "mid-run.png")
                live = robot_places(mid, floor_box(mid), plan.scene.workspace, 0.2)
                if len(live) == 3 or run.proc.poll() is not None:
                    break
            assert run.proc.poll() is None, "the run ended before the live screenshot"
            status, _ = run.finish(timeout_s=300)
            assert status == 0, run.err[-5:]
            assert_nothing_left(run, url)
            by_step = believed_by_step(read_rows(run_dir)[0], ids)
            # live: the robots in their colours where the recording has them (at the step the
            # viewer has got to: on a loaded machine it lags the run)
            assert sorted(live) == [0, 1, 2], f"robot colours on screen: {live}"
            assert steps_shown(live, by_step), live

            served.append(Served("review", str(run_dir)))
            review = served[-1]
            url = review.wait_line("view: ").removeprefix("view: ")
            review.wait_line("micad: serving")
            page = browser.open(url)
            deadline = time.monotonic() + REVIEW_DRAW_S
            for _ in range(REVIEW_SHOTS):  # the file loads in one go; right once it is drawn
                after = keep(page.screenshot(), tmp_path, "after-grasp.png")
                box = floor_box(after)
                places = robot_places(after, box, plan.scene.workspace, 0.2)
                shown = steps_shown(places, by_step)
                drawn = camera_frame_shown(after, box)
                if (drawn and len(plan.steps) - 1 in shown) or time.monotonic() > deadline:
                    break
            review.proc.terminate()
            review.finish()
            assert_nothing_left(review, url)
    finally:
        for s in served:
            if s.proc.poll() is None:
                s.proc.kill()
                s.proc.wait()
    assert sorted(places) == [0, 1, 2], f"robot colours on screen: {places}"
    assert len(plan.steps) - 1 in shown, (places, shown)  # the end: after the grasp
    assert drawn, "no camera frame with blobs in the camera panels"
