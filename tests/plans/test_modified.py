"""The modified object covers the object and every place its robots can reach, and little more."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import MultiPoint, Point

from plans.micad import MicadMethod, Micads
from plans.modified import DEFAULT_CLEARANCE_M, OUTER, ModifiedObjectError, modified_object
from plans.scene import load_scene
from runtime.cli import exit_status

SCENES = Path(__file__).resolve().parents[2] / "plans" / "scenes"


@pytest.fixture(scope="module")
def lab():
    return load_scene(SCENES / "lab.yaml")


def symmetric_micads(scene, radius_m: float) -> Micads:
    """MICaDs of a convex object by hand: disc i touches grown edge i at its midpoint's offset.

    For the equilateral triangle the three inward normals at the edge midpoints meet at the
    centroid, so these are the true double-contact MICaD positions (for any radius).
    """
    v = scene.object.array()
    rho = scene.robot_radius_m
    centers, contacts = [], []
    for i in range(3):
        a, b = v[i], v[(i + 1) % 3]
        d = (b - a) / np.linalg.norm(b - a)
        n_out = np.array([d[1], -d[0]])  # CCW polygon: outward normal is the edge turned clockwise
        g = (a + b) / 2 + rho * n_out
        contacts.append(tuple(g))
        centers.append(tuple(g + radius_m * n_out))
    return Micads(
        edges=(0, 1, 2),
        radius_m=radius_m,
        centers=tuple(centers),
        contacts=tuple(contacts),
        normal_point=(0.0, 0.0),
        method=MicadMethod.DOUBLE_CONTACT,
    )


def circle_points(center, radius, n=720):
    a = np.linspace(0, 2 * math.pi, n, endpoint=False)
    return np.column_stack([center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)])


def all_covered(shape, pts) -> bool:
    return all(shape.covers(Point(p)) for p in pts)


def test_discs_form_contains_object_and_every_true_robot_disc_grown_by_clearance(lab):
    m = symmetric_micads(lab, 0.12)
    eps = 0.03
    shape = modified_object(lab, m, clearance_m=eps)
    assert shape.geom_type == "Polygon" and shape.is_valid
    assert shape.covers(lab.object.shape().buffer(eps * 0.999))
    reach = m.radius_m + lab.robot_radius_m + eps
    for c in m.centers:
        # The exact circle, not shapely's inscribed polygon: the form is an outer approximation.
        assert all_covered(shape, circle_points(c, reach))


def test_discs_form_is_no_larger_than_the_exact_union_beyond_its_polygon_tolerance(lab):
    m = symmetric_micads(lab, 0.12)
    eps = 0.03
    shape = modified_object(lab, m, clearance_m=eps)
    exact = lab.object.shape().union(
        MultiPoint(m.centers).buffer(m.radius_m + lab.robot_radius_m, quad_segs=256)
    )
    slack = (OUTER - 1) * (m.radius_m + lab.robot_radius_m + eps) + 1e-6
    assert OUTER < 1.02
    assert exact.buffer(eps + slack, quad_segs=256).covers(shape)


def test_discs_form_keeps_the_non_convex_union(lab):
    shape = modified_object(lab, symmetric_micads(lab, 0.12), clearance_m=0.02)
    assert shape.area < 0.95 * shape.convex_hull.area


def test_enclosed_pockets_are_filled(lab):
    # Discs this large overlap each other beyond the triangle's corners and enclose pockets there.
    m = symmetric_micads(lab, 2.0)
    shape = modified_object(lab, m, clearance_m=0.0)
    assert len(shape.interiors) == 0
    v = lab.object.array()
    corner_out = v[0] * 1.05  # just outside vertex 0, away from every disc
    assert not any(
        Point(c).distance(Point(corner_out)) < m.radius_m + lab.robot_radius_m for c in m.centers
    )
    assert shape.covers(Point(corner_out))


def test_grown_form_is_object_grown_by_two_robot_radii_plus_clearance(lab):
    eps = 0.05
    shape = modified_object(lab, None, clearance_m=eps, form="grown")
    grow = 2 * lab.robot_radius_m + eps
    obj = lab.object.shape()
    boundary = np.asarray(obj.buffer(grow, quad_segs=256).exterior.coords)
    assert all_covered(shape, boundary)
    assert obj.buffer(grow * OUTER + 1e-6, quad_segs=256).covers(shape)
    # It contains the robots at the immobilizing grasp.
    for g in symmetric_micads(lab, 0.1).contacts:
        assert all_covered(shape, circle_points(g, lab.robot_radius_m))


def test_clearance_comes_from_the_scene_when_not_given(lab):
    with_scene = dataclasses.replace(lab, clearance_m=0.2)
    a = modified_object(with_scene, None, form="grown")
    b = modified_object(lab, None, clearance_m=0.2, form="grown")
    c = modified_object(lab, None, form="grown")
    assert a.equals(b)
    assert c.equals(modified_object(lab, None, clearance_m=DEFAULT_CLEARANCE_M, form="grown"))
    assert c.area < a.area


def test_micads_of_another_object_are_rejected(lab):
    far = dataclasses.replace(
        symmetric_micads(lab, 0.1), centers=((5.0, 5.0), (6.0, 5.0), (5.0, 6.0))
    )
    with pytest.raises(ModifiedObjectError, match="do not touch the object"):
        modified_object(lab, far, clearance_m=0.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"form": "hull"}, "form must be one of"),
        ({"clearance_m": -0.01}, "clearance must be"),
        ({"clearance_m": math.nan}, "clearance must be"),
    ],
)
def test_bad_options_raise_a_user_error(lab, kwargs, match):
    with pytest.raises(ModifiedObjectError, match=match) as info:
        modified_object(lab, symmetric_micads(lab, 0.1), **kwargs)
    assert exit_status(info.value) == 2


def test_discs_form_without_micads_is_a_user_error(lab):
    with pytest.raises(ModifiedObjectError, match="needs the MICaDs"):
        modified_object(lab, None)
