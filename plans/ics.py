"""The inescapable configuration space (ICS) of three point robots in closed form (Sec. IV-A,
Appendices III-IV): the slices T(theta), the orientation arc [theta_L, theta_H], the region
K(theta) the caged object may occupy, and the enclosure condition. CLEAR (plans/clear.py) and
the MICaD construction's enclosure cap (plans/micad.py) build on it.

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
them when C >= hypot(A, B)), bounded by the triple contacts theta_L, theta_H in closed form.
T(theta)'s corner where the lines of robots i and j meet is the double contact
Y_ij(theta) = M_ij^-1 (c_i, c_j): linear in cos, sin.

The captured object at theta occupies K(theta) = T(theta) + R(theta) B (Minkowski sum). T's edge
normals are among B's, so K(theta) is B with its three contact edges lengthened: vertex k of K is
W_k(theta) = R(theta) (Y_p(k)(theta) + v_k), p(k) the corner of T between the contact edges that
bracket vertex k. W_k is a trigonometric polynomial of degree 2: the vertex curves of Fig. 16(b)
(Appendix IV's Eq. 5, which we checked term by term, is the same equation in the paper's
notation). Edge e of K lies on n_e(theta) . x = n_e . (Y_p(e) + v_e), an offset linear in cos and
sin: the line stays tangent to a fixed circle (Lemma 8, Fig. 16(c)).

Enclosure: at corner (i, j) of T robot r in {i, j} must stay on its grown edge over the whole
arc (`corner_ics` checks it exactly at the given configurations); that is what keeping the
robots inside their MICaDs guarantees between them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from shapely.geometry import MultiPoint
from shapely.geometry import Polygon as ShapelyPolygon
from shapely.ops import unary_union

from plans.geometry import grown_edges, inward_normals

#: Distances below this (m) count as contact (object, robots) and caging leans this far to "no".
CONTACT_TOL_M = 1e-9
#: Corners of T(theta): where the lines of robots (0, 1), (1, 2) and (2, 0) meet.
PAIRS = ((0, 1), (1, 2), (2, 0))
#: Shapely buffers in `envelope_polygon`: segments per quarter circle and the factor that puts
#: the chords outside the true arc (GEOS may stretch a chord over 1.5 quanta).
_QUAD_SEGS = 8
_OUTER = 1.0 / math.cos(1.5 * (math.pi / 2 / _QUAD_SEGS) / 2)
_TWO_PI = 2.0 * math.pi
_PAIR_FIRST = np.array([i for i, _ in PAIRS])
_PAIR_SECOND = np.array([j for _, j in PAIRS])
#: (corner of T, robot) of the enclosure test: robot r's contact at each corner of T it makes.
_COMBOS = (
    np.array([p for p, pair in enumerate(PAIRS) for _ in pair]),
    np.array([r for pair in PAIRS for r in pair]),
)

# Points and vectors of the plane are complex numbers below (x + i y): rotating by theta is a
# multiplication by e^{i theta}, a . b = Re(conj(a) b), a x b = Im(conj(a) b).


def as_complex(a) -> np.ndarray:
    """(..., 2) points -> (...,) complex x + i y."""
    a = np.asarray(a, dtype=float)
    return a[..., 0] + 1j * a[..., 1]


def as_xy(z) -> np.ndarray:
    """(...,) complex -> (..., 2) points."""
    return np.stack([np.real(z), np.imag(z)], axis=-1)


# ----------------------------------------------------------------------------------------------
# The fixed part: object, robot radius and contact edges.


@dataclass(frozen=True, eq=False)
class IcsModel:
    """What the ICS of any robot configuration needs from the object, the robot radius and the
    contact edges (built once per object, see `ics_model`)."""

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
    # constants of `corner_ics`, computed once
    conj_cn: np.ndarray = field(repr=False, default=None)  # conj(cn)
    conj_normals: np.ndarray = field(repr=False, default=None)  # conj(normals)
    weighted_cb: float = 0.0  # cb . weights
    weight_sum: float = 0.0
    combo_tangent: np.ndarray = field(repr=False, default=None)  # conj(tangent) per _COMBOS
    combo_s0: np.ndarray = field(repr=False, default=None)  # constant of the enclosure sinusoid
    combo_length: np.ndarray = field(repr=False, default=None)  # length per _COMBOS

    def __post_init__(self) -> None:
        pr, rr = _COMBOS
        ct = np.conj(self.tangent[rr])
        for name, value in (
            ("conj_cn", np.conj(self.cn)),
            ("conj_normals", np.conj(self.normals)),
            ("weighted_cb", float(self.cb @ self.weights)),
            ("weight_sum", float(self.weights.sum())),
            ("combo_tangent", ct),
            ("combo_s0", -np.real(ct * (self.y0[pr] + self.start[rr]))),
            ("combo_length", self.length[rr]),
        ):
            object.__setattr__(self, name, value)


_MODELS: dict[tuple, IcsModel] = {}


def ics_model(object_vertices, robot_radius_m: float, edges) -> IcsModel:
    """The model of one object, robot radius and edge triple (cached: CLEAR asks thousands of
    times for the same one)."""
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


def _build_model(v: np.ndarray, rho: float, edges: tuple[int, int, int]) -> IcsModel:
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
    u = as_complex(np.moveaxis(minv, 1, 2))  # columns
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
    return IcsModel(
        vertices=v,
        v=as_complex(v),
        normals=as_complex(normals),
        miter=as_complex(miter),
        edges=edges,
        cn=as_complex(cn),
        cb=cb,
        weights=w,
        tangent=as_complex(d / length[:, None]),
        start=as_complex(g[:, 0]),
        length=length,
        u=u,
        y0=y0,
        pair_of_vertex=np.array(pov),
    )


# ----------------------------------------------------------------------------------------------
# The ICS of robot configurations, vectorised over configurations.


@dataclass(frozen=True, eq=False)
class CornerIcs:
    """The ICS of C robot configurations at once (`corner_ics`)."""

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


def corner_ics(m: IcsModel, q: np.ndarray, theta_ref: float, tol_m: float) -> CornerIcs:
    """ICS data of C robot configurations q (C, 3) complex (world frame), leaning tol_m to "not
    caged"."""
    g = m.conj_cn * q  # alpha + i beta = n . q + i n x q
    alpha, beta = g.real, g.imag
    A = alpha @ m.weights
    B = beta @ m.weights
    # lambda = C - A cos - B sin >= 0; leaning to a larger ICS by tol_m of robot penetration
    C = m.weighted_cb + tol_m * m.weight_sum
    amp = np.hypot(A, B)
    nonempty = C - A * math.cos(theta_ref) - B * math.sin(theta_ref) >= 0.0
    full = C >= amp
    # cos(theta - phi) <= C / amp: an arc centred on phi + pi, unwrapped near theta_ref
    phi = np.arctan2(B, A)
    # np.clip's arithmetic (maximum, then minimum) without its wrapper's cost
    ratio = np.divide(C, amp, out=np.ones_like(amp), where=amp > 0)
    half = np.pi - np.arccos(np.minimum(np.maximum(ratio, -1.0), 1.0))
    centre = theta_ref + np.mod(phi - theta_ref, _TWO_PI) - np.pi
    lo = np.where(full, theta_ref - np.pi, centre - half)
    hi = np.where(full, theta_ref + np.pi, centre + half)
    ab = np.stack([alpha, beta])  # ycos from alpha, ysin from beta, at once
    ycos, ysin = m.u[:, 0] * ab[..., _PAIR_FIRST] + m.u[:, 1] * ab[..., _PAIR_SECOND]
    # enclosure: at corner (i, j) of T, robot r in {i, j} sits at p_r = R^T q_r - Y_ij (object
    # frame), which must stay on grown edge r: s = tangent_r . (p_r - start_r) within
    # [tol, length_r - tol] over the whole arc (R^T q = cos q + sin (-i q))
    pr, rr = _COMBOS
    ct = m.combo_tangent
    qr = q[:, rr]
    sc = np.real(ct * (qr - ycos[:, pr]))
    ss = np.real(ct * (-1j * qr - ysin[:, pr]))
    mn, mx = _sinusoid_range(sc, ss, m.combo_s0, lo[:, None], hi[:, None], full[:, None])
    enclosed = ((mn >= tol_m) & (mx <= m.combo_length - tol_m)).all(axis=1)
    ok = nonempty & enclosed
    why = (
        [None] * len(ok)  # the reasons only when some configuration fails
        if ok.all()
        else [
            None
            if (ne and en)
            else (
                "the robots leave no room for the object at theta_ref"
                if not ne
                else "the robots do not enclose the object (a double contact leaves its edge)"
            )
            for ne, en in zip(nonempty, enclosed)
        ]
    )
    return CornerIcs(ok=ok, why=why, lo=lo, hi=hi, full=full, ycos=ycos, ysin=ysin)


