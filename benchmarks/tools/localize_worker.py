"""One tree's localizer, timed on frame sets from a file: the worker of `benchmarks/localize.py
--speed` (in tools/, so that `make bench` does not run it bare).

Run as `python localize_worker.py TREE FRAMES.npz SEED` (TREE: a checkout of the project, the
current one or an old commit unpacked by `git archive`). It imports the localizer from TREE,
builds the lab rig as `localize.py`'s "declared" case does (each camera file stating its own
calibration error for SEED), then for every line `round` on stdin localizes every frame set
(`REPEAT` times, the least thread CPU time kept) and prints one JSON line: the CPU time per set
(s), that of its blob detection alone (`detect_blobs_in`, the localizer's first step), and the
fixes of every set (robot -> x, y, heading, bound). It exits on end of input.

With `--instructions` (run under `valgrind --tool=callgrind --instr-atstart=no`) it localizes
every set once untimed, then once more with callgrind's instrumentation on (`callgrind_control
-i on/off`), and exits: callgrind's totals are then the instructions of that one pass, which a
loaded machine does not change.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

#: timings per frame set in a round (the least is kept: a scheduler's interruption is not work)
REPEAT = 3


def main() -> int:
    tree, frames_file, seed = Path(sys.argv[1]).resolve(), sys.argv[2], int(sys.argv[3])
    sys.path.insert(0, str(tree))
    import cv2
    import numpy as np

    from calibration.rig import load_rig
    from drivers.camera.frame import Frame
    from drivers.sim.calibrated_rig import calibrated_rig
    from drivers.sim.ir_camera import DEFAULT_CALIBRATION_ERROR
    from runtime.localization.blobs import detect_blobs_in
    from runtime.localization.led_localizer import localize_frame_set

    cv2.setNumThreads(1)  # one core, as the target says
    rig = calibrated_rig(
        load_rig(tree / "plans" / "rigs" / "lab.yaml"), seed, DEFAULT_CALIBRATION_ERROR
    )
    data = np.load(frames_file)
    ids = [c.id for c in rig.cameras]
    n_sets = len(data.files) // len(ids)
    sets = [{cid: Frame(cid, 10.0, data[f"{k}/{cid}"]) for cid in ids} for k in range(n_sets)]
    if "--instructions" in sys.argv:
        return count_instructions(rig, sets, localize_frame_set)
    for line in sys.stdin:
        if line.strip() != "round":
            continue
        cpu, blob_cpu, fixes = [], [], []
        for frames in sets:
            best = best_blobs = float("inf")
            images = [f.image for f in frames.values()]
            for _ in range(REPEAT):
                c0 = time.thread_time()
                result = localize_frame_set(rig, frames)
                c1 = time.thread_time()
                detect_blobs_in(images)
                best = min(best, c1 - c0)
                best_blobs = min(best_blobs, time.thread_time() - c1)
            cpu.append(best)
            blob_cpu.append(best_blobs)
            fixes.append(
                {r: [f.x_m, f.y_m, f.heading_rad, f.bound_m] for r, f in result.fixes.items()}
            )
        print(json.dumps({"cpu_s": cpu, "blobs_cpu_s": blob_cpu, "fixes": fixes}), flush=True)
    return 0


def count_instructions(rig, sets, localize_frame_set) -> int:
    """One instrumented pass over the sets (after an untimed one: caches filled, code compiled)."""
    import gc
    import os
    import subprocess

    for frames in sets:
        localize_frame_set(rig, frames)
    gc.collect()
    gc.disable()  # a collection would count towards whichever set it fell in

    def instrument(state: str) -> None:
        subprocess.run(["callgrind_control", "-i", state, str(os.getpid())], check=True)

    instrument("on")
    for frames in sets:
        localize_frame_set(rig, frames)
    instrument("off")
    return 0


if __name__ == "__main__":
    sys.exit(main())
