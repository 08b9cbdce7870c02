"""The final grasp and its settle (runtime/execution/grasp_settle.py): the object's final error before and
after the settle, in full runs and replayed by robot-object friction.

    .venv/bin/python benchmarks/grasp.py [--plans lab open corridor] [--seeds 5]
        [--corridor-seeds 2] [--frictions 0.36 0.25 0.15 0.1] [--no-replay] [--real-time]

Full runs: `run_plan` (simulated Scouts, closed loop, --speed max), one per plan and seed.
The settle is wrapped so that the benchmark (never the executive) reads the simulator's truth at
rest when the grasp has closed and the settle begins ("before": what a run left before the
settle existed) and when the run has ended ("after": the run's `object_final_error`). Per seed:
angle and position error before and after, how the settle ended, and disc honesty (the true
robot position's distance from its belief over the disc radius; > 1 is a violation) before and
after the settle. `--real-time`: one more lab run (seed 0) at --speed 1.

Replays by friction: from each full run's pre-grasp truth (the object when the last push step
ended), the final grasp alone through the real executive and simulated Scouts (a three-step plan
at the plan's last pose: stand, stand, grasp; the object placed at the recorded pose) for each
robot-object friction product: angle before and after the settle (the closing removes rotation
only while sin(theta) > mu h / rho: drivers/sim/world.py). The short plan does not rotate, so the
settle is given the lag sign the whole plan predicts (runtime/execution/grasp_settle.py, lag_sign).

Medians and maxima over the seeds; progress goes to stderr, figures to stdout.
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import math
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import runtime.execution.executive as executive_module  # noqa: E402
import runtime.execution.grasp_settle as grasp_settle  # noqa: E402
from drivers.sim.world import WorldParams  # noqa: E402
from plans.plan import Plan, Step, load_plan, save_plan  # noqa: E402
from runtime.execution.grasp_geometry import grasp_geometry  # noqa: E402
from runtime.execution.grasp_settle import SETTLE  # noqa: E402
from runtime.records.final_error import object_final_error  # noqa: E402
from runtime.session import RunHooks, RunRequest, SimSettings, run_plan, wait_for_rest  # noqa: E402

EXAMPLES = ROOT / "plans" / "examples"
#: Robot-object friction products replayed (the simulator's default is 0.6 * 0.6 = 0.36).
FRICTIONS = (0.36, 0.25, 0.15, 0.1)


def say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


@dataclass
class Probe:
    """Watches one run: the truth and beliefs when the settle begins, and the settle's events."""

    sim: object = None
    steps: int = 0
    pre_grasp: object = None  # GroundTruth when the last push step ended
    before: object = None  # GroundTruth at rest when the settle begins
    beliefs_before: tuple = ()
    beliefs_after: tuple = ()
    events: list[str] = field(default_factory=list)
    friction: float | None = None

    def on_started(self, executive, sim) -> None:
        self.sim = sim
        self.steps = len(executive.plan.steps)
        if self.friction is not None:
            share = self.friction / WorldParams().object_surface_friction

            def set_friction() -> None:  # on the simulator's thread, between steps
                for robot in sim.world.robots:
                    robot.shape.friction = share

            sim._call(set_friction)

    def on_progress(self, done, n, first, elapsed_s) -> None:
        if done == self.steps - 1:
            self.pre_grasp = self.sim.ground_truth()

    async def settle(self, real, plan, links, beliefs, gate, log_event):
        self.before = await _at_rest(self.sim)
        self.beliefs_before = tuple(beliefs)

        def log(text, **fields):
            if fields.get("kind") == SETTLE:
                self.events.append(text)
            log_event(text, **fields)

        out = await real(plan, links, beliefs, gate, log)
        self.beliefs_after = tuple(out)
        return out


async def _at_rest(sim):
    """The simulator's truth at rest (runtime/session.py's wait_for_rest), off the event loop."""
    return await asyncio.to_thread(wait_for_rest, sim)


