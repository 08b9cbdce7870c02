"""CLEAR (plans/clear.py) against the brute-force capture judge (plans/cage.py), which shares no
code with it: the closed-form ICS has the judge's orientation range and slices, and on thousands
of random obstacles near the object CLEAR never says clear where the judge's envelope touches.

The judge's envelope is the union over its slices (theta_s, region_s) of region_s + object at
theta_s (Minkowski sums of a polygon with a convex polygon: a triangulation of the region, each
triangle's sum the hull of the vertex sums). It is NOT inflated: every piece is a set of true
caged configurations, so "clear says clear, the judge envelope meets the obstacle" is a real
contradiction. Between slices the true envelope may reach a little farther (at most about the
Hausdorff distance between consecutive pieces, `delta`): a "not clear" with the judge envelope
within delta of the obstacle may be right; one farther than delta is needless caution.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
import shapely
from scipy.spatial import ConvexHull
from shapely.geometry import MultiPoint, Polygon
from shapely.geometry.polygon import orient

from plans.cage import judge_capture
from plans.clear import (
    CONTACT_TOL_M,
    ClearCheck,
    ObstacleIndex,
    corner_configurations,
    robots_clear,
)
from plans.geometry import rotation, to_world
from plans.ics import envelope_polygon, ics
from plans.micad import MicadMethod, compute_micads
from plans.scene import Polygon as ScenePolygon
from plans.scene import Scene, load_scene

SCENES = Path(__file__).resolve().parents[2] / "plans" / "scenes"
#: Judge orientation step for the tests (the benchmark uses the judge's default, 0.5 degrees).
JUDGE_STEP = np.deg2rad(1.0)
#: A workspace far from everything, for tests about obstacles only.
FAR = (-100.0, -100.0, 100.0, 100.0)


def random_convex(seed: int) -> np.ndarray:
    """A convex polygon (3-6 vertices, no short edges or near-straight corners) whose frame origin
    is off its centroid."""
    rng = np.random.default_rng(seed)
    while True:
        n = int(rng.integers(3, 7))
        ang = np.sort(rng.uniform(0, 2 * np.pi, n))
        pts = rng.uniform(0.3, 0.7, n)[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        try:
            v = pts[ConvexHull(pts).vertices]
        except Exception:  # degenerate draw
            continue
        e = np.roll(v, -1, axis=0) - v
        f = np.roll(e, -1, axis=0)
        cosang = np.einsum("ij,ij->i", e, f) / (
            np.linalg.norm(e, axis=1) * np.linalg.norm(f, axis=1)
        )
        if np.min(np.linalg.norm(e, axis=1)) > 0.12 and np.all(cosang < np.cos(np.deg2rad(8))):
            return v + rng.uniform(-0.2, 0.2, 2)


@dataclass(frozen=True)
class Obj:
    name: str
    vertices: np.ndarray
    rho: float
    micads: object


@pytest.fixture(scope="module")
def objects() -> list[Obj]:
    return example_objects()


def example_objects() -> list[Obj]:
    out = []
    for name in ("lab", "corridor"):
        s = load_scene(SCENES / f"{name}.yaml")
        out.append(Obj(name, s.object.array(), s.robot_radius_m, None))
    seed = 0
    while len(out) < 4:
        seed += 1
        out.append(Obj(f"convex-{seed}", random_convex(seed), 0.2, None))
    objs = []
    for o in out:
        m = compute_micads(o.vertices, o.rho)
        if (
            m.method == MicadMethod.DOUBLE_CONTACT
        ):  # triple-contact discs are not proven to cage (docs/micads.md)
            objs.append(Obj(o.name, o.vertices, o.rho, m))
    return objs


def disc_points(rng, micads, pose, shrink: float = 1.0) -> np.ndarray:
    """Three world points, each uniform in its MICaD (radius scaled by `shrink`) at `pose`."""
    ang = rng.uniform(0, 2 * np.pi, 3)
    rad = shrink * micads.radius_m * np.sqrt(rng.uniform(0, 1, 3))
    local = np.array(micads.centers) + rad[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    return to_world(pose, local)


def near_grasp(micads, pose, out_m: float = 1e-4) -> np.ndarray:
    """The immobilizing grasp moved out_m outward (the judge cannot slice a zero-area ICS)."""
    c, g = np.array(micads.centers), np.array(micads.contacts)
    return to_world(pose, g + out_m * (c - g) / micads.radius_m)


def minkowski_pieces(region, body: np.ndarray) -> list[Polygon]:
    """Convex polygons whose union is region + body (body convex, (k, 2))."""
    out = []
    for part in getattr(region, "geoms", [region]):
        for tri in shapely.constrained_delaunay_triangles(part).geoms:
            t = np.asarray(tri.exterior.coords)[:-1]
            out.append(MultiPoint((t[:, None] + body[None]).reshape(-1, 2)).convex_hull)
    return out


def judge_envelope(vertices, rho, corners, pose, step=JUDGE_STEP) -> tuple[list[Polygon], float]:
    """The judge's envelope of every corner configuration as convex pieces, and delta: the largest
    Hausdorff distance between the pieces of consecutive slices."""
    pieces, delta = [], 0.0
    for q in corners:
        verdict = judge_capture(vertices, rho, q, pose, step_rad=step, keep_slices=True)
        assert verdict.caged, f"the judge finds robots in their MICaDs not caging: {verdict.reason}"
        prev = None
        for theta, region in verdict.slices:
            piece = shapely.union_all(minkowski_pieces(region, vertices @ rotation(theta).T))
            pieces.append(piece)
            if prev is not None:
                delta = max(delta, prev.hausdorff_distance(piece))
            prev = piece
    return pieces, delta


def random_obstacle(rng, anchor: np.ndarray, outward: np.ndarray) -> np.ndarray:
    """A random simple polygon (star-shaped, often non-convex; sometimes a sliver or a big one)
    near `anchor`, a point of the judge envelope's boundary; half of them are pushed out along
    the boundary's `outward` normal by a log-uniform gap (0.1 mm to 5 cm) to probe near misses."""
    kind = rng.uniform()
    k = int(rng.integers(3, 8))
    ang = np.sort(rng.uniform(0, 2 * np.pi, k))
    if kind < 0.15:  # a sliver: almost a segment
        d = rng.normal(size=2)
        d /= np.linalg.norm(d)
        half = rng.uniform(0.01, 0.3)
        n = np.array([-d[1], d[0]]) * 1e-4
        local = np.array([-half * d - n, half * d - n, half * d + n, -half * d + n])
    else:
        size = rng.uniform(0.3, 0.8) if kind > 0.95 else 10 ** rng.uniform(-3, np.log10(0.15))
        r = size * rng.uniform(0.3, 1.0, k)
        local = r[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    if rng.uniform() < 0.5:
        reach = float(np.max(-(local @ outward)))  # how far the shape extends back towards it
        return anchor + (reach + 10 ** rng.uniform(-4, np.log10(0.05))) * outward + local
    return anchor + rng.normal(0, rng.choice([0.002, 0.01, 0.04]), 2) + local


@dataclass
class Stats:
    cases: int = 0
    judge_contacts: int = 0
    near: int = 0  # judge envelope within 1 cm of the obstacle, not touching
    contradictions: list = field(default_factory=list)
    cautious: int = 0  # not clear, judge envelope farther than delta
    ambiguous: int = 0  # not clear, judge envelope within delta (may be right)
    clear_true: int = 0
    resolved_contacts: int = 0  # ambiguous at first, the finer judge finds the contact
    deltas: list = field(default_factory=list)  # the judge's between-slice delta per configuration

    def add(self, other: Stats) -> None:
        for k in (
            "cases",
            "judge_contacts",
            "near",
            "cautious",
            "ambiguous",
            "clear_true",
            "resolved_contacts",
        ):
            setattr(self, k, getattr(self, k) + getattr(other, k))
        self.contradictions += other.contradictions
        self.deltas += other.deltas

    def summary(self) -> str:
        not_clear = self.cases - self.clear_true
        return (
            f"{self.cases} cases, {self.judge_contacts} touching the judge envelope, {self.near} within "
            f"1 cm of it; clear said clear {self.clear_true} times; contradictions "
            f"{len(self.contradictions)}; needlessly cautious {self.cautious} "
            f"({100.0 * self.cautious / max(self.cases, 1):.2f}% of cases, "
            f"{100.0 * self.cautious / max(not_clear - self.judge_contacts, 1):.2f}% of the not-clear "
            f"answers without a judge contact); ambiguous (not clear, judge envelope within the "
            f"judge's between-slice delta, median {1e3 * float(np.median(self.deltas or [0])):.2f} mm) "
            f"{self.ambiguous}"
            + (
                f"; contacts found by the finer judge {self.resolved_contacts}"
                if self.resolved_contacts
                else ""
            )
        )


def run_cases(
    obj: Obj,
    rng,
    configs: int,
    obstacles: int,
    step: float = JUDGE_STEP,
    refine_step: float | None = None,
) -> Stats:
    """Random robot segments in the MICaDs at random poses, random obstacles near the judge's
    envelope; compares envelope_clear with the judge. With `refine_step`, a configuration with
    ambiguous answers is judged again at that finer step and those answers re-classified (a
    contact then found means CLEAR was right: counted in `resolved_contacts`)."""
    st = Stats()
    for c in range(configs):
        pose = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-np.pi, np.pi)])
        q_from = near_grasp(obj.micads, pose) if c % 4 == 0 else disc_points(rng, obj.micads, pose)
        q_to = q_from if c % 4 == 1 else disc_points(rng, obj.micads, pose)
        corners = corner_configurations(q_from, q_to)
        pieces, delta = judge_envelope(obj.vertices, obj.rho, corners, pose, step)
        st.deltas.append(delta)
        tree = shapely.STRtree(pieces)
        boundary = orient(shapely.union_all(pieces)).exterior  # CCW: the outside is on the right
        unsure = []
        for _ in range(obstacles):
            at = rng.uniform(0, boundary.length)
            anchor, ahead = (np.asarray(boundary.interpolate(x).coords[0]) for x in (at, at + 1e-4))
            tangent = (ahead - anchor) / max(np.linalg.norm(ahead - anchor), 1e-15)
            ob = random_obstacle(rng, anchor, np.array([tangent[1], -tangent[0]]))
            shape = Polygon(ob)
            if not shape.is_valid or shape.area <= 0:
                continue
            ok = ClearCheck(
                ObstacleIndex.from_polygons([ob], FAR), obj.vertices, obj.rho, obj.micads.edges
            ).envelope_clear(q_from, q_to, pose[2])
            touching = len(tree.query(shape, predicate="intersects")) > 0
            st.cases += 1
            st.clear_true += ok
            st.judge_contacts += touching
            if touching and ok:
                st.contradictions.append(
                    (obj.name, pose.tolist(), q_from.tolist(), q_to.tolist(), ob.tolist())
                )
            if not touching:
                d = float(tree.query_nearest(shape, return_distance=True)[1][0])
                st.near += d < 0.01
                if not ok:
                    st.cautious += d > delta
                    if d <= delta:
                        unsure.append(shape)
        if unsure and refine_step is not None:
            fine, fine_delta = judge_envelope(obj.vertices, obj.rho, corners, pose, refine_step)
            fine_tree = shapely.STRtree(fine)
            for shape in unsure:
                if len(fine_tree.query(shape, predicate="intersects")):
                    st.resolved_contacts += 1
                elif float(fine_tree.query_nearest(shape, return_distance=True)[1][0]) > fine_delta:
                    st.cautious += 1
                else:
                    st.ambiguous += 1
        else:
            st.ambiguous += len(unsure)
    return st


