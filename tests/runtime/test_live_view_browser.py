"""A real browser on `--serve-web`: headless Chromium (software WebGL) opens the printed URL while
a simulated closed-loop run streams into it, and later the finished run through
`micad review RUN --serve-web`; each screenshot must show the run: the floor map (found by the
planned path drawn in it) with the robots' colours (runtime/records/palette.py) where the
recording puts the robots: live, at the step the viewer has got to; after the run, all three at
the grasp that ends it.

Slow (a run at twice real time, a browser rendering in software): two screenshots in all. Skipped, with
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
from test_web_viewer import OPEN_PLAN, ROOT, Served, assert_nothing_left, viewer_ports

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
REVIEW_DRAW_S = 360.0
#: Pause (s) between two screenshots of the review page that did not show the end yet.
REVIEW_POLL_S = 10.0
LIVE_SHOTS = 2


def floor_map(rgb: np.ndarray, plan) -> tuple[float, float, float, float, float]:
    """Where the floor map is on screen, from the planned path drawn in it (palette.PATH, the
    left part of the picture): (px per m, column and row of the path's lowest x and y, and that
    x and y in metres). rerun's 2D view keeps metres square, y down."""
    rows, cols = np.nonzero(_path_pixels(rgb))
    assert len(cols) > 100, "no planned path drawn: the floor map is not on screen"
    xy = np.array([(p[0], p[1]) for p in plan.path])
    (x0, y0), (x1, y1) = xy.min(axis=0), xy.max(axis=0)
    if x1 - x0 >= y1 - y0:
        scale = (cols.max() - cols.min()) / (x1 - x0)
    else:
        scale = (rows.max() - rows.min()) / (y1 - y0)
    # the path line is a few pixels thick: its middle is where the path is
    return float(scale), float(cols.min()), float(rows.min() + 1), float(x0), float(y0)


def _path_pixels(rgb: np.ndarray) -> np.ndarray:
    region = rgb[:, : int(rgb.shape[1] * 0.6)].astype(int)
    return np.abs(region - np.array(palette.PATH)).max(axis=2) < 40


def path_drawn(rgb: np.ndarray) -> bool:
    """Whether the floor map is drawn yet (not the viewer's loading splash)."""
    return int(_path_pixels(rgb).sum()) > 100


#: what joins the pieces of a robot's body that the lines drawn over it leave (`robot_places`)
_CLOSE_GAPS = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))


def robot_places(rgb: np.ndarray, floor, radius_m: float) -> dict[int, tuple]:
    """Fleet index -> (x_m, y_m) of the largest blob of that robot's colour in the floor map's
    part of the picture, as big as a body at least, mapped through `floor` (`floor_map`). The
    body's heading line, its label and the rings drawn over it may cut it in pieces a few px
    apart (a robot at the grasp was found as 341 + 250 px against the 551 px asked): gaps of up
    to 4 px are closed before the blobs are measured."""
    scale, c0, r0, x0, y0 = floor
    hsv = cv2.cvtColor(np.ascontiguousarray(rgb[:, :, ::-1]), cv2.COLOR_BGR2HSV).astype(int)
    inside = np.zeros(rgb.shape[:2], bool)
    inside[40 : int(rgb.shape[0] * 0.72), : int(rgb.shape[1] * 0.58)] = True
    found = {}
    for i, color in enumerate(palette.ROBOTS):
        hue = int(cv2.cvtColor(np.uint8([[color[::-1]]]), cv2.COLOR_BGR2HSV)[0, 0, 0])
        mask = inside & (np.abs(hsv[:, :, 0] - hue) < 8) & (hsv[:, :, 1] > 100)
        mask &= hsv[:, :, 2] > 60
        body = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_CLOSE, _CLOSE_GAPS)
        n, _, stats, centres = cv2.connectedComponentsWithStats(body)
        if n < 2:
            continue
        k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        if stats[k, cv2.CC_STAT_AREA] < MIN_BODY_SHARE * math.pi * (radius_m * scale) ** 2:
            continue
        cx, cy = centres[k]
        found[i] = (x0 + (cx - c0) / scale, y0 + (cy - r0) / scale)
    return found


