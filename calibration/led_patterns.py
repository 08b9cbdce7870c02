"""Robots' LED patterns and the rule that keeps them telling robot and heading apart.

A camera may see only three LEDs of a robot (the others hidden by the object, an obstacle or
the image border). So every set of three LEDs must fix both the robot and its heading:

* no pattern may look the same after a rotation about its centre (it could never give a
  heading), and no two LEDs may coincide;
* no three LEDs of one robot may match three LEDs of another robot after a rotation and a
  translation of the plane (the view could not tell the robots apart);
* no three LEDs of one robot may match three LEDs of the same robot (another subset, or the same
  LEDs in another order) after a rotation and translation other than the identity (the view
  would give two headings).

"Match" means: after the best rigid alignment (rotation + translation, no mirror: an overhead
camera never sees a robot itself mirrored) every LED lies within `PATTERN_TOLERANCE_M` of its
counterpart.

A reflection does show a robot mirrored (a glossy wall, a shiny obstacle side, a wet floor seen at
an angle): three LEDs of such a ghost can match three LEDs of a pattern, and a robot hidden from a
camera would be found where its ghost is. `mirror_triples` names the triples of every pattern that
match a mirrored triple of any pattern (their own mirror image too, for a nearly isosceles
triple); the localizer takes no fix from three LEDs alone that form one of them
(runtime/localization/led_matching.py): it demands four.
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass

import numpy as np

from calibration.errors import CalibrationError

#: Two LED triples closer than this (m, worst LED after rigid alignment) count as the same.
PATTERN_TOLERANCE_M = 0.010
MIN_LEDS = 3
#: What a Scout's LED mount can do unless the rig says otherwise (`led_height_tolerance_m`,
#: `lean_tolerance_rad`). Height: the LED board is screwed to the top plate and its height
#: measured with a rule to about 1 mm; the solid tyres and the pushing load move it by up to
#: another 1 mm. Lean: the Scout stands on two wheels and a caster about 0.3 m apart, and a lab
#: floor flat to 0.6 mm over that footprint leans it by 0.002 rad (0.11 deg: 0.9 mm at the
#: 0.45 m LED plane). A floor with bumps or a worn caster needs larger figures; a lab that
#: measured its robots writes smaller ones.
DEFAULT_LED_HEIGHT_TOLERANCE_M = 0.002
DEFAULT_LEAN_TOLERANCE_RAD = 0.002


class PatternError(CalibrationError):
    """LED patterns that cannot identify robots or headings."""


@dataclass(frozen=True)
class LedPattern:
    robot_id: str
    leds_m: np.ndarray  # (n, 2) LED centres in the robot frame (m), x forward
    height_m: float  # LED plane above the floor (robot override or the rig's led_height_m)
    #: how far the LEDs may really lie from `height_m` (m), and the robot lean from upright (rad)
    height_tolerance_m: float = DEFAULT_LED_HEIGHT_TOLERANCE_M
    lean_tolerance_rad: float = DEFAULT_LEAN_TOLERANCE_RAD


def rigid_residual_m(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Worst distance (m) between b and a after the best proper rigid motion of a onto b
    (least squares, no reflection), and that motion's rotation angle (rad)."""
    ac, bc = a - a.mean(axis=0), b - b.mean(axis=0)
    angle = math.atan2(
        float(np.sum(ac[:, 0] * bc[:, 1] - ac[:, 1] * bc[:, 0])),
        float(np.sum(ac[:, 0] * bc[:, 0] + ac[:, 1] * bc[:, 1])),
    )
    c, s = math.cos(angle), math.sin(angle)
    rotated = ac @ np.array([[c, s], [-s, c]])
    return float(np.max(np.linalg.norm(rotated - bc, axis=1))), angle


def symmetry_angle(leds: np.ndarray, tol_m: float = PATTERN_TOLERANCE_M) -> float | None:
    """The smallest rotation (rad, 0 < angle < 2 pi) about the centroid that maps the pattern onto
    itself within tol_m, or None."""
    c = leds.mean(axis=0)
    rel = leds - c
    radii = np.linalg.norm(rel, axis=1)
    ref = int(np.argmax(radii))
    if radii[ref] < tol_m:
        return 0.0  # all LEDs on one spot: no heading at all
    best = None
    for j in range(len(leds)):
        if j == ref or abs(radii[j] - radii[ref]) > tol_m:
            continue
        angle = math.atan2(rel[j, 1], rel[j, 0]) - math.atan2(rel[ref, 1], rel[ref, 0])
        angle %= 2 * math.pi
        cs, sn = math.cos(angle), math.sin(angle)
        moved = rel @ np.array([[cs, sn], [-sn, cs]])
        dist = np.linalg.norm(moved[:, None, :] - rel[None, :, :], axis=2)
        if np.all(dist.min(axis=1) <= tol_m) and (best is None or angle < best):
            best = angle
    return best


