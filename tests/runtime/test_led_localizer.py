"""The IR-LED localizer on rendered frames of the lab rig: robots found and identified within
their bounds, strays and unknown constellations refused, occluded robots, each LED point's noise
carried through the lens and onto its plane, a robot in an overlap averaging two cameras'
calibration errors, and the live `LedLocalizer` waiting for frames after `since_s`, skipping a
stalled camera, timing out."""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from calibration.projection import backproject_to_plane
from calibration.rig import LedPattern, RigError, load_rig
from drivers.camera.frame import Frame
from drivers.camera.source import CameraError, CameraTimeout
from drivers.sim.ir_camera import IrCameraModel, IrCameraParams, StrayReflection, render_ir_image
from plans.geometry import to_world
from runtime.localization.blobs import Blob
from runtime.localization.calibration_scale import image_rms
from runtime.localization.fix_bound import DEFAULT_BOUND
from runtime.localization.led_localizer import (
    DEFAULT_LOCALIZER,
    LedLocalizer,
    camera_blobs,
    localize_frame_set,
    plane_points,
    rig_frame_period_s,
)
from runtime.localization.localizer import Localizer

ROOT = Path(__file__).resolve().parents[2]
# the simulated cameras are exactly their files, and the files say so (floor rms_m 0)
RIG = load_rig(ROOT / "plans" / "rigs" / "lab.yaml")
RIG = dataclasses.replace(
    RIG,
    cameras=tuple(
        dataclasses.replace(c, calibration=dataclasses.replace(c.calibration, floor={"rms_m": 0.0}))
        for c in RIG.cameras
    ),
)
PARAMS = IrCameraParams(bit_depth=8, stray_reflections=0, seed=4)
POSES = {"scout-1": (2.2, 1.8, 0.4), "scout-2": (6.5, 4.2, -1.2), "scout-3": (10.2, 5.8, 2.5)}


def render_set(poses, *, rig=RIG, params=PARAMS, seed=0, t_s=5.0, strays=()):
    rng = np.random.default_rng(seed)
    frames = {}
    for cam in RIG.cameras:
        if strays:
            image = IrCameraModel(cam.calibration, rig, None, params, strays).render(poses, rng)
        else:
            image = render_ir_image(cam.calibration, rig, poses, None, params, rng)
        frames[cam.id] = Frame(cam.id, t_s, image)
    return frames


def with_pattern(robot_id: str, leds_m) -> object:
    """The rig with another LED pattern on one robot (what the simulator renders)."""
    pats = tuple(
        LedPattern(p.robot_id, np.asarray(leds_m, float), p.height_m)
        if p.robot_id == robot_id
        else p
        for p in RIG.patterns
    )
    return dataclasses.replace(RIG, patterns=pats)


def assert_fix_is_right(fix, pose):
    err = math.hypot(fix.x_m - pose[0], fix.y_m - pose[1])
    assert err <= fix.bound_m, (err, fix)
    assert fix.bound_m < 0.003  # with the rig's LED height and lean tolerances, and overlaps
    assert abs((fix.heading_rad - pose[2] + math.pi) % (2 * math.pi) - math.pi) < math.radians(0.3)


@pytest.mark.parametrize("bits", [8, 16])
def test_every_robot_is_found_identified_and_within_its_bound(bits):
    frames = render_set(POSES, params=dataclasses.replace(PARAMS, bit_depth=bits))
    result = localize_frame_set(RIG, frames)
    assert sorted(result.fixes) == sorted(POSES)
    for rid, fix in result.fixes.items():
        assert_fix_is_right(fix, POSES[rid])
        assert fix.leds_used == 5 and fix.time_s == 5.0 and fix.robot_id == rid
    # the recorder's view: each camera's blobs, the matched ones naming robot and LED
    matched = [(m.robot_id, m.led_index) for v in result.views.values() for m in v.matched]
    assert {r for r, _ in matched} == set(POSES)
    for view in result.views.values():
        for m in view.matched:
            assert 0 <= m.blob_index < len(view.blobs)


def test_a_robot_in_the_overlap_of_two_cameras_is_one_robot_seen_by_both():
    pose = (4.3, 3.0, 0.8)
    frames = render_set({"scout-2": pose})
    fix = localize_frame_set(RIG, frames).fixes["scout-2"]
    assert fix.cameras_used == ("cam-1", "cam-2") and fix.leds_used == 5  # fused, not doubled
    assert_fix_is_right(fix, pose)


def test_each_point_carries_its_pixel_noise_through_the_lens_onto_its_plane():
    """The covariance on the LED plane is sigma_px^2 J J^T, J the pixel -> plane Jacobian (by
    finite differences here), also in the image corners where the lens compresses most."""
    for cam in RIG.cameras:
        cal = cam.calibration
        px = np.array([[640.0, 512.0], [1100.0, 800.0], [1250.0, 1000.0], [30.0, 990.0]])
        blobs = [Blob(x, y, 1.0, 1, False, sigma_xy_px=0.1) for x, y in px]
        params = dataclasses.replace(DEFAULT_LOCALIZER, floor_px=0.0)
        xy, cov = plane_points(cal, camera_blobs(cal, blobs, params), 0.45)
        for p, point, c in zip(px, xy, cov):
            q = backproject_to_plane(cal, np.array([p, p + (1e-3, 0.0), p + (0.0, 1e-3)]), 0.45)
            jac = np.column_stack([q[1] - q[0], q[2] - q[0]]) / 1e-3
            assert np.allclose(point, q[0], atol=1e-9)
            assert np.allclose(c, 0.01 * jac @ jac.T, rtol=0, atol=1e-4 * np.abs(c).max())


