"""Overlap consistency: where two cameras see the same robot, they must agree on where it is.

Each camera's own LED points are matched to the robots alone (`per_camera_positions`: the
same matcher, one camera at a time), and every two cameras that found the same robot are
compared: their positions must lie within `k` times the root sum of squares of their stated
errors there (each camera's `floor.rms_m` times its corner scale, with its fit's noise), plus
the shifts the lab's tolerances allow each of them (LED height and lean through its viewing
angle, the robot's motion between their frames: runtime/localization/lab_tolerance.py), or they
disagree (`PairVerdict`). A robot whose cameras disagree is not averaged: which camera moved is
decided from all the verdicts (runtime/localization/camera_health.py), and while it is not
clear the robot gets no fix.

Cameras that agree are averaged. Two cameras farther apart than `suspect_k` rms radii (a clean
pair is, with P = exp(-suspect_k^2) = 2 %) neither clearly agree nor disagree: their average's bound
then also covers one of them being off (`single_fault_bound_m`): if camera g is right within
its own bound R_g, the average is off by at most R_g + |average - p_g|.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from calibration.camera_file import CameraCalibration
from runtime.localization.camera_geometry import geometry, project
from runtime.localization.led_matching import MatchParams, identify


@dataclass(frozen=True)
class OverlapParams:
    #: cameras agree when their positions of a robot lie within k rms radii of their combined
    #: error: a 2-D Gaussian of that rms radius exceeds k = 3.5 with P = exp(-k^2) = 5e-6
    k: float = 3.5
    #: beyond this many rms radii apart, the average is bounded as if one camera may be off
    suspect_k: float = 2.0
    #: disagreements below this are never one (m)
    floor_m: float = 0.001
    #: a camera's own bound of a robot, per rms radius of its error (the 99 % radius of a
    #: circular 2-D Gaussian per rms radius: sqrt(ln 100))
    radius_factor: float = 2.146


DEFAULT_OVERLAP = OverlapParams()


@dataclass(frozen=True)
class CameraPosition:
    """Where one camera alone puts a robot: position (m), its error's rms radius (m), LEDs."""

    camera: str
    xy: np.ndarray
    rms_m: float
    leds: int
    #: the largest shift the lab's tolerances allow this camera's position (m), and its frame's time
    tol_m: float = 0.0
    t_s: float = 0.0


@dataclass(frozen=True)
class PairVerdict:
    """Cameras `a` and `b` on robot `robot_id`: `distance_m` apart, `allowed_m` allowed."""

    a: str
    b: str
    robot_id: str
    distance_m: float
    allowed_m: float
    #: beyond this distance the average is bounded as if one camera may be off
    suspect_m: float = math.inf

    @property
    def agree(self) -> bool:
        return self.distance_m <= self.allowed_m

    def describe(self) -> str:
        return (
            f"{self.a} and {self.b} put {self.robot_id} {self.distance_m * 1000:.1f} mm apart "
            f"(allowed {self.allowed_m * 1000:.1f} mm)"
        )


def per_camera_positions(
    points: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
    patterns: dict[str, np.ndarray],
    cal_rms_m: Mapping[str, float],
    match: MatchParams,
    mirror: Mapping[str, frozenset] | None = None,
    tolerance: Callable[[str, str, np.ndarray], float] | None = None,
    times: Mapping[str, float] | None = None,
) -> dict[str, list[CameraPosition]]:
    """robot id -> where each camera alone puts it, for the robots that two cameras or more
    found (one camera's position meets no other's: nothing to compare, and no single-fault
    bound). `points`: camera -> (xy (n, 2), sigma (n,), calibration scale (n,)) of its LED
    points on one plane; `tolerance(camera, robot, points)` the shift the lab's tolerances
    allow (m); `times` each camera's frame time (s)."""
    out: dict[str, list[CameraPosition]] = {}
    for k, (cid, (xy, sigma, scale)) in enumerate(points.items()):
        if k == len(points) - 1 and not out:
            break  # no other camera found a robot: the last one's would meet none
        ok = np.isfinite(xy).all(axis=1)
        if ok.sum() < match.min_leds:
            continue
        idx = ok.nonzero()[0]
        for m in identify(xy[idx], sigma[idx], patterns, match, mirror).matches:
            pi = idx[m.point_index]
            s_pi, n_pi = scale[pi], sigma[pi]
            cal = cal_rms_m[cid] * math.sqrt(float((s_pi * s_pi).sum()) / len(pi))
            noise2 = 2.0 * (float((n_pi * n_pi).sum()) / len(pi)) / m.n_leds
            tol = 0.0 if tolerance is None else tolerance(cid, m.robot_id, xy[pi])
            t_s = 0.0 if times is None else times[cid]
            rms = math.sqrt(cal**2 + noise2)
            pos = CameraPosition(cid, np.array([m.x_m, m.y_m]), rms, m.n_leds, tol, t_s)
            out.setdefault(m.robot_id, []).append(pos)
    return {rid: seen for rid, seen in out.items() if len(seen) >= 2}