# ----------------------------------------------------------------------------------------------
# (a) The closed-form ICS is the judge's.


def test_closed_form_ics_has_the_judges_orientation_range_and_triangles(objects):
    rng = np.random.default_rng(7)
    for obj in objects:
        for k in range(5):
            pose = (rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-np.pi, np.pi))
            q = near_grasp(obj.micads, pose, 1e-3) if k == 0 else disc_points(rng, obj.micads, pose)
            verdict = judge_capture(
                obj.vertices, obj.rho, q, pose, step_rad=JUDGE_STEP, keep_slices=True
            )
            assert verdict.caged
            mine = ics(obj.vertices, obj.rho, obj.micads.edges, q, pose[2])
            assert mine is not None and not mine.full_turn
            lo, hi = mine.theta_range
            jlo, jhi = (
                verdict.theta_range
            )  # the first orientations where the judge's region is gone
            assert jlo - 1e-9 <= lo <= jlo + JUDGE_STEP + 1e-9, (obj.name, lo, jlo)
            assert jhi - JUDGE_STEP - 1e-9 <= hi <= jhi + 1e-9, (obj.name, hi, jhi)
            for theta, region in verdict.slices[:: max(1, len(verdict.slices) // 6)]:
                tri = Polygon(mine.triangle(theta))
                assert tri.symmetric_difference(region).area <= 1e-9 * max(region.area, 1e-6), (
                    obj.name
                )


def test_the_immobilizing_grasp_has_a_point_ics_at_its_orientation(objects):
    for obj in objects:
        pose = (1.0, -2.0, 0.7)
        grasp = to_world(pose, np.array(obj.micads.contacts))
        mine = ics(obj.vertices, obj.rho, obj.micads.edges, grasp, pose[2])
        assert mine is not None and mine.contains(pose[2])
        lo, hi = mine.theta_range
        assert hi - lo < 1e-3
        np.testing.assert_allclose(mine.triangle(pose[2]), np.tile(pose[:2], (3, 1)), atol=1e-6)


def test_object_region_is_the_convex_sum_of_the_triangle_and_the_object(objects):
    for obj in objects:
        pose = (0.3, 0.1, -1.1)
        q = disc_points(np.random.default_rng(3), obj.micads, pose)
        mine = ics(obj.vertices, obj.rho, obj.micads.edges, q, pose[2])
        theta = sum(mine.theta_range) / 2
        region = Polygon(mine.object_region(theta))
        sums = mine.triangle(theta)[:, None] + (obj.vertices @ rotation(theta).T)[None]
        hull = MultiPoint(sums.reshape(-1, 2)).convex_hull
        assert region.is_valid and region.exterior.is_ccw
        assert region.symmetric_difference(hull).area < 1e-12


# ----------------------------------------------------------------------------------------------
# (b) Never clear where the judge's envelope touches.


def test_clear_never_says_clear_where_the_judge_envelope_touches_an_obstacle(objects):
    rng = np.random.default_rng(2024)
    total = Stats()
    for obj in objects:
        total.add(run_cases(obj, rng, configs=4, obstacles=160))
    print("\nCLEAR vs judge:", total.summary())
    assert total.cases >= 2000
    assert total.judge_contacts >= 200 and total.near >= 200  # the cases do probe the boundary
    assert total.contradictions == []
    assert total.cautious <= 0.01 * total.cases


def test_clear_is_exact_against_dense_sampling_of_the_closed_form_envelope(objects):
    # Segments placed at the envelope's support line in a random direction, offset by +-eps:
    # within the judge's resolution this checks the root finding itself (tangencies included).
    rng = np.random.default_rng(5)
    for obj in objects:
        for _ in range(3):
            pose = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-np.pi, np.pi))
            q = disc_points(rng, obj.micads, pose)
            mine = ics(obj.vertices, obj.rho, obj.micads.edges, q, pose[2])
            thetas = np.linspace(*mine.theta_range, 4001)
            pts = np.concatenate([mine.object_region(t) for t in thetas])
            for _ in range(6):
                u = rng.normal(size=2)
                u /= np.linalg.norm(u)
                proj = pts @ u
                top = pts[np.argmax(proj)]
                side = np.array([-u[1], u[0]])
                for eps, expect in ((-1e-6, False), (-1e-4, False), (1e-6, True), (1e-4, True)):
                    c = top + eps * u
                    a, b = c - 0.3 * side, c + 0.3 * side  # a sliver along the support line
                    long_seg = np.array([a, b, b + 1e-5 * u, a + 1e-5 * u])
                    poke = np.array(
                        [c + 0.2 * u, c + 1e-7 * side, c - 1e-7 * side]
                    )  # a spike ending at c
                    for ob in (long_seg, poke):
                        got = ClearCheck(
                            ObstacleIndex.from_polygons([ob], FAR),
                            obj.vertices,
                            obj.rho,
                            obj.micads.edges,
                        ).envelope_clear(q, q, pose[2])
                        assert got == expect, (obj.name, eps, "long" if ob is long_seg else "poke")


