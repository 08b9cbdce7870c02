"""Certificate speed: `micad verify` end to end (a fresh process: imports, plan loading, the
judge on every step) for each example plan, median of several runs, beside the baseline of
23 s for lab on 2 cores (uniform 0.5 degree slices, before adaptive slices and vectorised
shapely); also the in-process time with one worker, the judge's proof of the plan's declared
discs alone (plans/disc_proof.py). There is no cached re-check: no file on disk stands in for
the judge.

`--compare [REV]` (default baseline 1292010, before the disc proof) runs `micad verify` of each
plan with the code of commit REV and with the working tree side by side, alternating, median of
`--runs` rounds each, and prints both, the ratio and whether they agree.

Run: .venv/bin/python benchmarks/verify.py [--runs N] [--jobs N] [--plans lab corridor open]
         [--compare [REV]]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from plans.disc_proof import declared_discs_problem
from plans.plan import load_plan
from plans.verify import verify_plan

sys.path.insert(0, str(Path(__file__).resolve().parent))
from baseline_code import checkout, run_python  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "plans" / "examples"
BASELINE_S = {"lab": 23.0}  # micad verify, 2 cores, judge slicing every 0.5 degree
BASELINE_REV = "1292010"


def cli_seconds(plan: Path, jobs: int) -> tuple[float, str]:
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "runtime.cli", "verify", str(plan), "--json", "--jobs", str(jobs)],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    elapsed = time.perf_counter() - t0
    if proc.returncode not in (0, 1):
        raise SystemExit(f"micad verify {plan} failed: {proc.stderr.strip()}")
    return elapsed, proc.stdout.strip()


def compare(rev: str, names: list[str], runs: int, jobs: int) -> None:
    """`micad verify` with the code of commit rev and the working tree, alternating."""
    with checkout(rev) as old:
        trees = {"old": old, "new": ROOT}
        for name in names:
            plan = f"plans/examples/{name}.yaml"
            args = ["-m", "runtime.cli", "verify", plan, "--json", "--jobs", str(jobs)]
            times: dict[str, list[float]] = {"old": [], "new": []}
            answers: dict[str, set[str]] = {"old": set(), "new": set()}
            for i in range(runs):
                for label, tree in trees.items():
                    t0 = time.perf_counter()
                    proc = run_python(tree, args)
                    times[label].append(time.perf_counter() - t0)
                    if proc.returncode not in (0, 1):
                        raise SystemExit(f"{label} micad verify {plan}: {proc.stderr.strip()}")
                    answers[label].add(proc.stdout.strip())
                print(
                    f"  {name} round {i + 1}: {times['old'][-1]:.2f} / {times['new'][-1]:.2f} s",
                    file=sys.stderr,
                )
            o, n = statistics.median(times["old"]), statistics.median(times["new"])
            same = len(answers["old"]) == 1 and answers["old"] == answers["new"]
            print(
                f"== {name}: micad verify --jobs {jobs}, median of {runs}: old ({rev}) {o:.2f} s, "
                f"new {n:.2f} s, ratio old / new {o / n:.2f}; answers "
                f"{'identical' if same else 'DIFFERENT'}: {sorted(answers['new'])[0][:90]}"
            )


def disc_proof_seconds(plan, runs: int) -> float:
    """Median time (s) of the judge's proof of the plan's declared discs."""
    v, rho = plan.scene.object.array(), plan.scene.robot_radius_m
    out = []
    for _ in range(runs):
        t0 = time.perf_counter()
        declared_discs_problem(v, rho, plan.micads.centers, plan.micads.radius_m)
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--plans", nargs="+", default=["lab", "corridor", "open"])
    ap.add_argument("--compare", nargs="?", const=BASELINE_REV, default=None, metavar="REV")
    args = ap.parse_args()
    print(f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} (other work slows this)")
    if args.compare:
        compare(args.compare, args.plans, args.runs, args.jobs)
        return
    for name in args.plans:
        path = EXAMPLES / f"{name}.yaml"
        plan = load_plan(path)
        cli = []
        for i in range(args.runs):
            s, out = cli_seconds(path, args.jobs)
            cli.append(s)
            print(f"  {name} run {i + 1}: {s:.2f} s {out}", file=sys.stderr)
        inproc = []
        for _ in range(max(1, args.runs // 2)):
            t0 = time.perf_counter()
            cert = verify_plan(plan, workers=1)
            inproc.append(time.perf_counter() - t0)
        med = statistics.median(cli)
        base = BASELINE_S.get(name)
        ratio = f", {base / med:.1f}x faster than the {base:.0f} s baseline" if base else ""
        print(
            f"== {name}: {len(plan.steps)} steps, "
            f"{'certified' if cert.certified else 'NOT certified: ' + cert.reason}; "
            f"micad verify --jobs {args.jobs}: median {med:.2f} s of {args.runs} "
            f"(min {min(cli):.2f}, max {max(cli):.2f}){ratio}; "
            f"in process, 1 worker: {statistics.median(inproc):.2f} s (the disc proof "
            f"{disc_proof_seconds(plan, args.runs) * 1e3:.0f} ms of it)"
        )


if __name__ == "__main__":
    main()