def compare(
    positions: Mapping[str, list[CameraPosition]],
    params: OverlapParams = DEFAULT_OVERLAP,
    speed_m_s: float = 0.0,
) -> list[PairVerdict]:
    """Every two cameras that found the same robot, compared (see the module docstring); a
    robot may move at up to `speed_m_s` between their frames."""
    out = []
    for rid, seen in positions.items():
        for i, a in enumerate(seen):
            for b in seen[i + 1 :]:
                spread = a.tol_m + b.tol_m + speed_m_s * abs(a.t_s - b.t_s)
                rms = math.hypot(a.rms_m, b.rms_m)
                allowed = max(params.k * rms, params.floor_m) + spread
                dist = float(np.linalg.norm(a.xy - b.xy))
                first, second = sorted((a.camera, b.camera))
                suspect = params.suspect_k * rms + spread
                out.append(PairVerdict(first, second, rid, dist, allowed, suspect))
    return out


def single_fault_bound_m(
    xy: np.ndarray,
    cameras: tuple[str, ...],
    positions: list[CameraPosition],
    verdicts: list[PairVerdict],
    params: OverlapParams = DEFAULT_OVERLAP,
) -> float:
    """The bound of an average `xy` of `cameras` when one of them may be off: max over g of
    R_g + |xy - p_g| (R_g: its own bound, with its tolerances); 0 unless two of them placed
    the robot alone farther apart than their `suspect_m`."""
    own = [c for c in positions if c.camera in cameras]
    names = {c.camera for c in own}
    if not any(v.a in names and v.b in names and v.distance_m > v.suspect_m for v in verdicts):
        return 0.0
    return max(
        params.radius_factor * c.rms_m + c.tol_m + float(np.linalg.norm(xy - c.xy)) for c in own
    )


def seen_by_others(
    cams: Mapping[str, CameraCalibration],
    points: Mapping[str, np.ndarray],
    height_m: float,
    reach_m: float,
) -> dict[str, np.ndarray]:
    """camera -> (n,) which of its points (n, 2, `points`) on the plane z = `height_m` lie
    within `reach_m` of another camera's image (only robots there can be compared: the others'
    points need no identification of their own). Each camera of `cams` projects the points of
    all the others at once."""
    near = {cid: [False] * len(xy) for cid, xy in points.items()}
    rows: dict[str, list[int]] = {}  # each camera's finite points
    at = {}  # and those on the plane (x, y, height_m), made once for every other camera
    for cid, xy in points.items():
        xy_l = xy.tolist()
        rows[cid] = [i for i, (x, y) in enumerate(xy_l) if math.isfinite(x) and math.isfinite(y)]
        at[cid] = np.array([(*xy_l[i], height_m) for i in rows[cid]]).reshape(-1, 3)
    for target, cal in cams.items():
        sources = [c for c in points if c != target and rows[c]]
        if not sources:
            continue
        pts = np.concatenate([at[c] for c in sources])
        g = geometry(cal)
        px = project(cal, pts).tolist()
        depth = ((pts - g.centre_m) @ g.rotation[2]).tolist()
        reach_px = float(g.k[0, 0]) * reach_m
        w, h = g.size
        # plain floats: numpy's arithmetic and comparisons, for a few dozen points
        k = 0
        for c in sources:
            for i in rows[c]:
                (x, y), z = px[k], depth[k]
                k += 1
                margin = reach_px / max(z, 1e-6)
                if z > 0 and -margin < x < w + margin and -margin < y < h + margin:
                    near[c][i] = True
    return {cid: np.array(flags, dtype=bool) for cid, flags in near.items()}
