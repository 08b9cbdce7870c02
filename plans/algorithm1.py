"""Algorithm 1 of the paper (Sec. III-IV): the object path cut into the largest steps whose
MICaDs overlap (MaxDelta, Sec. III-B) and whose motions are CLEAR of obstacles (Sec. IV,
plans/clear.py), each robot moving to the point of its disc overlap closest to its edge
(Closest, Sec. III-A, Fig. 11).

Targets are chosen in the discs shrunk by the safety `margin_m`, so a robot that misses its
target by up to the margin is still inside its true disc; the runtime relies on that.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from plans.clear import CONTACT_TOL_M, ClearCheck, ObstacleIndex
from plans.geometry import grown_edges, inward_normals, rotation, to_world
from plans.micad import Micads
from plans.path import ObjectPath, PlanningError, place_xy
from plans.scene import Scene
from plans.verify import certificate_slack_m

#: Relative resolution of the MaxDelta scan: a disc centre moves at most this fraction of the
#: disc radius between two samples, so no early crossing of the helicoid is stepped over.
SCAN_FRACTION = 0.02
#: Samples per chunk of the MaxDelta scan.
SCAN_CHUNK = 64
#: Chunks the MaxDelta scan computes per pass (numpy's cost is per call, not per sample).
SCAN_BATCH = 4
#: Bisection rounds for the largest CLEAR step.
BISECTION_ROUNDS = 14
#: Rounds of that bisection decided together: CLEAR is asked at once for every midpoint the
#: next rounds can reach (2^k - 1 of them), which costs far less than k separate asks.
BISECTION_AHEAD = 3
#: Steps shorter than this (in t) mean CLEAR cannot make progress.
MIN_STEP_T = 1e-7


class MarginError(ValueError):
    """A safety margin the MICaDs cannot hold (bad input: exit status 2)."""


class StepBlocked(PlanningError):
    """Algorithm 1 cannot step on at path parameter `t` (object at `pose`, x_m, y_m, theta_rad):
    the place a planner that wants to go on must change (plans.completion)."""

    def __init__(self, message: str, t: float, pose):
        super().__init__(message)
        self.t = float(t)
        self.pose = tuple(float(v) for v in pose)

    def __reduce__(self):  # picklable like the plain error
        return (type(self), (str(self), self.t, self.pose))


@dataclass(frozen=True)
class PushStep:
    """One Algorithm 1 step: at parameter t the robots are sent to `robots` (world, m)."""

    t: float
    robots: np.ndarray  # (3, 2)


class Stepper:
    """MaxDelta, Closest and the Algorithm 1 loop for one path and one set of MICaDs."""

    def __init__(self, scene: Scene, micads: Micads, path: ObjectPath, margin_m: float):
        if not 0 <= margin_m < micads.radius_m:
            raise MarginError(
                f"margin {margin_m} m must be >= 0 and below the MICaD radius "
                f"{micads.radius_m:.4f} m"
            )
        self.scene, self.micads, self.path = scene, micads, path
        self.margin_m = margin_m
        self.r = micads.radius_m - margin_m  # radius of the shrunk discs targets are chosen in
        self.centers = np.array(micads.centers)
        self.contacts = np.array(micads.contacts)
        v = scene.object.array()
        self.edge_lines = grown_edges(v, scene.robot_radius_m)[list(micads.edges)]
        self.edge_normals = inward_normals(v)[list(micads.edges)]
        self.obstacles = ObstacleIndex(scene)
        # CLEAR keeps more distance than the certificate's between-slice slack (x 1.25), so that
        # every plan made here passes `micad verify`
        self.clear_tol_m = CONTACT_TOL_M + 1.25 * certificate_slack_m(v)
        self.clear_check = ClearCheck(
            self.obstacles, v, scene.robot_radius_m, micads.edges, tol_m=self.clear_tol_m
        )
        w = path.waypoints
        # bound on |d u_i / d t| for the piecewise linear path: per segment, translation speed
        # plus the largest disc-centre lever arm times the rotation speed
        dt = np.diff(path.params)
        dw = np.diff(w, axis=0)
        arm = float(np.max(np.hypot(*self.centers.T)))
        with np.errstate(divide="ignore", invalid="ignore"):
            speed = np.where(
                dt > 0, (np.hypot(dw[:, 0], dw[:, 1]) + arm * np.abs(dw[:, 2])) / dt, 0.0
            )
        self.center_speed = float(np.max(speed)) if len(speed) else 0.0
        self._centers_at: dict[float, np.ndarray] = {}
        self._closest_at: dict[tuple[float, float], np.ndarray] = {}

    def disc_centers(self, t: float, known: np.ndarray | None = None) -> np.ndarray:
        """u_i(p(t)), (3, 2) world (read-only: Algorithm 1 asks again and again for the same
        t while it bisects, so the answers are kept for the step; `known`: the caller has
        computed them already, as to_world does)."""
        hit = self._centers_at.get(t)
        if hit is None:
            if len(self._centers_at) > 256:
                self._centers_at.clear()
            hit = to_world(self.path.pose(t), self.centers) if known is None else known
            self._centers_at[t] = hit
            hit.setflags(write=False)
        return hit

    def grasp(self, t: float) -> np.ndarray:
        """g(p(t)): the immobilizing robot positions, (3, 2) world."""
        return to_world(self.path.pose(t), self.contacts)

    def max_delta(self, t: float) -> float:
        """MaxDelta(t): the largest delta with every shrunk disc at p(t) still overlapping itself
        at p(t + delta): the first crossing of a helicoid (centre moved 2 r) along the path.

        The scan step keeps every centre's motion between samples below SCAN_FRACTION * r, and
        a sample counts as crossed as soon as the bound allows a crossing inside its interval,
        so an early crossing is never stepped over; the crossing is then bisected."""
        if t >= 1.0:
            return 0.0
        u0 = self.disc_centers(t)
        limit = 2 * self.r
        if self.center_speed == 0:
            return 1.0 - t
        h = SCAN_FRACTION * self.r / self.center_speed
        slack = SCAN_FRACTION * self.r
        # scan in chunks from t on, SCAN_BATCH chunks per pass (the first crossing is usually
        # within a few): chunk c + 1 starts at chunk c's last sample, as a chunk-by-chunk scan
        # computes it, so the samples and the first crossed one are the same
        steps = h * np.arange(1, SCAN_CHUNK + 1)
        lo = hi = None
        start = t
        while start < 1.0 and hi is None:
            starts = []
            while start < 1.0 and len(starts) < SCAN_BATCH:
                starts.append(start)
                start = min(start + float(steps[-1]), 1.0)
            grid = np.minimum(np.array(starts)[:, None] + steps, 1.0).reshape(-1)
            x, y = place_xy(self.centers, self.path.pose(grid))
            dx, dy = x - u0[:, 0], y - u0[:, 1]
            # |u_i(p) - u0_i| as np.linalg.norm computes it (sqrt of the sum of the squares)
            moved = np.sqrt(dx * dx + dy * dy).max(axis=1)
            bad = np.flatnonzero(moved > limit - slack)
            if len(bad):
                first = int(bad[0])
                lo = grid[first - 1] if first else t
                hi = grid[first]
        if hi is None:
            return 1.0 - t

        bound = limit - slack
        moved_at = _CentreMotion(self.path, self.centers, u0)

        def ok(x: float) -> bool:
            # the float arithmetic below is within ~1e-15 m of to_world's (which may fuse
            # multiply-adds); only answers that close to the bound need the exact one
            moved = moved_at(x)
            if abs(moved - bound) > _FILTER_M:
                return moved <= bound
            exact = np.linalg.norm(to_world(self.path.pose(x), self.centers) - u0, axis=1)
            return bool(np.max(exact) <= bound)

        if not ok(lo):
            return max(lo - t, 0.0)
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if ok(mid) else (lo, mid)
        return lo - t

    def closest(self, t: float, delta: float) -> np.ndarray:
        """Closest(t, delta): for each robot the point of Omega_i(t) ∩ Omega_i(t + delta) (shrunk
        discs) closest to the line E_i(t + delta): one of the four points of Fig. 11 (each disc's
        point nearest the line, the two circle intersections) that lies in both discs."""
        key = (t, delta)
        hit = self._closest_at.get(key)
        if hit is None:
            if len(self._closest_at) > 64:
                self._closest_at.clear()
            hit = self._closest_at[key] = self._closest(t, delta)
            hit.setflags(write=False)
        return hit

    def _closest(self, t: float, delta: float) -> np.ndarray:
        pose = self.path.pose(t + delta)
        rot = rotation(pose[2]).T  # to_world's, computed once for the three uses below
        a, b = self.disc_centers(t), self._centers_at.get(t + delta)
        if b is None:
            b = self.disc_centers(t + delta, self.centers @ rot + pose[:2])
        normals = self.edge_normals @ rot  # inward, world
        line_pts = self.edge_lines[:, 0] @ rot + pose[:2]
        fast = _closest_points(a, b, normals, line_pts, self.r)
        if fast is not None:
            return fast
        out = np.empty((3, 2))
        reach = self.r * (1 + 1e-9) + 1e-12
        for i in range(3):
            cands = [
                a[i] + self.r * normals[i],
                b[i] + self.r * normals[i],
                *_circle_pair(a[i], b[i], self.r),
            ]
            inside = [c for c in cands if _norm(c - a[i]) <= reach and _norm(c - b[i]) <= reach]
            if not inside:
                raise PlanningError(
                    f"discs of robot {i} no longer overlap at t = {t:.6f} + {delta:.3g}"
                )
            dist = [
                float(np.dot(c - line_pts[i], normals[i])) for c in inside
            ]  # signed, outside < 0
            out[i] = inside[int(np.argmax(dist))]
        return out

    def is_clear(self, q: np.ndarray, t: float, delta: float) -> bool:
        """CLEAR(q, t, delta): the move from q to Closest(t, delta) cannot bring the object or
        the robots into an obstacle."""
        target = self.closest(t, delta)
        theta = float(self.path.pose(t)[2])
        return self.clear_check.clear(q, target, theta)

    def largest_clear(self, q: np.ndarray, t: float, d_max: float) -> float:
        """The bisection of Algorithm 1 for the largest CLEAR step below d_max: BISECTION_ROUNDS
        rounds of mid = (lo + hi) / 2, lo = mid when CLEAR(q, t, mid) else hi = mid, from
        (0, d_max). The rounds go BISECTION_AHEAD at a time: the midpoints they can reach are
        computed as those rounds would, CLEAR answers them together (ClearCheck.clear_steps),
        and the rounds then follow the answers: the same midpoints, answers and result."""
        lo, hi = 0.0, d_max
        left = BISECTION_ROUNDS
        theta = float(self.path.pose(t)[2])
        while left > 0:
            depth = min(BISECTION_AHEAD, left)
            mids = _midpoint_tree(lo, hi, depth)
            targets, failed = [], {}
            for k, mid in enumerate(mids):
                try:
                    targets.append(self.closest(t, mid))
                except PlanningError as exc:  # raised only if the bisection gets there
                    failed[k] = exc
            asked = [k for k in range(len(mids)) if k not in failed]
            answers = dict(zip(asked, self.clear_check.clear_steps(q, targets, theta)))
            node = 0
            for _ in range(depth):
                if node in failed:
                    raise failed[node]
                if answers[node]:
                    lo, node = mids[node], 2 * node + 2
                else:
                    hi, node = mids[node], 2 * node + 1
            left -= depth
        return lo

    def run(self, progress=None) -> list[PushStep]:
        """Algorithm 1 from q = g(0) to t = 1, then the final grasp g(1)."""
        q = self.grasp(0.0)
        t = 0.0
        steps: list[PushStep] = []
        while t < 1.0:
            d_max = self.max_delta(t)
            if d_max < MIN_STEP_T:
                raise StepBlocked(
                    f"MaxDelta vanishes at t = {t:.6f}: the discs cannot move on",
                    t,
                    self.path.pose(t),
                )
            if self.is_clear(q, t, d_max):
                delta = d_max
            else:
                delta = self.largest_clear(q, t, d_max)
                if delta < MIN_STEP_T:
                    pose = self.path.pose(t)
                    raise StepBlocked(
                        f"CLEAR fails for every step at t = {t:.4f} (object at {pose[0]:.3f}, {pose[1]:.3f}, "
                        f"{pose[2]:.3f}): the path passes too close to an obstacle for the robots' discs; "
                        "raise the clearance of the modified object",
                        t,
                        pose,
                    )
            t_next = 1.0 if t + delta >= 1.0 - 1e-12 else t + delta
            q = self.closest(t, t_next - t)
            steps.append(PushStep(t_next, q))
            t = t_next
            if progress:
                progress(t, len(steps))
        final = self.grasp(1.0)
        if not self.clear_check.clear(q, final, float(self.path.pose(1.0)[2])):
            raise StepBlocked(
                "the final grasp g(1) is not clear of obstacles", 1.0, self.path.pose(1.0)
            )
        return steps

    def free_steps_bound(self) -> int:
        """Steps MaxDelta alone would need (no obstacles): the obstacle-free bound."""
        t, n = 0.0, 0
        while t < 1.0:
            d = self.max_delta(t)
            if d < MIN_STEP_T:
                break
            t = min(1.0, t + d)
            n += 1
        return n


def _midpoint_tree(lo: float, hi: float, depth: int) -> list[float]:
    """The midpoints `depth` bisection rounds from (lo, hi) can ask, in heap order (node k's
    are 2 k + 1 for the lower half and 2 k + 2 for the upper), each computed as its round
    would: (lo + hi) / 2 of that round's interval."""
    spans = [(lo, hi)]
    mids: list[float] = []
    for k in range(2**depth - 1):
        a, b = spans[k]
        mid = 0.5 * (a + b)
        mids.append(mid)
        spans += [(a, mid), (mid, b)]
    return mids


