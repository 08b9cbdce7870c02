"""Figures of CLEAR (plans/envelope.py): time per call on the lab scene, and how often it is
needlessly cautious against the brute-force judge.

    .venv/bin/python benchmarks/clear_caution.py [--quick] [--runs N]

* time: the lab scene's object path (OMPL, seed 0) walked with an Algorithm-1-like loop: each step
  bisects (up to 12 halvings) for the largest delta <= MaxDelta whose CLEAR holds, robots moving
  to a point of Omega_i(t) n Omega_i(t + delta) near the edge line (a stand-in for the planner's
  Closest). Per-call times are reported as median / p90 / mean over all calls, median of runs.
* caution: the random cases of tests/plans/test_envelope.py (robot segments in the MICaDs, random
  obstacles near the judge's envelope) with the judge at 0.5 degrees, the ambiguous answers judged
  again at 0.05 degrees; prints contradictions (must be 0), needless caution (not clear, judge
  envelope farther than the judge's between-slice delta), contacts the finer judge finds and the
  ambiguous remainder.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from plans.envelope import ObstacleIndex, clear  # noqa: E402
from plans.geometry import grown_edges, inward_normals, to_world  # noqa: E402
from plans.micad import scene_micads  # noqa: E402
from plans.modified import modified_object  # noqa: E402
from plans.path import plan_object_path  # noqa: E402
from plans.scene import load_scene  # noqa: E402

SCENE = ROOT / "plans" / "scenes" / "lab.yaml"
HALVINGS = 12


def lens_point_near_line(c0, c1, r, line_pt, line_n, k=48):
    """A point of disc(c0, r) n disc(c1, r) close to the line {x: n . (x - line_pt) = 0}."""
    ang = np.linspace(0, 2 * np.pi, k, endpoint=False)
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=1) * r * (1 - 1e-9)
    cand = np.concatenate([c0 + ring, c1 + ring, [(c0 + c1) / 2]])
    ok = (np.linalg.norm(cand - c0, axis=1) <= r) & (np.linalg.norm(cand - c1, axis=1) <= r)
    cand = cand[ok]
    return cand[np.argmin(np.abs((cand - line_pt) @ line_n))]


def walk(scene, micads, path, index):
    """One Algorithm-1-like pass; returns (per-call seconds, outcomes, steps)."""
    v, rho, r = scene.object.array(), scene.robot_radius_m, micads.radius_m
    centers = np.array(micads.centers)
    g_lines = grown_edges(v, rho)[list(micads.edges)]
    g_norm = inward_normals(v)[list(micads.edges)]
    q = to_world(path.pose(0.0), np.array(micads.contacts))
    t, steps, times, outcomes = 0.0, 0, [], []

    def target(t1, d):
        p0, p1 = path.pose(t1), path.pose(min(t1 + d, 1.0))
        c0, c1 = to_world(p0, centers), to_world(p1, centers)
        pts = []
        for i in range(3):
            lp = to_world(p1, g_lines[i, 0])
            ln = to_world((0, 0, p1[2]), g_norm[i])
            pts.append(lens_point_near_line(c0[i], c1[i], r, lp, ln))
        return np.array(pts)

    def max_delta(t1):
        c0 = to_world(path.pose(t1), centers)

        def ok(d):
            moved = to_world(path.pose(min(t1 + d, 1.0)), centers) - c0
            return bool(np.all(np.linalg.norm(moved, axis=1) < 2 * r))

        d = 1e-3
        while t1 + d < 1.0 and ok(2 * d):
            d *= 2
        lo, hi = d, min(2 * d, 1.0 - t1)
        for _ in range(30):
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if ok(mid) else (lo, mid)
        return min(lo, 1.0 - t1)

    while t < 1.0 - 1e-12 and steps < 2000:
        dmax = max_delta(t)
        theta = float(path.pose(t)[2])

        def test(d):
            q_to = target(t, d)
            t0 = time.perf_counter()
            ok = clear(index, v, rho, micads.edges, q, q_to, theta)
            times.append(time.perf_counter() - t0)
            outcomes.append(ok)
            return ok, q_to

        ok, q_to = test(dmax)
        best, best_q = (dmax, q_to) if ok else (0.0, None)
        if not ok:
            lo, hi = 0.0, dmax
            for _ in range(HALVINGS):
                mid = (lo + hi) / 2
                ok, q_mid = test(mid)
                if ok:
                    lo, best, best_q = mid, mid, q_mid
                else:
                    hi = mid
        if best_q is None:
            print(f"  stuck at t = {t:.4f}: no clear step", file=sys.stderr)
            break
        q, t, steps = best_q, t + best, steps + 1
    return times, outcomes, steps


def timing(runs: int) -> None:
    scene = load_scene(SCENE)
    micads = scene_micads(scene)
    path = plan_object_path(scene, modified_object(scene, micads), seed=0)
    t0 = time.perf_counter()
    index = ObstacleIndex(scene)
    build = time.perf_counter() - t0
    med, p90, mean, n, steps, share = [], [], [], 0, 0, 0.0
    for _ in range(runs):
        times, outcomes, steps = walk(scene, micads, path, index)
        ms = np.array(times) * 1e3
        med.append(float(np.median(ms)))
        p90.append(float(np.percentile(ms, 90)))
        mean.append(float(ms.mean()))
        n = len(ms)
        share = 1.0 - float(np.mean(outcomes))
    print(f"lab: ObstacleIndex built in {build * 1e3:.2f} ms; {steps} steps, {n} CLEAR calls per run "
          f"({n / max(steps, 1):.1f} per step, {100 * share:.0f}% not clear)")
    print(f"CLEAR per call (ms, median of {runs} runs): median {statistics.median(med):.3f}  "
          f"p90 {statistics.median(p90):.3f}  mean {statistics.median(mean):.3f}")


def caution(configs: int, obstacles: int, step_deg: float, refine_deg: float) -> None:
    from tests.plans.test_envelope import Stats, example_objects, run_cases  # the test's cases

    rng = np.random.default_rng(99)
    total = Stats()
    t0 = time.perf_counter()
    for obj in example_objects():
        st = run_cases(obj, rng, configs, obstacles, step=np.deg2rad(step_deg),
                       refine_step=np.deg2rad(refine_deg))
        print(f"  {obj.name}: {st.summary()}")
        total.add(st)
    print(f"caution (judge step {step_deg} deg, ambiguous ones judged again at {refine_deg} deg; "
          f"{time.perf_counter() - t0:.0f} s): {total.summary()}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer runs and cases")
    ap.add_argument("--runs", type=int, default=None, help="timing runs (default 5, quick 1)")
    a = ap.parse_args()
    timing(a.runs or (1 if a.quick else 5))
    if a.quick:
        caution(configs=3, obstacles=100, step_deg=0.5, refine_deg=0.1)
    else:
        caution(configs=8, obstacles=150, step_deg=0.5, refine_deg=0.05)
    return 0


if __name__ == "__main__":
    sys.exit(main())
