"""Planner figures per example scene: median of 5 runs of each phase beside the paper's
(MICaDs 2.02 s, modified object 293.44 s, path 2.71 s, Algorithm 1 23.31 s for 129 steps),
steps, path length, efficiency (paper 0.1014 m/step) and the ratio of steps to the obstacle-free
bound (the steps MaxDelta alone would need, from one more untimed run), and Algorithm 1's
time per step. `--verify` also times the certificate once. `--margins` prints the step counts
of lab, corridor and a hexagon (MICaD radius 0.0124 m, a 7.4 m path) for margins of 2, 5 and
10 mm along each scene's own object path.

`--compare REV` (default baseline 1292010) times the code of commit REV and the working tree
side by side, alternating, in fresh processes on the same machine: Algorithm 1's time per step
on the lab scene (the plan's own object path, median of 3 passes per process) and `micad plan
plans/scenes/lab.yaml -o X` end to end (wall and CPU time of the whole process; and its wall
with --json; before 7eeac9c the plain command also ran the margin table's three extra
Algorithm 1 passes and the obstacle-free bound, which are now asked for with --margins), median of
`--runs` rounds each (and the fastest round of each, which other work on a shared machine
moves least), the ratio old / new, and whether the plans the two write are identical
(every field but planner.created, planner.timings_s and the hash, which covers those). Both
trees' bytecode is written first (baseline_code.compile_tree), as installing them does.

Run: .venv/bin/python benchmarks/plan.py [--runs N] [--verify] [--margins]
         [--compare [REV] [--no-cli]]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import yaml

from plans.margins import TABLE_MARGINS_M, steps_for_margins
from plans.plan import object_path
from plans.planner import make_plan
from plans.scene import load_scene, scene_from_dict
from plans.verify import verify_plan

sys.path.insert(0, str(Path(__file__).resolve().parent))
from baseline_code import checkout, compile_tree, run_python  # noqa: E402

BASELINE_REV = "1292010"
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


#: Run in a fresh process of either tree: Algorithm 1 along the lab plan's own object path, s
#: per push step, wall and CPU (median of 3 passes after one warm-up pass); both trees' names.
ALGORITHM1_SNIPPET = """
import inspect, json, os, statistics, time
try:  # the old tree's name first: the editable install finds the new tree's modules by name
    from plans.stepping import Stepper
except ImportError:
    from plans.algorithm1 import Stepper
assert inspect.getfile(Stepper).startswith(os.getcwd()), inspect.getfile(Stepper)
from plans.planner import make_plan
from plans.plan import object_path
from plans.scene import load_scene
scene = load_scene("plans/scenes/lab.yaml")
plan, _ = make_plan(scene, seed=0)
path = object_path(plan)
def once():
    t0, c0 = time.perf_counter(), time.process_time()
    n = len(Stepper(scene, plan.micads, path, plan.margin_m).run())
    return (time.perf_counter() - t0) / n, (time.process_time() - c0) / n
once()
runs = [once() for _ in range(3)]
print(json.dumps([statistics.median(r[k] for r in runs) for k in (0, 1)]))
"""


def plan_digest(path: Path) -> str:
    """sha256 of a plan file's content without planner.created, planner.timings_s and hash."""
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    data["planner"].pop("created", None)
    data["planner"].pop("timings_s", None)
    data.pop("hash", None)
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


def timed_plan_command(tree: Path, out: Path, *extra: str) -> tuple[float, float]:
    """(wall s, CPU s of the child) of `micad plan plans/scenes/lab.yaml -o out` in `tree`."""
    before = os.times()
    t0 = time.perf_counter()
    args = ["-m", "runtime.cli", "plan", "plans/scenes/lab.yaml", "-o", str(out), *extra]
    proc = run_python(tree, args)
    wall = time.perf_counter() - t0
    after = os.times()
    if proc.returncode != 0:
        raise SystemExit(f"micad plan failed in {tree}: {proc.stderr.strip()[-400:]}")
    cpu = (after.children_user - before.children_user) + (
        after.children_system - before.children_system
    )
    return wall, cpu


def compare(rev: str, runs: int, cli: bool = True) -> None:
    """Old (commit rev) and new code side by side; see the module docstring."""
    print(f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} (other work slows both)")
    figures: dict[str, dict[str, list[float]]] = {
        k: {"a1": [], "a1_cpu": [], "wall": [], "cpu": [], "json": []} for k in ("old", "new")
    }
    digests: dict[str, set[str]] = {"old": set(), "new": set()}
    with checkout(rev) as old, tempfile.TemporaryDirectory() as tmp:
        trees = {"old": old, "new": Path(__file__).resolve().parents[1]}
        for tree in trees.values():
            compile_tree(tree)
        for i in range(runs):
            for label, tree in trees.items():
                proc = run_python(tree, ["-c", ALGORITHM1_SNIPPET])
                if proc.returncode != 0:
                    raise SystemExit(f"{label}: {proc.stderr.strip()[-400:]}")
                wall_s, cpu_s = json.loads(proc.stdout)
                figures[label]["a1"].append(wall_s * 1e3)
                figures[label]["a1_cpu"].append(cpu_s * 1e3)
                if not cli:
                    continue
                out = Path(tmp) / f"{label}-{i}.yaml"
                wall, cpu = timed_plan_command(tree, out)
                figures[label]["wall"].append(wall)
                figures[label]["cpu"].append(cpu)
                digests[label].add(plan_digest(out))
                figures[label]["json"].append(timed_plan_command(tree, out, "--json")[0])
            print(
                f"  round {i + 1}: Algorithm 1 {figures['old']['a1'][-1]:.2f} / "
                f"{figures['new']['a1'][-1]:.2f} ms per step (old / new)",
                file=sys.stderr,
            )
    med = {
        k: {f: statistics.median(v or [math.nan]) for f, v in d.items()} for k, d in figures.items()
    }
    # the fastest round of each: the figure other work on a shared machine moves least
    best = {k: {f: min(v or [math.nan]) for f, v in d.items()} for k, d in figures.items()}
    same = len(digests["old"]) == 1 and digests["old"] == digests["new"]
    print(f"== lab, old = {rev}, new = working tree, median of {runs} rounds")
    for key, name, unit, goal in (
        ("a1", "Algorithm 1 per push step", "ms", "goal <= 3 ms"),
        ("a1_cpu", "  the same, CPU time", "ms", ""),
        ("wall", "micad plan lab, wall", "s", "goal <= 1.0 s"),
        ("cpu", "micad plan lab, CPU", "s", ""),
        ("json", "micad plan lab --json, wall", "s", "(never a margin table or free bound)"),
    ):
        o, n = med["old"][key], med["new"][key]
        print(
            f"   {name:<26} old {o:>7.3f} {unit}  new {n:>7.3f} {unit}  ratio {o / n:.2f}x  "
            f"(fastest: {best['old'][key]:.3f} / {best['new'][key]:.3f})  {goal}"
        )
    if cli:
        print(
            f"   plans written: {'identical' if same else 'DIFFERENT'} (old and new, every round)"
        )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--verify", action="store_true")
    ap.add_argument("--margins", action="store_true")
    ap.add_argument("--compare", nargs="?", const=BASELINE_REV, default=None, metavar="REV")
    ap.add_argument("--no-cli", action="store_true", help="with --compare: Algorithm 1 only")
    args = ap.parse_args()
    if args.compare:
        compare(args.compare, args.runs, cli=not args.no_cli)
        return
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
