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

(the opposite sign of the form first suggested in the brief: robots far outside their edges make
lambda large). That is one arc of orientations (or all of them when C >= hypot(A, B)), bounded by
the triple contacts theta_L, theta_H in closed form. T(theta)'s corner where the lines of robots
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
from shapely.geometry import LineString, MultiPoint, Polygon as ShapelyPolygon
from shapely.ops import unary_union

from plans.geometry import grown_edges, inward_normals, rotation

#: Distances below this (m) count as contact (object, robots) and caging leans this far to "no".
CONTACT_TOL_M = 1e-9
#: Corners of T(theta): where the lines of robots (0, 1), (1, 2) and (2, 0) meet.
PAIRS = ((0, 1), (1, 2), (2, 0))
#: Orientations at which each corner's K(theta) is sampled for its bounding box and the coarse
#: (Lipschitz-certified) pass that spares the exact test for segments far from the envelope.
SAMPLES = 17
#: Shapely buffers in `envelope_polygon`: segments per quarter circle and the factor that puts
#: the chords outside the true arc (GEOS may stretch a chord over 1.5 quanta).
_QUAD_SEGS = 8
_OUTER = 1.0 / math.cos(1.5 * (math.pi / 2 / _QUAD_SEGS) / 2)
_TWO_PI = 2.0 * math.pi
#: (corner of T, robot) pairs of the enclosure test: robot r's contact at each corner it makes.
_COMBOS = (np.array([p for p, pair in enumerate(PAIRS) for _ in pair]),
           np.array([r for pair in PAIRS for r in pair]))


# ----------------------------------------------------------------------------------------------
# The fixed part: object, robot radius and contact edges.

@dataclass(frozen=True, eq=False)
class _Model:
    vertices: np.ndarray      # (n, 2) object B, CCW, object frame
    normals: np.ndarray       # (n, 2) inward unit normals of B's edges
    miter: np.ndarray         # (n, 2) mu_k: v_k + tol mu_k is B grown by tol (mitred)
    edges: tuple[int, int, int]
    cn: np.ndarray            # (3, 2) contact (grown) edge normals, robot order
    cb: np.ndarray            # (3,) grown offsets b_r
    weights: np.ndarray       # (3,) w_r > 0, sum w_r n_r = 0
    tangent: np.ndarray       # (3, 2) unit direction of grown edge r
    start: np.ndarray         # (3, 2) start point of grown edge r
    length: np.ndarray        # (3,) length of grown edge r
    minv: np.ndarray          # (3, 2, 2) inverse of [n_i; n_j] for each pair
    y0: np.ndarray            # (3, 2) constant part of Y_ij(theta)
    pair_of_vertex: np.ndarray  # (n,) index into PAIRS of the corner of T paired with vertex k
    reach_m: float            # max distance from a grown-edge point to a vertex of B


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
    n = len(v)
    if v.ndim != 2 or v.shape[1] != 2 or n < 3:
        raise ValueError(f"object vertices must be an (n >= 3, 2) array, got shape {v.shape}")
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
    minv = np.array([np.linalg.inv(np.array([cn[i], cn[j]])) for i, j in PAIRS])
    y0 = -np.einsum("pab,pb->pa", minv, np.array([[cb[i], cb[j]] for i, j in PAIRS]))
    # mitre: n_{k-1} . mu = n_k . mu = -1 moves both edges at vertex k outward by one unit
    miter = np.array([np.linalg.solve(np.array([normals[k - 1], normals[k]]), [-1.0, -1.0])
                      for k in range(n)])
    # vertex k lies between edges k-1 and k; its corner of T is between the contact edges that
    # bracket it in CCW order (the outward normal cone of v_k lies inside that corner's cone)
    ed = np.array(edges)
    pair_index = {frozenset(p): i for i, p in enumerate(PAIRS)}
    pov = []
    for k in range(n):
        prev = int(np.argmin((k - 1 - ed) % n))
        nxt = int(np.argmin((ed - k) % n))
        pov.append(pair_index[frozenset((prev, nxt))])
    reach = max(float(np.max(np.hypot(*(v - p).T))) for p in g.reshape(-1, 2))
    return _Model(vertices=v, normals=normals, miter=miter, edges=edges, cn=cn, cb=cb, weights=w,
                  tangent=d / length[:, None], start=g[:, 0], length=length, minv=minv, y0=y0,
                  pair_of_vertex=np.array(pov), reach_m=reach)


