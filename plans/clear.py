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

from plans.ics import CONTACT_TOL_M, IcsModel, as_complex, as_xy, corner_ics, ics_model
from plans.obstacle_index import ObstacleIndex

__all__ = [
    "CONTACT_TOL_M",
    "ClearCheck",
    "ObstacleIndex",
    "corner_configurations",
    "robots_blocked",
    "robots_clear",
]

#: Orientations at which each corner's K(theta) is sampled for its bounding box and for the
#: coarse (Lipschitz-certified) pass that spares the exact test to segments far from it.
SAMPLES = 17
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


def _pieces(m: IcsModel, v: np.ndarray, ycos: np.ndarray, ysin: np.ndarray) -> _Pieces:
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


def _gap(m: IcsModel, pc: _Pieces, th: np.ndarray, p1, p2, mn, dd) -> np.ndarray:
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


def _touching(m: IcsModel, pc: _Pieces, lo, hi, full, p1, p2, theta_ref: float) -> np.ndarray:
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

    def __post_init__(self) -> None:
        m = ics_model(self.object_vertices, self.robot_radius_m, self.edges)
        object.__setattr__(self, "model", m)
        object.__setattr__(self, "edges", m.edges)
        object.__setattr__(self, "grown", m.v + self.tol_m * m.miter)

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
        theta_ref = float(theta_ref)
        q = corner_configurations(q_from, q_to)
        cor = corner_ics(self.model, as_complex(q), theta_ref, self.tol_m)
        if not np.all(cor.ok):
            k = int(np.argmin(cor.ok))
            return f"corner configuration {k}: {cor.why[k]}"
        pc = _pieces(self.model, self.grown, cor.ycos, cor.ysin)  # per corner
        # K at SAMPLES orientations: boxes, and a band no point of K leaves between samples
        th = cor.lo[:, None] + (cor.hi - cor.lo)[:, None] * np.linspace(0.0, 1.0, SAMPLES)
        e = np.exp(1j * th)[..., None]
        w = pc.beta[:, None] + pc.z0 * e + pc.alpha[:, None] * (e * e)  # (8, S, n)
        band = _speed(pc) * (cor.hi - cor.lo) / (SAMPLES - 1) / 2 * (1 + 1e-9) + 1e-12
        # the envelope is connected: one point tells inside / outside when no boundary touches it
        inside = self.obstacles.blocked(as_xy(w[:, 0, 0]))
        if np.any(inside):
            return (
                f"corner configuration {int(np.argmax(inside))}: the object is inside an "
                "obstacle or outside the workspace"
            )
        ci, seg = self._segments_near(w, band)
        if not len(ci):
            return None
        touch = self._touching_segments(cor, ci, seg, th, band, theta_ref)
        if not np.any(touch):
            return None
        k = int(np.argmax(touch))
        a, b = seg[k, 0], seg[k, 1]
        return (
            f"corner configuration {int(ci[k])}: the object can touch the obstacle edge "
            f"({a.real:.3f}, {a.imag:.3f})-({b.real:.3f}, {b.imag:.3f})"
        )

    def _segments_near(self, w: np.ndarray, band: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(corner, obstacle segment) pairs whose boxes meet: each corner's sampled K (w, (8, S,
        n)) boxed and grown by its band; the corner indices and the segments (P, 2) complex."""
        boxes = np.stack(
            [
                w.real.min(axis=(1, 2)) - band,
                w.imag.min(axis=(1, 2)) - band,
                w.real.max(axis=(1, 2)) + band,
                w.imag.max(axis=(1, 2)) + band,
            ],
            axis=1,
        )
        idx = self.obstacles.near(
            (boxes[:, 0].min(), boxes[:, 1].min(), boxes[:, 2].max(), boxes[:, 3].max())
        )
        if len(idx) == 0:
            return _NO_INDEX, _NO_SEGMENTS
        sb = self.obstacles.boxes[idx]
        hit = (
            (sb[None, :, 0] <= boxes[:, None, 2])
            & (sb[None, :, 2] >= boxes[:, None, 0])
            & (sb[None, :, 1] <= boxes[:, None, 3])
            & (sb[None, :, 3] >= boxes[:, None, 1])
        )
        ci, si = np.nonzero(hit)
        return ci, self.obstacles.complex_segments[idx[si]]

    def _touching_segments(self, cor, ci, seg, th, band, theta_ref: float) -> np.ndarray:
        """(P,) bool per (corner ci, segment seg) pair: the object at that corner can touch the
        segment. Coarse first: a gap <= 0 at a sample is a contact, gaps above the band at every
        sample are clear; only the rest gets the exact test."""
        p1, p2 = seg[:, 0], seg[:, 1]
        pp = _pieces(self.model, self.grown, cor.ycos[ci], cor.ysin[ci])
        gap = _gap(self.model, pp, th[ci], p1, p2, *_segment_frames(p1, p2))
        touch = np.any(gap <= _ROUNDING_M, axis=1)
        if np.any(touch):
            return touch
        rest = np.nonzero(~np.all(gap > band[ci][:, None], axis=1))[0]
        if len(rest):
            sub = _Pieces(
                zc=pp.zc[rest], zs=pp.zs[rest], alpha=pp.alpha[rest], beta=pp.beta[rest], z0=pp.z0
            )
            c = ci[rest]
            touch[rest] = _touching(
                self.model, sub, cor.lo[c], cor.hi[c], cor.full[c], p1[rest], p2[rest], theta_ref
            )
        return touch


_NO_INDEX = np.empty(0, dtype=int)
_NO_SEGMENTS = np.empty((0, 2), dtype=complex)
