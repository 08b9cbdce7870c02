"""CLEAR(q, t, delta) of Algorithm 1 (Sec. IV-A..C, Lemma 7, Appendices II-IV): can the caged
object or the robots touch an obstacle while the three robots move along straight segments?

The ICS of a robot configuration, its slices T(theta), its orientation arc and the region
K(theta) the caged object may occupy are in closed form in plans/ics.py; this module tests them
against the scene's obstacle segments (plans/obstacle_index.py). `ClearCheck` holds what is
fixed for one scene and one set of MICaDs (obstacles, object, robot radius, contact edges,
tolerance) and answers CLEAR for one step.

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
robots inside their (convex) MICaDs guarantees. CLEAR checks the enclosure condition at the
corners exactly (robot r's contact stays within its grown edge over the whole arc) and says "not
clear" when it fails, but relies on the MICaDs for the configurations between corners.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from plans.ics import (
    CONTACT_TOL_M,
    CornerIcs,
    IcsModel,
    as_complex,
    as_xy,
    corner_ics,
    ics_model,
)
from plans.obstacle_index import ObstacleIndex

__all__ = [
    "CONTACT_TOL_M",
    "ClearCheck",
    "ObstacleIndex",
    "corner_configurations",
    "robots_blocked",
    "robots_clear",
    "robots_clear_steps",
]

#: Orientations at which each corner's K(theta) is sampled for its bounding box and for the
#: coarse (Lipschitz-certified) pass that spares the exact test to segments far from it.
SAMPLES = 17
_SAMPLE_FRACTIONS = np.linspace(0.0, 1.0, SAMPLES)
#: Gaps (m) at or below this are contact (the object is already grown by tol_m; this absorbs
#: rounding only).
_ROUNDING_M = 1e-12
_TWO_PI = 2.0 * math.pi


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
        d = _segment_distances(
            as_complex(a2)[:, None], as_complex(b2)[:, None], s[None, :, 0], s[None, :, 1]
        )
        if np.any(d < r):
            return f"robot {int(np.argmin(d.min(axis=1)))}'s disc touches an obstacle along its segment"
    return None


def robots_clear_steps(
    obstacles: ObstacleIndex, robot_radius_m: float, q_from, q_tos, tol_m: float = CONTACT_TOL_M
) -> np.ndarray:
    """(K,) bool: `robots_blocked(..., q_from, q_tos[k], ...) is None` for K steps (q_tos (K, 3,
    2)) at once, by the same tests: each step's ends in the workspace, no robot starting in an
    obstacle, and the capsule distances to the segments whose boxes meet that step's box."""
    a = np.asarray(q_from, dtype=float).reshape(-1, 2)
    b = np.asarray(q_tos, dtype=float).reshape(-1, len(a), 2)
    r = float(robot_radius_m) + tol_m
    x0, y0, x1, y1 = obstacles.workspace

    def in_workspace(p):
        return (
            (p[..., 0] >= x0 + r)
            & (p[..., 0] <= x1 - r)
            & (p[..., 1] >= y0 + r)
            & (p[..., 1] <= y1 - r)
        )

    ok = np.all(in_workspace(b), axis=1) & bool(np.all(in_workspace(a)))
    if not np.any(ok) or np.any(obstacles.blocked(a)):
        return np.zeros(len(b), dtype=bool)
    lo = np.minimum(a.min(axis=0), b.min(axis=1)) - r  # (K, 2): each step's box
    hi = np.maximum(a.max(axis=0), b.max(axis=1)) + r
    idx = obstacles.near((lo[ok, 0].min(), lo[ok, 1].min(), hi[ok, 0].max(), hi[ok, 1].max()))
    if len(idx):
        sb = obstacles.boxes[idx]
        hit = (
            (sb[None, :, 0] <= hi[:, None, 0])
            & (sb[None, :, 2] >= lo[:, None, 0])
            & (sb[None, :, 1] <= hi[:, None, 1])
            & (sb[None, :, 3] >= lo[:, None, 1])
        )
        s = obstacles.complex_segments[idx]
        d = _segment_distances(
            as_complex(a)[None, :, None], as_complex(b)[:, :, None], s[:, 0], s[:, 1]
        )  # (K, robots, segments)
        ok &= ~np.any((d < r) & hit[:, None, :], axis=(1, 2))
    return ok


