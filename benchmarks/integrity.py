"""Camera integrity: the localizer's fixes when the lab is not as its files say.

The rows of the issue's table, through the real localizer (runtime.localization.led_localizer:
beacons, overlap checks, camera health, LED height / lean tolerances, time spread, mirror rule)
on frame sets the simulated cameras render (drivers/sim/lab_faults.py: the lab rig's seeded
calibration error, strays and noise, plus the row's fault). The localizer's rig is the lab rig
as calibrating the simulated cameras leaves it (drivers/sim/calibrated_rig.py), with its beacons
(plans/rigs/lab/beacons.yaml) or without them. Each row is one run: a `CameraHealth` carries
what the frame sets before showed (a moved camera stays moved).

Columns: frame sets, fixes, error p50 / max (mm) against the truth at the fix's time, bound p50
(mm), share of fixes over their bound, the frame set in which a moved camera was reported (1:
the first), and false fixes (> 2 cm off: a ghost, a wrong robot). Then the targets of the issue's
"Done when", each with its figure and pass / FAIL.

Poses: "floor": three robots anywhere on the floor (apart, off the obstacles); "overlap": one in
cam-1/cam-2's overlap, one in cam-2/cam-3's, one anywhere.

Run: .venv/bin/python benchmarks/integrity.py [--sets 60] [--clean-sets 1000] [--seed 0]
(default: 60 frame sets per row, 1000 clean frame sets over 5 seeds: ~1700 frame sets at ~0.12 s
each on an idle core, ~3.5 min)
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

import numpy as np
from shapely.geometry import MultiPoint, Point, Polygon

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.localize import random_poses  # noqa: E402
from calibration.projection import footprint_on_plane  # noqa: E402
from calibration.rig import load_rig  # noqa: E402
from drivers.sim.calibrated_rig import calibrated_rig  # noqa: E402
from drivers.sim.camera_bump import CameraBump  # noqa: E402
from drivers.sim.lab_faults import FaultyLab, LabFault  # noqa: E402
from plans.scene import load_scene  # noqa: E402
from runtime.localization.camera_health import CameraHealth  # noqa: E402
from runtime.localization.led_localizer import localize_frame_set  # noqa: E402

RIG = load_rig(ROOT / "plans" / "rigs" / "lab.yaml")
SCENE = load_scene(ROOT / "plans" / "scenes" / "lab.yaml")
FALSE_M = 0.02
IDS = [p.robot_id for p in RIG.patterns]


def tolerances(rig, height_m: float | None = None, lean_rad: float | None = None):
    """`rig` with every robot's LED height / lean tolerance replaced (None: kept)."""
    pats = tuple(
        dataclasses.replace(
            p,
            height_tolerance_m=p.height_tolerance_m if height_m is None else height_m,
            lean_tolerance_rad=p.lean_tolerance_rad if lean_rad is None else lean_rad,
        )
        for p in rig.patterns
    )
    return dataclasses.replace(rig, patterns=pats)


def overlap_areas(rig) -> list[Polygon]:
    """cam-1/cam-2 and cam-2/cam-3 overlaps on the LED plane, 0.2 m inside, off the obstacles."""
    feet = {
        c.id: MultiPoint([tuple(p) for p in footprint_on_plane(c.calibration, 0.45)]).convex_hull
        for c in rig.cameras
    }
    xmin, ymin, xmax, ymax = SCENE.workspace
    floor = Polygon([(xmin, ymin), (xmax, ymin), (xmax, ymax), (xmin, ymax)]).buffer(-0.25)
    for o in SCENE.obstacles:
        floor = floor.difference(Polygon(o.array()).buffer(SCENE.robot_radius_m + 0.02))
    return [
        feet[a].intersection(feet[b]).buffer(-0.2).intersection(floor)
        for a, b in (("cam-1", "cam-2"), ("cam-2", "cam-3"))
    ]


def overlap_poses(rng, areas):
    poses = {}
    for rid, area in zip(IDS[:2], areas):
        x0, y0, x1, y1 = area.bounds
        while True:
            x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
            if area.contains(Point(x, y)):
                poses[rid] = (x, y, rng.uniform(-math.pi, math.pi))
                break
    while True:
        extra = random_poses(rng, SCENE, IDS, SCENE.robot_radius_m)[IDS[2]]
        if all(math.dist(extra[:2], p[:2]) > 0.45 for p in poses.values()):
            poses[IDS[2]] = extra
            return poses


