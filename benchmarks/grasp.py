"""Where the object's final error comes from: the cage's lag during pushing, or the final grasp.

    .venv/bin/python benchmarks/grasp.py [--plans open lab] [--seeds 3] [--open-loop]

For each example plan and seed, `micad run` (simulated, closed loop, --speed max) and the
simulator's ground truth of the object (error to the goal) twice: when the last push step has
ended (the robots stand at g_i + margin n_i, the object wherever the cage left it) and at rest
after the final grasp (the run's `object_final_error`). Prints both, per seed and median / max.

Then the closing alone, replayed in a fresh physics world from each recorded pre-grasp state
(same object and robot poses; each robot turns toward g_i and drives straight to it with the
fleet's speed profile, stopping after 1 s without progress, as runtime/fleet_link.py does) for
several robot-object friction products: how much rotation the closing removes depends on it
(drivers/sim/world.py: the closing jams below sin(theta) ~ mu h / rho).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from drivers.sim.world import World, WorldParams  # noqa: E402
from plans.plan import load_plan  # noqa: E402
from runtime.commands.run import execute_plan  # noqa: E402
from runtime.config import default_fleet  # noqa: E402
from runtime.final_error import object_final_error  # noqa: E402

EXAMPLES = ROOT / "plans" / "examples"
#: Robot-object friction products replayed (the simulator's default is 0.6 * 0.6 = 0.36).
FRICTIONS = (0.36, 0.25, 0.15, 0.1)


def run_once(plan_path: Path, seed: int, closed_loop: bool, runs_dir: Path):
    """(error after the last push, error after the grasp, pre-grasp truth) of one run."""
    held: dict = {}
    steps = len(load_plan(plan_path).steps)

    def started(executive, sim) -> None:
        held["sim"] = sim

    def progress(done, n, first, elapsed_s) -> None:
        if done == steps - 1:  # the last push step has ended: the robots stand still
            held["pre"] = held["sim"].ground_truth()

    out = execute_plan(
        plan_path,
        speed=None,
        seed=seed,
        runs_dir=runs_dir,
        closed_loop=closed_loop,
        on_started=started,
        on_progress=progress,
    )
    if out.summary["state"] != "completed":  # no final grasp to measure
        print(f"{plan_path.name} seed {seed}: {out.summary['state']}: {out.summary.get('reason')}")
        return None
    goal = load_plan(plan_path).scene.goal
    return object_final_error(held["pre"].object_pose, goal), out.summary["sim"], held["pre"]


def replay_closing(plan, truth, friction: float) -> dict[str, float]:
    """The final grasp's closing alone, from `truth`, with robot-object friction `friction`."""
    limits = default_fleet().robots[0].limits
    params = WorldParams(robot_surface_friction=friction / WorldParams().object_surface_friction)
    world = World(plan.scene, list(truth.robot_poses), params, object_pose=truth.object_pose)
    targets = np.asarray(plan.steps[-1].robots, dtype=float)
    dt = params.step_s
    heading, speed, best, best_t = {}, {}, {}, {}
    for i, (tx, ty) in enumerate(targets):
        x, y, _ = world.robot_pose(i)
        heading[i] = math.atan2(ty - y, tx - x)  # a turn in place does not move the disc
        world.robots[i].body.angle = heading[i]
        speed[i], best[i], best_t[i] = 0.0, math.inf, 0.0
    active = set(range(len(targets)))
    while active and world.time_s < 10.0:
        for i in range(len(targets)):
            if i not in active:
                world.drive(i, 0.0, 0.0)
                continue
            x, y, _ = world.robot_pose(i)
            h = heading[i]
            left = (targets[i][0] - x) * math.cos(h) + (targets[i][1] - y) * math.sin(h)
            if left < 0.0005 or world.time_s - best_t[i] > 1.0:  # arrived, or stalled 1 s
                active.discard(i)
                world.drive(i, 0.0, 0.0)
                continue
            if left < best[i] - 0.001:
                best[i], best_t[i] = left, world.time_s
            brake = math.sqrt(2.0 * limits.accel_mps2 * left)
            speed[i] = min(limits.speed_mps, brake, speed[i] + limits.accel_mps2 * dt)
            world.drive(i, speed[i], 0.0)
        world.step()
    for _ in range(int(1.0 / dt)):
        for i in range(len(targets)):
            world.drive(i, 0.0, 0.0)
        world.step()
    return object_final_error(world.object_pose(), plan.scene.goal)


def _deg(e: dict) -> float:
    return math.degrees(e["object_final_error_rad"])


def _mm(e: dict) -> float:
    return 1000.0 * e["object_final_error_m"]


def _stats(values: list[float]) -> str:
    return f"median {statistics.median(values):6.2f}  max {max(values):6.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plans", nargs="+", default=["open", "lab"])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--open-loop", action="store_true")
    args = ap.parse_args()
    for name in args.plans:
        path = EXAMPLES / f"{name}.yaml"
        plan = load_plan(path)
        pres, posts, truths = [], [], []
        with tempfile.TemporaryDirectory() as tmp:
            for seed in range(args.seeds):
                got = run_once(path, seed, not args.open_loop, Path(tmp))
                if got is None:
                    continue
                pre, post, truth = got
                pres.append(pre)
                posts.append(post)
                truths.append(truth)
                print(
                    f"{name} seed {seed}: after the last push {_mm(pre):6.1f} mm "
                    f"{_deg(pre):5.2f} deg -> after the grasp {_mm(post):5.1f} mm "
                    f"{_deg(post):5.2f} deg",
                    flush=True,
                )
        if not posts:
            continue
        loop = "open loop" if args.open_loop else "closed loop"
        print(f"{name} ({loop}, {len(posts)} of {args.seeds} seeds completed), object error:")
        print(f"  after the last push  mm  {_stats([_mm(e) for e in pres])}")
        print(f"  after the last push  deg {_stats([_deg(e) for e in pres])}")
        print(f"  after the grasp      mm  {_stats([_mm(e) for e in posts])}")
        print(f"  after the grasp      deg {_stats([_deg(e) for e in posts])}")
        print("  closing replayed from the pre-grasp truth (physics world), by friction:")
        for mu in FRICTIONS:
            errs = [replay_closing(plan, t, mu) for t in truths]
            print(
                f"    robot-object mu {mu:4.2f}: deg {_stats([_deg(e) for e in errs])}   "
                f"mm {_stats([_mm(e) for e in errs])}",
                flush=True,
            )


if __name__ == "__main__":
    main()