def robots_clear(
    obstacles: ObstacleIndex, robot_radius_m: float, q_from, q_to, tol_m: float = CONTACT_TOL_M
) -> bool:
    """True when each robot disc of radius rho swept along its segment stays tol_m clear of
    every obstacle and inside the workspace."""
    return robots_blocked(obstacles, robot_radius_m, q_from, q_to, tol_m) is None


# ----------------------------------------------------------------------------------------------
# The object's envelope at the 8 corner configurations.


#: Bit r of corner configuration k: robot r at q_to (set) or q_from (clear), (8, 3).
_CORNER_BITS = (np.arange(8)[:, None] >> np.arange(3)[None]) & 1
_CORNER_TO = _CORNER_BITS == 1


def corner_configurations(q_from, q_to) -> np.ndarray:
    """The 8 configurations (8, 3, 2) of Lemma 7: robot r at q_from[r] where bit r of the index
    is clear, at q_to[r] where it is set."""
    a = np.asarray(q_from, dtype=float).reshape(3, 2)
    b = np.asarray(q_to, dtype=float).reshape(3, 2)
    return np.where(_CORNER_TO[..., None], b[None], a[None])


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


#: theta = s + pi for each sample j (the largest |f|) and its e^{i s}, e^{2 i s}: s takes only
#: these 8 values, so the exponentials are looked up instead of computed for every pair.
_SHIFTS = _SAMPLE_ANGLES + np.pi
_SHIFT_E1 = np.exp(1j * _SHIFTS)
_SHIFT_E2 = np.exp(2j * _SHIFTS)
#: The companion matrix's sub-diagonal of ones (its first row is set per quartic).
_COMPANION = np.diag(np.ones(3), -1)


def _quartic_candidates(coef: np.ndarray):
    """Orientations near the real roots of f = a0 + a1 cos + b1 sin + a2 cos 2t + b2 sin 2t,
    coef (..., 5) = (a0, a1, b1, a2, b2) -> (..., 4), and a flag where f vanishes identically.

    theta = s + phi with t = tan(phi / 2), s chosen so that t = infinity (theta = s + pi) is the
    largest |f| of 8 samples, gives (1 + t^2)^2 f = quartic in t with that value as leading
    coefficient. All 4 complex roots are returned by their real part: a spurious candidate costs
    one gap evaluation, and a near-double root (a tangency) is never lost."""
    size = np.abs(coef @ _HARMONICS)
    j = np.argmax(size, axis=-1)
    a0, a1, b1, a2, b2 = (coef[..., k] for k in range(5))
    scale = np.abs(a0) + np.hypot(a1, b1) + np.hypot(a2, b2)
    degenerate = np.max(size, axis=-1) <= 1e-13 * (1.0 + scale)  # |f| at sample j
    s = _SHIFTS[j]
    g1 = (a1 - 1j * b1) * _SHIFT_E1[j]  # f(s + phi) = a0 + Re(g1 e^{i phi}) + Re(g2 e^{2 i phi})
    g2 = (a2 - 1j * b2) * _SHIFT_E2[j]
    A1, B1, A2, B2 = g1.real, -g1.imag, g2.real, -g2.imag
    lead = np.where(degenerate, 1.0, a0 - A1 + A2)  # = f(s + pi), the largest sample
    comp = np.repeat(_COMPANION[None], a0.size, axis=0).reshape(a0.shape + (4, 4))
    comp[..., 0, :] = (
        np.stack([-(2 * B1 - 4 * B2), -(2 * a0 - 6 * A2), -(2 * B1 + 4 * B2), -(a0 + A1 + A2)], -1)
        / lead[..., None]
    )
    roots = np.linalg.eigvals(comp)
    return s[..., None] + 2 * np.arctan(roots.real), degenerate