def test_a_robot_in_an_overlap_averages_the_calibration_errors_of_both_cameras():
    """Two cameras that agree on the robot (runtime/localization/overlap_check.py) are
    averaged: their independent calibration errors partly cancel."""
    declared = dataclasses.replace(
        RIG,
        # the calibration part alone: LEDs exactly at their height, robots upright
        patterns=tuple(
            dataclasses.replace(p, height_tolerance_m=0.0, lean_tolerance_rad=0.0)
            for p in RIG.patterns
        ),
        cameras=tuple(
            dataclasses.replace(
                c, calibration=dataclasses.replace(c.calibration, floor={"rms_m": 0.001})
            )
            for c in RIG.cameras
        ),
    )
    alone = localize_frame_set(declared, render_set({"scout-1": POSES["scout-1"]}))
    both = localize_frame_set(declared, render_set({"scout-2": (4.3, 3.0, 0.8)}))
    # inside its corners one camera's error is the file's figure over the corner scale's rms
    # over the image (runtime/localization/calibration_scale.py)
    p = DEFAULT_LOCALIZER
    spread = image_rms(declared.camera("cam-1").calibration, p.cal_corner_start, p.cal_corner_slope)
    assert 1.05 < spread < 1.2
    one_camera = DEFAULT_BOUND.cal_factor * 0.001 / spread
    assert alone.fixes["scout-1"].cameras_used == ("cam-1",)
    assert one_camera < alone.fixes["scout-1"].bound_m < 1.05 * one_camera
    assert both.fixes["scout-2"].cameras_used == ("cam-1", "cam-2")
    assert both.fixes["scout-2"].bound_m < 0.85 * one_camera
    (verdict,) = both.verdicts
    assert verdict.agree and (verdict.a, verdict.b) == ("cam-1", "cam-2")


def test_a_stray_reflection_inside_a_robot_disc_is_not_taken():
    pose = POSES["scout-1"]
    hidden = [0, 1, 2, 4]  # scout-1 shows LEDs 0, 1, 2, 4; a glint sits where LED 3 would be
    rig = with_pattern("scout-1", RIG.pattern("scout-1").leds_m[hidden])
    led3 = to_world(pose, RIG.pattern("scout-1").leds_m[[3]])[0]
    stray = StrayReflection((led3[0] + 0.005, led3[1] - 0.003, 0.45), 1800.0, 0.95)
    frames = render_set({"scout-1": pose}, rig=rig, strays=[stray])
    fix = localize_frame_set(RIG, frames).fixes["scout-1"]
    assert fix.leds_used == 4
    assert_fix_is_right(fix, pose)


def test_a_partly_occluded_robot_gets_a_larger_bound_and_two_leds_give_none():
    pose = (6.35, 4.0, -1.2)  # under cam-2 only: one camera's bound
    full = localize_frame_set(RIG, render_set({"scout-2": pose})).fixes["scout-2"]
    three = with_pattern("scout-2", RIG.pattern("scout-2").leds_m[[0, 1, 3]])
    fix = localize_frame_set(RIG, render_set({"scout-2": pose}, rig=three)).fixes["scout-2"]
    assert fix.leds_used == 3 and fix.bound_m > full.bound_m
    assert math.hypot(fix.x_m - pose[0], fix.y_m - pose[1]) <= fix.bound_m
    two = with_pattern("scout-2", RIG.pattern("scout-2").leds_m[[0, 1]])
    assert localize_frame_set(RIG, render_set({"scout-2": pose}, rig=two)).fixes == {}


def test_two_robots_close_together_are_not_confused():
    poses = {"scout-1": (6.3, 4.0, 0.0), "scout-3": (6.72, 4.05, 2.0)}  # 2 cm between the discs
    result = localize_frame_set(RIG, render_set(poses))
    assert sorted(result.fixes) == ["scout-1", "scout-3"]
    for rid, fix in result.fixes.items():
        assert_fix_is_right(fix, poses[rid])


def test_an_unknown_constellation_gives_no_fix():
    mirrored = RIG.pattern("scout-1").leds_m * [1.0, -1.0]  # the same distances, not the pattern
    rig = with_pattern("scout-1", mirrored)
    result = localize_frame_set(RIG, render_set({"scout-1": POSES["scout-1"]}, rig=rig))
    assert result.fixes == {}


# ---------------------------------------------------------------------------- live localizer


#: The rig's frame period (s): its cameras' 15 fps
PERIOD_S = rig_frame_period_s(RIG)