def _norm(v: np.ndarray) -> float:
    """|v| of a 2-vector exactly as np.linalg.norm computes it (sqrt of v . v), without its
    argument checks."""
    return math.sqrt(v.dot(v))


#: How far (m) the fast float arithmetic of _CentreMotion may be from to_world's and still
#: decide a comparison alone (the two differ by a few 1e-16 m).
_FILTER_M = 1e-12


class _CentreMotion:
    """max_i |u_i(p(x)) - u0_i| for scalar x in plain float arithmetic: MaxDelta's bisection
    asks it 30 times per step, where numpy's per-call overhead dominated."""

    def __init__(self, path: ObjectPath, centers: np.ndarray, u0: np.ndarray):
        self.pose = path.pose_floats
        self.rows = [(cx, cy, ux, uy) for (cx, cy), (ux, uy) in zip(centers.tolist(), u0.tolist())]

    def __call__(self, x: float) -> float:
        px, py, th = self.pose(x)
        c, s = math.cos(th), math.sin(th)
        out = 0.0
        for cx, cy, ux, uy in self.rows:
            d = math.sqrt((cx * c - cy * s + px - ux) ** 2 + (cx * s + cy * c + py - uy) ** 2)
            if d > out:
                out = d
        return out


def _closest_points(a, b, normals, line_pts, r: float) -> np.ndarray | None:
    """Closest for the three robots in plain float arithmetic (a, b: (3, 2) disc centres at t
    and t + delta): the same candidates as Stepper.closest's loop, computed by the same
    operations (|b - a| by the same dot product), and its choice; None when a comparison is
    too close to call here (the distances below may differ from np.dot's by a few 1e-16) or
    a robot has no candidate: the loop decides then."""
    reach = r * (1 + 1e-9) + 1e-12
    out = []
    for (ax, ay), (bx, by), (nx, ny), (lx, ly), d in zip(
        a.tolist(), b.tolist(), normals.tolist(), line_pts.tolist(), (_norm(v) for v in b - a)
    ):
        cands = [(ax + r * nx, ay + r * ny), (bx + r * nx, by + r * ny)]
        if not (d == 0 or d > 2 * r):  # the two circle intersections, as _circle_pair
            mx, my = 0.5 * (ax + bx), 0.5 * (ay + by)
            h = math.sqrt(max(r * r - 0.25 * d * d, 0.0))
            px, py = -(by - ay) / d, (bx - ax) / d
            cands += [(mx + h * px, my + h * py), (mx - h * px, my - h * py)]
        best, best_side, second = None, -math.inf, -math.inf
        for cx, cy in cands:
            da = math.sqrt((cx - ax) * (cx - ax) + (cy - ay) * (cy - ay))
            db = math.sqrt((cx - bx) * (cx - bx) + (cy - by) * (cy - by))
            if min(abs(da - reach), abs(db - reach)) <= _FILTER_M:
                return None
            if da <= reach and db <= reach:
                side = (cx - lx) * nx + (cy - ly) * ny
                if side > best_side:
                    best, best_side, second = (cx, cy), side, best_side
                elif side > second:
                    second = side
        if best is None or best_side - second <= _FILTER_M:
            return None  # no candidate, or two (nearly) as close to the edge: the loop decides
        out.append(best)
    return np.array(out)


def _circle_pair(a: np.ndarray, b: np.ndarray, r: float) -> list[np.ndarray]:
    """The intersection points of two circles of equal radius r centred at a and b."""
    d = _norm(b - a)
    if d == 0 or d > 2 * r:
        return []
    mid = 0.5 * (a + b)
    h = np.sqrt(max(r * r - 0.25 * d * d, 0.0))
    perp = np.array([-(b - a)[1], (b - a)[0]]) / d
    return [mid + h * perp, mid - h * perp]
