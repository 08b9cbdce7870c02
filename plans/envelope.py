"""CLEAR (Sec. IV-A..C, Appendices II-IV): can the caged object touch an obstacle while the three
robots move along straight segments?

Model (Sec. II): the object B is convex, CCW vertices in its frame; robots are points on the
object grown by rho; robot r only touches grown edge E_r = edge `edges[r]` (inward unit normal
n_r, grown object inside n_r . x >= b_r). In the rotated frame Y = R(theta)^T X of the object's
reference point X, robot r is outside its half-plane when n_r . Y >= c_r(theta) with

    c_r(theta) = n_r(theta) . q_r - b_r = alpha_r cos theta + beta_r sin theta - b_r,
    alpha_r = n_r . q_r,  beta_r = n_r x q_r  (2-D cross product),

so the slice of the ICS at orientation theta is the triangle T(theta) = R(theta) {Y : n_r . Y >=
c_r(theta)}, whose sides keep the directions of the contact edges: it only translates and scales.
With w_r > 0 the weights of sum_r w_r n_r = 0 (w_0 = n_1 x n_2 and cyclically), any Y gives
sum_r w_r (n_r . Y - c_r) = -sum_r w_r c_r, so T(theta) is non-empty iff

    lambda(theta) = sum_r w_r (b_r - n_r(theta) . q_r) = C - A cos theta - B sin theta >= 0

(robots far outside their edges make lambda large). That is one arc of orientations (or all of
them when C >= hypot(A, B)), bounded by the triple contacts theta_L, theta_H in closed form. T(theta)'s corner where the lines of robots
i and j meet is the double contact Y_ij(theta) = M_ij^-1 (c_i, c_j): linear in cos, sin.

The captured object at theta occupies K(theta) = T(theta) + R(theta) B (Minkowski sum). T's edge
normals are among B's, so K(theta) is B with its three contact edges lengthened: vertex k of K is
W_k(theta) = R(theta) (Y_p(k)(theta) + v_k), p(k) the corner of T between the contact edges that
bracket vertex k. W_k is a trigonometric polynomial of degree 2: the vertex curves of Fig. 16(b)
(Appendix IV's Eq. 5, which we checked term by term, is the same equation in the paper's
notation). Edge e of K lies on n_e(theta) . x = n_e . (Y_p(e) + v_e), an offset linear in cos and
sin: the line stays tangent to a fixed circle (Lemma 8, Fig. 16(c)).

CLEAR for one obstacle segment S and one corner configuration: S meets the envelope (the union of
K(theta) over the arc) iff S meets K(theta_L) (K(theta_ref) for a full turn), or there is a first
orientation at which S touches K, where either a vertex of K lies on the line of S (a quartic in
t = tan(phi / 2), np.roots-style companion eigenvalues) or an endpoint of S lies on the line of an
edge of K (a cos + b sin + c = 0, closed form). These are exactly the paper's tests: edges at
theta_L / theta_H, vertex curves, circular arcs, and "segment inside the region swept by the
edges" (containment, first way). Every candidate orientation is verified by a separating-axis
gap between S and the polygon K(theta) (never larger than their distance), so an inexact or
spurious root can only add work, never a wrong "clear". Containment the other way (the envelope
inside an obstacle, or outside the workspace) is one point-in-polygon test: the envelope is
connected, so if no boundary segment touches it, it is wholly inside or wholly outside.

Pruning (Sec. IV-C): instead of Fig. 17's box (stated without proof in the paper) each corner's
K(theta) is sampled at SAMPLES orientations; no point of K moves farther between samples than a
speed bound of its vertices times half the spacing (the band), so the samples' box grown by the
band contains the envelope. The union of the 8 boxes queries an STRtree of obstacle edges and
workspace walls; each candidate segment first gets a coarse pass on the same samples (a gap <= 0
at a sample is a contact; gaps above the band at every sample mean clear) and only the rest the
exact test above.

Tolerance: the object is grown by `tol_m` (mitred, so it contains B + disc(tol_m)) in every test,
so any approach closer than tol_m counts as contact; the robot discs use radius rho + tol_m; the
caging tests also lean to "not caged" by tol_m. Everything errs towards False.

Lemma 7 reduces a step (robots moving along q_from[r] -> q_to[r]) to the 8 corner configurations.
Its proof (Appendix II) only uses that each ICS is the intersection of the three half-plane
conditions, i.e. that the enclosure condition holds along the segments; that is what keeping the
robots inside their (convex) MICaDs guarantees. `clear` checks the enclosure condition at the
corners exactly (robot r's contact stays within its grown edge over the whole arc) and returns
False when it fails, but relies on the MICaDs for the configurations between corners.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import MultiPoint
from shapely.geometry import Polygon as ShapelyPolygon
from shapely.ops import unary_union

from plans.geometry import grown_edges, inward_normals

#: Distances below this (m) count as contact (object, robots) and caging leans this far to "no".
CONTACT_TOL_M = 1e-9
#: Corners of T(theta): where the lines of robots (0, 1), (1, 2) and (2, 0) meet.
PAIRS = ((0, 1), (1, 2), (2, 0))
#: Orientations at which each corner's K(theta) is sampled for its bounding box and for the
#: coarse (Lipschitz-certified) pass that spares the exact test to segments far from it.
SAMPLES = 17
#: Shapely buffers in `envelope_polygon`: segments per quarter circle and the factor that puts
#: the chords outside the true arc (GEOS may stretch a chord over 1.5 quanta).
_QUAD_SEGS = 8
_OUTER = 1.0 / math.cos(1.5 * (math.pi / 2 / _QUAD_SEGS) / 2)
_TWO_PI = 2.0 * math.pi
#: (corner of T, robot) of the enclosure test: robot r's contact at each corner of T it makes.
_COMBOS = (
    np.array([p for p, pair in enumerate(PAIRS) for _ in pair]),
    np.array([r for pair in PAIRS for r in pair]),
)
#: Gaps (m) at or below this are contact (the object is already grown by tol_m; this absorbs
#: rounding only).
_ROUNDING_M = 1e-12

# Points and vectors of the plane are complex numbers below (x + i y): rotating by theta is a
# multiplication by e^{i theta}, a . b = Re(conj(a) b), a x b = Im(conj(a) b).


def _c(a) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    return a[..., 0] + 1j * a[..., 1]


def _xy(z) -> np.ndarray:
    return np.stack([np.real(z), np.imag(z)], axis=-1)


# ----------------------------------------------------------------------------------------------
# The fixed part: object, robot radius and contact edges.


@dataclass(frozen=True, eq=False)
class _Model:
    vertices: np.ndarray  # (n, 2) object B, CCW, object frame
    v: np.ndarray  # (n,) the same, complex
    normals: np.ndarray  # (n,) inward unit normals of B's edges (edge e: vertex e -> e+1)
    miter: np.ndarray  # (n,) v_k + tol * miter_k is B grown by tol (mitred)
    edges: tuple[int, int, int]
    cn: np.ndarray  # (3,) contact edge normals, robot order
    cb: np.ndarray  # (3,) grown offsets b_r: grown object inside cn_r . x >= b_r
    weights: np.ndarray  # (3,) w_r > 0 with sum w_r cn_r = 0
    tangent: np.ndarray  # (3,) unit direction of grown edge r
    start: np.ndarray  # (3,) start point of grown edge r
    length: np.ndarray  # (3,) its length
    u: np.ndarray  # (3, 2) Y_ij = u[p, 0] c_i + u[p, 1] c_j (columns of [n_i; n_j]^-1)
    y0: np.ndarray  # (3,) constant part of Y_ij(theta)
    pair_of_vertex: np.ndarray  # (n,) index into PAIRS of the corner of T that vertex k rides on


_MODELS: dict[tuple, _Model] = {}


def _model(object_vertices, robot_radius_m: float, edges) -> _Model:
    v = np.ascontiguousarray(object_vertices, dtype=float)
    edges = tuple(int(e) for e in edges)
    key = (v.tobytes(), v.shape, float(robot_radius_m), edges)
    m = _MODELS.get(key)
    if m is None:
        if len(_MODELS) > 64:
            _MODELS.clear()
        m = _MODELS[key] = _build_model(v, float(robot_radius_m), edges)
    return m


def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _build_model(v: np.ndarray, rho: float, edges: tuple[int, int, int]) -> _Model:
    if v.ndim != 2 or v.shape[1] != 2 or len(v) < 3:
        raise ValueError(f"object vertices must be an (n >= 3, 2) array, got shape {v.shape}")
    n = len(v)
    if len(edges) != 3 or len(set(edges)) != 3 or not all(0 <= e < n for e in edges):
        raise ValueError(f"edges must be three distinct edge indices of the object, got {edges}")
    normals = inward_normals(v)
    cn = normals[list(edges)]
    w = np.array([_cross(cn[1], cn[2]), _cross(cn[2], cn[0]), _cross(cn[0], cn[1])])
    if w.sum() < 0:
        w = -w
    if not np.all(w > 1e-12):
        raise ValueError(f"the inward normals of edges {edges} do not positively span the plane")
    g = grown_edges(v, rho)[list(edges)]
    cb = np.einsum("ij,ij->i", cn, g[:, 0])
    d = g[:, 1] - g[:, 0]
    length = np.hypot(d[:, 0], d[:, 1])
    minv = np.array([np.linalg.inv(np.array([cn[i], cn[j]])) for i, j in PAIRS])  # (3, 2, 2)
    u = _c(np.moveaxis(minv, 1, 2))  # columns
    y0 = -(u[:, 0] * cb[[i for i, _ in PAIRS]] + u[:, 1] * cb[[j for _, j in PAIRS]])
    # mitre: n_{k-1} . mu = n_k . mu = -1 moves both edges at vertex k outward by one unit
    miter = np.array(
        [np.linalg.solve(np.array([normals[k - 1], normals[k]]), [-1.0, -1.0]) for k in range(n)]
    )
    # vertex k lies between edges k-1 and k; it rides on the corner of T between the contact
    # edges that bracket it in CCW order (its outward normal cone lies in that corner's cone)
    ed = np.array(edges)
    pair_index = {frozenset(p): i for i, p in enumerate(PAIRS)}
    pov = [
        pair_index[frozenset((int(np.argmin((k - 1 - ed) % n)), int(np.argmin((ed - k) % n))))]
        for k in range(n)
    ]
    return _Model(
        vertices=v,
        v=_c(v),
        normals=_c(normals),
        miter=_c(miter),
        edges=edges,
        cn=_c(cn),
        cb=cb,
        weights=w,
        tangent=_c(d / length[:, None]),
        start=_c(g[:, 0]),
        length=length,
        u=u,
        y0=y0,
        pair_of_vertex=np.array(pov),
    )


# ----------------------------------------------------------------------------------------------
# The ICS of robot configurations, vectorised over configurations.


@dataclass(frozen=True, eq=False)
class _Corners:
    ok: np.ndarray  # (C,) T(theta_ref) non-empty and the robots enclose the object
    why: list  # (C,) reason when not ok
    lo: np.ndarray  # (C,) theta_L (theta_ref - pi for a full turn)
    hi: np.ndarray  # (C,) theta_H
    full: np.ndarray  # (C,) T(theta) non-empty for every orientation
    ycos: np.ndarray  # (C, 3) complex: Y_p(theta) = ycos cos + ysin sin + model.y0
    ysin: np.ndarray


def _sinusoid_range(a, b, c, lo, hi, full):
    """min and max of a cos + b sin + c over [lo, hi] (every angle where `full`)."""
    amp = np.hypot(a, b)
    phi = np.arctan2(b, a)
    f_lo = a * np.cos(lo) + b * np.sin(lo)
    f_hi = a * np.cos(hi) + b * np.sin(hi)
    has_max = full | (lo + np.mod(phi - lo, _TWO_PI) <= hi)
    has_min = full | (lo + np.mod(phi + np.pi - lo, _TWO_PI) <= hi)
    mx = np.where(has_max, amp, np.maximum(f_lo, f_hi))
    mn = np.where(has_min, -amp, np.minimum(f_lo, f_hi))
    return mn + c, mx + c


def _corners(m: _Model, q: np.ndarray, theta_ref: float, tol_m: float) -> _Corners:
    """ICS data of C robot configurations q (C, 3) complex (world frame)."""
    g = np.conj(m.cn) * q  # alpha + i beta = n . q + i n x q
    alpha, beta = g.real, g.imag
    A = alpha @ m.weights
    B = beta @ m.weights
    # lambda = C - A cos - B sin >= 0; leaning to a larger ICS by tol_m of robot penetration
    C = float(m.cb @ m.weights) + tol_m * float(m.weights.sum())
    amp = np.hypot(A, B)
    nonempty = C - A * math.cos(theta_ref) - B * math.sin(theta_ref) >= 0.0
    full = C >= amp
    # cos(theta - phi) <= C / amp: an arc centred on phi + pi, unwrapped near theta_ref
    phi = np.arctan2(B, A)
    half = np.pi - np.arccos(
        np.clip(np.divide(C, amp, out=np.ones_like(amp), where=amp > 0), -1, 1)
    )
    centre = theta_ref + np.mod(phi - theta_ref, _TWO_PI) - np.pi
    lo = np.where(full, theta_ref - np.pi, centre - half)
    hi = np.where(full, theta_ref + np.pi, centre + half)
    pi_, pj_ = np.array([i for i, _ in PAIRS]), np.array([j for _, j in PAIRS])
    ycos = m.u[:, 0] * alpha[:, pi_] + m.u[:, 1] * alpha[:, pj_]
    ysin = m.u[:, 0] * beta[:, pi_] + m.u[:, 1] * beta[:, pj_]
    # enclosure: at corner (i, j) of T, robot r in {i, j} sits at p_r = R^T q_r - Y_ij (object
    # frame), which must stay on grown edge r: s = tangent_r . (p_r - start_r) within
    # [tol, length_r - tol] over the whole arc (R^T q = cos q + sin (-i q))
    pr, rr = _COMBOS
    ct = np.conj(m.tangent[rr])
    qr = q[:, rr]
    sc = np.real(ct * (qr - ycos[:, pr]))
    ss = np.real(ct * (-1j * qr - ysin[:, pr]))
    s0 = -np.real(ct * (m.y0[pr] + m.start[rr]))
    mn, mx = _sinusoid_range(sc, ss, s0, lo[:, None], hi[:, None], full[:, None])
    enclosed = np.all((mn >= tol_m) & (mx <= m.length[rr] - tol_m), axis=1)
    why = [
        None
        if (ne and en)
        else (
            "the robots leave no room for the object at theta_ref"
            if not ne
            else "the robots do not enclose the object (a double contact leaves its edge)"
        )
        for ne, en in zip(nonempty, enclosed)
    ]
    return _Corners(ok=nonempty & enclosed, why=why, lo=lo, hi=hi, full=full, ycos=ycos, ysin=ysin)


@dataclass(frozen=True, eq=False)
class Ics:
    """The inescapable region of three point robots: orientations `theta_range` (rad, unwrapped
    around theta_ref; (theta_ref - pi, theta_ref + pi) when `full_turn`) times the triangle
    T(theta) of the object's reference-point positions."""

    theta_range: tuple[float, float]
    full_turn: bool
    robots: np.ndarray = field(repr=False)  # (3, 2) world
    edges: tuple[int, int, int] = field(repr=False)
    _model: _Model = field(repr=False)
    _ycos: np.ndarray = field(repr=False)  # (3,) complex
    _ysin: np.ndarray = field(repr=False)

    def contains(self, theta: float) -> bool:
        """True when orientation theta (any unwrapping) is in the ICS."""
        if self.full_turn:
            return True
        lo, hi = self.theta_range
        return lo + (theta - lo) % _TWO_PI <= hi

    def _y(self, theta: float) -> np.ndarray:
        return self._ycos * math.cos(theta) + self._ysin * math.sin(theta) + self._model.y0

    def triangle(self, theta: float) -> np.ndarray:
        """T(theta), (3, 2) world positions of the object's reference point: the double contacts
        of robots (0, 1), (1, 2), (2, 0) (degenerate or inverted outside theta_range)."""
        return _xy(self._y(theta) * np.exp(1j * theta))

    def object_region(self, theta: float) -> np.ndarray:
        """K(theta) = T(theta) + object at theta: the region the caged object may occupy at
        orientation theta, (n, 2) CCW world vertices (vertex k is object vertex k at its corner
        of T)."""
        z = self._y(theta)[self._model.pair_of_vertex] + self._model.v
        return _xy(z * np.exp(1j * theta))