@dataclass
class Result:
    """One run: the object's error (m, rad) before and after the settle, disc honesty ratios
    before and after, how the settle ended, wall time."""

    label: str
    state: str
    before: dict | None = None
    after: dict | None = None
    honesty_before: list[float] = field(default_factory=list)
    honesty_after: list[float] = field(default_factory=list)
    along_mm: list[float] = field(default_factory=list)
    ended: str = ""
    wall_s: float = 0.0
    pre_grasp: object = None


def run_probed(path: Path, *, seed: int, speed, runs_dir: Path, friction=None, label="") -> Result:
    """One run of `path` with the settle watched (see the module docstring)."""
    probe = Probe(friction=friction)
    real = executive_module.settle_grasp

    async def watched(plan, links, beliefs, gate, log_event):
        return await probe.settle(real, plan, links, beliefs, gate, log_event)

    executive_module.settle_grasp = watched
    t0 = time.perf_counter()
    try:
        out = run_plan(
            RunRequest(
                path,
                runs_dir=runs_dir,
                closed_loop=True,
                sim=SimSettings(speed=speed, seed=seed),
                hooks=RunHooks(on_started=probe.on_started, on_progress=probe.on_progress),
            )
        )
    finally:
        executive_module.settle_grasp = real
    res = Result(label, str(out.summary["state"]), wall_s=time.perf_counter() - t0)
    res.pre_grasp = probe.pre_grasp
    if out.summary["state"] != "completed" or probe.before is None:
        res.ended = str(out.summary.get("reason"))
        return res
    plan = load_plan(path)
    goal = plan.scene.goal
    res.before = object_final_error(probe.before.object_pose, goal)
    res.after = out.summary["sim"]
    after_truth = probe.sim.ground_truth()
    res.honesty_before = _honesty(probe.beliefs_before, probe.before.robot_poses)
    res.honesty_after = _honesty(probe.beliefs_after, after_truth.robot_poses)
    geom = grasp_geometry(plan)
    d = np.array([p[:2] for p in after_truth.robot_poses]) - geom.contacts
    res.along_mm = [float(v) for v in 1000 * np.einsum("ij,ij->i", d, geom.tangents)]
    res.ended = probe.events[-1] if probe.events else "(no settle)"
    return res


def _honesty(beliefs, poses) -> list[float]:
    return [
        math.hypot(p[0] - b.x_m, p[1] - b.y_m) / b.radius_m if b.radius_m > 0 else math.inf
        for b, p in zip(beliefs, poses)
    ]


def grasp_plan_at(plan: Plan, path: Path) -> Plan:
    """The final grasp of `plan` alone: robots where its last push step leaves them (steps 0, 1)
    and the grasp contacts (step 2), all at the plan's last object pose."""
    pose = plan.steps[-1].object
    scene = dataclasses.replace(plan.scene, start=pose, goal=pose, robots_start=None)
    stand, grasp = plan.steps[-2].robots, plan.steps[-1].robots
    short = Plan(
        scene=scene,
        micads=plan.micads,
        margin_m=plan.margin_m,
        path=(pose, pose),
        steps=(
            Step(0.0, pose, stand, "approach"),
            Step(1.0, pose, stand, "push"),
            Step(1.0, pose, grasp, "grasp"),
        ),
        planner=plan.planner,
    )
    return save_plan(short, path)


def replay(plan: Plan, object_pose, friction: float, runs_dir: Path) -> Result:
    """The final grasp of `plan` from `object_pose` (the pre-grasp truth) at `friction`."""
    short = grasp_plan_at(plan, runs_dir / f"grasp-{plan.scene.name}.yaml")
    probe_label = f"{plan.scene.name} mu {friction}"
    real_started = Probe.on_started

    def started(self, executive, sim) -> None:
        real_started(self, executive, sim)

        def place() -> None:
            body = sim.world.object_body
            body.position = (float(object_pose[0]), float(object_pose[1]))
            body.angle = float(object_pose[2])
            body.velocity, body.angular_velocity = (0.0, 0.0), 0.0

        sim._call(place)

    Probe.on_started = started
    # the short plan does not rotate: the settle gets the lag sign the whole plan predicts
    prior = grasp_settle.lag_sign(plan)
    real_lag = grasp_settle.lag_sign
    grasp_settle.lag_sign = lambda _plan: prior
    try:
        return run_probed(
            short.source,
            seed=0,
            speed=None,
            runs_dir=runs_dir,
            friction=friction,
            label=probe_label,
        )
    finally:
        Probe.on_started = real_started
        grasp_settle.lag_sign = real_lag


