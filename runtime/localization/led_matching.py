"""Identify robots from LED points on their LED plane, and fit their poses by least squares.

Input: the observed LED points of one frame set on one LED plane (world x, y in metres, the
cameras already fused) with their expected noise, and the robots' LED patterns (robot frame,
metres, x forward). Output: one `PatternMatch` per robot that the points identify beyond doubt.

How:
1. Pairwise distances are invariant under the robot's motion: every pair of observed points
   whose distance matches a pair of a pattern's LEDs (within `pair_tol_m`) proposes a rigid
   pose of that pattern (both orientations of the pair).
2. Each proposal is scored by the pattern LEDs that land on an observed point (within
   `assoc_tol_m`); the best is refined by a weighted 2-D least-squares fit (Kabsch) with
   re-association and outlier rejection (a stray point near a robot is dropped when its
   residual is far beyond the others').
3. A match needs `min_leds` LEDs (3). It is refused when another pose, of the same pattern or
   another, explains the same points about as well (`ambiguity_margin`, in LEDs; the quality of
   a pose is its LED count minus its squared residuals in units of the association tolerance),
   or when the pattern leaves as many bright points unexplained inside its own footprint as it
   explains (an unknown constellation that happens to contain three LEDs of a pattern), or when
   it rests on three LEDs that a mirrored robot (a reflection) could show as well
   (calibration/led_patterns.py `mirror_triples`: those need a fourth).
"""

from __future__ import annotations

import bisect
import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class MatchParams:
    """Tolerances of the matcher (metres, LEDs)."""

    #: pairwise-distance tolerance when proposing correspondences
    pair_tol_m: float = 0.006
    #: an LED of a posed pattern takes an observed point this close
    assoc_tol_m: float = 0.006
    #: least LEDs for a fix
    min_leds: int = 3
    #: a competing pose within this many LEDs of quality makes the match ambiguous
    ambiguity_margin: float = 1.0
    #: outlier rejection: residual beyond this many robust sigmas (and `min_outlier_m`). With a
    #: floor of 1.5 mm a reflection 3.4 mm from an LED (merged with its image) stayed in the
    #: fit and left the fix 1.1 mm off, 10 % beyond its bound (seen in tests/runtime/
    #: test_closed_loop.py; reproduced in tests/runtime/test_led_matching.py)
    outlier_sigmas: float = 5.0
    min_outlier_m: float = 0.0005
    #: bright points this far beyond a robot's outermost LED count as inside its footprint
    footprint_margin_m: float = 0.05
    #: proposals kept per pattern for the ambiguity check (distinct poses)
    keep_poses: int = 4


DEFAULT_MATCH = MatchParams()


@dataclass(frozen=True)
class PatternMatch:
    """One robot identified: pose (world, metres/radians) and the LEDs it was fitted to.

    `point_index[i]` is the observed point matched to pattern LED `led_index[i]`;
    `residuals_m[i]` the distance between them after the fit."""

    robot_id: str
    x_m: float
    y_m: float
    heading_rad: float
    point_index: np.ndarray
    led_index: np.ndarray
    residuals_m: np.ndarray
    quality: float

    @property
    def n_leds(self) -> int:
        return len(self.point_index)


@dataclass
class MatchResult:
    """The matches of one LED plane, and why other candidates were refused."""

    matches: list[PatternMatch] = field(default_factory=list)
    refused: list[str] = field(default_factory=list)