def ics(object_vertices, robot_radius_m: float, edges, robots, theta_ref: float) -> Ics | None:
    """The ICS of point robots `robots` (3, 2) (world; robot r on grown edge `edges[r]`) in
    closed form; None when T(theta_ref) is empty (beyond CONTACT_TOL_M of penetration) or the
    robots do not enclose the object (a double contact leaves its grown edge within the arc)."""
    m = _model(object_vertices, robot_radius_m, edges)
    r = np.asarray(robots, dtype=float).reshape(3, 2)
    c = _corners(m, _c(r)[None], float(theta_ref), CONTACT_TOL_M)
    if not c.ok[0]:
        return None
    return Ics(
        theta_range=(float(c.lo[0]), float(c.hi[0])),
        full_turn=bool(c.full[0]),
        robots=r.copy(),
        edges=m.edges,
        _model=m,
        _ycos=c.ycos[0],
        _ysin=c.ysin[0],
    )


def encloses(object_vertices, robot_radius_m: float, edges, robots, theta_ref: float) -> np.ndarray:
    """For a batch of robot configurations (m, 3, 2) (object frame when theta_ref is the object's
    orientation 0, or world), whether each satisfies the enclosure condition: T(theta_ref) is
    non-empty and no double contact leaves its grown edge over the ICS's orientation range.
    Vectorised: one call checks thousands of configurations."""
    m = _model(object_vertices, robot_radius_m, edges)
    q = np.asarray(robots, dtype=float).reshape(-1, 3, 2)
    return np.asarray(_corners(m, _c(q), float(theta_ref), CONTACT_TOL_M).ok, dtype=bool)


