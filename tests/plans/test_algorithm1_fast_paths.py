"""Algorithm 1's plain-float shortcuts decide exactly as the numpy arithmetic they stand in for
(plans/algorithm1.py): Closest's three-robot pass picks the loop's points bit for bit whenever
it answers, and MaxDelta's centre motion is within a hair of to_world's, so the bisections and
the plans are unchanged; CLEAR asked for several steps at once (the bisection asking ahead)
answers as for each alone."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from plans.algorithm1 import _FILTER_M, BISECTION_ROUNDS, Stepper, _CentreMotion, _closest_points
from plans.clear import robots_clear_steps
from plans.geometry import rotation, to_world
from plans.plan import load_plan, object_path

EXAMPLES = Path(__file__).resolve().parents[2] / "plans" / "examples"


@pytest.fixture(scope="module", params=["lab", "corridor"])
def stepper(request):
    plan = load_plan(EXAMPLES / f"{request.param}.yaml")
    return Stepper(plan.scene, plan.micads, object_path(plan), plan.margin_m)


def loop_closest(st: Stepper, t: float, delta: float) -> np.ndarray:
    """Stepper.closest with the shortcut switched off: the per-robot loop alone."""
    import plans.algorithm1 as algorithm1

    saved = algorithm1._closest_points
    algorithm1._closest_points = lambda *args: None
    try:
        return st._closest(t, delta)
    finally:
        algorithm1._closest_points = saved


def test_closest_shortcut_picks_the_loops_points_bit_for_bit(stepper):
    rng = np.random.default_rng(5)
    answered = cases = 0
    for _ in range(300):
        t = float(rng.uniform(0, 0.95))
        delta = (
            float(rng.uniform(0, 1.0) * stepper.max_delta(t))
            if rng.uniform() < 0.2
            else (float(rng.uniform(1e-6, 0.03)))
        )
        delta = min(delta, 1.0 - t)
        a, b = stepper.disc_centers(t), stepper.disc_centers(t + delta)
        pose = stepper.path.pose(t + delta)
        normals = stepper.edge_normals @ rotation(pose[2]).T
        lines = to_world(pose, stepper.edge_lines[:, 0])
        try:
            expected = loop_closest(stepper, t, delta)
        except Exception:  # the discs no longer overlap: the shortcut must not answer
            assert _closest_points(a, b, normals, lines, stepper.r) is None
            continue
        cases += 1
        got = _closest_points(a, b, normals, lines, stepper.r)
        if got is not None:
            answered += 1
            assert np.array_equal(got, expected), (t, delta)
    assert cases >= 100 and answered >= 0.9 * cases  # the shortcut is what runs


def test_centre_motion_is_within_the_filter_of_to_world(stepper):
    rng = np.random.default_rng(6)
    for _ in range(50):
        t = float(rng.uniform(0, 0.9))
        u0 = stepper.disc_centers(t)
        motion = _CentreMotion(stepper.path, stepper.centers, u0)
        for x in rng.uniform(t, 1.0, 20):
            exact = np.max(
                np.linalg.norm(to_world(stepper.path.pose(float(x)), stepper.centers) - u0, axis=1)
            )
            assert abs(motion(float(x)) - exact) < _FILTER_M / 100


def sequential_bisection(st: Stepper, q: np.ndarray, t: float, d_max: float) -> float:
    """Algorithm 1's bisection one CLEAR at a time, as the paper writes it."""
    lo, hi = 0.0, d_max
    for _ in range(BISECTION_ROUNDS):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if st.is_clear(q, t, mid) else (lo, mid)
    return lo


def test_the_bisection_asked_ahead_is_the_sequential_one(stepper):
    rng = np.random.default_rng(11)
    for t in rng.uniform(0.0, 0.95, 12):
        t = float(t)
        d_max = stepper.max_delta(t)
        q = stepper.closest(max(t - 0.3 * d_max, 0.0), t - max(t - 0.3 * d_max, 0.0))
        assert stepper.largest_clear(q, t, d_max) == sequential_bisection(stepper, q, t, d_max)


def test_clear_for_several_steps_answers_as_clear_for_each(stepper):
    rng = np.random.default_rng(12)
    cc = stepper.clear_check
    blocked = 0
    for t in rng.uniform(0.0, 0.95, 10):
        t = float(t)
        q = stepper.grasp(t)
        theta = float(stepper.path.pose(t)[2])
        targets = [stepper.closest(t, float(d)) for d in rng.uniform(0, stepper.max_delta(t), 6)]
        targets += [x + rng.normal(0.0, 0.05, (3, 2)) for x in targets[:3]]  # some not caged
        alone = [cc.blocked(q, x, theta) for x in targets]
        assert cc.clear_steps(q, np.array(targets), theta) == [w is None for w in alone]
        envelope = [cc.envelope_blocked(q, x, theta) for x in targets]
        assert cc.envelope_blocked_steps(q, np.array(targets), theta) == envelope
        blocked += sum(w is not None for w in alone)
    assert blocked  # the blocked branches were exercised too


def test_robots_clear_for_several_steps_answers_as_for_each(stepper):
    rng = np.random.default_rng(13)
    cc = stepper.clear_check
    x0, y0, x1, y1 = cc.obstacles.workspace
    for _ in range(300):
        q = rng.uniform((x0, y0), (x1, y1), (3, 2))
        targets = q[None] + rng.normal(0.0, 0.5, (5, 3, 2))
        got = robots_clear_steps(cc.obstacles, cc.robot_radius_m, q, targets, cc.tol_m)
        alone = [cc.robots_blocked(q, x) is None for x in targets]
        assert got.tolist() == alone