def rotation(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def transform(leds_m: np.ndarray, x_m: float, y_m: float, heading_rad: float) -> np.ndarray:
    """Robot-frame points (n, 2) to world at pose (x, y, heading)."""
    return leds_m @ rotation(heading_rad).T + np.array([x_m, y_m])


def rigid_fit(
    src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None
) -> tuple[float, np.ndarray, np.ndarray]:
    """Weighted least-squares rigid motion (heading, translation) taking `src` onto `dst`
    (2-D Kabsch/Procrustes), and the residual distances (m) after it."""
    w = [1.0] * len(src) if weights is None else np.asarray(weights, dtype=np.float64).tolist()
    src_l = np.asarray(src, dtype=np.float64).tolist()
    theta, tx, ty, res = _fit_few(src_l, np.asarray(dst, dtype=np.float64).tolist(), w)
    return theta, np.array([tx, ty]), np.array(res)


def _fit_few(src: list, dst: list, w: list) -> tuple[float, float, float, list[float]]:
    """`rigid_fit` of points (lists of (x, y), weights) in plain floats (numpy's cost is per
    call, and a fit is of 3 to 10 LEDs): heading, translation x, y, residuals (m)."""
    total = sum(w)
    w = [v / total for v in w]
    # one pass per sum kind, each added up in order (as sum() does)
    sx = sy = dx = dy = 0.0
    for v, (qx, qy), (px, py) in zip(w, src, dst):
        sx += v * qx
        sy += v * qy
        dx += v * px
        dy += v * py
    a = [(q[0] - sx, q[1] - sy) for q in src]
    b = [(q[0] - dx, q[1] - dy) for q in dst]
    dot = cross = 0.0
    for v, (ax, ay), (bx, by) in zip(w, a, b):
        dot += v * (ax * bx + ay * by)
        cross += v * (ax * by - ay * bx)
    theta = math.atan2(cross, dot)
    c, s = math.cos(theta), math.sin(theta)
    res = [
        math.hypot(c * ax - s * ay - bx, s * ax + c * ay - by) for (ax, ay), (bx, by) in zip(a, b)
    ]
    return theta, dx - (c * sx - s * sy), dy - (s * sx + c * sy), res


def rigid_fit_residuals(src: np.ndarray, dst: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """`rigid_fit` of the same points under m sets of weights (m, n) at once: every point's
    residual (m) under each fit (m, n)."""
    w = weights / weights.sum(axis=1, keepdims=True)
    sc, dc = w @ src, w @ dst  # (m, 2): each fit's centroids
    a = src[None, :, :] - sc[:, None, :]  # (m fits, n points, 2)
    b = dst[None, :, :] - dc[:, None, :]
    (a0, a1), (b0, b1) = (a[..., 0], a[..., 1]), (b[..., 0], b[..., 1])
    # sum w (a . b) and sum w (a x b)
    sxx = np.sum(w * (a0 * b0 + a1 * b1), axis=1)
    sxy = np.sum(w * (a0 * b1 - a1 * b0), axis=1)
    theta = np.arctan2(sxy, sxx)
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    # the residual of point i: R a_i - b_i (the centroids map onto each other; the
    # translations are not needed for it)
    return np.hypot(c * a0 - s * a1 - b0, s * a0 + c * a1 - b1)


def leave_one_out(
    src: np.ndarray, dst: np.ndarray, weights: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """For every point k: its residual (m) under the `rigid_fit` of all the others, and that
    fit's noise estimate (m): the rms of the others' residuals over its 2 (n - 1) - 3 degrees of
    freedom (plus 1e-9). All n fits at once (`rigid_fit_residuals`): fit k has point k's weight
    zeroed."""
    n = len(src)
    w = np.tile(np.asarray(weights, dtype=np.float64), (n, 1))
    np.fill_diagonal(w, 0.0)
    res = rigid_fit_residuals(src, dst, w)
    own = np.diagonal(res).copy()
    others = np.sum(res**2, axis=1) - own**2
    sigma = np.sqrt(np.maximum(others, 0.0) / max(2 * (n - 1) - 3, 1)) + 1e-9
    return own, sigma


def pair_table(leds_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a, b, distance) of every LED pair a < b of a pattern."""
    leds_m = np.ascontiguousarray(leds_m, dtype=np.float64)
    return _pair_table(leds_m.tobytes(), len(leds_m))


@functools.lru_cache(maxsize=64)
def _pair_table(data: bytes, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    leds = np.frombuffer(data, dtype=np.float64).reshape(n, 2)
    a, b = np.triu_indices(n, 1)
    return a, b, np.linalg.norm(leds[a] - leds[b], axis=1)


def _point_pairs(points: np.ndarray, reach_m: float):
    """Ordered pairs (i, j) of observed points closer than `reach_m`: (distance, direction
    angle, midpoint) of each (computed once for all patterns)."""
    # point j - point i, a coordinate at a time (a sum over an axis of two costs more)
    x, y = points[:, 0], points[:, 1]
    dx, dy = x[None, :] - x[:, None], y[None, :] - y[:, None]
    d = np.sqrt(dx * dx + dy * dy)
    i, j = np.nonzero((d > 0) & (d <= reach_m))
    return d[i, j], np.arctan2(dy[i, j], dx[i, j]), (points[i] + points[j]) / 2


def _pair_tables(leds: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`pair_table` of patterns of as many LEDs each (m, n, 2), one after the other: (pattern,
    a, b, distance) of every LED pair (made once per set of patterns, `_pattern_set`)."""
    tables = [pair_table(one) for one in leds]
    own = np.concatenate([np.full(len(t[0]), j) for j, t in enumerate(tables)])
    return own, *(np.concatenate([t[k] for t in tables]) for k in range(3))


@dataclass(frozen=True)
class _PatternGroup:
    """Patterns of as many LEDs each (their x `led_x` and y `led_y`: n LEDs by m patterns; m,
    robot frame) and their LED pairs, one pattern after the other: each pair's pattern `own`,
    distance `d_led` (m), direction angle from its first LED to its second `ang_led` (rad) and
    midpoint `mid` (k, 2; m)."""

    rids: tuple[str, ...]
    led_x: np.ndarray
    led_y: np.ndarray
    own: np.ndarray
    d_led: np.ndarray
    ang_led: np.ndarray
    mid: np.ndarray


@dataclass(frozen=True)
class _PatternSet:
    """What `identify` needs of its patterns, the same for every frame set: the groups of
    patterns of as many LEDs, the longest LED pair (m) and each pattern's outermost LED's
    distance from the robot's centre (m)."""

    groups: tuple[_PatternGroup, ...]
    reach_m: float
    foot_m: dict[str, float]
    #: each pattern's LEDs as a list of (x, y)
    leds: dict[str, list]


def _pattern_set(patterns: dict[str, np.ndarray]) -> _PatternSet:
    """`_PatternSet` of robot id -> LEDs (n, 2; float64), computed once per set of patterns."""
    return _pattern_set_of(
        tuple((rid, len(leds), leds.tobytes()) for rid, leds in patterns.items())
    )


@functools.lru_cache(maxsize=16)
def _pattern_set_of(key) -> _PatternSet:
    patterns = {rid: np.frombuffer(data, dtype=np.float64).reshape(n, 2) for rid, n, data in key}
    by_size: dict[int, list[str]] = {}
    for rid, leds in patterns.items():
        by_size.setdefault(len(leds), []).append(rid)
    groups = []
    for rids in by_size.values():
        stack = np.stack([patterns[rid] for rid in rids])
        own, a, b, d_led = _pair_tables(stack)
        la, lb = stack[own, a], stack[own, b]
        ang = np.arctan2(lb[:, 1] - la[:, 1], lb[:, 0] - la[:, 0])
        lx, ly = stack[:, :, 0].T.copy(), stack[:, :, 1].T.copy()
        groups.append(_PatternGroup(tuple(rids), lx, ly, own, d_led, ang, (la + lb) / 2))
    reach = max(float(pair_table(leds)[2].max(initial=0.0)) for leds in patterns.values())
    foot = {rid: float(np.sqrt((leds * leds).sum(axis=1)).max()) for rid, leds in patterns.items()}
    leds = {rid: leds.tolist() for rid, leds in patterns.items()}
    return _PatternSet(tuple(groups), reach, foot, leds)


def _proposals(pairs, group: _PatternGroup, tol: float):
    """Poses proposed by point pairs matching LED pairs in distance, for a group of patterns
    of as many LEDs each: heading, translation x and y, the cosine and sine of each heading,
    and the pattern of each pose (in the group's order; each pattern's poses in the order of
    its own LED pairs). None when no pair matches."""
    d_pts, ang_pts, mid_pts = pairs
    k_pair, k_pts = np.nonzero(np.abs(group.d_led[:, None] - d_pts[None, :]) < tol)
    if len(k_pair) == 0:
        return None
    theta = ang_pts[k_pts] - group.ang_led[k_pair]
    c, s = np.cos(theta), np.sin(theta)
    # translation through the pairs' midpoints (splits the pair's noise evenly)
    ml = group.mid[k_pair]
    mp = mid_pts[k_pts]
    tx = mp[:, 0] - (c * ml[:, 0] - s * ml[:, 1])
    ty = mp[:, 1] - (s * ml[:, 0] + c * ml[:, 1])
    return theta, tx, ty, c, s, group.own[k_pair]


def _associate_few(leds: list, points: list, pose, tol: float, by_x) -> tuple[list[int], list[int]]:
    """Unique LED -> nearest point pairs within `tol` (led indices, point indices; a point
    claimed by two LEDs goes to the closer one) of a pattern's LEDs (list of (x, y), robot
    frame) posed at (heading, x, y) with points (list of (x, y)), in plain floats (a few LEDs,
    a few dozen points). `by_x`: `_by_x` of the points; only those within 2 `tol` in x of a
    LED are measured (a point farther in x is farther than `tol`, whatever the rounding), and
    of equally near ones the first, as a scan of all would keep."""
    xs, order = by_x
    reach = 2 * tol
    c, s = math.cos(pose[0]), math.sin(pose[0])
    tx, ty = pose[1], pose[2]
    led, pt, dist = [], [], []
    for i, (lx, ly) in enumerate(leds):
        x, y = c * lx - s * ly + tx, s * lx + c * ly + ty
        best, k = math.inf, -1
        for j in order[bisect.bisect_left(xs, x - reach) : bisect.bisect_right(xs, x + reach)]:
            px, py = points[j]
            d = math.sqrt((x - px) ** 2 + (y - py) ** 2)
            if d < best or (d == best and j < k):
                best, k = d, j
        if best < tol:
            led.append(i)
            pt.append(k)
            dist.append(best)
    if len(set(pt)) < len(pt):  # a point claimed by two LEDs goes to the closer one
        first: dict[int, int] = {}
        for n in sorted(range(len(pt)), key=dist.__getitem__):
            first.setdefault(pt[n], n)
        keep = sorted(first.values())
        led, pt = [led[n] for n in keep], [pt[n] for n in keep]
    return led, pt


def _by_x(points: list) -> tuple[list[float], list[int]]:
    """The x of points (list of (x, y)) in increasing order, and their indices in that order."""
    order = sorted(range(len(points)), key=lambda j: points[j][0])
    return [points[j][0] for j in order], order


def _refine(points, weights, leds_m, pose, p: MatchParams, plain):
    """Least-squares pose from a proposal: associate, fit, re-associate, fit, reject outliers.
    `plain`: the points, their weights and the pattern's LEDs as lists, and `_by_x` of the
    points."""
    pts_l, w_l, leds_l, by_x = plain
    fitted = None
    for _ in range(2):
        led, pt = _associate_few(leds_l, pts_l, pose, p.assoc_tol_m, by_x)
        if len(led) < p.min_leds:
            return None
        if fitted is not None and fitted == (led, pt):
            break  # the same LEDs on the same points: the same fit again
        fitted = (led, pt)
        pose = _fit_few([leds_l[i] for i in led], [pts_l[i] for i in pt], [w_l[i] for i in pt])
    theta, tx, ty, res = pose
    led, pt = np.array(led), np.array(pt)
    # drop the point that stands out most from a fit of the others (an outlier spreads its
    # error over the residuals of a fit that includes it), while one does
    while len(led) > p.min_leds and max(res) > p.min_outlier_m:
        r_out, sigma = leave_one_out(leds_m[led], points[pt], weights[pt])
        worst = int(np.argmax(r_out / sigma))
        if r_out[worst] <= max(p.outlier_sigmas * math.sqrt(2) * sigma[worst], p.min_outlier_m):
            break
        keep = np.arange(len(led)) != worst
        led, pt = led[keep], pt[keep]
        theta, t, res = rigid_fit(leds_m[led], points[pt], weights[pt])
        tx, ty, res = float(t[0]), float(t[1]), res.tolist()
    quality = len(led) - sum((r / p.assoc_tol_m) ** 2 for r in res)
    return theta, tx, ty, led, pt, np.array(res), quality


def _candidates(points, pts_l, pairs, weights, patterns: dict[str, np.ndarray], table, p):
    """robot id -> distinct refined poses of its pattern, best first: (quality, theta, tx, ty,
    led, pt, res). The proposals of patterns of as many LEDs are made and scored together
    (`table`: the patterns' `_PatternSet`; `pts_l`: the points as a list of (x, y))."""
    out: dict[str, list] = {rid: [] for rid in patterns}
    w_l = weights.tolist()
    by_x = _by_x(pts_l)
    for group in table.groups:
        props = _proposals(pairs, group, p.pair_tol_m)
        if props is None:
            continue
        theta, tx, ty, c, s, which = props
        # score every proposal by the LEDs that land on a point, refine only the best few
        # (point, LED, proposal): numpy reduces over the first axis fastest
        led_x, led_y = group.led_x[:, which], group.led_y[:, which]
        lx = c * led_x - s * led_y + tx
        ly = s * led_x + c * led_y + ty
        gx = lx[None, :, :] - points[:, 0, None, None]
        gy = ly[None, :, :] - points[:, 1, None, None]
        score = ((gx * gx + gy * gy).min(axis=0) < p.assoc_tol_m**2).sum(axis=0).tolist()
        which_l = which.tolist()
        ends = [bisect.bisect_left(which_l, j) for j in range(len(group.rids) + 1)]
        # plain floats: the loops are Python's
        poses = list(zip(theta.tolist(), tx.tolist(), ty.tolist()))
        for j, rid in enumerate(group.rids):
            lo, hi = ends[j], ends[j + 1]
            if hi > lo and max(score[lo:hi]) >= p.min_leds:
                plain = (pts_l, w_l, table.leds[rid], by_x)
                out[rid] = _refined(
                    points, weights, patterns[rid], poses[lo:hi], score[lo:hi], p, plain
                )
    return out


def _refined(points, weights, leds_m, poses: list, score: list, p: MatchParams, plain):
    """The distinct refined poses of one pattern from its proposals (lists of (heading, x, y)
    and their scores), best scored first."""
    # best first, stable (as argsort's); those below min_leds would end the loop at once
    order = [k for k in range(len(score)) if score[k] >= p.min_leds]
    order.sort(key=score.__getitem__, reverse=True)
    out = []
    tried: list[tuple[float, float, float]] = []
    near = 2 * p.assoc_tol_m
    for k in order:
        if len(out) >= p.keep_poses or len(tried) >= 4 * p.keep_poses:
            break
        if _near_any(poses[k], tried, near):  # most proposals repeat a pose already tried
            continue
        tried.append(poses[k])
        r = _refine(points, weights, leds_m, poses[k], p, plain)
        if r is None or len(r[3]) < p.min_leds:
            continue
        if _near_any(r[:3], [q[1:4] for q in out], near):
            continue
        out.append((r[6], *r[:6]))
    out.sort(key=lambda q: -q[0])
    return out


def _same_pose(a, b, p: MatchParams) -> bool:
    return _near_any(a, (b,), 2 * p.assoc_tol_m)


def _near_any(pose, poses, near_m: float) -> bool:
    """Whether `pose` (heading, x, y) is one of `poses` again: within `near_m` and 0.05 rad of
    one. One call for all of them: most proposals repeat a pose already tried."""
    theta, tx, ty = pose
    for qt, qx, qy in poses:
        if (
            math.hypot(tx - qx, ty - qy) < near_m
            and abs((theta - qt + math.pi) % (2 * math.pi) - math.pi) < 0.05
        ):
            return True
    return False


def identify(
    points_m: np.ndarray,
    sigmas_m: np.ndarray,
    patterns: dict[str, np.ndarray],
    params: MatchParams = DEFAULT_MATCH,
    mirror: Mapping[str, frozenset] | None = None,
) -> MatchResult:
    """The robots that the observed points (n, 2) identify, with their least-squares poses.

    `sigmas_m` is each point's expected noise (m; weights of the fit); `patterns` maps robot id
    to its LED positions (robot frame); `mirror` robot id -> its LED triples a reflection could
    fake (no fix from those three alone). Each point is used by one robot at most."""
    p = params
    result = MatchResult()
    points = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
    if len(points) < p.min_leds:
        return result
    weights = 1.0 / np.maximum(np.asarray(sigmas_m, dtype=np.float64), 1e-6) ** 2
    patterns = {rid: np.asarray(leds, dtype=np.float64) for rid, leds in patterns.items()}
    table = _pattern_set(patterns)
    pairs = _point_pairs(points, table.reach_m + p.pair_tol_m)
    pts_l = points.tolist()
    cands = [
        (rid, *q)
        for rid, qs in _candidates(points, pts_l, pairs, weights, patterns, table, p).items()
        for q in qs
    ]
    cands.sort(key=lambda c: -c[1])
    best = {}
    for c in cands:
        best.setdefault(c[0], c[1])
    claimed: dict[int, str] = {}
    taken: set[str] = set()
    accepted = []
    pt_sets = [set(c[6].tolist()) for c in cands]
    for k, (rid, quality, theta, tx, ty, led, pt, res) in enumerate(cands):
        if rid in taken or any(i in claimed for i in pt_sets[k]):
            continue
        rivals = [
            c
            for j, c in enumerate(cands)
            if j != k
            and c[1] > quality - p.ambiguity_margin
            and len(pt_sets[j] & pt_sets[k]) >= 2
            and not (c[0] == rid and _same_pose(c[2:5], (theta, tx, ty), p))
            # another robot better explained elsewhere is no rival here
            and (c[0] == rid or c[1] > best[c[0]] - p.ambiguity_margin)
        ]
        taken.add(rid)  # ambiguous or not, the robot and its points are spoken for
        for i in pt:
            claimed[int(i)] = rid
        if rivals:
            rival = rivals[0]
            what = "another pose of it" if rival[0] == rid else f"{rival[0]!r}"
            result.refused.append(
                f"{rid}: ambiguous: {len(pt)} LEDs (quality {quality:.2f}) also fit {what} "
                f"(quality {rival[1]:.2f})"
            )
            continue
        accepted.append(PatternMatch(rid, tx, ty, _wrap(theta), pt, led, res, quality))
    # an identification must explain most bright points inside the robot's own footprint
    for m in accepted:
        if m.n_leds == 3 and frozenset(m.led_index.tolist()) in (mirror or {}).get(m.robot_id, ()):
            result.refused.append(
                f"{m.robot_id}: none: only LEDs {sorted(m.led_index.tolist())}, which a mirrored "
                "robot (a reflection) could show as well: a fourth LED is needed"
            )
            continue
        inside = _strays_inside(m, pts_l, table.foot_m[m.robot_id], claimed, p)
        if len(inside) >= max(2, m.n_leds - 1):
            result.refused.append(
                f"{m.robot_id}: {m.n_leds} LEDs fit, but {len(inside)} other bright points lie "
                "inside its footprint (unknown constellation?)"
            )
            continue
        result.matches.append(m)
    return result


def _strays_inside(m: PatternMatch, pts_l: list, foot_m: float, claimed, p: MatchParams):
    """The bright points inside a match's footprint (`foot_m`: its outermost LED's distance
    from its centre) that no LED of it explains (not its own, and not right beside one of its
    LEDs: that LED again, another camera's view, a reflection); `pts_l`: the points, (x, y)
    each."""
    reach = foot_m + p.footprint_margin_m
    own = [pts_l[j] for j in m.point_index.tolist()]
    far = 2 * p.assoc_tol_m
    out = []
    for i, (x, y) in enumerate(pts_l):
        if claimed.get(i) == m.robot_id:
            continue
        dx, dy = x - m.x_m, y - m.y_m
        d = math.sqrt(dx * dx + dy * dy)
        if abs(d - reach) <= 1e-9 * reach:
            # at the edge: the footprint is numpy's hypot, which may differ in the last bit
            d = float(np.hypot(dx, dy))
        if not d <= reach:
            continue
        # beside a matched LED's point (numpy's arithmetic, a few points)
        if all(math.sqrt((x - ox) * (x - ox) + (y - oy) * (y - oy)) > far for ox, oy in own):
            out.append(i)
    return out


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi
