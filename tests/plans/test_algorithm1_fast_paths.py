"""Algorithm 1's plain-float shortcuts decide exactly as the numpy arithmetic they stand in for
(plans/algorithm1.py): Closest's three-robot pass picks the loop's points bit for bit whenever
it answers, and MaxDelta's centre motion is within a hair of to_world's, so the bisections and
the plans are unchanged."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from plans.algorithm1 import _FILTER_M, Stepper, _CentreMotion, _closest_points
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