def truth_shown(rgb: np.ndarray) -> bool:
    """The simulator's ground truth (palette.TRUTH outlines) drawn in the floor map."""
    region = rgb[40 : int(rgb.shape[0] * 0.72), : int(rgb.shape[1] * 0.58)].astype(int)
    return (np.abs(region - np.array(palette.TRUTH)).max(axis=2) < 40).sum() > 200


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
    ok: list[int] = []
    if not places:
        return ok  # nothing on screen matches nothing
    for step, tracks in sorted(by_step.items()):
        if all(
            i in tracks and np.hypot(*(tracks[i] - np.array(p)).T).min() <= PLACE_TOLERANCE_M
            for i, p in places.items()
        ):
            ok.append(step)
    return ok


def keep(png: bytes, tmp_path: Path, name: str) -> np.ndarray:
    path = tmp_path / name
    path.write_bytes(png)
    if os.environ.get("MICAD_SCREENSHOTS"):
        shutil.copy(path, Path(os.environ["MICAD_SCREENSHOTS"]) / name)
    bgr = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    assert bgr is not None and bgr.shape[1] == SIZE[0]  # the height is the window's less its frame
    return bgr[:, :, ::-1]


@pytest.mark.timeout(1200)  # a real-time run, then a viewer loading in software rendering
def test_the_browser_shows_the_run_live_and_after_the_grasp(tmp_path):
    plan = load_plan(OPEN_PLAN)
    ids = ("scout-1", "scout-2", "scout-3")
    runs = tmp_path / "runs"
    served: list[Served] = []
    try:
        with Chromium(tmp_path / "profile", size=SIZE) as browser:
            served.append(Served("run", str(OPEN_PLAN), "--speed", "2", "--runs-dir", str(runs)))
            run = served[-1]
            url = run.wait_line("view: ").removeprefix("view: ")
            page = browser.open(url)
            run_dir = wait_for_steps(runs, len(plan.steps) // 3, run.proc, timeout_s=300)
            for _ in range(LIVE_SHOTS):  # while the run goes on (the viewer may lag it)
                mid = keep(page.screenshot(), tmp_path, "mid-run.png")
                live = robot_places(mid, floor_map(mid, plan), plan.scene.robot_radius_m)
                if len(live) == 3 or run.proc.poll() is not None:
                    break
            assert run.proc.poll() is None, "the run ended before the live screenshot"
            status, _ = run.finish(timeout_s=300)
            assert status == 0, run.err[-5:]
            assert_nothing_left(run, url)
            by_step = believed_by_step(read_rows(run_dir)[0], ids)
            # live: the floor map and what the stream has brought so far: robots in their
            # colours where the recording has them at the step the viewer has got to (on a
            # loaded machine it lags the run by minutes: it takes in about one chunk of the
            # stream per frame it draws in software), the simulator's truth before any belief
            assert live or truth_shown(mid), "the live floor map shows nothing of the run"
            assert not live or steps_shown(live, by_step), live

            # the page again from the same origin (the live run's port, free again): the viewer
            # comes from the browser's cache, warm, not through its cold-load splash
            served.append(Served("review", str(run_dir), web_port=viewer_ports(url)[1]))
            review = served[-1]
            url = review.wait_line("view: ").removeprefix("view: ")
            review.wait_line("micad: serving")
            browser.close_page(page)  # it would go on taking in the live stream's backlog
            page = browser.open(url)
            deadline = time.monotonic() + REVIEW_DRAW_S
            while True:  # the file loads in one go; right once it is drawn
                after = keep(page.screenshot(), tmp_path, "after-grasp.png")
                drawn = path_drawn(after)
                places = (
                    robot_places(after, floor_map(after, plan), plan.scene.robot_radius_m)
                    if drawn
                    else {}
                )
                shown = steps_shown(places, by_step)
                # all three robots at the end: the file is drawn in pieces, and two robots at the
                # grasp may be on screen before the third is
                done = sorted(places) == [0, 1, 2] and len(plan.steps) - 1 in shown
                if done or time.monotonic() > deadline:
                    break
                time.sleep(REVIEW_POLL_S)  # polling the page: it says nothing when it has drawn
            review.proc.terminate()
            review.finish()
            assert_nothing_left(review, url)
    finally:
        for s in served:
            if s.proc.poll() is None:
                s.proc.kill()
                s.proc.wait()
    assert drawn, "the viewer never drew the finished run"
    assert sorted(places) == [0, 1, 2], f"robot colours on screen: {places}"
    assert len(plan.steps) - 1 in shown, (places, shown)  # the end: after the grasp