# ----------------------------------------------------------------------------------------------
# The ICS of robot configurations, vectorised over configurations.

@dataclass(frozen=True, eq=False)
class _Corners:
    ok: np.ndarray        # (C,) enclosing, T(theta_ref) non-empty
    why: list             # (C,) reason when not ok
    lo: np.ndarray        # (C,) theta_L (theta_ref - pi for a full turn)
    hi: np.ndarray        # (C,) theta_H
    full: np.ndarray      # (C,) lambda >= 0 for every orientation
    ycos: np.ndarray      # (C, 3, 2) Y_ij(theta) = ycos cos + ysin sin + y0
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
    """ICS data of C robot configurations q (C, 3, 2) (world frame)."""
    alpha = np.einsum("rj,crj->cr", m.cn, q)
    beta = _cross(m.cn[None], q)
    A = alpha @ m.weights
    B = beta @ m.weights
    C = float(m.cb @ m.weights) + tol_m * float(m.weights.sum())  # lean to larger: penetration tol
    amp = np.hypot(A, B)
    lam_ref = C - A * math.cos(theta_ref) - B * math.sin(theta_ref)
    full = C >= amp
    nonempty = lam_ref >= 0.0
    # lambda >= 0  <=>  cos(theta - phi) <= C / amp: an arc centred on phi + pi
    phi = np.arctan2(B, A)
    half = np.pi - np.arccos(np.clip(np.divide(C, amp, out=np.ones_like(amp), where=amp > 0), -1, 1))
    centre = theta_ref + np.mod(phi + np.pi - theta_ref + np.pi, _TWO_PI) - np.pi
    lo = np.where(full, theta_ref - np.pi, centre - half)
    hi = np.where(full, theta_ref + np.pi, centre + half)
    pa = np.array(PAIRS)
    ycos = np.einsum("pab,cpb->cpa", m.minv, alpha[:, pa])
    ysin = np.einsum("pab,cpb->cpa", m.minv, beta[:, pa])
    # enclosure: at corner (i, j) of T, robot r in {i, j} sits at p_r = R^T q_r - Y_ij, which must
    # stay on grown edge r: s = tangent_r . (p_r - start_r) in [tol, length_r - tol] over the arc
    pr, rr = _COMBOS
    t = m.tangent[rr]                                               # (6, 2)
    qr = q[:, rr]                                                   # (C, 6, 2)
    jq = np.stack([qr[..., 1], -qr[..., 0]], axis=-1)               # R^T q = cos q + sin (q_y, -q_x)
    sc = np.einsum("cki,ki->ck", qr - ycos[:, pr], t)
    ss = np.einsum("cki,ki->ck", jq - ysin[:, pr], t)
    s0 = -np.einsum("ki,ki->k", m.y0[pr] + m.start[rr], t)
    mn, mx = _sinusoid_range(sc, ss, s0, lo[:, None], hi[:, None], full[:, None])
    enclosed = np.all((mn >= tol_m) & (mx <= m.length[rr] - tol_m), axis=1)
    why = []
    for ne, en in zip(nonempty, enclosed):
        why.append(None if (ne and en) else
                   ("the robots leave no room for the object at theta_ref" if not ne else
                    "the robots do not enclose the object (a contact leaves its edge)"))
    return _Corners(ok=nonempty & enclosed, why=why, lo=lo, hi=hi, full=full, ycos=ycos, ysin=ysin)