def _linear_candidates(a, b, c):
    """The two solutions of a cos + b sin + c = 0 (the closest approach when there are none),
    (...,) -> (..., 2), and a flag where the expression vanishes identically."""
    amp = np.hypot(a, b)
    phi = np.arctan2(b, a)
    degenerate = (amp <= 1e-13 * (1.0 + np.abs(c))) & (np.abs(c) <= 1e-13)
    # np.clip's arithmetic (maximum, then minimum) without its wrapper's cost
    dev = np.arccos(np.minimum(np.maximum(-c / np.where(amp > 0, amp, 1.0), -1.0), 1.0))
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


def _pieces(m: IcsModel, v: np.ndarray, ycos: np.ndarray, ysin: np.ndarray, z0=None) -> _Pieces:
    """The pieces of corners with Y_p = ycos cos + ysin sin + y0 ((C, 3) each) for the object
    `v` (n,) complex; z0 = y0[pair_of_vertex] + v when the caller has it already."""
    zc = ycos[:, m.pair_of_vertex]
    zs = ysin[:, m.pair_of_vertex]
    return _Pieces(
        zc=zc,
        zs=zs,
        alpha=(zc - 1j * zs) / 2,
        beta=(zc + 1j * zs) / 2,
        z0=m.y0[m.pair_of_vertex] + v if z0 is None else z0,
    )


def _pairs(pc: _Pieces, ci: np.ndarray) -> _Pieces:
    """The pieces of the corners `ci` (one per pair)."""
    return _Pieces(zc=pc.zc[ci], zs=pc.zs[ci], alpha=pc.alpha[ci], beta=pc.beta[ci], z0=pc.z0)


def _speed(pc: _Pieces) -> np.ndarray:
    """(P,) bound on how fast any point of K(theta) moves (m/rad): |W'| <= |z0| + 2 |alpha|, and
    K is the convex hull of the W_k. Unlike |Z|, these do not depend on the world origin."""
    return _last_axis(np.maximum, np.abs(pc.z0) + 2 * np.abs(pc.alpha))


