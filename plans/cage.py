"""Brute-force capture judge: is the object caged by three point robots? (independent check)

This module deliberately shares nothing with the MICaD construction: it looks only at the
object polygon, the robot radius, three robot positions and an object pose, and decides by
computing the free configuration space of the object slice by slice.

At orientation theta, robot i (a point on the grown object) forbids the object positions
CO_i(theta) = q_i - R(theta) G, with G the grown object in its own frame (the reflected grown
object placed at q_i). The free slice is the complement of CO_1 u CO_2 u CO_3. The bounded free
regions are the holes of that union. Starting from the hole that holds the object's position,
we follow the overlapping holes in both orientation directions:

* the followed region meets the unbounded free region -> the object escapes;
* it vanishes -> that side of the inescapable region (ICS) is closed;
* both sides close, or the region survives a whole turn -> caged.

The judge errs only towards "escape": the rounded corners of G are chords inside the true arcs
(the c-obstacles are a little smaller than the truth), and two slices count as connected when
they come within the largest distance any c-obstacle boundary point can move between them.

Speed, without giving up any of that: slices may be adaptive (`coarse_step_rad`:
as far apart as the proof holds with each step's own slack, finer where it does not or where
the caller's `step_limit` asks), many robot configurations are followed in lock step so that
every shapely 2 call handles all of them, and a slice is first computed on the c-obstacles
clipped to a window around the followed region (see `_Slicer.slice` for why that is exact).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Point, Polygon

#: Orientation step between slices (rad).
DEFAULT_STEP_RAD = np.deg2rad(0.5)
#: Area (m^2) below which a slice region counts as empty (numerical dust of polygon booleans).
EMPTY_AREA_M2 = 1e-12
#: Robots this close to the object (m) touch it: the object's pose may sit on the boundary of
#: its free space (a grasp), and the followed region starts as this small disc around it.
TOUCH_M = 1e-7


@dataclass(frozen=True)
class CageVerdict:
    """Outcome of the judge. `theta_range` is the orientation interval (rad) of the followed
    region; `slices` holds (theta, region) pairs when requested (the ICS, slice by slice) and
    `slice_steps_rad` the largest orientation gap (rad) from each slice to a judged neighbour."""

    caged: bool
    reason: str
    theta_range: tuple[float, float]
    slices: tuple[tuple[float, Polygon | MultiPolygon], ...] = field(default=(), repr=False)
    slice_steps_rad: tuple[float, ...] = field(default=(), repr=False)


def _grown_object(vertices: np.ndarray, radius_m: float, quad_segs: int) -> np.ndarray:
    shape = Polygon(np.asarray(vertices, dtype=float)).buffer(radius_m, quad_segs=quad_segs)
    return np.asarray(shape.exterior.coords)[:-1]


def _rot(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


class _Slicer:
    """C-space slices of the object for fixed point robots."""

    def __init__(self, vertices, radius_m: float, robots, quad_segs: int):
        self.g = _grown_object(vertices, radius_m, quad_segs)
        self.robots = np.asarray(robots, dtype=float).reshape(-1, 2)
        self.arm = float(np.max(np.hypot(*self.g.T)))  # farthest grown-object point from origin

    def slice(self, theta: float, window=None):
        """(bounded free regions as an array of polygons, union of the outer shells, union) of
        the slice at orientation theta; with `window` (xmin, ymin, xmax, ymax) the c-obstacles
        clipped to that rectangle first (a few vertices each instead of hundreds).

        The c-obstacles are congruent convex sets, so a hole of their union never holds another
        piece of it: the bounded free regions are exactly the interior rings of the union.
        Clipped, the union is the true union inside the window, so its holes are exactly the
        true holes that stay inside the window, and a true hole crossing the window's edge is a
        notch of the clipped shells: whoever finds a set covered by the clipped shells knows
        that it touches no true hole but those returned (the judge relies on exactly that).
        Built with vectorised shapely 2 calls (one per kind of operation, not per polygon)."""
        pts = self.g @ _rot(theta + np.pi).T
        cobs = shapely.polygons(pts[None, :, :] + self.robots[:, None, :])
        if window is not None:
            cobs = shapely.clip_by_rect(cobs, *window)
            cobs = cobs[~shapely.is_empty(cobs)]
            if not len(cobs):
                return _NONE, Polygon(), Polygon()
        union = shapely.union_all(cobs)
        if union.is_empty:
            return _NONE, union, union
        parts = shapely.get_parts(union)
        shell_rings = shapely.get_exterior_ring(parts)
        shells = (
            shapely.polygons(shell_rings[0])
            if len(parts) == 1
            else shapely.union_all(shapely.polygons(shell_rings))
        )
        n_holes = shapely.get_num_interior_rings(parts)
        if n_holes.sum() == 0:
            return _NONE, shells, union
        rings = shapely.get_rings(parts)  # per polygon: its exterior first, then its interiors
        interior = np.ones(len(rings), dtype=bool)
        interior[np.concatenate([[0], np.cumsum(n_holes + 1)[:-1]])] = False
        holes = shapely.polygons(rings[interior])
        holes = holes[shapely.area(holes) > EMPTY_AREA_M2]
        return holes, shells, union


_NONE = np.empty(0, dtype=object)


def judge_capture(
    object_vertices,
    robot_radius_m: float,
    robots,
    pose,
    *,
    step_rad: float = DEFAULT_STEP_RAD,
    coarse_step_rad: float | None = None,
    quad_segs: int = 32,
    keep_slices: bool = False,
    step_limit=None,
) -> CageVerdict:
    """Decide whether point robots `robots` (3, 2) (world frame, m) cage the object of CCW
    `object_vertices` (object frame) grown by `robot_radius_m`, at `pose` (x, y, theta).
    One configuration of `judge_captures` (see there for the steps)."""
    return judge_captures(
        object_vertices,
        robot_radius_m,
        [robots],
        pose,
        step_rad=step_rad,
        coarse_step_rad=coarse_step_rad,
        quad_segs=quad_segs,
        keep_slices=keep_slices,
        step_limit=step_limit,
    )[0]


@dataclass
class _Follow:
    """One configuration followed in one orientation direction."""

    config: int
    direction: int
    current: object  # the followed region (reference-point positions), a shapely geometry
    theta: float
    step: float
    last: list  # kept[theta] entry of the slice the follow stands on: [region, largest gap]
    status: str = ""  # "", "closed", "turn" (survived a full turn) or "escape"
    end: float = 0.0  # orientation where it closed or escaped


def judge_captures(
    object_vertices,
    robot_radius_m: float,
    configurations,
    pose,
    *,
    step_rad: float = DEFAULT_STEP_RAD,
    coarse_step_rad: float | None = None,
    quad_segs: int = 32,
    keep_slices: bool = False,
    step_limit=None,
) -> list[CageVerdict]:
    """One verdict per robot configuration (each (3, 2), world frame, m) for the object at
    `pose`, as `judge_capture` would give them one by one; the configurations are followed in
    lock step so that each shapely call handles all of them (vectorised shapely 2).

    Slices are `step_rad` apart; with `coarse_step_rad` (a power-of-two multiple of `step_rad`)
    they are as far apart as the proof allows: the judge tries the coarse step, halves it (down
    to `step_rad`) wherever the followed region would reach the unbounded free region within
    the larger slack, and doubles it again after a success. Each transition is judged with the
    slack of its own step (arm x step), so every coarse verdict is as sound as a fine one and
    "escape" is only reported at `step_rad`. `CageVerdict.slice_steps_rad` gives, per kept
    slice, the larger of the gaps (rad) to the orientations judged next to it.

    `step_limit(thetas, regions) -> max_gaps_rad` (arrays) lets the caller ask for closer
    slices where it needs them (the certificate: where the envelope nears an obstacle): no
    gap next to a slice exceeds its limit, unless the limit is below `step_rad`."""
    fine = float(step_rad)
    coarse = fine if coarse_step_rad is None else float(coarse_step_rad)
    ratio = coarse / fine
    if not (ratio >= 1 and abs(ratio - 2 ** round(np.log2(ratio))) < 1e-9):
        raise ValueError(
            f"coarse step {coarse} rad must be the fine step {fine} rad times a power of two"
        )
    v = np.asarray(object_vertices, dtype=float)
    configs = np.asarray(configurations, dtype=float).reshape(-1, 3, 2)
    if not len(configs):
        return []
    slicers = [_Slicer(v, robot_radius_m, q, quad_segs) for q in configs]
    g, arm = slicers[0].g, slicers[0].arm
    theta0 = float(pose[2])
    verdicts = _starting_verdicts(v, robot_radius_m, configs, pose)
    # per configuration and direction: theta -> [region, largest gap to a judged neighbour]
    kept: dict[tuple[int, int], dict] = {}
    todo: list[_Follow] = []
    for c, sl in enumerate(slicers):
        if verdicts[c] is not None:
            continue
        region = _start_region(sl, pose)
        if region is None:
            verdicts[c] = CageVerdict(
                False,
                "the object is in the unbounded free region: it escapes at once",
                (theta0, theta0),
            )
            continue
        # Both directions at once; the minus side only counts when the plus side closes
        # (a region that survives a whole turn is caged whatever the other side does).
        for direction in (+1, -1):
            kept[c, direction] = {theta0: [region, 0.0]}
            todo.append(_Follow(c, direction, region, theta0, coarse, kept[c, direction][theta0]))
    finished: dict[tuple[int, int], _Follow] = {}
    while todo:
        _advance(todo, slicers, configs, g, arm, fine, coarse, theta0, kept, step_limit)
        for f in todo:
            if f.status:
                finished[f.config, f.direction] = f
        # the minus side is moot once the plus side escaped or survived a whole turn
        moot = {f.config for f in todo if f.direction == +1 and f.status in ("escape", "turn")}
        todo = [f for f in todo if not f.status and not (f.direction == -1 and f.config in moot)]
    return [
        verdict
        if verdict is not None
        else _followed_verdict(finished, kept, c, theta0, keep_slices)
        for c, verdict in enumerate(verdicts)
    ]


def _starting_verdicts(v: np.ndarray, robot_radius_m: float, configs, pose) -> list:
    """Per configuration: a "not caged" verdict when its robots overlap the object at `pose`,
    else None (to be followed)."""
    theta0 = float(pose[2])
    placed = Polygon(v @ _rot(theta0).T + np.array(pose[:2], dtype=float))
    depth = robot_radius_m - shapely.distance(placed, shapely.points(configs)).min(axis=1)
    return [
        CageVerdict(
            False,
            f"the robots overlap the object at the given pose (by {d:.2e} m)",
            (theta0, theta0),
        )
        if d > TOUCH_M
        else None
        for d in depth
    ]


def _start_region(slicer: _Slicer, pose):
    """The free region the object's reference point starts in at `pose`: the holes of the slice
    that hold it, or (robots touching the object, an immobilizing grasp is an isolated free
    point) a TOUCH_M disc around it when it is enclosed; None when it is in the unbounded free
    region."""
    p0 = Point(float(pose[0]), float(pose[1]))
    holes, shells, _ = slicer.slice(float(pose[2]))
    start = holes[shapely.distance(holes, p0) <= TOUCH_M] if len(holes) else _NONE
    if not len(start):
        seed = p0.buffer(TOUCH_M, quad_segs=2)
        if not shells.covers(seed):
            return None
        start = [seed]  # follow the point itself
    return shapely.union_all(start)


def _followed_verdict(finished, kept, c: int, theta0: float, keep_slices: bool) -> CageVerdict:
    """The verdict of configuration c from its finished follows (the minus side only counts when
    the plus side closed), with its slices merged from both sides when asked for."""
    plus = finished[c, +1]
    sides = [plus] if plus.status != "closed" else [plus, finished[c, -1]]
    escaped = next((f for f in sides if f.status == "escape"), None)
    if escaped is not None:
        return CageVerdict(
            False,
            f"escapes near theta = {escaped.end:.4f} rad",
            (min(escaped.end, theta0), max(escaped.end, theta0)),
        )
    ends = [f.end for f in sides]
    lo, hi = min(ends + [theta0]), max(ends + [theta0])
    if not keep_slices:
        return CageVerdict(True, "caged", (lo, hi))
    merged = {t: list(e) for t, e in kept[c, +1].items()}
    if len(sides) == 2:
        for t, e in kept[c, -1].items():
            merged[t] = [e[0], max(e[1], merged[t][1])] if t in merged else list(e)
    order = sorted(merged)
    return CageVerdict(
        True,
        "caged",
        (lo, hi),
        tuple((t, merged[t][0]) for t in order),
        tuple(merged[t][1] for t in order),
    )


def _advance(follows, slicers, configs, g, arm, fine, coarse, theta0, kept, step_limit) -> None:
    """One transition (or one halving of the step) for every unfinished follow."""
    steps = np.array([f.step for f in follows])
    nts = np.array([f.theta + f.direction * f.step for f in follows])
    # any c-obstacle boundary point moves at most arm * step between the two slices; an
    # octagon of circumradius slack / cos(pi/8) contains the true slack disc
    reach = shapely.buffer(
        np.array([f.current for f in follows], dtype=object),
        arm * steps / np.cos(np.pi / 8),
        quad_segs=2,
    )
    # the slices clipped to a window around each reach first (see _Slicer.slice)
    b = shapely.bounds(reach)
    pad = np.maximum(b[:, 2] - b[:, 0], b[:, 3] - b[:, 1])
    c, s = np.cos(nts + np.pi), np.sin(nts + np.pi)
    gx = g[None, :, 0] * c[:, None] - g[None, :, 1] * s[:, None]
    gy = g[None, :, 0] * s[:, None] + g[None, :, 1] * c[:, None]
    robots = configs[[f.config for f in follows]]  # (T, 3, 2)
    coords = np.stack([gx[:, None, :] + robots[..., 0:1], gy[:, None, :] + robots[..., 1:2]], -1)
    cobs = shapely.polygons(coords)  # (T, 3)
    for k in range(len(follows)):
        cobs[k] = shapely.clip_by_rect(
            cobs[k], b[k, 0] - pad[k], b[k, 1] - pad[k], b[k, 2] + pad[k], b[k, 3] + pad[k]
        )
    holes, owner, shells = _holes_and_shells(shapely.union_all(cobs, axis=1))
    covered = shapely.covers(shells, reach)
    arrived = []  # (follow, theta, region) of every transition that found the region again
    for k, f in enumerate(follows):
        if covered[k]:
            mine = holes[owner == k]
        else:  # the whole slice
            mine, shell, _ = slicers[f.config].slice(float(nts[k]))
            if not shell.covers(reach[k]):
                if f.step > fine * (1 + 1e-9):
                    f.step *= 0.5  # not proven at this step: judge the same transition finer
                    continue
                f.status, f.end = "escape", float(nts[k])
                continue
        nxt = mine[shapely.intersects(mine, reach[k])] if len(mine) else _NONE
        if not len(nxt):
            f.last[1] = max(f.last[1], f.step)
            f.status, f.end = "closed", float(nts[k])
            continue
        arrived.append((f, float(nts[k]), nxt[0] if len(nxt) == 1 else shapely.union_all(nxt)))
    if not arrived:
        return
    limits = (
        np.full(len(arrived), np.inf)
        if step_limit is None
        else np.asarray(
            step_limit(
                np.array([a[1] for a in arrived]),
                np.array([a[2] for a in arrived], dtype=object),
            ),
            dtype=float,
        )
    )
    for (f, nt, region), limit in zip(arrived, limits):
        if f.step > limit and f.step > fine * (1 + 1e-9):
            f.step *= 0.5  # the new slice asks for closer neighbours: judge it again finer
            continue
        f.last[1] = max(f.last[1], f.step)
        f.current, f.theta = region, nt
        f.last = kept[f.config, f.direction][f.theta] = [f.current, f.step]
        f.step = _next_step(f.step, limit, fine, coarse)
        if abs(f.theta - theta0) >= 2 * np.pi:
            f.status, f.end = "turn", theta0 + f.direction * 2 * np.pi


def _next_step(step: float, limit: float, fine: float, coarse: float) -> float:
    """Double the step (up to coarse), but not beyond the slice's limit: the largest fine x 2^k
    not above it (never below fine)."""
    nxt = min(coarse, 2 * step)
    while nxt > limit and nxt > fine * (1 + 1e-9):
        nxt *= 0.5
    return nxt


def _holes_and_shells(unions):
    """For an array of slice unions: every hole (area above EMPTY_AREA_M2), the index of the
    union it belongs to, and per union the union of its filled parts (the shells)."""
    parts, part_of = shapely.get_parts(unions, return_index=True)
    n = len(unions)
    shells = np.empty(n, dtype=object)
    shells[:] = [Polygon()] * n
    if not len(parts):
        return _NONE, np.empty(0, dtype=int), shells
    filled = shapely.polygons(shapely.get_exterior_ring(parts))
    counts = np.bincount(part_of, minlength=n)
    single = counts[part_of] == 1
    shells[part_of[single]] = filled[single]
    for k in np.flatnonzero(counts > 1):
        shells[k] = shapely.union_all(filled[part_of == k])
    rings, ring_of = shapely.get_rings(parts, return_index=True)
    interior = np.ones(len(rings), dtype=bool)
    interior[np.concatenate([[0], np.flatnonzero(np.diff(ring_of)) + 1])] = False
    if not interior.any():
        return _NONE, np.empty(0, dtype=int), shells
    holes = shapely.polygons(rings[interior])
    owner = part_of[ring_of[interior]]
    big = shapely.area(holes) > EMPTY_AREA_M2
    return holes[big], owner[big], shells
