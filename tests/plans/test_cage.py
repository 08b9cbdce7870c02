"""Capture, proven by the brute-force judge (free c-space slices), which shares no code with
the MICaD construction: robots anywhere on the disc boundaries cage the object, and discs 1.5
times larger let it escape (so these tests can fail)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, assume, given, settings
from hypothesis import strategies as st

from plans.cage import judge_capture
from plans.geometry import to_world
from plans.micad import MicadError, compute_micads
from plans.scene import load_scene

SCENES = Path(__file__).resolve().parents[2] / "plans" / "scenes"


def example_objects():
    seen = {}
    for name in ("lab", "open", "corridor"):
        s = load_scene(SCENES / f"{name}.yaml")
        seen.setdefault(s.object.vertices, (name, s.object.array(), s.robot_radius_m))
    h = 0.9 * np.sqrt(3) / 2
    seen["tri09"] = (
        "triangle-0.9",
        np.array([[-0.45, -h / 3], [0.45, -h / 3], [0.0, 2 * h / 3]]),
        0.2,
    )
    return list(seen.values())


def boundary_samples(centers: np.ndarray, radius: float, n: int, rng) -> np.ndarray:
    """n robot configurations (n, 3, 2) with every robot on its disc boundary."""
    ang = rng.uniform(0, 2 * np.pi, (n, 3))
    return centers[None] + radius * np.stack([np.cos(ang), np.sin(ang)], axis=-1)


def escapes(
    vertices, rho, micads, scale: float, n: int, seed: int, pose=(2.0, 1.5, 0.7)
) -> list[str]:
    rng = np.random.default_rng(seed)
    out = []
    for q in boundary_samples(np.array(micads.centers), scale * micads.radius_m, n, rng):
        verdict = judge_capture(vertices, rho, to_world(pose, q), pose)
        if not verdict.caged:
            out.append(verdict.reason)
    return out


@pytest.mark.parametrize(
    "name,vertices,rho", example_objects(), ids=lambda x: x if isinstance(x, str) else ""
)
def test_robots_on_the_disc_boundaries_always_cage_the_example_objects(name, vertices, rho):
    m = compute_micads(vertices, rho)
    assert escapes(vertices, rho, m, 1.0, 100, seed=1) == []


@pytest.mark.parametrize(
    "name,vertices,rho", example_objects(), ids=lambda x: x if isinstance(x, str) else ""
)
def test_discs_scaled_by_1_5_let_the_example_objects_escape(name, vertices, rho):
    m = compute_micads(vertices, rho)
    assert len(escapes(vertices, rho, m, 1.5, 60, seed=2)) >= 1


@st.composite
def convex_polygons(draw):
    n = draw(st.integers(3, 6))
    angles = np.sort(
        np.array(draw(st.lists(st.floats(0, 2 * np.pi, allow_nan=False), min_size=n, max_size=n)))
    )
    radii = np.array(draw(st.lists(st.floats(0.3, 0.7), min_size=n, max_size=n)))
    pts = np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1)
    from scipy.spatial import ConvexHull

    try:
        hull = ConvexHull(pts)
    except Exception:  # degenerate draw (collinear points)
        assume(False)
    v = pts[hull.vertices]
    e = np.roll(v, -1, axis=0) - v
    assume(np.min(np.linalg.norm(e, axis=1)) > 0.12)
    f = np.roll(e, -1, axis=0)
    turn = e[:, 0] * f[:, 1] - e[:, 1] * f[:, 0]
    cosang = np.einsum("ij,ij->i", e, np.roll(e, -1, axis=0)) / (
        np.linalg.norm(e, axis=1) * np.linalg.norm(np.roll(e, -1, axis=0), axis=1)
    )
    assume(np.all(turn > 0) and np.all(cosang < np.cos(np.deg2rad(15))))  # no near-straight corners
    return v


# no shrinking phase: a failing polygon is printed as drawn (shrinking geometry takes minutes)
RANDOM_POLYGONS = settings(
    max_examples=12,
    deadline=None,
    derandomize=True,
    phases=[Phase.explicit, Phase.generate],
    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow],
)


def micads_or_reject(vertices):
    try:
        m = compute_micads(vertices, 0.2)
    except MicadError:  # a sliver with no capture discs at all: nothing to check
        assume(False)
    return m


@RANDOM_POLYGONS
@given(convex_polygons())
def test_random_convex_polygons_are_caged_on_their_disc_boundaries(vertices):
    m = micads_or_reject(vertices)
    assert escapes(vertices, 0.2, m, 1.0, 30, seed=3, pose=(0.0, 0.0, 0.0)) == []


@RANDOM_POLYGONS
@given(convex_polygons())
def test_random_convex_polygons_escape_from_discs_scaled_by_1_5(vertices):
    m = micads_or_reject(vertices)
    assert len(escapes(vertices, 0.2, m, 1.5, 40, seed=4, pose=(0.0, 0.0, 0.0))) >= 1


def test_judge_sees_robots_far_apart_as_no_cage():
    h = np.sqrt(3) / 2
    tri = np.array([[-0.5, -h / 3], [0.5, -h / 3], [0.0, 2 * h / 3]])
    robots = np.array([[0.0, -2.0], [2.0, 1.0], [-2.0, 1.0]])
    assert not judge_capture(tri, 0.2, robots, (0, 0, 0)).caged


def test_judge_matches_second_order_immobility_near_the_grasp():
    # robots eps outside an equilibrium grasp: rotating by phi about the normal point lets an
    # edge at distance a come back by a (1 - cos phi), so the object turns by +-sqrt(2 eps / a)
    h = np.sqrt(3) / 2
    tri = np.array([[-0.5, -h / 3], [0.5, -h / 3], [0.0, 2 * h / 3]])
    m = compute_micads(tri, 0.2)
    contacts = np.array(m.contacts)
    outward = (np.array(m.centers) - contacts) / m.radius_m
    eps = 0.002
    a = np.linalg.norm(contacts[0] - np.array(m.normal_point))
    v = judge_capture(tri, 0.2, contacts + eps * outward, (0, 0, 0), step_rad=np.deg2rad(0.1))
    assert v.caged
    half = 0.5 * (v.theta_range[1] - v.theta_range[0])
    assert half == pytest.approx(np.sqrt(2 * (eps + 0.0) / a), rel=0.1)


def test_judge_reports_robots_overlapping_the_object():
    h = np.sqrt(3) / 2
    tri = np.array([[-0.5, -h / 3], [0.5, -h / 3], [0.0, 2 * h / 3]])
    v = judge_capture(tri, 0.2, np.array([[0.0, 0.0], [2.0, 0.0], [-2.0, 0.0]]), (0, 0, 0))
    assert not v.caged and "overlap" in v.reason


def test_triple_contact_discs_cage_the_object_and_1_5_times_larger_ones_do_not():
    from plans.micad import double_contact, edge_triple, triple_contact

    v = np.array([[-0.4609, -0.351], [0.1973, -0.4943], [0.1009, 0.3861], [-0.451, -0.2828]])
    tr = edge_triple(v, 0.2, (0, 1, 3))
    assert double_contact(tr) == []  # the fallback case
    sol = triple_contact(tr, v, 0.2)
    assert sol is not None and sol.radius_m > 0
    rng = np.random.default_rng(5)
    for scale, expect_escape in ((1.0, False), (1.5, True)):
        escaped = [
            not judge_capture(v, 0.2, q, (0.0, 0.0, 0.0)).caged
            for q in boundary_samples(sol.centers, scale * sol.radius_m, 60, rng)
        ]
        assert any(escaped) == expect_escape
