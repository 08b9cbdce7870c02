"""Planner figures per example scene: median of 5 runs of each phase beside the paper's
(MICaDs 2.02 s, modified object 293.44 s, path 2.71 s, Algorithm 1 23.31 s for 129 steps),
steps, path length, efficiency (paper 0.1014 m/step) and the ratio of steps to the obstacle-free
bound (the steps MaxDelta alone would need, from one more untimed run). `--verify` also
times the certificate once.

Run: .venv/bin/python benchmarks/plan.py [--runs N] [--verify]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from plans.planner import make_plan
from plans.scene import load_scene
from plans.verify import verify_plan

PAPER = {"micads": 2.02, "modified_object": 293.44, "path": 2.71, "algorithm1": 23.31}
SCENES = Path(__file__).resolve().parents[1] / "plans" / "scenes"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--verify", action="store_true")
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


if __name__ == "__main__":
    main()
