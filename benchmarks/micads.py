"""Time to compute the MICaDs (triple choice included) per example scene, beside the paper.

Prints the median of 5 runs per scene and the ratio to the paper's 2.02 s (500 MHz Celeron).
Run: .venv/bin/python benchmarks/micads.py
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

from plans.micad import scene_micads
from plans.scene import load_scene

PAPER_S = 2.02
SCENES = Path(__file__).resolve().parents[1] / "plans" / "scenes"
RUNS = 5


def main() -> None:
    print(
        f"{'scene':<10} {'edges':<10} {'radius_m':>9} {'method':<15} {'median_s':>9} {'paper_s':>8} {'speed-up':>9}"
    )
    for path in sorted(SCENES.glob("*.yaml")):
        scene = load_scene(path)
        scene_micads(scene)  # warm-up (imports, caches)
        times = []
        for _ in range(RUNS):
            t0 = time.perf_counter()
            m = scene_micads(scene)
            times.append(time.perf_counter() - t0)
        med = statistics.median(times)
        print(
            f"{scene.name:<10} {str(list(m.edges)):<10} {m.radius_m:>9.5f} {m.method:<15} {med:>9.4f} "
            f"{PAPER_S:>8.2f} {PAPER_S / med:>8.0f}x"
        )


if __name__ == "__main__":
    main()