@dataclass(frozen=True, eq=False)
class Ics:
    """The inescapable region of three point robots: orientations `theta_range` (rad, unwrapped
    around theta_ref; (theta_ref - pi, theta_ref + pi) when `full_turn`) times the triangle
    T(theta) of reference-point positions."""

    theta_range: tuple[float, float]
    full_turn: bool
    robots: np.ndarray = field(repr=False)        # (3, 2) world
    edges: tuple[int, int, int] = field(repr=False)
    _model: _Model = field(repr=False)
    _ycos: np.ndarray = field(repr=False)          # (3, 2)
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
        return self._y(theta) @ rotation(theta).T

    def object_region(self, theta: float) -> np.ndarray:
        """K(theta) = T(theta) + object at theta: the region the object may occupy at theta,
        (n, 2) CCW world vertices (vertex k is object vertex k at its corner of T)."""
        z = self._y(theta)[self._model.pair_of_vertex] + self._model.vertices
        return z @ rotation(theta).T


def ics(object_vertices, robot_radius_m: float, edges, robots, theta_ref: float) -> Ics | None:
    """The ICS of point robots `robots` (3, 2) (world; robot r on grown edge `edges[r]`) in
    closed form; None when T(theta_ref) is empty (up to CONTACT_TOL_M of penetration) or the
    robots do not enclose the object (some double contact leaves its grown edge in the arc)."""
    m = _model(object_vertices, robot_radius_m, edges)
    q = np.asarray(robots, dtype=float).reshape(1, 3, 2)
    c = _corners(m, q, float(theta_ref), CONTACT_TOL_M)
    if not c.ok[0]:
        return None
    return Ics(theta_range=(float(c.lo[0]), float(c.hi[0])), full_turn=bool(c.full[0]),
               robots=q[0].copy(), edges=m.edges, _model=m, _ycos=c.ycos[0], _ysin=c.ysin[0])


def envelope_polygon(ics_: Ics, object_vertices=None, samples: int = 64) -> ShapelyPolygon:
    """A shapely outer approximation of the envelope (union of the object over the ICS), for
    pictures and debugging (CLEAR does not use it): K(theta) at `samples` orientations, each
    grown by the farthest any point can move before the next sample. `object_vertices` defaults
    to the object the ICS was made for."""
    v = ics_._model.vertices if object_vertices is None else np.asarray(object_vertices, dtype=float)
    lo, hi = ics_.theta_range
    thetas = np.linspace(lo, hi, max(int(samples), 2))
    h = float(thetas[1] - thetas[0])
    # |d/dtheta (R Y_p + R b)| <= |Y_p| + |Y_p'| + |b|, |Y_p| <= F_p + |y0_p|, |Y_p'| <= F_p
    f = np.sqrt(np.sum(ics_._ycos ** 2 + ics_._ysin ** 2, axis=1))
    speed = float(np.max(2 * f + np.hypot(*ics_._model.y0.T)) + np.max(np.hypot(*v.T)))
    grow = speed * h / 2 * _OUTER + 1e-12
    parts = []
    for th in thetas:
        pts = ics_.triangle(th)[:, None, :] + (v @ rotation(th).T)[None]
        parts.append(MultiPoint(pts.reshape(-1, 2)).convex_hull.buffer(grow, quad_segs=_QUAD_SEGS))
    return unary_union(parts)


# ----------------------------------------------------------------------------------------------
# Obstacles.

