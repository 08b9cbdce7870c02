"""Planner figures per example scene: median of 5 runs of each phase beside the paper's
(MICaDs 2.02 s, modified object 293.44 s, path 2.71 s, Algorithm 1 23.31 s for 129 steps),
steps, path length, efficiency (paper 0.1014 m/step) and the ratio of steps to the obstacle-free
bound (the steps MaxDelta alone would need, from one more untimed run), and Algorithm 1's
time per step. `--verify` also times the certificate once. `--margins` prints the step counts
of lab, corridor and a hexagon (MICaD radius 0.0124 m, a 7.4 m path) for margins of 2, 5 and
10 mm along each scene's own object path.

Run: .venv/bin/python benchmarks/plan.py [--runs N] [--verify] [--margins]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from pathlib import Path

from plans.margins import TABLE_MARGINS_M, steps_for_margins
from plans.plan import object_path
from plans.planner import make_plan
from plans.scene import load_scene, scene_from_dict
from plans.verify import verify_plan

PAPER = {"micads": 2.02, "modified_object": 293.44, "path": 2.71, "algorithm1": 23.31}
SCENES = Path(__file__).resolve().parents[1] / "plans" / "scenes"
#: A regular hexagon (circumradius 0.4 m) pushed 7.4 m and turned: MICaD radius 0.0124 m.
HEXAGON = {
    "format": "micad-scene/1",
    "name": "hexagon",
    "robot_radius": 0.2,
    "object": {
        "name": "hexagon",
        "vertices": [
            [round(0.4 * math.cos(k * math.pi / 3), 6), round(0.4 * math.sin(k * math.pi / 3), 6)]
            for k in range(6)
        ],
    },
    "workspace": [0.0, 0.0, 10.0, 4.0],
    "obstacles": [],
    "start": [1.3, 2.0, 0.0],
    "goal": [8.7, 2.0, 1.0],
}


def margin_rows() -> None:
    print("== step counts against the margin (same object path per scene, Algorithm 1 run)")
    print(
        f"   {'scene':<10} {'r (m)':>7} " + " ".join(f"{m * 1e3:>5.0f} mm" for m in TABLE_MARGINS_M)
    )
    for name in ("lab", "corridor", "hexagon"):
        scene = (
            scene_from_dict(HEXAGON, "hexagon")
            if name == "hexagon"
            else load_scene(SCENES / f"{name}.yaml")
        )
        plan, _ = make_plan(scene, seed=0)
        rows = steps_for_margins(scene, plan.micads, object_path(plan), TABLE_MARGINS_M)
        cells = " ".join(f"{r.steps if r.steps is not None else '-':>8}" for r in rows)
        print(f"   {name:<10} {plan.micads.radius_m:>7.4f} {cells}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--verify", action="store_true")
    ap.add_argument("--margins", action="store_true")
    args = ap.parse_args()
    for name in ("lab", "corridor", "open"):
        scene = load_scene(SCENES / f"{name}.yaml")
        runs = []
        for _ in range(args.runs):
            t0 = time.perf_counter()
            plan, report = make_plan(scene, seed=0)
            report["total"] = time.perf_counter() - t0
            runs.append(report)
        med = {k: statistics.median(r["timings_s"][k] for r in runs) for k in PAPER}
        total = statistics.median(r["total"] for r in runs)
        r = make_plan(scene, seed=0, free_bound=True)[
            1
        ]  # untimed: the bound is a figure, not planning
        print(
            f"== {name}: {r['steps']} steps, path {r['path_length_m']:.3f} m, "
            f"efficiency {r['efficiency_m_per_step']:.4f} m/step (paper 0.1014), "
            f"obstacle-free bound {r['free_steps_bound']} steps (ratio {r['steps'] / r['free_steps_bound']:.3f}), "
            f"end to end {total:.3f} s"
        )
        per_step = med["algorithm1"] / max(r["steps"], 1)
        print(f"   Algorithm 1 per step: {per_step * 1e3:.2f} ms (goal <= 3 ms)")
        for k, paper in PAPER.items():
            print(
                f"   {k:<16} {med[k]:>9.4f} s   paper {paper:>7.2f} s   ratio {paper / max(med[k], 1e-9):>9.0f}x"
            )
        if args.verify:
            t0 = time.perf_counter()
            cert = verify_plan(plan)
            print(
                f"   certificate: {'certified' if cert.certified else 'NOT certified: ' + cert.reason} "
                f"in {time.perf_counter() - t0:.1f} s"
            )
    if args.margins:
        margin_rows()


if __name__ == "__main__":
    main()