def envelope_polygon(ics_: Ics, object_vertices=None, samples: int = 64) -> ShapelyPolygon:
    """A shapely outer approximation of the envelope (the union of the object over the ICS) for
    pictures and debugging (CLEAR does not use it): the convex K(theta) at `samples`
    orientations, each grown by the farthest a point can move to the nearest sample.
    `object_vertices` defaults to the object the ICS was made for."""
    v = ics_._model.v if object_vertices is None else _c(object_vertices)
    lo, hi = ics_.theta_range
    thetas = np.linspace(lo, hi, max(int(samples), 2))
    # T's corners move as R Y_p: |d/dtheta| <= |z0| + 2 |alpha| (see _speed); points of the
    # object about them at most |b|
    a = (ics_._ycos - 1j * ics_._ysin) / 2
    speed = float(np.max(np.abs(ics_._model.y0) + 2 * np.abs(a)) + np.max(np.abs(v)))
    grow = speed * float(thetas[1] - thetas[0]) / 2 * _OUTER + 1e-12
    parts = []
    for th in thetas:
        pts = (ics_._y(th)[:, None] + v[None]) * np.exp(1j * th)
        parts.append(
            MultiPoint(_xy(pts.reshape(-1))).convex_hull.buffer(grow, quad_segs=_QUAD_SEGS)
        )
    return unary_union(parts)