def _placed(pc: _Pieces, th: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """e^{i theta} (P, K, 1) and K(theta)'s vertices W_k (P, K, n), world, at orientations th
    (P, K)."""
    e = np.exp(1j * th)[..., None]
    return e, pc.beta[:, None] + pc.z0 * e + pc.alpha[:, None] * (e * e)


def _gap(m: IcsModel, e: np.ndarray, w: np.ndarray, p1, p2, mn, dd) -> np.ndarray:
    """Separating-axis gap (P, K) between segment [p1, p2] (P,) (unit normal mn, mn . p1 = dd)
    and K(theta) at orientations theta (e, w: `_placed`): > 0 iff disjoint, and never more than
    their distance. K lies in n_e . Y >= n_e . Z_e (rotated frame), and on one side of the
    segment's line iff all its vertices do."""
    ce = np.conj(e)
    cn = m.conj_normals
    h = np.real(cn * (w * ce))
    reach = np.maximum(
        np.real(cn * (p1[:, None, None] * ce)),
        np.real(cn * (p2[:, None, None] * ce)),
    )
    sep_e = _last_axis(np.maximum, h - reach)
    side = np.real(np.conj(mn)[:, None, None] * w) - dd[:, None, None]
    sep_s = np.maximum(_last_axis(np.minimum, side), -_last_axis(np.maximum, side))
    return np.maximum(sep_e, sep_s)


def _last_axis(op, x: np.ndarray) -> np.ndarray:
    """op (np.maximum or np.minimum) folded over the last axis of x, slice by slice: the same
    values as x.max(axis=-1) or x.min(axis=-1) (exact either way), but numpy's reduction over a
    short last axis with many outputs costs about ten times more."""
    out = x[..., 0]
    for k in range(1, x.shape[-1]):
        out = op(out, x[..., k])
    return out


def _segment_frames(p1, p2):
    d = p2 - p1
    ln = np.abs(d)
    mn = 1j * d / np.where(ln > 0, ln, 1.0)
    return mn, np.real(np.conj(mn) * p1)


def _touching(m: IcsModel, pc: _Pieces, lo, hi, full, seg, theta_ref: float) -> np.ndarray:
    """(P,) bool, exact: does segment [p1, p2] meet K(theta) for some theta in [lo, hi]? (seg:
    p1, p2 and their `_segment_frames`)"""
    p1, p2, mn, dd = seg
    cm = np.conj(mn)[:, None]
    # vertex curves on the segment's line: Re(conj(m) W_k) = d, degree 2 (Appendix IV, Eq. 5)
    g1 = cm * pc.z0
    g2 = cm * pc.alpha
    coef = np.stack(
        [np.real(cm * pc.beta) - dd[:, None], g1.real, -g1.imag, g2.real, -g2.imag], axis=-1
    )
    th_v, deg_v = _quartic_candidates(coef)  # (P, n, 4)
    # segment ends on the edge lines of K (Lemma 8): Re(conj(n_e) (P e^{-it} - Z_e)) = 0, degree 1;
    # both ends at once, (2, P, n)
    cn = m.conj_normals
    p = np.stack([p1, p2])[:, :, None]
    th_e, deg_e = _linear_candidates(
        np.real(cn * (p - pc.zc)),
        np.real(cn * (-1j * p - pc.zs)),
        np.broadcast_to(-np.real(cn * pc.z0), p.shape[:2] + pc.zc.shape[1:]),
    )
    th_e = th_e.reshape(2, len(p1), -1)
    deg_e = deg_e.any(axis=2)
    ends = np.where(full[:, None], theta_ref, np.stack([lo, hi], axis=1))
    cand = np.concatenate([th_v.reshape(len(p1), -1), th_e[0], th_e[1], ends], axis=1)  # (P, K)
    # into the arc; a root just outside it is a contact at theta_L / theta_H, also candidates
    u = lo[:, None] + np.mod(cand - lo[:, None], _TWO_PI)
    inside = u <= hi[:, None] + 1e-12
    th = np.where(full[:, None], cand, np.where(inside, np.minimum(u, hi[:, None]), lo[:, None]))
    gap = _gap(m, *_placed(pc, th), p1, p2, mn, dd)
    return np.any(gap <= _ROUNDING_M, axis=1) | deg_v.any(axis=1) | deg_e[0] | deg_e[1]


@dataclass(frozen=True, eq=False)
class ClearCheck:
    """CLEAR(q, t, delta) of Algorithm 1 for one scene and one set of MICaDs: the obstacles, the
    object (CCW vertices, object frame), the robot radius rho, the contact edges (robot r on
    grown edge `edges[r]`) and the tolerance tol_m are fixed; each question is one step, the
    robots moving along q_from[r] -> q_to[r] (world frame, (3, 2)) from an object orientation
    theta_ref (rad), which must lie in every corner's ICS (it does when all robot points are in
    their MICaDs at the current pose), else the answer is "not clear"."""

    obstacles: ObstacleIndex
    object_vertices: np.ndarray
    robot_radius_m: float
    edges: tuple[int, int, int]
    tol_m: float = CONTACT_TOL_M
    model: IcsModel = field(init=False, repr=False)
    grown: np.ndarray = field(init=False, repr=False)  # (n,) complex: B grown by tol_m, mitred
    grown_z0: np.ndarray = field(init=False, repr=False)  # _Pieces.z0 of the grown object

    def __post_init__(self) -> None:
        m = ics_model(self.object_vertices, self.robot_radius_m, self.edges)
        object.__setattr__(self, "model", m)
        object.__setattr__(self, "edges", m.edges)
        object.__setattr__(self, "grown", m.v + self.tol_m * m.miter)
        object.__setattr__(self, "grown_z0", m.y0[m.pair_of_vertex] + self.grown)

    def clear(self, q_from, q_to, theta_ref: float) -> bool:
        """CLEAR: True only when neither the robots (discs of radius rho swept along their
        segments) nor the object caged by them (every configuration of the 8 corner ICSs,
        Lemma 7) can come within tol_m of an obstacle or wall."""
        return self.blocked(q_from, q_to, theta_ref) is None

    def blocked(self, q_from, q_to, theta_ref: float) -> str | None:
        """Why CLEAR fails for the step (robots first, then the object's envelope); None when
        clear."""
        return self.robots_blocked(q_from, q_to) or self.envelope_blocked(q_from, q_to, theta_ref)

    def robots_blocked(self, q_from, q_to) -> str | None:
        """The robot part of CLEAR (see `robots_blocked`)."""
        return robots_blocked(self.obstacles, self.robot_radius_m, q_from, q_to, self.tol_m)

    def envelope_clear(self, q_from, q_to, theta_ref: float) -> bool:
        """The object part of CLEAR: True when at every corner configuration the robots cage the
        object and its envelope stays at least tol_m from every obstacle and wall."""
        return self.envelope_blocked(q_from, q_to, theta_ref) is None

    def envelope_blocked(self, q_from, q_to, theta_ref: float) -> str | None:
        """Why the object, caged at one of the 8 corner configurations of the step, may come
        within tol_m of an obstacle or wall (or is not caged there); None when clear."""
        q_to = np.asarray(q_to, dtype=float).reshape(1, 3, 2)
        return self.envelope_blocked_steps(q_from, q_to, theta_ref)[0]

    def clear_steps(self, q_from, q_tos, theta_ref: float) -> list[bool]:
        """CLEAR for K steps from the same q_from and orientation to q_tos (K, 3, 2) at once:
        the answers `clear` gives one by one (Algorithm 1's bisection asks several ahead)."""
        q_tos = np.asarray(q_tos, dtype=float).reshape(-1, 3, 2)
        out = robots_clear_steps(
            self.obstacles, self.robot_radius_m, q_from, q_tos, self.tol_m
        ).tolist()
        todo = [k for k, ok in enumerate(out) if ok]
        if todo:
            why = self.envelope_blocked_steps(q_from, q_tos[todo], theta_ref)
            for k, w in zip(todo, why):
                out[k] = w is None
        return out

    def envelope_blocked_steps(self, q_from, q_tos, theta_ref: float) -> list[str | None]:
        """`envelope_blocked` for K steps from the same q_from and orientation to q_tos (K, 3,
        2), computed together: each step's 8 corners are rows 8 k ... 8 k + 7 of one batch, and
        every test below is per corner or per (corner, segment) pair, so each step gets the
        answer it would get alone."""
        theta_ref = float(theta_ref)
        a = np.asarray(q_from, dtype=float).reshape(3, 2)
        b = np.asarray(q_tos, dtype=float).reshape(-1, 3, 2)
        out: list[str | None] = [None] * len(b)
        q = np.where(_CORNER_TO[None, ..., None], b[:, None], a[None, None])
        cor = corner_ics(self.model, as_complex(q.reshape(-1, 3, 2)), theta_ref, self.tol_m)
        ok = cor.ok.reshape(-1, 8)
        caged = ok.all(axis=1)
        for st in np.flatnonzero(~caged):
            k = int(np.argmin(ok[st]))
            out[st] = f"corner configuration {k}: {cor.why[8 * st + k]}"
        live = np.flatnonzero(caged)
        if not len(live):
            return out
        if len(live) < len(b):
            cor = _rows(cor, (8 * live[:, None] + np.arange(8)).reshape(-1))
        pc = _pieces(self.model, self.grown, cor.ycos, cor.ysin, self.grown_z0)  # per corner
        # K at SAMPLES orientations: boxes, and a band no point of K leaves between samples
        th = cor.lo[:, None] + (cor.hi - cor.lo)[:, None] * _SAMPLE_FRACTIONS
        e, w = _placed(pc, th)  # (8 L, S, n)
        band = _speed(pc) * (cor.hi - cor.lo) / (SAMPLES - 1) / 2 * (1 + 1e-9) + 1e-12
        # the envelope is connected: one point tells inside / outside when no boundary touches it
        inside = self.obstacles.blocked(as_xy(w[:, 0, 0])).reshape(-1, 8)
        in_obstacle = inside.any(axis=1)
        for st, row in zip(live[in_obstacle], inside[in_obstacle]):
            out[st] = (
                f"corner configuration {int(np.argmax(row))}: the object is inside an "
                "obstacle or outside the workspace"
            )
        keep = ~in_obstacle
        ci, seg = self._segments_near(w, band, np.repeat(keep, 8))
        if len(ci):
            touch = self._touching_segments(cor, pc, ci, seg, (e, w), band, theta_ref)
            for k in _first_per_step(ci // 8, touch):
                a, b = seg[k, 0], seg[k, 1]
                out[live[ci[k] // 8]] = (
                    f"corner configuration {int(ci[k] % 8)}: the object can touch the obstacle "
                    f"edge ({a.real:.3f}, {a.imag:.3f})-({b.real:.3f}, {b.imag:.3f})"
                )
        return out

    def _segments_near(self, w: np.ndarray, band: np.ndarray, use: np.ndarray):
        """(corner, obstacle segment) pairs whose boxes meet: each corner's sampled K (w, (C, S,
        n)) boxed and grown by its band (only corners where `use`); the corner indices
        (ascending, then the segments') and the segments (P, 2) complex."""
        if not np.any(use):
            return _NO_INDEX, _NO_SEGMENTS
        wr, wi = w.real, w.imag
        boxes = np.stack(
            [
                wr.min(axis=(1, 2)) - band,
                wi.min(axis=(1, 2)) - band,
                wr.max(axis=(1, 2)) + band,
                wi.max(axis=(1, 2)) + band,
            ],
            axis=1,
        )
        used = boxes[use]
        idx = self.obstacles.near(
            (used[:, 0].min(), used[:, 1].min(), used[:, 2].max(), used[:, 3].max())
        )
        if len(idx) == 0:
            return _NO_INDEX, _NO_SEGMENTS
        sb = self.obstacles.boxes[idx]
        hit = (
            (sb[None, :, 0] <= boxes[:, None, 2])
            & (sb[None, :, 2] >= boxes[:, None, 0])
            & (sb[None, :, 1] <= boxes[:, None, 3])
            & (sb[None, :, 3] >= boxes[:, None, 1])
            & use[:, None]
        )
        ci, si = np.nonzero(hit)
        return ci, self.obstacles.complex_segments[idx[si]]

    def _touching_segments(self, cor, pc, ci, seg, samples, band, theta_ref: float) -> np.ndarray:
        """(P,) bool per (corner ci, segment seg) pair: the object at that corner can touch the
        segment. Coarse first: a gap <= 0 at a sample is a contact, gaps above the band at every
        sample are clear; only the rest gets the exact test (pc: the corners' pieces, samples:
        the corners' K at the samples, `_placed`). Corners 8 k ... 8 k + 7 are one step's: a
        step with a contact at a sample is decided by it (its other pairs are left at their
        samples' answer, as `envelope_blocked` alone does)."""
        p1, p2 = seg[:, 0], seg[:, 1]
        mn, dd = _segment_frames(p1, p2)
        e, w = samples
        gap = _gap(self.model, e[ci], w[ci], p1, p2, mn, dd)
        touch = (gap <= _ROUNDING_M).any(axis=1)
        # a step with a contact at a sample is decided; the others' undecided pairs go on
        step = ci // 8
        decided = np.zeros(step[-1] + 1, dtype=bool)
        decided[step[touch]] = True
        open_ = ~decided[step]
        rest = np.flatnonzero(open_ & ~(gap > band[ci][:, None]).all(axis=1))
        if len(rest):
            c = ci[rest]
            frames = (p1[rest], p2[rest], mn[rest], dd[rest])
            touch[rest] = _touching(
                self.model, _pairs(pc, c), cor.lo[c], cor.hi[c], cor.full[c], frames, theta_ref
            )
        return touch


def _rows(cor: CornerIcs, rows: np.ndarray) -> CornerIcs:
    """The corners `rows` of `cor`."""
    return CornerIcs(
        ok=cor.ok[rows],
        why=[cor.why[r] for r in rows],
        lo=cor.lo[rows],
        hi=cor.hi[rows],
        full=cor.full[rows],
        ycos=cor.ycos[rows],
        ysin=cor.ysin[rows],
    )


def _first_per_step(step: np.ndarray, flag: np.ndarray) -> list[int]:
    """For each step (ascending `step`, one per pair) with a flagged pair, its first one."""
    hits = np.flatnonzero(flag)
    s = step[hits]
    first = np.ones(len(hits), dtype=bool)
    first[1:] = s[1:] != s[:-1]  # `step` ascends: a step's first hit is where the step changes
    return hits[first].tolist()


_NO_INDEX = np.empty(0, dtype=int)
_NO_SEGMENTS = np.empty((0, 2), dtype=complex)