class ObstacleIndex:
    """Obstacle edges and workspace walls of a scene in a shapely STRtree, built once per scene,
    plus the obstacle polygons for point-in-obstacle tests."""

    def __init__(self, scene):
        self._build([o.array() for o in scene.obstacles], scene.workspace)

    @classmethod
    def from_polygons(cls, polygons, workspace) -> "ObstacleIndex":
        """From obstacle vertex arrays (each (k, 2)) and a workspace box (xmin, ymin, xmax, ymax)."""
        self = cls.__new__(cls)
        self._build([np.asarray(p, dtype=float) for p in polygons], workspace)
        return self

    def _build(self, polygons, workspace) -> None:
        x0, y0, x1, y1 = (float(a) for a in workspace)
        self.workspace = (x0, y0, x1, y1)
        walls = np.array([[[x0, y0], [x1, y0]], [[x1, y0], [x1, y1]],
                          [[x1, y1], [x0, y1]], [[x0, y1], [x0, y0]]])
        segs = [walls] + [np.stack([p, np.roll(p, -1, axis=0)], axis=1) for p in polygons]
        self.segments = np.concatenate(segs, axis=0)            # (m, 2, 2)
        self.boxes = np.concatenate([self.segments.min(axis=1), self.segments.max(axis=1)], axis=1)
        self._tree = shapely.STRtree(shapely.linestrings(self.segments))
        self.polygons = [ShapelyPolygon(p) for p in polygons]
        self._poly_tree = shapely.STRtree(self.polygons) if self.polygons else None

    def near(self, box) -> np.ndarray:
        """Indices of segments whose bounding box meets `box` (xmin, ymin, xmax, ymax)."""
        return self._tree.query(shapely.box(*box))

    def blocked(self, points) -> np.ndarray:
        """(k,) bool: point inside (or on) an obstacle, or not strictly inside the workspace."""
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
    """Distance between segments [a, b] and [c, d], batched (..., 2) -> (...); crossing or
    collinear-overlapping segments give 0."""
    def point_seg(p, s, e):
        v = e - s
        den = np.einsum("...i,...i->...", v, v)
        u = np.clip(np.einsum("...i,...i->...", p - s, v) / np.where(den > 0, den, 1.0), 0.0, 1.0)
        return np.hypot(*np.moveaxis(p - (s + u[..., None] * v), -1, 0))

    dist = np.minimum(np.minimum(point_seg(a, c, d), point_seg(b, c, d)),
                      np.minimum(point_seg(c, a, b), point_seg(d, a, b)))
    o1, o2 = _cross(b - a, c - a), _cross(b - a, d - a)
    o3, o4 = _cross(d - c, a - c), _cross(d - c, b - c)
    crossing = (o1 * o2 <= 0) & (o3 * o4 <= 0)
    return np.where(crossing, 0.0, dist)


def robots_blocked(obstacles: ObstacleIndex, robot_radius_m: float, q_from, q_to,
                   tol_m: float = CONTACT_TOL_M) -> str | None:
    """Why a robot disc of radius rho swept along q_from[r] -> q_to[r] is not clear of the
    obstacles or not inside the workspace (exact capsule distances); None when clear."""
    a = np.asarray(q_from, dtype=float).reshape(-1, 2)
    b = np.asarray(q_to, dtype=float).reshape(-1, 2)
    r = float(robot_radius_m) + tol_m
    x0, y0, x1, y1 = obstacles.workspace
    ends = np.concatenate([a, b])
    inside = (ends[:, 0] >= x0 + r) & (ends[:, 0] <= x1 - r) & (ends[:, 1] >= y0 + r) & (ends[:, 1] <= y1 - r)
    if not np.all(inside):
        k = int(np.argmin(inside)) % len(a)
        return f"robot {k}'s disc leaves the workspace"
    if np.any(obstacles.blocked(a)):
        return f"robot {int(np.argmax(obstacles.blocked(a)))} starts inside an obstacle"
    lo, hi = ends.min(axis=0) - r, ends.max(axis=0) + r
    idx = obstacles.near((lo[0], lo[1], hi[0], hi[1]))
    if len(idx):
        s = obstacles.segments[idx]
        d = _segment_distances(a[:, None], b[:, None], s[None, :, 0], s[None, :, 1])
        if np.any(d < r):
            k = int(np.argmin(d.min(axis=1)))
            return f"robot {k}'s disc touches an obstacle along its segment"
    return None


def robots_clear(obstacles: ObstacleIndex, robot_radius_m: float, q_from, q_to,
                 tol_m: float = CONTACT_TOL_M) -> bool:
    """True when each robot disc of radius rho swept along its segment is clear of every obstacle
    and inside the workspace."""
    return robots_blocked(obstacles, robot_radius_m, q_from, q_to, tol_m) is None


# ----------------------------------------------------------------------------------------------
# The object's envelope at the 8 corner configurations.