# ----------------------------------------------------------------------------------------------
# (c) Edge cases.


@pytest.fixture(scope="module")
def lab_case(objects):
    obj = objects[0]
    pose = np.array([5.0, 4.0, 0.4])
    rng = np.random.default_rng(11)
    return (
        obj,
        pose,
        disc_points(rng, obj.micads, pose, 0.8),
        disc_points(rng, obj.micads, pose, 0.8),
    )


def call(obj, obstacles, q_from, q_to, pose, workspace=FAR, fn="clear"):
    """ClearCheck's `fn` ("clear" or "envelope_clear") for one step among `obstacles`."""
    check = ClearCheck(
        ObstacleIndex.from_polygons(obstacles, workspace), obj.vertices, obj.rho, obj.micads.edges
    )
    return getattr(check, fn)(q_from, q_to, pose[2])


def square(c, half):
    return np.asarray(c) + half * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])


def test_a_far_obstacle_is_clear(lab_case):
    obj, pose, a, b = lab_case
    assert call(obj, [square(pose[:2] + 5.0, 0.3)], a, b, pose)
    assert call(obj, [], a, b, pose, workspace=(0, 0, 14, 8))


def test_robots_that_do_not_enclose_the_object_are_never_clear(lab_case):
    obj, pose, a, b = lab_case
    spread = pose[:2] + 2.5 * (a - pose[:2])  # discs scaled about the object: the object escapes
    assert ics(obj.vertices, obj.rho, obj.micads.edges, spread, pose[2]) is None
    assert not call(obj, [], spread, b, pose)
    assert not call(obj, [], a, spread, pose)
    inside = np.tile(pose[:2], (3, 1))  # robots on the object: no room for it at theta_ref
    assert not call(obj, [], inside, inside, pose)