def check_patterns(patterns, *, source: str = "<rig>", tol_m: float = PATTERN_TOLERANCE_M) -> None:
    """Raise PatternError naming the robots (their index in the file) and LEDs that break the
    rule in the module docstring."""
    patterns = list(patterns)

    def fail(i: int, problem: str):
        raise PatternError(f"{source}: robots[{i}].leds: {problem}")

    for i, p in enumerate(patterns):
        leds = np.asarray(p.leds_m, dtype=float)
        if len(leds) < MIN_LEDS:
            fail(i, f"expected at least {MIN_LEDS} LEDs for robot {p.robot_id!r}, got {len(leds)}")
        d = np.linalg.norm(leds[:, None] - leds[None], axis=2) + np.eye(len(leds)) * 1e9
        a, b = np.unravel_index(int(np.argmin(d)), d.shape)
        if d[a, b] < tol_m:
            fail(
                i,
                f"LEDs {min(a, b)} and {max(a, b)} of {p.robot_id!r} are {d[a, b] * 1000:.1f} mm "
                f"apart; expected distinct LEDs (>= {tol_m * 1000:g} mm)",
            )
        angle = symmetry_angle(leds, tol_m)
        if angle is not None:
            fail(
                i,
                f"the pattern of {p.robot_id!r} looks the same rotated by "
                f"{math.degrees(angle):.0f} deg (rotational symmetry): it cannot give a heading",
            )

    triples = [
        (i, t, np.asarray(p.leds_m, dtype=float)[list(t)])
        for i, p in enumerate(patterns)
        for t in itertools.combinations(range(len(p.leds_m)), 3)
    ]
    tol = tol_m * 1000
    for (i, t, a), (j, u, b) in itertools.combinations_with_replacement(triples, 2):
        for perm in itertools.permutations(range(3)):
            if i == j and t == u and perm == (0, 1, 2):
                continue  # the identity
            res, angle = rigid_residual_m(a, b[list(perm)])
            if res > tol_m:
                continue
            ra, rb = patterns[i].robot_id, patterns[j].robot_id
            leds_b = [u[k] for k in perm]
            if i != j:
                fail(
                    j,
                    f"LEDs {leds_b} of {rb!r} match LEDs {list(t)} of {ra!r} (robots[{i}]) "
                    f"within {tol:g} mm: a view of only those 3 cannot tell the robots apart "
                    f"(expected every 3 LEDs to be unique across robots)",
                )
            fail(
                i,
                f"LEDs {list(t)} of {ra!r} match its LEDs {leds_b} rotated by "
                f"{math.degrees(angle):.0f} deg within {tol:g} mm: a view of only those 3 "
                f"gives two headings (expected every 3 LEDs to be unique)",
            )


def mirror_triples(patterns, tol_m: float = PATTERN_TOLERANCE_M) -> dict[str, frozenset]:
    """robot id -> the LED index triples (frozensets) of its pattern that match, after a rigid
    motion, the mirror image of a triple of any of `patterns` (within `tol_m`, worst LED)."""
    key = tuple((p.robot_id, np.asarray(p.leds_m, dtype=float).tobytes()) for p in patterns)
    return _mirror_triples(key, tol_m)


@functools.lru_cache(maxsize=16)
def _mirror_triples(key, tol_m: float) -> dict[str, frozenset]:
    pats = [(rid, np.frombuffer(data, dtype=float).reshape(-1, 2)) for rid, data in key]
    mirrored = [
        leds[list(t)] * np.array([1.0, -1.0])
        for _, leds in pats
        for t in itertools.combinations(range(len(leds)), 3)
    ]
    out: dict[str, frozenset] = {}
    for rid, leds in pats:
        found = set()
        for t in itertools.combinations(range(len(leds)), 3):
            a = leds[list(t)]
            if any(
                rigid_residual_m(m[list(perm)], a)[0] <= tol_m
                for m in mirrored
                for perm in itertools.permutations(range(3))
            ):
                found.add(frozenset(t))
        out[rid] = frozenset(found)
    return out