def run_row(rig, fault: LabFault, where: str, n_sets: int, seed: int, speed=None) -> dict:
    """One row: `n_sets` frame sets of `fault`, localized with `rig` and one CameraHealth."""
    lab = FaultyLab(RIG, SCENE, seed, fault)
    rng = np.random.default_rng([seed, 11])
    areas = overlap_areas(RIG) if where == "overlap" else None
    health = CameraHealth()
    params = None
    if speed is not None:
        from runtime.localization.led_localizer import DEFAULT_LOCALIZER

        params = dataclasses.replace(DEFAULT_LOCALIZER, robot_speed_m_s=speed)
    errs, bounds, over, false, moved_at, overlap_fixes = [], [], 0, 0, None, 0
    for k in range(n_sets):
        poses = (
            overlap_poses(rng, areas)
            if areas is not None
            else random_poses(rng, SCENE, IDS, SCENE.robot_radius_m)
        )
        frames, truth = lab.render(poses, rng, t_s=10.0 + k)
        kw = {} if params is None else {"params": params}
        result = localize_frame_set(rig, frames, health=health, **kw)
        if result.moved and moved_at is None:
            moved_at = k + 1
        for rid, f in result.fixes.items():
            cam = next(c for c in f.cameras_used if frames[c].t_s == f.time_s)
            x, y, _ = truth[rid][cam]
            e = math.hypot(f.x_m - x, f.y_m - y)
            if e > FALSE_M:
                false += 1
            errs.append(e)
            bounds.append(f.bound_m)
            over += e > f.bound_m
            overlap_fixes += rid in IDS[:2]
    return {
        "sets": n_sets,
        "errs": np.array(errs),
        "bounds": np.array(bounds),
        "over": over,
        "false": false,
        "moved_at": moved_at,
        "moved": dict(health.moved),
        "overlap_fixes": overlap_fixes,
    }