def corner_configurations(q_from, q_to) -> np.ndarray:
    """The 8 configurations (8, 3, 2) with robot r at q_from[r] (bit r of the index clear) or
    q_to[r] (bit r set) (Lemma 7)."""
    a = np.asarray(q_from, dtype=float).reshape(3, 2)
    b = np.asarray(q_to, dtype=float).reshape(3, 2)
    bits = (np.arange(8)[:, None] >> np.arange(3)[None]) & 1
    return np.where(bits[..., None] == 1, b[None], a[None])


def _quartic_candidates(a0, a1, b1, a2, b2):
    """Orientations near the real roots of a0 + a1 cos + b1 sin + a2 cos 2t + b2 sin 2t (batched,
    (...,) -> (..., 4)), and a flag where the polynomial vanishes identically.

    Substituting theta = s + phi, t = tan(phi / 2), with s chosen so that theta = s + pi (t at
    infinity) is where |f| is largest over 8 samples, gives a quartic whose leading coefficient
    is that value; its 4 complex roots are returned by their real part: a spurious candidate
    costs one gap evaluation, a near-double root (tangency) is never lost."""
    shp = a0.shape
    samp = np.arange(8) * (np.pi / 4)
    f = (a0[..., None] + a1[..., None] * np.cos(samp) + b1[..., None] * np.sin(samp)
         + a2[..., None] * np.cos(2 * samp) + b2[..., None] * np.sin(2 * samp))
    j = np.argmax(np.abs(f), axis=-1)
    fmax = np.take_along_axis(f, j[..., None], axis=-1)[..., 0]
    scale = np.abs(a0) + np.hypot(a1, b1) + np.hypot(a2, b2)
    degenerate = np.abs(fmax) <= 1e-13 * (1.0 + scale)
    s = samp[j] + np.pi  # phi = 0 at theta = s, phi = pi at theta = samp[j]
    cs, ss, c2, s2 = np.cos(s), np.sin(s), np.cos(2 * s), np.sin(2 * s)
    A1, B1 = a1 * cs + b1 * ss, -a1 * ss + b1 * cs
    A2, B2 = a2 * c2 + b2 * s2, -a2 * s2 + b2 * c2
    lead = a0 - A1 + A2  # = f(samp[j]), the largest sample
    lead = np.where(degenerate, 1.0, lead)
    c3 = (2 * B1 - 4 * B2) / lead
    c2_ = (2 * a0 - 6 * A2) / lead
    c1 = (2 * B1 + 4 * B2) / lead
    c0 = (a0 + A1 + A2) / lead
    comp = np.zeros(shp + (4, 4))
    comp[..., 0, 0], comp[..., 0, 1], comp[..., 0, 2], comp[..., 0, 3] = -c3, -c2_, -c1, -c0
    comp[..., 1, 0] = comp[..., 2, 1] = comp[..., 3, 2] = 1.0
    bad = ~np.all(np.isfinite(comp), axis=(-2, -1))
    comp[bad] = 0.0
    roots = np.linalg.eigvals(comp)
    theta = s[..., None] + 2 * np.arctan(roots.real)
    return theta, degenerate | bad


def _linear_candidates(a, b, c):
    """The two solutions of a cos + b sin + c = 0 (the closest approach when there are none),
    (...,) -> (..., 2), and a flag where the expression vanishes identically."""
    amp = np.hypot(a, b)
    phi = np.arctan2(b, a)
    degenerate = (amp <= 1e-13 * (1.0 + np.abs(c))) & (np.abs(c) <= 1e-13)
    dev = np.arccos(np.clip(-c / np.where(amp > 0, amp, 1.0), -1.0, 1.0))
    return np.stack([phi + dev, phi - dev], axis=-1), degenerate


