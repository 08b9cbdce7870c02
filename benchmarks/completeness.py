"""Completeness of `micad plan` on random scenes (issue 11): the share of scenes planned with the
defaults (which re-plan by themselves when Algorithm 1 gets stuck, plans.completion) against
an exhaustive baseline (every clearance of a grid x several seeds, each tried as one plain
attempt, as a user would by hand), with planning times.

Scenes: a random room (5-8 m a side), a random convex object (3-8 vertices on an ellipse, so
in convex position), 2-8 obstacles (boxes anywhere and walls from the room's sides), a start
and a goal at least 2 m apart where the object grown by the robots and 0.1 m is free. The
same --seed gives the same scenes.

Run: .venv/bin/python benchmarks/completeness.py [--scenes 50] [--seed 0] [--time-limit 2]
     [--verify] [--save DIR]   (progress on stderr; a few minutes)
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import yaml
from shapely.geometry import Polygon as ShapelyPolygon
from shapely.geometry import box

from plans.geometry import to_world
from plans.micad import MicadError, compute_micads
from plans.path import PlanningError
from plans.planner import make_plan
from plans.scene import scene_from_dict
from plans.verify import verify_plan

#: The exhaustive baseline: every clearance (m) x every seed, plain attempts.
BASELINE_CLEARANCES_M = (0.05, 0.1, 0.15, 0.2, 0.3)
BASELINE_SEEDS = (0, 1, 2, 3)
ROBOT_RADIUS_M = 0.2
#: Objects whose MICaDs are smaller than this (m) are drawn again (the margin is 0.01 m).
MIN_RADIUS_M = 0.02


def random_object(rng) -> np.ndarray:
    n = int(rng.integers(3, 9))
    a = rng.uniform(0.35, 0.6)
    b = rng.uniform(0.25, a)
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    while np.min(np.diff(np.concatenate([ang, [ang[0] + 2 * np.pi]]))) < 0.25:
        ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    pts = np.column_stack([a * np.cos(ang), b * np.sin(ang)])
    return pts - ShapelyPolygon(pts).centroid.coords[0]


def random_obstacle(rng, w: float, h: float, k: int) -> dict:
    if rng.uniform() < 0.4:  # a wall from one side of the room, 40-70 % across
        thick, frac = rng.uniform(0.1, 0.25), rng.uniform(0.4, 0.7)
        side = int(rng.integers(4))
        if side in (0, 1):  # from the left / right wall, horizontal
            y = rng.uniform(0.3 * h, 0.7 * h)
            x0, x1 = (0.0, frac * w) if side == 0 else ((1 - frac) * w, w)
            shape = box(x0, y - thick / 2, x1, y + thick / 2)
        else:  # from the bottom / top wall, vertical
            x = rng.uniform(0.3 * w, 0.7 * w)
            y0, y1 = (0.0, frac * h) if side == 2 else ((1 - frac) * h, h)
            shape = box(x - thick / 2, y0, x + thick / 2, y1)
        name = f"wall-{k}"
    else:
        cx, cy = rng.uniform(0.5, w - 0.5), rng.uniform(0.5, h - 0.5)
        sx, sy = rng.uniform(0.2, 1.2, 2)
        phi = rng.uniform(0, np.pi)
        corners = np.array([[-sx, -sy], [sx, -sy], [sx, sy], [-sx, sy]]) / 2
        c, s = np.cos(phi), np.sin(phi)
        shape = ShapelyPolygon(corners @ np.array([[c, s], [-s, c]]) + [cx, cy])
        shape = shape.intersection(box(0, 0, w, h))
        name = f"box-{k}"
    coords = np.asarray(shape.exterior.coords)[:-1]
    if ShapelyPolygon(coords).exterior.is_ccw is False:
        coords = coords[::-1]
    return {"name": name, "vertices": [[round(float(x), 4), round(float(y), 4)] for x, y in coords]}


def free(pose, grown, room, blocked) -> bool:
    placed = ShapelyPolygon(to_world(pose, np.asarray(grown.exterior.coords)))
    return room.contains(placed) and not any(placed.intersects(b) for b in blocked)


def random_scene(rng, index: int) -> dict:
    while True:
        w, h = rng.uniform(5, 8, 2)
        v = random_object(rng)
        try:
            if compute_micads(v, ROBOT_RADIUS_M).radius_m < MIN_RADIUS_M:
                continue  # the default 0.01 m margin needs room in the discs
        except MicadError:
            continue
        obstacles = [random_obstacle(rng, w, h, k) for k in range(int(rng.integers(2, 9)))]
        blocked = [ShapelyPolygon(o["vertices"]) for o in obstacles]
        grown = ShapelyPolygon(v).buffer(2 * ROBOT_RADIUS_M + 0.1)
        room = box(0, 0, w, h)

        for _ in range(200):
            start = (rng.uniform(0, w), rng.uniform(0, h), rng.uniform(-np.pi, np.pi))
            goal = (rng.uniform(0, w), rng.uniform(0, h), rng.uniform(-np.pi, np.pi))
            if (
                np.hypot(goal[0] - start[0], goal[1] - start[1]) >= 2.0
                and free(start, grown, room, blocked)
                and free(goal, grown, room, blocked)
            ):
                break
        else:
            continue
        return {
            "format": "micad-scene/1",
            "name": f"random-{index}",
            "robot_radius": ROBOT_RADIUS_M,
            "object": {
                "name": f"convex-{len(v)}",
                "vertices": [[round(float(x), 4), round(float(y), 4)] for x, y in v],
            },
            "workspace": [0.0, 0.0, round(float(w), 3), round(float(h), 3)],
            "obstacles": obstacles,
            "start": [round(float(x), 4) for x in start],
            "goal": [round(float(x), 4) for x in goal],
        }


def attempt(scene, **kw):
    """(plan or None, seconds, report or error text)."""
    t0 = time.perf_counter()
    try:
        plan, report = make_plan(scene, **kw)
        return plan, time.perf_counter() - t0, report
    except PlanningError as exc:
        return None, time.perf_counter() - t0, str(exc)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--time-limit", type=float, default=2.0, help="OMPL time limit per attempt (s)")
    ap.add_argument(
        "--verify", action="store_true", help="also certify every plan made with defaults"
    )
    ap.add_argument("--save", metavar="DIR", help="write the scenes as YAML files there")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    rows = []
    for i in range(args.scenes):
        data = random_scene(rng, i)
        if args.save:
            Path(args.save).mkdir(parents=True, exist_ok=True)
            (Path(args.save) / f"{data['name']}.yaml").write_text(
                yaml.safe_dump(data, sort_keys=False)
            )
        scene = scene_from_dict(data, f"{data['name']}")
        plan, seconds, info = attempt(scene, seed=0, time_limit_s=args.time_limit)
        row = {
            "name": data["name"],
            "vertices": len(data["object"]["vertices"]),
            "obstacles": len(data["obstacles"]),
            "defaults": plan is not None,
            "defaults_s": seconds,
            "strategy": info["strategy"] if plan is not None else "",
            "attempts": len(info["attempts"]) if plan is not None else 0,
            "why": "" if plan is not None else info,
        }
        # the exhaustive baseline, plain attempts, stopping at the first success
        p, sec, _ = attempt(scene, seed=0, time_limit_s=args.time_limit, complete=False)
        row["plain"] = p is not None  # what micad plan did before it re-planned by itself
        row["baseline"] = row["plain"]
        baseline_s = sec
        for eps in BASELINE_CLEARANCES_M if not row["plain"] else ():
            for s in BASELINE_SEEDS:
                if (eps, s) == (0.1, 0):
                    continue  # the plain attempt
                p, sec, _ = attempt(
                    scene, seed=s, clearance_m=eps, time_limit_s=args.time_limit, complete=False
                )
                baseline_s += sec
                if p is not None:
                    row["baseline"] = True
                    break
            if row["baseline"]:
                break
        row["baseline_s"] = baseline_s
        if args.verify and plan is not None:
            cert = verify_plan(plan)
            row["certified"] = cert.certified
        rows.append(row)
        print(
            f"[{i + 1}/{args.scenes}] {row['name']}: {row['vertices']} vertices, {row['obstacles']} obstacles; "
            f"defaults {'planned' if row['defaults'] else 'FAILED'} in {seconds:.2f} s"
            f"{' (' + row['strategy'] + ')' if row['attempts'] > 1 else ''}; "
            f"plain {'yes' if row['plain'] else 'no'}; baseline {'yes' if row['baseline'] else 'no'}"
            + (f"; certified {row['certified']}" if "certified" in row else "")
            + (f"\n    why: {row['why']}" if row["why"] else ""),
            file=sys.stderr,
        )
    n = len(rows)
    base = [r for r in rows if r["baseline"]]
    print(
        f"\n{n} random scenes (seed {args.seed}), OMPL time limit {args.time_limit} s per attempt"
    )
    print(f"{'':36} {'planned':>8} {'share':>7} {'median s':>9} {'max s':>7}")

    def line(label, ok, times):
        share = f"{len(ok) / n:.0%}"
        med = f"{statistics.median(times):.2f}" if times else "-"
        mx = f"{max(times):.2f}" if times else "-"
        print(f"{label:36} {len(ok):>8} {share:>7} {med:>9} {mx:>7}")

    line("plain defaults (no re-planning)", [r for r in rows if r["plain"]], [])
    line(
        "micad plan defaults (re-planning)",
        [r for r in rows if r["defaults"]],
        [r["defaults_s"] for r in rows],
    )
    line(
        f"baseline ({len(BASELINE_CLEARANCES_M)} clearances x {len(BASELINE_SEEDS)} seeds)",
        base,
        [r["baseline_s"] for r in rows],
    )
    missed = [r["name"] for r in base if not r["defaults"]]
    extra = [r["name"] for r in rows if r["defaults"] and not r["baseline"]]
    print(
        f"baseline-plannable scenes planned with defaults: {len(base) - len(missed)}/{len(base)}"
        + (f" (missed: {', '.join(missed)})" if missed else "")
    )
    print(
        f"planned with defaults but not by the baseline: {len(extra)}"
        + (f" ({', '.join(extra)})" if extra else "")
    )
    fixed = [r for r in rows if r["defaults"] and not r["plain"]]
    if fixed:
        print(
            "re-planned by micad plan: " + "; ".join(f"{r['name']}: {r['strategy']}" for r in fixed)
        )
    if args.verify:
        cert = [r for r in rows if r.get("certified")]
        print(f"certified: {len(cert)}/{sum(r['defaults'] for r in rows)} plans made with defaults")


if __name__ == "__main__":
    main()