def test_an_obstacle_wholly_inside_the_envelope_is_not_clear(lab_case):
    obj, pose, a, b = lab_case
    # tiny obstacles inside the object's body at its current pose, and inside a double-contact
    # configuration at the middle of the ICS
    body = to_world(pose, obj.vertices.mean(axis=0))
    assert not call(obj, [square(body, 1e-4)], a, b, pose, fn="envelope_clear")
    mine = ics(obj.vertices, obj.rho, obj.micads.edges, a, pose[2])
    theta = sum(mine.theta_range) / 2
    corner = mine.triangle(theta)[1] + rotation(theta) @ obj.vertices.mean(axis=0)
    assert not call(obj, [square(corner, 1e-4)], a, a, pose, fn="envelope_clear")
    assert envelope_polygon(mine).contains(Polygon(square(corner, 1e-4)))


def test_an_obstacle_enclosing_everything_is_not_clear(lab_case):
    obj, pose, a, b = lab_case
    big = [square(pose[:2], 3.0)]
    assert not call(obj, big, a, b, pose)
    assert not call(obj, big, a, b, pose, fn="envelope_clear")  # the object alone, too
    outside = (50.0, 50.0, 60.0, 60.0)  # a workspace that holds nothing of the step
    assert not call(obj, [], a, b, pose, workspace=outside, fn="envelope_clear")


