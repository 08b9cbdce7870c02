"""Figures of CLEAR (plans/clear.py): time per call on the lab scene, and how often it is
needlessly cautious against the brute-force judge.

    .venv/bin/python benchmarks/clear_caution.py [--quick] [--runs N]

* time: the lab scene's object path (OMPL, seed 0) walked with the planner's own Algorithm 1
  (plans/algorithm1.py), every CLEAR call timed. Per-call times are reported as median / p90 /
  mean over all calls, median of runs.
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

from plans.algorithm1 import Stepper  # noqa: E402
from plans.clear import ObstacleIndex  # noqa: E402
from plans.micad import scene_micads  # noqa: E402
from plans.modified import modified_object  # noqa: E402
from plans.path import plan_object_path  # noqa: E402
from plans.planner import DEFAULT_MARGIN_M  # noqa: E402
from plans.scene import load_scene  # noqa: E402

SCENE = ROOT / "plans" / "scenes" / "lab.yaml"


class TimedStepper(Stepper):
    """The planner's own Algorithm 1, with every CLEAR call timed."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.times: list[float] = []
        self.outcomes: list[bool] = []

    def is_clear(self, q, t, delta):
        target = self.closest(t, delta)
        theta = float(self.path.pose(t)[2])
        t0 = time.perf_counter()
        ok = self.clear_check.clear(q, target, theta)
        self.times.append(time.perf_counter() - t0)
        self.outcomes.append(ok)
        return ok


def walk(scene, micads, path):
    """One Algorithm 1 pass; returns (per-call seconds, outcomes, steps)."""
    stepper = TimedStepper(scene, micads, path, DEFAULT_MARGIN_M)
    steps = stepper.run()
    return stepper.times, stepper.outcomes, len(steps)


def timing(runs: int) -> None:
    scene = load_scene(SCENE)
    micads = scene_micads(scene)
    path = plan_object_path(scene, modified_object(scene, micads), seed=0)
    t0 = time.perf_counter()
    ObstacleIndex(scene)  # timed alone: the planner builds it once per scene
    build = time.perf_counter() - t0
    med, p90, mean, n, steps, share = [], [], [], 0, 0, 0.0
    for _ in range(runs):
        times, outcomes, steps = walk(scene, micads, path)
        ms = np.array(times) * 1e3
        med.append(float(np.median(ms)))
        p90.append(float(np.percentile(ms, 90)))
        mean.append(float(ms.mean()))
        n = len(ms)
        share = 1.0 - float(np.mean(outcomes))
    print(
        f"lab: ObstacleIndex built in {build * 1e3:.2f} ms; {steps} steps, {n} CLEAR calls per run "
        f"({n / max(steps, 1):.1f} per step, {100 * share:.0f}% not clear)"
    )
    print(
        f"CLEAR per call (ms, median of {runs} runs): median {statistics.median(med):.3f}  "
        f"p90 {statistics.median(p90):.3f}  mean {statistics.median(mean):.3f}"
    )


def caution(configs: int, obstacles: int, step_deg: float, refine_deg: float) -> None:
    from tests.plans.test_envelope import Stats, example_objects, run_cases  # the test's cases

    rng = np.random.default_rng(99)
    total = Stats()
    t0 = time.perf_counter()
    for obj in example_objects():
        st = run_cases(
            obj,
            rng,
            configs,
            obstacles,
            step=np.deg2rad(step_deg),
            refine_step=np.deg2rad(refine_deg),
        )
        print(f"  {obj.name}: {st.summary()}")
        total.add(st)
    print(
        f"caution (judge step {step_deg} deg, ambiguous ones judged again at {refine_deg} deg; "
        f"{time.perf_counter() - t0:.0f} s): {total.summary()}"
    )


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