def line(name: str, r: dict) -> str:
    n = len(r["errs"])
    err = f"{1e3 * np.median(r['errs']):.1f} / {1e3 * r['errs'].max():.1f}" if n else "- / -"
    bound = f"{1e3 * np.median(r['bounds']):.2f}" if n else "-"
    over = f"{100 * r['over'] / n:.1f} %" if n else "-"
    moved = "-" if r["moved_at"] is None else f"set {r['moved_at']} ({', '.join(r['moved'])})"
    return (
        f"| {name} | {r['sets']} | {n} | {err} mm | {bound} mm | {over} | {moved} | {r['false']} |"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", type=int, default=60, help="frame sets per row (default 60)")
    ap.add_argument(
        "--clean-sets", type=int, default=1000, help="clean frame sets, over 5 seeds (1000)"
    )
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    n, seed = args.sets, args.seed
    t0 = time.perf_counter()
    rig = calibrated_rig(RIG, seed)
    bare = dataclasses.replace(rig, beacons=(), beacons_path=None)
    deg = math.radians
    roll = lambda r, t=0.0: CameraBump("cam-2", deg(r), deg(t))  # noqa: E731
    rows = [
        ("cam-2 rolled 0.3 deg, beacons", rig, LabFault(bump=roll(0.3)), "floor", None),
        (
            "cam-2 rolled 0.3 deg, no beacons, overlap",
            bare,
            LabFault(bump=roll(0.3)),
            "overlap",
            None,
        ),
        ("cam-2 rolled 1 deg, no beacons", bare, LabFault(bump=roll(1)), "floor", None),
        ("cam-2 rolled 3 deg, no beacons, overlap", bare, LabFault(bump=roll(3)), "overlap", None),
        ("cam-2 tilted 0.5 deg, no beacons", bare, LabFault(bump=roll(0, 0.5)), "floor", None),
        ("cam-2 tilted 0.5 deg, beacons", rig, LabFault(bump=roll(0, 0.5)), "floor", None),
        (
            "LEDs 5 mm higher (tolerance 5 mm)",
            tolerances(rig, height_m=0.005),
            LabFault(led_height_offset_m=0.005),
            "floor",
            None,
        ),
        (
            "robots leaning 0.5 deg (tolerance 0.5 deg)",
            tolerances(rig, lean_rad=deg(0.5)),
            LabFault(lean_rad=deg(0.5)),
            "floor",
            None,
        ),
        (
            "frames 30 ms apart, robots at 0.3 m/s, overlap",
            rig,
            LabFault(frame_spacing_s=0.03, speed_m_s=0.3),
            "overlap",
            0.3,
        ),
        ("mirror ghosts of hidden robots", rig, LabFault(mirror_ghosts=True), "floor", None),
        ("no fault, overlap (a healthy rig)", rig, LabFault(), "overlap", None),
    ]
    results = {}
    print(
        "| what the lab did | sets | fixes | error p50 / max | bound p50 | over bound | "
        "moved reported | false fixes |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name, loc_rig, fault, where, speed in rows:
        r = run_row(loc_rig, fault, where, n, seed, speed)
        results[name] = r
        print(line(name, r), flush=True)
    clean = []
    per_seed = max(1, args.clean_sets // 5)
    for s in range(5):
        clean.append(run_row(calibrated_rig(RIG, s), LabFault(), "floor", per_seed, s))
    pooled = {
        "sets": sum(c["sets"] for c in clean),
        "errs": np.concatenate([c["errs"] for c in clean]),
        "bounds": np.concatenate([c["bounds"] for c in clean]),
        "over": sum(c["over"] for c in clean),
        "false": sum(c["false"] for c in clean),
        "moved_at": next((c["moved_at"] for c in clean if c["moved_at"]), None),
        "moved": {k: v for c in clean for k, v in c["moved"].items()},
        "overlap_fixes": 0,
    }
    results["clean"] = pooled
    print(line(f"no fault, floor, seeds 0-4 ({per_seed} sets each)", pooled))
    print(f"\n({time.perf_counter() - t0:.0f} s)\n\ntargets:")
    targets(results)


def _share(r) -> float:
    return r["over"] / len(r["errs"]) if len(r["errs"]) else 0.0


def targets(res: dict) -> None:
    def say(ok: bool, text: str) -> None:
        print(f"  {'pass' if ok else 'FAIL'}  {text}")

    a = res["cam-2 rolled 0.3 deg, beacons"]
    say(
        a["moved_at"] == 1 and a["over"] == 0,
        f"0.3 deg roll with beacons reported in frame set {a['moved_at']} (target 1), "
        f"{a['over']} fixes over bound (target 0)",
    )
    healthy = res["no fault, overlap (a healthy rig)"]["overlap_fixes"]
    for name in (
        "cam-2 rolled 0.3 deg, no beacons, overlap",
        "cam-2 rolled 3 deg, no beacons, overlap",
    ):
        r = res[name]
        named = bool(r["moved"])
        say(_share(r) <= 0.01, f"{name}: {100 * _share(r):.1f} % over bound (target <= 1 %)")
        if named:
            say(
                r["overlap_fixes"] >= 0.5 * healthy,
                f"{name}: cam-2 named moved; {r['overlap_fixes']} overlap fixes vs {healthy} of a "
                "healthy rig (target >= half)",
            )
    for name in ("LEDs 5 mm higher (tolerance 5 mm)", "robots leaning 0.5 deg (tolerance 0.5 deg)"):
        say(
            _share(res[name]) <= 0.01,
            f"{name}: {100 * _share(res[name]):.1f} % over bound (target <= 1 %)",
        )
    g = res["mirror ghosts of hidden robots"]
    say(g["false"] == 0, f"mirror ghosts: {g['false']} false fixes (target 0)")
    c = res["clean"]
    ratio = float(np.median(c["bounds"]) / np.median(c["errs"])) if len(c["errs"]) else math.nan
    say(
        ratio <= 3,
        f"clean: median bound / median error {ratio:.2f} (target <= 3), "
        f"{100 * _share(c):.2f} % over bound",
    )
    say(
        not c["moved"],
        f"clean: {c['sets']} frame sets, false 'moved' alarms: "
        f"{', '.join(c['moved']) or 'none'} (target none)",
    )


if __name__ == "__main__":
    main()
