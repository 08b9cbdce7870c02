"""MICaDs: known radii, the geometry of the result, all roots found, and optimality against a
dense search over the normal point that shares no code with the construction."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from plans.homotopy import GAMMA_ANGLES, solve_all
from plans.micad import MicadMethod, compute_micads
from plans.scene import load_scene

SCENES = Path(__file__).resolve().parents[2] / "plans" / "scenes"


def equilateral(side: float) -> np.ndarray:
    h = side * np.sqrt(3) / 2
    return np.array([[-side / 2, -h / 3], [side / 2, -h / 3], [0.0, 2 * h / 3]])


def test_equilateral_triangle_side_0_9_has_the_analytic_radius():
    m = compute_micads(equilateral(0.9), 0.2)
    assert m.method == MicadMethod.DOUBLE_CONTACT
    assert m.radius_m == pytest.approx(0.07583, abs=5e-6)
    assert np.allclose(m.normal_point, 0.0, atol=1e-9)  # the centroid, by symmetry


def test_lab_triangle_radius_is_about_0_0856():
    scene = load_scene(SCENES / "lab.yaml")
    m = compute_micads(scene.object.array(), scene.robot_radius_m)
    assert m.radius_m == pytest.approx(0.0856, abs=5e-5)


@pytest.mark.parametrize("name", ["lab", "open", "corridor"])
def test_discs_touch_their_grown_edges_from_outside_at_the_contacts(name):
    scene = load_scene(SCENES / f"{name}.yaml")
    v, rho = scene.object.array(), scene.robot_radius_m
    m = compute_micads(v, rho)
    for e, c, g in zip(m.edges, np.array(m.centers), np.array(m.contacts)):
        a, b = v[e], v[(e + 1) % len(v)]
        d = (b - a) / np.linalg.norm(b - a)
        outward = np.array([d[1], -d[0]])
        # contact on the grown edge (offset rho outward), within the segment
        assert np.dot(g - a, outward) == pytest.approx(rho, abs=1e-9)
        assert -1e-9 <= np.dot(g - a, d) <= np.linalg.norm(b - a) + 1e-9
        # centre r further out along the same normal: the disc is tangent at the contact
        assert np.allclose(c, g + m.radius_m * outward, atol=1e-9)
        # the inward normal through the contact passes through the normal point
        to_p = np.array(m.normal_point) - g
        assert abs(to_p[0] * outward[1] - to_p[1] * outward[0]) < 1e-9


def test_the_kept_gamma_angles_are_the_generator_s():
    for seed, angle in GAMMA_ANGLES.items():
        assert angle == np.random.default_rng(seed).uniform(0, 2 * np.pi)


def test_homotopy_finds_every_root_of_a_system_with_eight_known_roots():
    # (x^2 - 1)(...) style: x^2 = 4, y^2 = 9, z^2 = x + y + 10 -> 8 real roots
    def f(X):
        x, y, z = X[:, 0], X[:, 1], X[:, 2]
        return np.stack([x * x - 4, y * y - 9, z * z - x - y - 10], axis=1)

    def jac(X):
        J = np.zeros((len(X), 3, 3), dtype=complex)
        J[:, 0, 0] = 2 * X[:, 0]
        J[:, 1, 1] = 2 * X[:, 1]
        J[:, 2, 0] = -1
        J[:, 2, 1] = -1
        J[:, 2, 2] = 2 * X[:, 2]
        return J

    roots = solve_all(lambda X: (f(X), jac(X)), (2, 2, 2), scale=3.0)
    expected = {(x, y, s * np.sqrt(x + y + 10)) for x in (2, -2) for y in (3, -3) for s in (1, -1)}
    assert len(roots) == 8
    for e in expected:
        assert any(np.allclose(r, e, atol=1e-9) for r in roots)


def _dense_search_radius(
    v: np.ndarray, rho: float, edges: tuple[int, int, int], n: int = 301
) -> float:
    """Largest common radius over a grid of normal points (s, t), written from Definition 2 and
    Lemma 3 alone: contacts are the feet of the normals on the grown edges, discs are tangent
    outside, and every pair of points of discs i, j must be within R_ij."""
    k = len(v)
    seg = []
    for e in edges:
        a, b = v[e], v[(e + 1) % k]
        d = (b - a) / np.linalg.norm(b - a)
        out = np.array([d[1], -d[0]])
        seg.append((a + rho * out, b + rho * out, -out))
    R = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            if i != j:
                a, b, n_in = seg[i]
                dij = max(np.dot(p - a, n_in) for p in seg[j][:2])
                a2, b2, n2 = seg[j]
                dji = max(np.dot(p - a2, n2) for p in seg[i][:2])
                R[i, j] = min(dij, dji)
    pts = np.vstack([s[0] for s in seg] + [s[1] for s in seg])
    xs = np.linspace(pts[:, 0].min(), pts[:, 0].max(), n)
    ys = np.linspace(pts[:, 1].min(), pts[:, 1].max(), n)
    P = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    ok = np.ones(len(P), dtype=bool)
    feet = []
    for a, b, n_in in seg:
        d = b - a
        u = (P - a) @ d / (d @ d)
        ok &= (u >= 0) & (u <= 1) & ((P - a) @ n_in > 0)
        feet.append(a + u[:, None] * d)
    lo, hi = np.zeros(len(P)), np.full(len(P), 1.0)

    def fits(r):
        good = ok.copy()
        centers = [f - r[:, None] * s[2] for f, s in zip(feet, seg)]
        for i, j in ((0, 1), (1, 2), (2, 0)):
            good &= np.linalg.norm(centers[i] - centers[j], axis=1) + 2 * r <= R[i, j]
        return good

    start = fits(lo)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        g = fits(mid)
        lo = np.where(g, mid, lo)
        hi = np.where(g, hi, mid)
    return float(np.max(np.where(start, lo, 0.0)))


@pytest.mark.parametrize(
    "polygon",
    [
        equilateral(1.0),
        np.array([[-0.5, -0.3], [0.5, -0.3], [0.3, 0.3], [-0.3, 0.3]]),
        np.array([[-0.4, -0.35], [0.45, -0.3], [0.5, 0.2], [0.0, 0.5], [-0.5, 0.15]]),
        np.array([[0.0, -0.5], [0.6, 0.0], [0.0, 0.4], [-0.4, 0.1]]),
    ],
    ids=["triangle", "trapezoid", "pentagon", "kite"],
)
def test_double_contact_radius_is_within_one_percent_of_a_dense_search(polygon):
    m = compute_micads(polygon, 0.2)
    assert m.method == MicadMethod.DOUBLE_CONTACT
    dense = _dense_search_radius(polygon, 0.2, m.edges)
    assert m.radius_m >= 0.99 * dense
    assert (
        m.radius_m <= dense * 1.02 + 1e-4
    )  # the grid cannot beat the optimum by more than its pitch


def test_cli_json_has_exactly_the_documented_keys():
    proc = subprocess.run(
        [sys.executable, "-m", "runtime.cli", "micads", str(SCENES / "lab.yaml"), "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    data = json.loads(proc.stdout)
    assert set(data) == {
        "edges",
        "radius_m",
        "method",
        "centers",
        "contacts",
        "normal_point",
        "candidates",
    }
    assert data["method"] in ("double-contact", "triple-contact")
    assert len(data["centers"]) == 3 and len(data["contacts"]) == 3
    assert data["candidates"][0].keys() == {"edges", "radius_m", "method"}


def test_cli_png_draws_a_picture(tmp_path):
    out = tmp_path / "m.png"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "runtime.cli",
            "micads",
            str(SCENES / "open.yaml"),
            "--png",
            str(out),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    import cv2

    img = cv2.imread(str(out))
    assert img is not None and img.shape[0] > 100 and (img < 250).any()


def test_triple_contact_discs_touch_their_edges_at_an_immobilizing_grasp():
    from plans.micad import (
        contacts_for,
        double_contact,
        edge_triple,
        immobilizing,
        spanning_triples,
        triple_contact,
    )

    v = np.array(
        [
            [0.499, 0.152],
            [0.474, 0.398],
            [-0.007, 0.177],
            [-0.265, -0.065],
            [-0.455, -0.451],
            [-0.214, -0.446],
            [0.344, -0.108],
        ]
    )
    found = 0
    for tri in spanning_triples(v)[:8]:
        tr = edge_triple(v, 0.2, tri)
        if double_contact(tr):
            continue
        sol = triple_contact(tr, v, 0.2)
        if sol is None:
            continue
        found += 1
        assert sol.radius_m > 0
        assert immobilizing(tr, sol.normal_point)
        feet, params = contacts_for(tr, sol.normal_point)
        assert np.allclose(feet, sol.contacts)
        lengths = np.linalg.norm(tr.lines[:, 1] - tr.lines[:, 0], axis=1)
        # no disc reaches past the end of its straight edge
        assert np.all(np.minimum(params, 1 - params) * lengths >= sol.radius_m - 1e-9)
        # tangent from outside: centre r out along the outward normal
        assert np.allclose(sol.centers, sol.contacts - sol.radius_m * tr.normals, atol=1e-12)
    assert found >= 1