def test_robot_discs_are_checked_along_their_segments(lab_case):
    obj, pose, a, b = lab_case
    # an obstacle the robot disc sweeps through between its ends, far from the object
    r0 = a[0] + 4.0 * (a[0] - pose[:2]) / np.linalg.norm(a[0] - pose[:2])
    far_a, far_b = a.copy(), a.copy()
    far_a[0], far_b[0] = r0 + [-1.0, 0.0], r0 + [1.0, 0.0]
    post_in = ObstacleIndex.from_polygons([square(r0 + [0.0, obj.rho - 0.002], 0.001)], FAR)
    post_out = ObstacleIndex.from_polygons([square(r0 + [0.0, obj.rho + 0.002], 0.001)], FAR)
    assert robots_clear(post_in, obj.rho, far_a, far_a)
    assert not robots_clear(post_in, obj.rho, far_a, far_b)
    assert robots_clear(post_out, obj.rho, far_a, far_b)
    # a disc crossing the workspace wall
    x0 = a[:, 0].min() - obj.rho + 0.01
    assert not call(obj, [], a, b, pose, workspace=(x0, -100, 100, 100))


def test_obstacle_index_is_built_from_a_scene():
    s = load_scene(SCENES / "lab.yaml")
    idx = ObstacleIndex(s)
    assert len(idx.segments) == 4 + sum(len(o.vertices) for o in s.obstacles)
    assert list(idx.blocked([[4.0, 2.3], [2.0, 2.0], [-1.0, 1.0]])) == [True, False, True]
    tri = ScenePolygon("o", ((1.0, 1.0), (2.0, 1.0), (2.0, 2.0)))
    sc = Scene(
        name="t",
        robot_radius_m=0.2,
        object=s.object,
        workspace=(0, 0, 4, 4),
        obstacles=(tri,),
        start=(0.5, 0.5, 0),
        goal=(3, 3, 0),
    )
    assert len(ObstacleIndex(sc).segments) == 7


def test_contact_tolerance_is_applied():
    assert 0 < CONTACT_TOL_M <= 1e-6