def _deg(e: dict | None) -> float:
    return math.nan if e is None else math.degrees(e["object_final_error_rad"])


def _mm(e: dict | None) -> float:
    return math.nan if e is None else 1000.0 * e["object_final_error_m"]


def _stats(values: list[float]) -> str:
    v = [x for x in values if not math.isnan(x)]
    if not v:
        return "-"
    return f"median {statistics.median(v):5.2f} max {max(v):5.2f}"


def print_runs(name: str, results: list[Result], speed: str = "max") -> None:
    print(f"\n{name} plan, closed loop, --speed {speed} ({len(results)} seeds): object error")
    for r in results:
        if r.after is None:
            print(f"  {r.label}: {r.state} ({r.ended})")
            continue
        hb = sum(x > 1 for x in r.honesty_before)
        ha = sum(x > 1 for x in r.honesty_after)
        print(
            f"  {r.label}: before the settle {_deg(r.before):5.2f} deg {_mm(r.before):5.1f} mm"
            f" -> after {_deg(r.after):5.2f} deg {_mm(r.after):5.1f} mm; disc honesty "
            f"max {max(r.honesty_before):.2f} -> {max(r.honesty_after):.2f} "
            f"(violations {hb} -> {ha}); along-edge offsets "
            f"{', '.join(f'{v:+.1f}' for v in r.along_mm)} mm; wall {r.wall_s:.0f} s"
        )
        print(f"      {r.ended}")
    done = [r for r in results if r.after is not None]
    if not done:
        return
    within = sum(_deg(r.after) <= 3.0 and _mm(r.after) <= 30.0 for r in done)
    print(
        f"  before: deg {_stats([_deg(r.before) for r in done])}, "
        f"mm {_stats([_mm(r.before) for r in done])}"
    )
    print(
        f"  after:  deg {_stats([_deg(r.after) for r in done])}, "
        f"mm {_stats([_mm(r.after) for r in done])}; within 3 cm and 3 deg: {within}/{len(done)}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plans", nargs="*", default=["lab", "open", "corridor"])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--corridor-seeds", type=int, default=2)
    ap.add_argument("--frictions", type=float, nargs="+", default=list(FRICTIONS))
    ap.add_argument("--no-replay", action="store_true")
    ap.add_argument("--real-time", action="store_true", help="one more lab run at --speed 1")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        runs_dir = Path(tmp)
        for name in args.plans:
            path = EXAMPLES / f"{name}.yaml"
            plan = load_plan(path)
            seeds = args.corridor_seeds if name == "corridor" else args.seeds
            results = []
            for seed in range(seeds):
                say(f"{name} seed {seed}: running")
                r = run_probed(path, seed=seed, speed=None, runs_dir=runs_dir, label=f"seed {seed}")
                say(f"{name} seed {seed}: {r.state}, {_deg(r.after):.2f} deg, {r.wall_s:.0f} s")
                results.append(r)
            print_runs(name, results)
            truths = [r.pre_grasp for r in results if r.pre_grasp is not None]
            if args.no_replay or not truths:
                continue
            print(
                f"  the final grasp replayed from the {len(truths)} pre-grasp truths, by friction:"
            )
            for mu in args.frictions:
                reps = [replay(plan, t.object_pose, mu, runs_dir) for t in truths]
                print(
                    f"    robot-object mu {mu:4.2f}: before the settle deg "
                    f"{_stats([_deg(r.before) for r in reps])} -> after deg "
                    f"{_stats([_deg(r.after) for r in reps])}, mm "
                    f"{_stats([_mm(r.after) for r in reps])}",
                    flush=True,
                )
        if args.real_time:
            say("lab seed 0 at --speed 1: running (real time)")
            r = run_probed(
                EXAMPLES / "lab.yaml", seed=0, speed=1.0, runs_dir=runs_dir, label="seed 0"
            )
            print_runs("lab", [r], speed="1 (real time)")


if __name__ == "__main__":
    main()