@dataclass(frozen=True, eq=False)
class Ics:
    """The inescapable region of three point robots: orientations `theta_range` (rad, unwrapped
    around theta_ref; (theta_ref - pi, theta_ref + pi) when `full_turn`) times the triangle
    T(theta) of the object's reference-point positions."""

    theta_range: tuple[float, float]
    full_turn: bool
    robots: np.ndarray = field(repr=False)  # (3, 2) world
    edges: tuple[int, int, int] = field(repr=False)
    _model: IcsModel = field(repr=False)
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
        return as_xy(self._y(theta) * np.exp(1j * theta))

    def object_region(self, theta: float) -> np.ndarray:
        """K(theta) = T(theta) + object at theta: the region the caged object may occupy at
        orientation theta, (n, 2) CCW world vertices (vertex k is object vertex k at its corner
        of T)."""
        z = self._y(theta)[self._model.pair_of_vertex] + self._model.v
        return as_xy(z * np.exp(1j * theta))


def ics(object_vertices, robot_radius_m: float, edges, robots, theta_ref: float) -> Ics | None:
    """The ICS of point robots `robots` (3, 2) (world; robot r on grown edge `edges[r]`) in
    closed form; None when T(theta_ref) is empty (beyond CONTACT_TOL_M of penetration) or the
    robots do not enclose the object (a double contact leaves its grown edge within the arc)."""
    m = ics_model(object_vertices, robot_radius_m, edges)
    r = np.asarray(robots, dtype=float).reshape(3, 2)
    c = corner_ics(m, as_complex(r)[None], float(theta_ref), CONTACT_TOL_M)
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
    m = ics_model(object_vertices, robot_radius_m, edges)
    q = np.asarray(robots, dtype=float).reshape(-1, 3, 2)
    return np.asarray(corner_ics(m, as_complex(q), float(theta_ref), CONTACT_TOL_M).ok, dtype=bool)


def envelope_polygon(ics_: Ics, object_vertices=None, samples: int = 64) -> ShapelyPolygon:
    """A shapely outer approximation of the envelope (the union of the object over the ICS) for
    pictures and debugging (CLEAR does not use it): the convex K(theta) at `samples`
    orientations, each grown by the farthest a point can move to the nearest sample.
    `object_vertices` defaults to the object the ICS was made for."""
    v = ics_._model.v if object_vertices is None else as_complex(object_vertices)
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
            MultiPoint(as_xy(pts.reshape(-1))).convex_hull.buffer(grow, quad_segs=_QUAD_SEGS)
        )
    return unary_union(parts)
