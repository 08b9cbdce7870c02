"""Identifying robots from LED points on their plane: least-squares poses, stray points rejected,
three LEDs enough and two not, close robots kept apart, unknown or ambiguous constellations
refused."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from calibration.rig import load_rig
from runtime.localization.led_matching import identify, leave_one_out, rigid_fit, transform

ROOT = Path(__file__).resolve().parents[2]
PATTERNS = {p.robot_id: p.leds_m for p in load_rig(ROOT / "plans" / "rigs" / "lab.yaml").patterns}
NOISE_M = 0.0002


def observe(poses, rng, drop=None):
    pts = []
    for rid, pose in poses.items():
        leds = PATTERNS[rid]
        keep = [i for i in range(len(leds)) if not drop or i not in drop.get(rid, ())]
        pts.append(transform(leds[keep], *pose) + rng.normal(0, NOISE_M, (len(keep), 2)))
    return np.vstack(pts)


def run(points):
    return identify(points, np.full(len(points), NOISE_M), PATTERNS)


def test_rigid_fit_recovers_a_pose_exactly():
    leds = PATTERNS["scout-1"]
    theta, t, res = rigid_fit(leds, transform(leds, 3.2, -1.5, 2.9))
    assert math.isclose(theta, 2.9, abs_tol=1e-12) and np.allclose(t, [3.2, -1.5])
    assert res.max() < 1e-12


def test_each_robot_is_identified_with_its_pose():
    rng = np.random.default_rng(0)
    poses = {"scout-1": (1.0, 2.0, 0.3), "scout-2": (4.0, 1.0, -2.0), "scout-3": (6.0, 5.0, 3.0)}
    res = run(rng.permutation(observe(poses, rng)))
    assert sorted(m.robot_id for m in res.matches) == sorted(poses)
    for m in res.matches:
        x, y, th = poses[m.robot_id]
        assert math.hypot(m.x_m - x, m.y_m - y) < 0.001
        assert abs((m.heading_rad - th + math.pi) % (2 * math.pi) - math.pi) < 0.01
        assert m.n_leds == 5


def test_a_stray_point_near_a_robot_is_not_taken_and_does_not_spoil_the_fit():
    rng = np.random.default_rng(1)
    pose = (2.0, 2.0, 1.0)
    clean = run(observe({"scout-1": pose}, rng)).matches[0]
    # a stray 4 mm from where an occluded LED would be, inside the robot's disc
    led = transform(PATTERNS["scout-1"][[2]], *pose)[0]
    pts = np.vstack([observe({"scout-1": pose}, rng, drop={"scout-1": [2]}), led + [0.004, 0.0]])
    m = run(pts).matches[0]
    assert m.n_leds == 4 and len(pts) - 1 not in m.point_index
    assert math.hypot(m.x_m - pose[0], m.y_m - pose[1]) < 0.001
    assert math.hypot(m.x_m - clean.x_m, m.y_m - clean.y_m) < 0.001


def test_an_led_pulled_by_a_reflection_merged_with_its_image_is_dropped():
    # A reflection a few mm from an LED merges with its image: the blob's centroid lies between
    # them, the LED point sits 1.2 mm off (well inside the association tolerance, and the fit
    # that keeps it spreads that over every residual: none reaches 1 mm). Kept, it would pull
    # the pose by a fifth of that, beyond what the bound's noise part allows for.
    rng = np.random.default_rng(2)
    pose = (2.0, 2.0, 1.0)
    sigma = 0.00005  # a bright LED's centroid noise on its plane (m)
    leds = transform(PATTERNS["scout-1"], *pose) + rng.normal(0, sigma, (5, 2))
    pulled = leds.copy()
    pulled[3] += [0.0012, 0.0]
    m = identify(pulled, np.full(5, sigma), PATTERNS).matches[0]
    assert m.n_leds == 4 and 3 not in m.point_index
    assert math.hypot(m.x_m - pose[0], m.y_m - pose[1]) < 4 * sigma


def test_three_leds_are_enough_and_two_are_not():
    rng = np.random.default_rng(2)
    pose = (5.0, 3.0, -0.7)
    three = run(observe({"scout-2": pose}, rng, drop={"scout-2": [0, 3]}))
    assert [m.robot_id for m in three.matches] == ["scout-2"]
    assert math.hypot(three.matches[0].x_m - pose[0], three.matches[0].y_m - pose[1]) < 0.002
    two = run(observe({"scout-2": pose}, rng, drop={"scout-2": [0, 1, 3]}))
    assert two.matches == []


def test_two_robots_close_together_are_not_confused():
    rng = np.random.default_rng(3)
    poses = {"scout-1": (3.0, 3.0, 0.0), "scout-3": (3.41, 3.0, math.pi)}  # 1 cm apart
    res = run(observe(poses, rng))
    assert sorted(m.robot_id for m in res.matches) == ["scout-1", "scout-3"]
    for m in res.matches:
        assert math.hypot(m.x_m - poses[m.robot_id][0], m.y_m - poses[m.robot_id][1]) < 0.001


def test_an_unknown_constellation_gives_no_fix():
    rng = np.random.default_rng(4)
    # a mirrored scout-1: the same distances, but no rigid motion maps the pattern onto it
    mirrored = PATTERNS["scout-1"] * [1.0, -1.0]
    pts = transform(mirrored, 2.0, 2.0, 0.5) + rng.normal(0, NOISE_M, mirrored.shape)
    assert run(pts).matches == []
    # six random points in a robot's disc
    blob = rng.uniform(-0.15, 0.15, (6, 2)) + [5.0, 5.0]
    assert run(blob).matches == []


def test_two_poses_explaining_the_points_equally_give_no_fix():
    square = np.array([[0.1, 0.1], [-0.1, 0.1], [-0.1, -0.1], [0.1, -0.1], [0.1, 0.0]])
    patterns = {"a": square}
    # the LED that breaks the square's symmetry is hidden: four poses explain the square
    pts = transform(square[:4], 1.0, 1.0, 0.2)
    res = identify(pts, np.full(4, NOISE_M), patterns)
    assert res.matches == [] and "ambiguous" in res.refused[0]
    full = identify(transform(square, 1.0, 1.0, 0.2), np.full(5, NOISE_M), patterns)
    assert [m.robot_id for m in full.matches] == ["a"]


def test_leave_one_out_gives_each_points_residual_under_the_fit_of_the_others():
    # against the fits made one by one: point k left out, fitted, its residual and the noise
    # estimate of the others (2 (n - 1) - 3 degrees of freedom)
    rng = np.random.default_rng(5)
    for trial in range(50):
        n = int(rng.integers(4, 9))
        src = rng.normal(0.0, 0.1, (n, 2))
        dst = transform(src, 1.0, 2.0, rng.uniform(-3, 3)) + rng.normal(0.0, 0.0005, (n, 2))
        dst[trial % n] += rng.normal(0.0, 0.003, 2)  # one point pulled, as a reflection does
        w = rng.uniform(0.5, 2.0, n)
        own, sigma = leave_one_out(src, dst, w)
        for k in range(n):
            keep = np.arange(n) != k
            th, t, res = rigid_fit(src[keep], dst[keep], w[keep])
            r_k = np.linalg.norm(transform(src[[k]], t[0], t[1], th)[0] - dst[k])
            s_k = math.sqrt(float(np.sum(res**2)) / (2 * (n - 1) - 3)) + 1e-9
            assert own[k] == pytest.approx(r_k, abs=1e-12)
            assert sigma[k] == pytest.approx(s_k, abs=1e-12)
