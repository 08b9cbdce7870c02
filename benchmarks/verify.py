"""Certificate speed: `micad verify` end to end (a fresh process: imports, plan loading, the
judge on every step) for each example plan, median of several runs, beside the baseline of
23 s for lab on 2 cores (uniform 0.5 degree slices, before adaptive slices and vectorised
shapely); also the in-process time with one worker and a cached re-check.

Run: .venv/bin/python benchmarks/verify.py [--runs N] [--jobs N] [--plans lab corridor open]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from plans.plan import load_plan
from plans.verify import verify_plan, verify_plan_cached

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "plans" / "examples"
BASELINE_S = {"lab": 23.0}  # micad verify, 2 cores, judge slicing every 0.5 degree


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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--plans", nargs="+", default=["lab", "corridor", "open"])
    args = ap.parse_args()
    print(f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} (other work slows this)")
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
        with tempfile.TemporaryDirectory() as cache:
            verify_plan_cached(plan, cache)
            t0 = time.perf_counter()
            verify_plan_cached(plan, cache)
            cached = time.perf_counter() - t0
        med = statistics.median(cli)
        base = BASELINE_S.get(name)
        ratio = f", {base / med:.1f}x faster than the {base:.0f} s baseline" if base else ""
        print(
            f"== {name}: {len(plan.steps)} steps, "
            f"{'certified' if cert.certified else 'NOT certified: ' + cert.reason}; "
            f"micad verify --jobs {args.jobs}: median {med:.2f} s of {args.runs} "
            f"(min {min(cli):.2f}, max {max(cli):.2f}){ratio}; "
            f"in process, 1 worker: {statistics.median(inproc):.2f} s; cached: {cached * 1e3:.1f} ms"
        )


if __name__ == "__main__":
    main()