# ----------------------------------------------------------------------------------------------
# Obstacles.


class ObstacleIndex:
    """Obstacle edges and the workspace walls of a scene in a shapely STRtree (built once per
    scene), plus the obstacle polygons for point-in-obstacle tests."""

    def __init__(self, scene):
        self._build([o.array() for o in scene.obstacles], scene.workspace)

    @classmethod
    def from_polygons(cls, polygons, workspace) -> ObstacleIndex:
        """From obstacle vertex arrays (each (k, 2)) and a workspace box (xmin, ymin, xmax, ymax)."""
        self = cls.__new__(cls)
        self._build([np.asarray(p, dtype=float) for p in polygons], workspace)
        return self

    def _build(self, polygons, workspace) -> None:
        x0, y0, x1, y1 = (float(a) for a in workspace)
        self.workspace = (x0, y0, x1, y1)
        walls = np.array(
            [[[x0, y0], [x1, y0]], [[x1, y0], [x1, y1]], [[x1, y1], [x0, y1]], [[x0, y1], [x0, y0]]]
        )
        segs = np.concatenate(
            [walls] + [np.stack([p, np.roll(p, -1, axis=0)], axis=1) for p in polygons]
        )
        # a zero-length edge (repeated vertex) bounds nothing; dropping it keeps the normals defined
        self.segments = segs[np.hypot(*(segs[:, 1] - segs[:, 0]).T) > 1e-12]  # (m, 2, 2)
        self.complex_segments = _c(self.segments)  # (m, 2)
        self.boxes = np.concatenate([self.segments.min(axis=1), self.segments.max(axis=1)], axis=1)
        self._tree = shapely.STRtree(shapely.linestrings(self.segments))
        self.polygons = [ShapelyPolygon(p) for p in polygons]
        self._poly_tree = shapely.STRtree(self.polygons) if self.polygons else None

    def near(self, box) -> np.ndarray:
        """Indices of segments whose bounding box meets `box` (xmin, ymin, xmax, ymax)."""
        return self._tree.query(shapely.box(*box))

    def blocked(self, points) -> np.ndarray:
        """(k,) bool: the point is inside (or on) an obstacle, or not strictly inside the
        workspace."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        x0, y0, x1, y1 = self.workspace
        out = ~((p[:, 0] > x0) & (p[:, 0] < x1) & (p[:, 1] > y0) & (p[:, 1] < y1))
        if self._poly_tree is not None:
            hit = self._poly_tree.query(shapely.points(p), predicate="intersects")
            out[hit[0]] = True
        return out


# ----------------------------------------------------------------------------------------------
# The robots' discs along their segments.


def _segment_distances(a, b, c, d) -> np.ndarray:
    """Distance between segments [a, b] and [c, d] (complex, broadcast); crossing or collinear
    overlapping segments give 0."""

    def point_seg(p, s, e):
        v = e - s
        den = np.real(v * np.conj(v))
        t = np.clip(np.real(np.conj(v) * (p - s)) / np.where(den > 0, den, 1.0), 0.0, 1.0)
        return np.abs(p - s - t * v)

    dist = np.minimum(
        np.minimum(point_seg(a, c, d), point_seg(b, c, d)),
        np.minimum(point_seg(c, a, b), point_seg(d, a, b)),
    )
    ba, dc = np.conj(b - a), np.conj(d - c)
    o1, o2 = np.imag(ba * (c - a)), np.imag(ba * (d - a))
    o3, o4 = np.imag(dc * (a - c)), np.imag(dc * (b - c))
    return np.where((o1 * o2 <= 0) & (o3 * o4 <= 0), 0.0, dist)


def robots_blocked(
    obstacles: ObstacleIndex, robot_radius_m: float, q_from, q_to, tol_m: float = CONTACT_TOL_M
) -> str | None:
    """Why some robot disc of radius rho swept along q_from[r] -> q_to[r] (world, (3, 2)) is
    not clear of the obstacles or not inside the workspace (exact capsule distances); None when
    every one is clear."""
    a2 = np.asarray(q_from, dtype=float).reshape(-1, 2)
    b2 = np.asarray(q_to, dtype=float).reshape(-1, 2)
    r = float(robot_radius_m) + tol_m
    x0, y0, x1, y1 = obstacles.workspace
    ends = np.concatenate([a2, b2])
    inside = (
        (ends[:, 0] >= x0 + r)
        & (ends[:, 0] <= x1 - r)
        & (ends[:, 1] >= y0 + r)
        & (ends[:, 1] <= y1 - r)
    )
    if not np.all(inside):
        return f"robot {int(np.argmin(inside)) % len(a2)}'s disc leaves the workspace"
    start_in = obstacles.blocked(a2)
    if np.any(start_in):
        return f"robot {int(np.argmax(start_in))} starts inside an obstacle"
    lo, hi = ends.min(axis=0) - r, ends.max(axis=0) + r
    idx = obstacles.near((lo[0], lo[1], hi[0], hi[1]))
    if len(idx):
        s = obstacles.complex_segments[idx]
        d = _segment_distances(_c(a2)[:, None], _c(b2)[:, None], s[None, :, 0], s[None, :, 1])
        if np.any(d < r):
            return f"robot {int(np.argmin(d.min(axis=1)))}'s disc touches an obstacle along its segment"
    return None


def robots_clear(
    obstacles: ObstacleIndex, robot_radius_m: float, q_from, q_to, tol_m: float = CONTACT_TOL_M
) -> bool:
    """True when each robot disc of radius rho swept along its segment stays tol_m clear of
    every obstacle and inside the workspace."""
    return robots_blocked(obstacles, robot_radius_m, q_from, q_to, tol_m) is None


# ----------------------------------------------------------------------------------------------
# The object's envelope at the 8 corner configurations.


def corner_configurations(q_from, q_to) -> np.ndarray:
    """The 8 configurations (8, 3, 2) of Lemma 7: robot r at q_from[r] where bit r of the index
    is clear, at q_to[r] where it is set."""
    a = np.asarray(q_from, dtype=float).reshape(3, 2)
    b = np.asarray(q_to, dtype=float).reshape(3, 2)
    bits = (np.arange(8)[:, None] >> np.arange(3)[None]) & 1
    return np.where(bits[..., None] == 1, b[None], a[None])


_SAMPLE_ANGLES = np.arange(8) * (np.pi / 4)
_HARMONICS = np.stack(
    [
        np.ones(8),
        np.cos(_SAMPLE_ANGLES),
        np.sin(_SAMPLE_ANGLES),
        np.cos(2 * _SAMPLE_ANGLES),
        np.sin(2 * _SAMPLE_ANGLES),
    ]
)  # (5, 8)


def _quartic_candidates(coef: np.ndarray):
    """Orientations near the real roots of f = a0 + a1 cos + b1 sin + a2 cos 2t + b2 sin 2t,
    coef (..., 5) = (a0, a1, b1, a2, b2) -> (..., 4), and a flag where f vanishes identically.

    theta = s + phi with t = tan(phi / 2), s chosen so that t = infinity (theta = s + pi) is the
    largest |f| of 8 samples, gives (1 + t^2)^2 f = quartic in t with that value as leading
    coefficient. All 4 complex roots are returned by their real part: a spurious candidate costs
    one gap evaluation, and a near-double root (a tangency) is never lost."""
    f = coef @ _HARMONICS
    j = np.argmax(np.abs(f), axis=-1)
    lead = np.take_along_axis(f, j[..., None], axis=-1)[..., 0]
    a0, a1, b1, a2, b2 = np.moveaxis(coef, -1, 0)
    scale = np.abs(a0) + np.hypot(a1, b1) + np.hypot(a2, b2)
    degenerate = np.abs(lead) <= 1e-13 * (1.0 + scale)
    s = _SAMPLE_ANGLES[j] + np.pi
    e1, e2 = np.exp(1j * s), np.exp(2j * s)
    g1 = (a1 - 1j * b1) * e1  # f(s + phi) = a0 + Re(g1 e^{i phi}) + Re(g2 e^{2 i phi})
    g2 = (a2 - 1j * b2) * e2
    A1, B1, A2, B2 = g1.real, -g1.imag, g2.real, -g2.imag
    lead = np.where(degenerate, 1.0, a0 - A1 + A2)  # = f(s + pi), the largest sample
    comp = np.zeros(a0.shape + (4, 4))
    comp[..., 0, 0] = -(2 * B1 - 4 * B2) / lead
    comp[..., 0, 1] = -(2 * a0 - 6 * A2) / lead
    comp[..., 0, 2] = -(2 * B1 + 4 * B2) / lead
    comp[..., 0, 3] = -(a0 + A1 + A2) / lead
    comp[..., 1, 0] = comp[..., 2, 1] = comp[..., 3, 2] = 1.0
    roots = np.linalg.eigvals(comp)
    return s[..., None] + 2 * np.arctan(roots.real), degenerate


def _linear_candidates(a, b, c):
    """The two solutions of a cos + b sin + c = 0 (the closest approach when there are none),
    (...,) -> (..., 2), and a flag where the expression vanishes identically."""
    amp = np.hypot(a, b)
    phi = np.arctan2(b, a)
    degenerate = (amp <= 1e-13 * (1.0 + np.abs(c))) & (np.abs(c) <= 1e-13)
    dev = np.arccos(np.clip(-c / np.where(amp > 0, amp, 1.0), -1.0, 1.0))
    return np.stack([phi + dev, phi - dev], axis=-1), degenerate


@dataclass(frozen=True, eq=False)
class _Pieces:
    """Per (corner, segment) pair: K's vertex curves W_k(theta) = beta + z0 e^{it} + alpha e^{2it}
    (world, complex) and Z_k = W_k e^{-it} = zc cos + zs sin + z0 in the rotated frame."""

    zc: np.ndarray  # (P, n)
    zs: np.ndarray  # (P, n)
    alpha: np.ndarray  # (P, n)
    beta: np.ndarray  # (P, n)
    z0: np.ndarray  # (n,)


def _pieces(m: _Model, v: np.ndarray, ycos: np.ndarray, ysin: np.ndarray) -> _Pieces:
    zc = ycos[:, m.pair_of_vertex]
    zs = ysin[:, m.pair_of_vertex]
    return _Pieces(
        zc=zc,
        zs=zs,
        alpha=(zc - 1j * zs) / 2,
        beta=(zc + 1j * zs) / 2,
        z0=m.y0[m.pair_of_vertex] + v,
    )


def _speed(pc: _Pieces) -> np.ndarray:
    """(P,) bound on how fast any point of K(theta) moves (m/rad): |W'| <= |z0| + 2 |alpha|, and
    K is the convex hull of the W_k. Unlike |Z|, these do not depend on the world origin."""
    return np.max(np.abs(pc.z0) + 2 * np.abs(pc.alpha), axis=-1)


def _gap(m: _Model, pc: _Pieces, th: np.ndarray, p1, p2, mn, dd) -> np.ndarray:
    """Separating-axis gap (P, K) between segment [p1, p2] (P,) (unit normal mn, mn . p1 = dd)
    and K(theta) at orientations th (P, K): > 0 iff disjoint, and never more than their
    distance. K lies in n_e . Y >= n_e . Z_e (rotated frame), and on one side of the segment's
    line iff all its vertices do."""
    e = np.exp(1j * th)[..., None]  # (P, K, 1)
    w = pc.beta[:, None] + pc.z0 * e + pc.alpha[:, None] * (e * e)  # (P, K, n) world
    z = w * np.conj(e)
    cn = np.conj(m.normals)
    h = np.real(cn * z)
    reach = np.maximum(
        np.real(cn * (p1[:, None, None] * np.conj(e))),
        np.real(cn * (p2[:, None, None] * np.conj(e))),
    )
    sep_e = np.max(h - reach, axis=-1)
    side = np.real(np.conj(mn)[:, None, None] * w) - dd[:, None, None]
    sep_s = np.maximum(side.min(axis=-1), -side.max(axis=-1))
    return np.maximum(sep_e, sep_s)


def _segment_frames(p1, p2):
    d = p2 - p1
    ln = np.abs(d)
    mn = 1j * d / np.where(ln > 0, ln, 1.0)
    return mn, np.real(np.conj(mn) * p1)


def _touching(m: _Model, pc: _Pieces, lo, hi, full, p1, p2, theta_ref: float) -> np.ndarray:
    """(P,) bool, exact: does segment [p1, p2] meet K(theta) for some theta in [lo, hi]?"""
    mn, dd = _segment_frames(p1, p2)
    cm = np.conj(mn)[:, None]
    # vertex curves on the segment's line: Re(conj(m) W_k) = d, degree 2 (Appendix IV, Eq. 5)
    g1 = cm * pc.z0
    g2 = cm * pc.alpha
    coef = np.stack(
        [np.real(cm * pc.beta) - dd[:, None], g1.real, -g1.imag, g2.real, -g2.imag], axis=-1
    )
    th_v, deg_v = _quartic_candidates(coef)  # (P, n, 4)
    # segment ends on the edge lines of K (Lemma 8): Re(conj(n_e) (P e^{-it} - Z_e)) = 0, degree 1
    cn = np.conj(m.normals)
    th_e, deg_e = [], []
    for p in (p1, p2):
        p = p[:, None]
        th, dg = _linear_candidates(
            np.real(cn * (p - pc.zc)),
            np.real(cn * (-1j * p - pc.zs)),
            np.broadcast_to(-np.real(cn * pc.z0), pc.zc.shape),
        )
        th_e.append(th.reshape(len(p), -1))
        deg_e.append(dg.any(axis=1))
    ends = np.where(full[:, None], theta_ref, np.stack([lo, hi], axis=1))
    cand = np.concatenate([th_v.reshape(len(p1), -1), *th_e, ends], axis=1)  # (P, K)
    # into the arc; a root just outside it is a contact at theta_L / theta_H, also candidates
    u = lo[:, None] + np.mod(cand - lo[:, None], _TWO_PI)
    inside = u <= hi[:, None] + 1e-12
    th = np.where(full[:, None], cand, np.where(inside, np.minimum(u, hi[:, None]), lo[:, None]))
    gap = _gap(m, pc, th, p1, p2, mn, dd)
    return np.any(gap <= _ROUNDING_M, axis=1) | deg_v.any(axis=1) | deg_e[0] | deg_e[1]


def envelope_blocked(
    obstacles: ObstacleIndex,
    object_vertices,
    robot_radius_m: float,
    edges,
    q_from,
    q_to,
    theta_ref: float,
    tol_m: float = CONTACT_TOL_M,
) -> str | None:
    """Why the object, caged at one of the 8 corner configurations of the step q_from -> q_to,
    may come within tol_m of an obstacle or wall (or is not caged there); None when clear."""
    m = _model(object_vertices, robot_radius_m, edges)
    q = corner_configurations(q_from, q_to)
    cor = _corners(m, _c(q), float(theta_ref), tol_m)
    if not np.all(cor.ok):
        k = int(np.argmin(cor.ok))
        return f"corner configuration {k}: {cor.why[k]}"
    v = m.v + tol_m * m.miter
    pc = _pieces(m, v, cor.ycos, cor.ysin)  # per corner
    # K at SAMPLES orientations: boxes, and a band no point of K leaves between samples
    th = cor.lo[:, None] + (cor.hi - cor.lo)[:, None] * np.linspace(0.0, 1.0, SAMPLES)
    e = np.exp(1j * th)[..., None]
    w = pc.beta[:, None] + pc.z0 * e + pc.alpha[:, None] * (e * e)  # (8, S, n)
    band = _speed(pc) * (cor.hi - cor.lo) / (SAMPLES - 1) / 2 * (1 + 1e-9) + 1e-12
    # the envelope is connected: one point tells inside / outside when no boundary touches it
    blocked = obstacles.blocked(_xy(w[:, 0, 0]))
    if np.any(blocked):
        return (
            f"corner configuration {int(np.argmax(blocked))}: the object is inside an "
            "obstacle or outside the workspace"
        )
    boxes = np.stack(
        [
            w.real.min(axis=(1, 2)) - band,
            w.imag.min(axis=(1, 2)) - band,
            w.real.max(axis=(1, 2)) + band,
            w.imag.max(axis=(1, 2)) + band,
        ],
        axis=1,
    )
    idx = obstacles.near(
        (boxes[:, 0].min(), boxes[:, 1].min(), boxes[:, 2].max(), boxes[:, 3].max())
    )
    if len(idx) == 0:
        return None
    sb = obstacles.boxes[idx]
    hit = (
        (sb[None, :, 0] <= boxes[:, None, 2])
        & (sb[None, :, 2] >= boxes[:, None, 0])
        & (sb[None, :, 1] <= boxes[:, None, 3])
        & (sb[None, :, 3] >= boxes[:, None, 1])
    )
    ci, si = np.nonzero(hit)
    if len(ci) == 0:
        return None
    seg = obstacles.complex_segments[idx[si]]
    p1, p2 = seg[:, 0], seg[:, 1]
    pp = _pieces(m, v, cor.ycos[ci], cor.ysin[ci])
    # coarse: a gap <= 0 at a sample is a contact; gaps above the band everywhere are clear
    gap = _gap(m, pp, th[ci], p1, p2, *_segment_frames(p1, p2))
    touch = np.any(gap <= _ROUNDING_M, axis=1)
    if not np.any(touch):
        rest = np.nonzero(~np.all(gap > band[ci][:, None], axis=1))[0]
        if len(rest):
            sub = _Pieces(
                zc=pp.zc[rest], zs=pp.zs[rest], alpha=pp.alpha[rest], beta=pp.beta[rest], z0=pp.z0
            )
            c = ci[rest]
            touch[rest] = _touching(
                m, sub, cor.lo[c], cor.hi[c], cor.full[c], p1[rest], p2[rest], float(theta_ref)
            )
    if np.any(touch):
        k = int(np.argmax(touch))
        a, b = p1[k], p2[k]
        return (
            f"corner configuration {int(ci[k])}: the object can touch the obstacle edge "
            f"({a.real:.3f}, {a.imag:.3f})-({b.real:.3f}, {b.imag:.3f})"
        )
    return None


def envelope_clear(
    obstacles: ObstacleIndex,
    object_vertices,
    robot_radius_m: float,
    edges,
    q_from,
    q_to,
    theta_ref: float,
    tol_m: float = CONTACT_TOL_M,
) -> bool:
    """The object part of CLEAR: True when at every corner configuration the robots cage the
    object and its envelope stays at least tol_m from every obstacle and wall."""
    return (
        envelope_blocked(
            obstacles, object_vertices, robot_radius_m, edges, q_from, q_to, theta_ref, tol_m
        )
        is None
    )


def clear_blocked(
    obstacles: ObstacleIndex,
    object_vertices,
    robot_radius_m: float,
    edges,
    q_from,
    q_to,
    theta_ref: float,
    tol_m: float = CONTACT_TOL_M,
) -> str | None:
    """Why CLEAR fails for the step (robots first, then the object's envelope); None when clear."""
    return robots_blocked(obstacles, robot_radius_m, q_from, q_to, tol_m) or envelope_blocked(
        obstacles, object_vertices, robot_radius_m, edges, q_from, q_to, theta_ref, tol_m
    )


def clear(
    obstacles: ObstacleIndex,
    object_vertices,
    robot_radius_m: float,
    edges,
    q_from,
    q_to,
    theta_ref: float,
    tol_m: float = CONTACT_TOL_M,
) -> bool:
    """CLEAR(q, t, delta) of Algorithm 1: True only when neither the robots (discs of radius rho
    swept along q_from[r] -> q_to[r], world frame (3, 2), robot r on grown edge edges[r]) nor the
    object caged by them (every configuration of the 8 corner ICSs, Lemma 7) can come within
    tol_m of an obstacle or wall. theta_ref is the object's current orientation; it must lie in
    every corner's ICS (it does when all robot points are in their MICaDs at the current pose),
    else the answer is False."""
    return (
        clear_blocked(
            obstacles, object_vertices, robot_radius_m, edges, q_from, q_to, theta_ref, tol_m
        )
        is None
    )
