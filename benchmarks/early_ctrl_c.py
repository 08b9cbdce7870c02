"""An early Ctrl-C on `micad run`, on the wire: how each run ends.

    .venv/bin/python benchmarks/early_ctrl_c.py [--count 40] [--seed 0] [--from 0.2] [--to 8]

`micad sim plans/scenes/open.yaml --cameras ... --write-rig` serves three simulated Scouts on
TCP and the rig's cameras as MJPEG (tests/tools/wire_sim.py); `micad run
plans/examples/open.yaml --fleet F --rig R` starts in a process group of its own, SIGINT
inherited as default and core files allowed, and a Ctrl-C (SIGINT to its process group) comes
at a random delay in [--from, --to] s (seeded), most of them (LATE_SHARE) in the second half,
where the pre-flight and the placement fixes read the cameras. Expected: exit 130 every time.

Per run it prints the delay, the exit status, the seconds to exit and whether the run folder
existed; a run killed by a signal (SIGABRT: a native thread at interpreter exit) keeps its
folder, stderr and core, and the native and Python backtraces of every thread when gdb is
there; a run still going IGNORED_S after its Ctrl-C is a lost Ctrl-C: its Python stacks are
dumped (gdb) and it is killed. The simulator is restarted after a run that got as far as its
run folder (its robots may have moved). Rare failures need many runs: one in about 36 before
the fixes of video_source.py (reader waited on its own event, not Thread.join).
"""

from __future__ import annotations

import argparse
import collections
import math
import os
import random
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.tools.wire_sim import IDS, WireLab, micad_command  # noqa: E402

PLAN = ROOT / "plans" / "examples" / "open.yaml"
#: Share of the delays drawn from the second half of [--from, --to].
LATE_SHARE = 0.7
#: A run still going this long after its Ctrl-C ignored it (s).
IGNORED_S = 60.0
GDB = shutil.which("gdb")


def _own_group_with_cores() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    os.setpgrp()
    resource.setrlimit(resource.RLIMIT_CORE, (resource.RLIM_INFINITY, resource.RLIM_INFINITY))


def _gdb(args: list[str], out: Path) -> None:
    if GDB is None:
        return
    cmd = [GDB, "-batch", "-iex", "add-auto-load-safe-path /", *args]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    out.write_text(done.stdout + done.stderr)


def one_run(lab: WireLab, delay_s: float, folder: Path) -> dict:
    """`micad run` on `lab`, SIGINT to its group after `delay_s`: what became of it."""
    folder.mkdir(parents=True)
    t0 = time.monotonic()
    proc = subprocess.Popen(
        [*micad_command(), *lab.run_args(PLAN, folder / "runs")],
        cwd=folder,  # where a core file lands
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_own_group_with_cores,
    )
    try:
        proc.wait(delay_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGINT)
    ignored = False
    try:
        out, err = proc.communicate(timeout=IGNORED_S)
    except subprocess.TimeoutExpired:
        ignored = True
        _gdb(["-p", str(proc.pid), "-ex", "thread apply all py-bt"], folder / "stacks.txt")
        proc.kill()
        out, err = proc.communicate()
    runs = folder / "runs"
    result = {
        "delay_s": round(delay_s, 2),
        "exit": proc.returncode,
        "exit_s": round(time.monotonic() - t0, 1),
        "run_folder": runs.exists() and any(runs.iterdir()),
        "ignored": ignored,
    }
    if proc.returncode == 130 and not ignored:
        shutil.rmtree(folder)
        return result
    (folder / "stdout.txt").write_text(out)
    (folder / "stderr.txt").write_text(err)
    for core in folder.glob("core*"):
        bt = ["-ex", "thread apply all bt", "-ex", "thread apply all py-bt"]
        _gdb([*bt, sys.executable, str(core)], folder / "backtrace.txt")
    result["kept"] = str(folder)
    return result


def _moved(before: dict, after: dict) -> bool:
    return any(math.dist(before[k][:2], after[k][:2]) > 0.002 for k in (*IDS, "object"))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--count", type=int, default=40)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--from", dest="lo", type=float, default=0.2, metavar="S")
    p.add_argument("--to", dest="hi", type=float, default=8.0, metavar="S")
    p.add_argument("--keep", type=Path, default=None, help="where a new folder keeps failed runs")
    args = p.parse_args()
    rng = random.Random(args.seed)
    if args.keep is not None:
        args.keep.mkdir(parents=True, exist_ok=True)
    keep = Path(tempfile.mkdtemp(prefix="early-ctrl-c-", dir=args.keep))
    exits: collections.Counter = collections.Counter()
    lab = None
    try:
        for k in range(args.count):
            if lab is None:
                lab = WireLab(keep / f"lab-{k}").__enter__()
            before = lab.fresh_truth()
            late = rng.random() < LATE_SHARE
            delay = rng.uniform((args.lo + args.hi) / 2 if late else args.lo, args.hi)
            result = one_run(lab, delay, keep / f"run-{k}")
            exits["ignored" if result["ignored"] else result["exit"]] += 1
            print(k, " ".join(f"{key}={value}" for key, value in result.items()), flush=True)
            if result["run_folder"] or _moved(before, lab.fresh_truth()):
                lab.__exit__()
                lab = None
    finally:
        if lab is not None:
            lab.__exit__()
    print(f"{args.count} runs, Ctrl-C at {args.lo:g}-{args.hi:g} s: exits {dict(exits)}; {keep}")
    return 0 if set(exits) <= {130} else 1


if __name__ == "__main__":
    sys.exit(main())