def _touching(m: _Model, v: np.ndarray, cor: _Corners, ci: np.ndarray, p1: np.ndarray, p2: np.ndarray,
              theta_ref: float) -> np.ndarray:
    """(P,) bool: does segment [p1, p2] (P, 2) meet the envelope of corner ci (P,)? `v` is the
    (tolerance-grown) object."""
    pov = m.pair_of_vertex
    zc = cor.ycos[ci][:, pov]                  # (P, n, 2)
    zs = cor.ysin[ci][:, pov]
    z0 = m.y0[pov] + v                         # (n, 2)
    lo, hi, full = cor.lo[ci], cor.hi[ci], cor.full[ci]
    dvec = p2 - p1
    ln = np.hypot(dvec[:, 0], dvec[:, 1])
    mn = np.stack([-dvec[:, 1], dvec[:, 0]], axis=1) / np.where(ln > 0, ln, 1.0)[:, None]
    dd = np.einsum("pi,pi->p", mn, p1)
    mp = np.stack([mn[:, 1], -mn[:, 0]], axis=1)   # R^T m = cos m + sin mp
    # vertex curves: m . W_k(theta) = d, a trigonometric polynomial of degree 2
    mzc = np.einsum("pi,pki->pk", mn, zc)
    mpzs = np.einsum("pi,pki->pk", mp, zs)
    a0 = (mzc + mpzs) / 2 - dd[:, None]
    a2 = (mzc - mpzs) / 2
    b2 = (np.einsum("pi,pki->pk", mn, zs) + np.einsum("pi,pki->pk", mp, zc)) / 2
    a1 = mn @ z0.T
    b1 = mp @ z0.T
    th_v, deg_v = _quartic_candidates(a0, a1, b1, a2, b2)        # (P, n, 4)
    # segment endpoints on the edge lines of K: n_e . (R^T P - Z_e(theta)) = 0, degree 1
    nz_c = np.einsum("ei,pei->pe", m.normals, zc)
    nz_s = np.einsum("ei,pei->pe", m.normals, zs)
    nz_0 = np.einsum("ei,ei->e", m.normals, z0)
    th_e, deg_e = [], []
    for p in (p1, p2):
        pp = np.stack([p[:, 1], -p[:, 0]], axis=1)
        th, dg = _linear_candidates(p @ m.normals.T - nz_c, pp @ m.normals.T - nz_s,
                                    np.broadcast_to(-nz_0, nz_c.shape))
        th_e.append(th.reshape(len(p), -1))
        deg_e.append(dg.any(axis=1))
    ends = np.where(full[:, None], theta_ref, np.stack([lo, hi], axis=1))
    cand = np.concatenate([th_v.reshape(len(ci), -1), *th_e, ends], axis=1)  # (P, K)
    # into the arc; roots just outside it are contacts at theta_L / theta_H, which are candidates
    u = lo[:, None] + np.mod(cand - lo[:, None], _TWO_PI)
    keep = full[:, None] | (u <= hi[:, None] + 1e-12)
    th = np.where(full[:, None], cand, np.where(keep, np.minimum(u, hi[:, None]), lo[:, None]))
    # separating-axis gap between the segment and K(theta) at every candidate
    c, s = np.cos(th), np.sin(th)                                  # (P, K)
    z = zc[:, None] * c[..., None, None] + zs[:, None] * s[..., None, None] + z0    # (P, K, n, 2)
    h = np.einsum("ei,pkei->pke", m.normals, z)                    # K inside n_e . Y >= h_e
    def rotated(p):
        pp = np.stack([p[:, 1], -p[:, 0]], axis=1)
        return p[:, None] * c[..., None] + pp[:, None] * s[..., None]  # R^T p, (P, K, 2)
    np1 = np.einsum("ei,pki->pke", m.normals, rotated(p1))
    np2 = np.einsum("ei,pki->pke", m.normals, rotated(p2))
    sep_e = np.max(h - np.maximum(np1, np2), axis=-1)
    wx = z[..., 0] * c[..., None] - z[..., 1] * s[..., None]
    wy = z[..., 0] * s[..., None] + z[..., 1] * c[..., None]
    side = wx * mn[:, None, None, 0] + wy * mn[:, None, None, 1] - dd[:, None, None]
    sep_s = np.maximum(side.min(axis=-1), (-side).min(axis=-1))
    gap = np.maximum(sep_e, sep_s)
    return np.any(gap <= 1e-12, axis=1) | deg_v.any(axis=1) | deg_e[0] | deg_e[1]