class RenderedCamera:
    """A camera source over a still scene: a frame every `period_s` (the rig's 15 fps), stamped
    on its frame clock on `clock`, the image rendered once; `stall` makes it stop delivering
    (reads time out), `die` fail."""

    def __init__(self, camera_id, image, clock, period_s=PERIOD_S):
        self.camera_id = camera_id
        self.image = image
        self.clock = clock
        self.period_s = period_s
        self.stall = threading.Event()
        self.dead = threading.Event()
        self.closed = threading.Event()
        self.index = 0
        self.start_s = clock()

    def read(self, timeout_s):
        if self.dead.is_set():
            raise CameraError(f"camera {self.camera_id}: unplugged")
        if self.stall.is_set():
            self.closed.wait(timeout_s)
            raise CameraTimeout(f"camera {self.camera_id}: no frame within {timeout_s:g} s")
        # the next tick of the camera's frame clock after now
        ticks = math.floor((self.clock() - self.start_s) / self.period_s) + 1
        self.index = max(self.index + 1, ticks)
        t_s = self.start_s + self.index * self.period_s
        self.closed.wait(max(0.0, t_s - self.clock()))
        return Frame(self.camera_id, t_s, self.image, self.index)

    def close(self):
        self.closed.set()


@pytest.fixture
def cameras():
    frames = render_set(POSES)
    cams = {cid: RenderedCamera(cid, f.image, time.monotonic) for cid, f in frames.items()}
    yield cams
    for c in cams.values():
        c.close()


def test_fix_waits_for_a_frame_set_taken_after_since_s(cameras):
    seen = []
    loc = LedLocalizer(RIG, list(cameras.values()), on_result=seen.append, fix_timeout_s=2.0)
    try:
        assert isinstance(loc, Localizer)
        since = time.monotonic() + 0.25  # the robot stops a quarter second from now

        async def ask():
            return await asyncio.gather(*(loc.fix(rid, since) for rid in POSES))

        fixes = asyncio.run(ask())
        for fix, rid in zip(fixes, POSES):
            assert fix is not None and fix.time_s >= since
            assert_fix_is_right(fix, POSES[rid])
        assert loc.frame_sets == 1 and len(seen) == 1  # three robots, one frame set
        assert set(seen[0].views) == set(cameras) and seen[0].missing == {}
    finally:
        loc.close()


def test_a_stalled_camera_is_reported_once_and_skipped(cameras, caplog):
    cameras["cam-2"].stall.set()
    # a fix timeout far beyond the grace: a fix that waited for the stalled camera's frame would
    # take the timeout, one that skipped it the grace (0.15 s) and the frame set's work
    loc = LedLocalizer(RIG, list(cameras.values()), fix_timeout_s=60.0, grace_s=0.15)
    try:
        with caplog.at_level(logging.WARNING, logger="micad.localizer"):
            results = []
            for _ in range(3):
                t0 = time.monotonic()
                fix = asyncio.run(loc.fix("scout-1", time.monotonic()))
                results.append((fix, time.monotonic() - t0, loc.latest))
        for fix, took, result in results:
            assert fix is not None and fix.cameras_used == ("cam-1",)
            assert took < 30.0  # the stalled camera cost the grace period, not the timeout
            assert "cam-2" in result.missing and "cam-2" not in result.views
        warnings = [
            r for r in caplog.records if r.name == "micad.localizer" and "cam-2" in r.message
        ]
        assert len(warnings) == 1
        assert "cam-2" in loc.reported
    finally:
        loc.close()


def test_a_dead_camera_is_skipped_without_waiting(cameras):
    cameras["cam-3"].dead.set()
    loc = LedLocalizer(RIG, list(cameras.values()), fix_timeout_s=2.0, grace_s=0.15)
    try:
        fix = asyncio.run(loc.fix("scout-2", time.monotonic() + 0.1))
        assert fix is not None and fix.robot_id == "scout-2"
        assert "dead" in loc.latest.missing["cam-3"] or "cam-3" in loc.latest.missing["cam-3"]
        # scout-3 stands under cam-3 only: no fix, and no exception either
        assert asyncio.run(loc.fix("scout-3", time.monotonic() + 0.1)) is None
    finally:
        loc.close()


def test_fix_gives_none_after_fix_timeout_when_no_camera_delivers(cameras):
    for c in cameras.values():
        c.stall.set()
    loc = LedLocalizer(RIG, list(cameras.values()), fix_timeout_s=0.3)
    try:
        t0 = time.monotonic()
        assert asyncio.run(loc.fix("scout-1", time.monotonic())) is None
        took = time.monotonic() - t0
        assert took >= 0.28  # it waited for the timeout (a shorter wait would be a bug)
    finally:
        loc.close()


def test_an_unknown_robot_or_camera_is_an_error(cameras):
    loc = LedLocalizer(RIG, list(cameras.values()))
    try:
        with pytest.raises(RigError, match="no robot 'scout-9'"):
            asyncio.run(loc.fix("scout-9", 0.0))
    finally:
        loc.close()
    stranger = RenderedCamera("cam-9", cameras["cam-1"].image, time.monotonic)
    with pytest.raises(RigError, match="cam-9"):
        LedLocalizer(RIG, [stranger])
    stranger.close()
