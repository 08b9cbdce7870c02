"""How fast the command line starts: wall time of `micad --version`, `micad --help` (every
command's parser) and `micad fleet --help` (one command), median of RUNS runs each.

    python benchmarks/cli_start.py            # goal (issue 10): micad --version <= 0.15 s

The interpreter's own start (`python -c pass`) is printed first: on a loaded machine every
figure grows with it.

Also prints which heavy modules (numpy, scipy, shapely, cv2, rerun, plans.plan) building the
full parser imports; each one listed is a command module that still imports it at module level.
"""

from __future__ import annotations

import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

RUNS = 9
ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("numpy", "scipy", "shapely", "cv2", "rerun", "plans.plan")


def micad() -> list[str]:
    exe = Path(sys.executable).parent / "micad"
    return [str(exe)] if exe.exists() else [shutil.which("micad") or "micad"]


def median_s(args: list[str], command: list[str] | None = None) -> float:
    times = []
    for _ in range(RUNS):
        t0 = time.perf_counter()
        subprocess.run((command or micad()) + args, capture_output=True, check=True, cwd=ROOT)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def heavy_after_full_parser() -> list[str]:
    code = (
        "import sys; from runtime.cli import build_parser; build_parser(); "
        f"print(' '.join(m for m in {HEAVY!r} if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    return out.stdout.split()


def main() -> None:
    base = median_s(["-c", "pass"], [sys.executable])
    print(f"python -c pass       median {base:.3f} s over {RUNS} runs (the interpreter alone)")
    for args in (["--version"], ["fleet", "--help"], ["--help"]):
        print(f"micad {' '.join(args):<14} median {median_s(args):.3f} s over {RUNS} runs")
    heavy = heavy_after_full_parser()
    print("full parser imports: " + (", ".join(heavy) if heavy else "none of " + ", ".join(HEAVY)))


if __name__ == "__main__":
    main()