@dataclass(frozen=True, eq=False)
class _Samples:
    """K(theta) of every corner at SAMPLES orientations spanning its arc."""

    w: np.ndarray      # (C, S, n, 2) world vertices
    band: np.ndarray   # (C,) no point of K moves farther between a sample and the orientations
                       # nearest to it (vertex speed bound x half the sample spacing)
    box: np.ndarray    # (C, 4) xmin, ymin, xmax, ymax of the corner's envelope


def _samples(m: _Model, v: np.ndarray, cor: _Corners) -> _Samples:
    pov = m.pair_of_vertex
    zc, zs = cor.ycos[:, pov], cor.ysin[:, pov]     # (C, n, 2)
    z0 = m.y0[pov] + v                              # (n, 2)
    # W = R Z = (zc + J zs)/2 + cos z0 + sin J z0 + cos 2t (zc - J zs)/2 + sin 2t (zs + J zc)/2
    # (J: quarter turn); these coefficients do not depend on where the world origin is, so
    # |W'| <= sqrt2 |z0| + 2 sqrt(|c2|^2 + |d2|^2) is a fair speed bound
    jzs = np.stack([-zs[..., 1], zs[..., 0]], axis=-1)
    jzc = np.stack([-zc[..., 1], zc[..., 0]], axis=-1)
    c2 = np.sum((zc - jzs) ** 2, axis=-1) + np.sum((zs + jzc) ** 2, axis=-1)
    speed = np.max(math.sqrt(2.0) * np.hypot(*z0.T) + np.sqrt(c2), axis=1)   # 2 * |.|/2
    f = np.linspace(0.0, 1.0, SAMPLES)
    th = cor.lo[:, None] + (cor.hi - cor.lo)[:, None] * f              # (C, S)
    c, s = np.cos(th)[..., None], np.sin(th)[..., None]
    zx = zc[:, None, :, 0] * c + zs[:, None, :, 0] * s + z0[:, 0]     # (C, S, n)
    zy = zc[:, None, :, 1] * c + zs[:, None, :, 1] * s + z0[:, 1]
    w = np.stack([zx * c - zy * s, zx * s + zy * c], axis=-1)
    band = speed * (cor.hi - cor.lo) / (SAMPLES - 1) / 2 * (1 + 1e-9) + 1e-12
    box = np.stack([w[..., 0].min(axis=(1, 2)) - band, w[..., 1].min(axis=(1, 2)) - band,
                    w[..., 0].max(axis=(1, 2)) + band, w[..., 1].max(axis=(1, 2)) + band], axis=1)
    return _Samples(w=w, band=band, box=box)


def _coarse(smp: _Samples, ci: np.ndarray, p1: np.ndarray, p2: np.ndarray):
    """For segment [p1, p2] (P, 2) against corner ci (P,): (certain contact at a sample, certainly
    clear everywhere) from the distances to K at the samples and the Lipschitz band."""
    w = smp.w[ci]                                   # (P, S, n, 2)
    wn = np.roll(w, -1, axis=2)
    a, b = p1[:, None, None], p2[:, None, None]
    dist = _segment_distances(a, b, w, wn).min(axis=-1)            # (P, S)
    e = wn - w
    inside = np.all(_cross(e, a - w) > 0, axis=-1)                  # p1 strictly inside K
    o1, o2 = _cross(b - a, w - a), _cross(b - a, wn - a)
    o3, o4 = _cross(e, a - w), _cross(e, b - w)
    proper = np.any((o1 * o2 < 0) & (o3 * o4 < 0), axis=-1)         # a transversal crossing
    certain = np.any(inside | proper, axis=1)
    free = np.all(dist > smp.band[ci][:, None], axis=1)
    return certain, free & ~certain


