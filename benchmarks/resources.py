"""Resources of closed-loop runs in simulation: memory over runs in one process, run-folder size
per minute of run, and a seed sweep.

    .venv/bin/python benchmarks/resources.py memory [--plan lab] [--runs N] [--types]
    .venv/bin/python benchmarks/resources.py folder [--plan open] [--seeds 0 1 2] [--speed 1]
    .venv/bin/python benchmarks/resources.py sweep [--open N] [--lab M] [--first F]

Every run is `runtime.session.run_plan` of a closed-loop `RunRequest` at `speed=None` with seed
s (what `micad run PLAN --speed max --seed s` does), in a temporary runs folder.

* memory: the process's RSS after each of N consecutive runs (gc collected), and the growth
  after the first (warm-up) run; with --types, the Python object types whose count or numpy
  bytes grew most since the previous run.
* folder: per run, the run folder's size (all of it: frames, recording, journal, rig) and per
  part, over the run's duration, in MB per minute. A run folder's bytes come per frame set
  (per fix asked), not per second: at --speed max the run takes less time than at real time
  (`--speed 1`), and its MB per minute overstate a real run's.
* sweep: open plan seeds F..F+N-1 and lab plan seeds F..F+M-1 (F: --first, default 0): each completes, or pauses safely
  with a reason (printed). The sweep's size is an option: a loaded machine fits only a few.
"""

from __future__ import annotations

import argparse
import collections
import gc
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from runtime.session import RunRequest, SimSettings, run_plan  # noqa: E402

PLANS = {"open": ROOT / "plans/examples/open.yaml", "lab": ROOT / "plans/examples/lab.yaml"}


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def run(plan: str, seed: int, runs_dir: Path, speed: float | None = None):
    request = RunRequest(
        plan_path=PLANS[plan],
        closed_loop=True,
        runs_dir=runs_dir,
        sim=SimSettings(speed=speed, seed=seed),
    )
    return run_plan(request)


def census() -> collections.Counter:
    """Objects per type of everything the gc tracks (numpy arrays are not tracked: their
    holders are)."""
    return collections.Counter(type(o).__qualname__ for o in gc.get_objects())


def memory(args) -> None:
    sizes = []
    before = census() if args.types else None
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.runs):
            t0 = time.monotonic()
            out = run(args.plan, i, Path(tmp))
            gc.collect()
            sizes.append(rss_mb())
            print(
                f"run {i}: {out.result.state}, {out.result.fixes['accepted']} fixes, "
                f"RSS {sizes[-1]:.0f} MB ({time.monotonic() - t0:.0f} s)",
                flush=True,
            )
            if before is not None:
                after = census()
                print("   objects grown:", (after - before).most_common(8), flush=True)
                before = after
    if len(sizes) > 1:
        print(
            f"{args.plan} x{args.runs}: RSS {' '.join(f'{s:.0f}' for s in sizes)} MB; "
            f"growth after warm-up {sizes[-1] - sizes[0]:+.1f} MB "
            f"(max {max(sizes[1:]) - sizes[0]:+.1f})"
        )


def folder_mb(path: Path) -> float:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) / 1e6


def folder(args) -> None:
    rates = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in args.seeds:
            out = run(args.plan, seed, Path(tmp), args.speed)
            d = Path(out.run_dir)
            minutes = out.summary["duration_s"] / 60.0
            parts = {
                p.name: folder_mb(p) if p.is_dir() else p.stat().st_size / 1e6 for p in d.iterdir()
            }
            total = folder_mb(d)
            rates.append(total / minutes)
            detail = ", ".join(f"{k} {v:.1f}" for k, v in sorted(parts.items()))
            print(
                f"{args.plan} seed {seed}: {out.result.state}, {minutes * 60:.0f} s of run, "
                f"{total:.1f} MB = {rates[-1]:.1f} MB/min ({detail} MB)",
                flush=True,
            )
    rates.sort()
    print(f"median {rates[len(rates) // 2]:.1f} MB/min over {len(rates)} runs")


def sweep(args) -> None:
    pauses = []
    n = 0
    with tempfile.TemporaryDirectory() as tmp:
        for plan, count in (("open", args.open), ("lab", args.lab)):
            for seed in range(args.first, args.first + count):
                out = run(plan, seed, Path(tmp))
                n += 1
                line = f"{plan} seed {seed}: {out.result.state}"
                if out.result.state != "completed":
                    line += f" — {out.result.reason}"
                    pauses.append(line)
                print(line, flush=True)
    print(f"{n} runs, {n - len(pauses)} completed, {len(pauses)} paused/failed")
    for line in pauses:
        print("  ", line)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    m = sub.add_parser("memory")
    m.add_argument("--plan", choices=sorted(PLANS), default="lab")
    m.add_argument("--runs", type=int, default=5)
    m.add_argument("--types", action="store_true")
    f = sub.add_parser("folder")
    f.add_argument("--plan", choices=sorted(PLANS), default="open")
    f.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    f.add_argument(
        "--speed", type=float, default=None, help="simulated s per wall s (default: max)"
    )
    s = sub.add_parser("sweep")
    s.add_argument("--open", type=int, default=50)
    s.add_argument("--lab", type=int, default=10)
    s.add_argument("--first", type=int, default=0, help="the sweep's first seed")
    args = ap.parse_args()
    {"memory": memory, "folder": folder, "sweep": sweep}[args.what](args)


if __name__ == "__main__":
    main()