def envelope_blocked(obstacles: ObstacleIndex, object_vertices, robot_radius_m: float, edges,
                     q_from, q_to, theta_ref: float, tol_m: float = CONTACT_TOL_M) -> str | None:
    """Why the object, caged at any of the 8 corner configurations of the step q_from -> q_to,
    may come within tol_m of an obstacle or wall (or is not caged); None when clear."""
    m = _model(object_vertices, robot_radius_m, edges)
    q = corner_configurations(q_from, q_to)
    cor = _corners(m, q, float(theta_ref), tol_m)
    if not np.all(cor.ok):
        k = int(np.argmin(cor.ok))
        return f"corner configuration {k}: {cor.why[k]}"
    v = m.vertices + tol_m * m.miter
    smp = _samples(m, v, cor)
    # the envelope is connected: one point tells inside / outside when no boundary touches it
    blocked = obstacles.blocked(smp.w[:, 0, 0])
    if np.any(blocked):
        return (f"corner configuration {int(np.argmax(blocked))}: the object is inside an obstacle "
                "or outside the workspace")
    boxes = smp.box
    idx = obstacles.near((boxes[:, 0].min(), boxes[:, 1].min(), boxes[:, 2].max(), boxes[:, 3].max()))
    if len(idx) == 0:
        return None
    sb = obstacles.boxes[idx]                                           # (k, 4)
    hit = ((sb[None, :, 0] <= boxes[:, None, 2]) & (sb[None, :, 2] >= boxes[:, None, 0])
           & (sb[None, :, 1] <= boxes[:, None, 3]) & (sb[None, :, 3] >= boxes[:, None, 1]))
    ci, si = np.nonzero(hit)
    if len(ci) == 0:
        return None
    seg = obstacles.segments[idx[si]]
    certain, free = _coarse(smp, ci, seg[:, 0], seg[:, 1])
    touch = certain.copy()
    if not np.any(certain):
        rest = np.nonzero(~free)[0]
        if len(rest):
            touch[rest] = _touching(m, v, cor, ci[rest], seg[rest, 0], seg[rest, 1], float(theta_ref))
    if np.any(touch):
        k = int(np.argmax(touch))
        a, b = seg[k]
        return (f"corner configuration {int(ci[k])}: the object can touch the obstacle edge "
                f"({a[0]:.3f}, {a[1]:.3f})-({b[0]:.3f}, {b[1]:.3f})")
    return None


def envelope_clear(obstacles: ObstacleIndex, object_vertices, robot_radius_m: float, edges,
                   q_from, q_to, theta_ref: float, tol_m: float = CONTACT_TOL_M) -> bool:
    """The object part of CLEAR: True when at every corner configuration the robots cage the
    object and its envelope stays at least tol_m from every obstacle and wall."""
    return envelope_blocked(obstacles, object_vertices, robot_radius_m, edges, q_from, q_to,
                            theta_ref, tol_m) is None


def clear_blocked(obstacles: ObstacleIndex, object_vertices, robot_radius_m: float, edges,
                  q_from, q_to, theta_ref: float, tol_m: float = CONTACT_TOL_M) -> str | None:
    """Why CLEAR fails for the step (robots first, then the object's envelope); None when clear."""
    return (robots_blocked(obstacles, robot_radius_m, q_from, q_to, tol_m)
            or envelope_blocked(obstacles, object_vertices, robot_radius_m, edges, q_from, q_to,
                                theta_ref, tol_m))


def clear(obstacles: ObstacleIndex, object_vertices, robot_radius_m: float, edges, q_from, q_to,
          theta_ref: float, tol_m: float = CONTACT_TOL_M) -> bool:
    """CLEAR(q, t, delta) of Algorithm 1: True only when neither the robots (discs of radius rho
    swept along q_from[r] -> q_to[r], world frame, robot r on grown edge edges[r]) nor the object
    caged by them (any configuration of the 8 corner ICSs, Lemma 7) can come within tol_m of an
    obstacle or wall. theta_ref is the object's current orientation (it must lie in each corner's
    ICS, as it does when every robot point is in its MICaD at the current pose)."""
    return clear_blocked(obstacles, object_vertices, robot_radius_m, edges, q_from, q_to,
                         theta_ref, tol_m) is None
