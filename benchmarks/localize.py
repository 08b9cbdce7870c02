"""Accuracy, honesty and speed of the IR-LED localizer on simulated frames of the lab rig.

Random frame sets over the whole floor of plans/rigs/lab.yaml: three robots at random poses
(apart, outside the obstacles), rendered by the simulated cameras (drivers.sim.ir_camera:
noise, the lens' distortion, the scene's stray reflections, occlusion by obstacles), localized
by runtime.localization.led_localizer.localize_frame_set, compared with the truth the simulator used.

Three calibrations:
- "exact": the simulated cameras are exactly their files (the files say so: floor rms_m 0), which
  measures the localizer itself;
- "declared": the simulator's default calibration error (1 mm, 0.05 deg per axis, ...), the files
  stating each camera's own size of it on the LED plane (floor rms_m, as calibrating the cameras
  would: drivers/sim/calibrated_rig.py), which is what a simulated run (`micad run`,
  benchmarks/closed_loop.py) sees;
- "perturbed": the same error, the files as shipped (their floor rms_m, a seed-independent
  figure, or none: the localizer then assumes its `unknown_cal_rms_m`).

With several seeds (`--seed 0 1 2 3 4`) each case is also reported over all of them pooled.

Figures: position rms (mm), heading rms (deg), identification rate where >= 4 LEDs of a robot
are seen (by any camera), false fixes (error > 2 cm), bound honesty (share of fixes within their
bound) and median bound / median error, and the time per three-camera 1280x1024 frame set on one
core (thread CPU time and wall time, median over the sets, each set timed `--repeat` times).

Run: .venv/bin/python benchmarks/localize.py [--sets 300] [--bits 8 16] [--seed 0 [1 ...]]

Speed against the code before (`--speed [--against REV] [--sets 40] [--rounds 5]`): the same
8-bit frame sets of the "declared" case, localized by this tree and by commit REV (default
BASELINE, unpacked by `git archive` into a temporary directory), each in its own worker process
(benchmarks/tools/localize_worker.py) on one core, rounds alternating between the two. Printed:
each round's median thread CPU time per frame set, the median over rounds and the ratio; each
set's least time over the rounds (median over the sets: robust to a loaded machine), that of
its blob detection alone and that of the steps after it (the least time less the least blob
detection time: what no faster blob detection can take away); and the largest difference
between the two trees' fixes (position, heading, bound; robots fixed by only one of them are
counted).

With `--instructions` the speed comparison also counts the instructions (callgrind, valgrind
on PATH) of one pass of each tree over the same sets, per frame set: a figure a loaded machine
does not change.

With `--sunlit` the same trees localize the same sets and each set again with a sunlit floor
patch (240x160 px, drivers/sim/sunlit_patch.py) at a random place in every camera's image; printed:
the robots each tree finds, and of those whose LEDs all lie 20 px or more from every patch, how
many it still finds with the patches.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from shapely.geometry import Point, Polygon

ROOT = Path(__file__).resolve().parents[1]
# the project root first: benchmarks/calibration_accuracy.py must not shadow the calibration package
sys.path.insert(0, str(ROOT))

from calibration.rig import load_rig  # noqa: E402
from drivers.camera.frame import Frame  # noqa: E402
from drivers.sim.calibrated_rig import calibrated_rig, camera_errors_m  # noqa: E402
from drivers.sim.ir_camera import (  # noqa: E402
    DEFAULT_CALIBRATION_ERROR,
    IrCameraModel,
    IrCameraParams,
    seeded_strays,
    true_camera,
)
from drivers.sim.sunlit_patch import add_sunlit_patch, distance_to_rect_px  # noqa: E402
from plans.scene import load_scene  # noqa: E402
from runtime.localization.led_localizer import localize_frame_set  # noqa: E402

RIG = ROOT / "plans" / "rigs" / "lab.yaml"
SCENE = ROOT / "plans" / "scenes" / "lab.yaml"
#: a fix farther than this from the truth is a false fix (wrong robot or wrong pose)
FALSE_M = 0.02
#: an LED counts as seen when its image lies this far inside the image border (px)
MARGIN_PX = 6.0
#: the localizer before the speed work, which `--speed` times beside this tree's
BASELINE = "1292010"


def random_poses(rng, scene, ids, robot_radius_m):
    xmin, ymin, xmax, ymax = scene.workspace
    obstacles = [Polygon(o.array()).buffer(robot_radius_m) for o in scene.obstacles]
    poses = {}
    while len(poses) < len(ids):
        x, y = rng.uniform(xmin + 0.25, xmax - 0.25), rng.uniform(ymin + 0.25, ymax - 0.25)
        if any(o.contains(Point(x, y)) for o in obstacles):
            continue
        if all(math.hypot(x - a, y - b) > 2 * robot_radius_m + 0.01 for a, b, _ in poses.values()):
            poses[ids[len(poses)]] = (x, y, rng.uniform(-math.pi, math.pi))
    return poses


def run(rig, scene, models, n_sets, seed, repeat):
    ids = [p.robot_id for p in rig.patterns]
    rng = np.random.default_rng([seed, 7])
    errs, herrs, bounds, leds = [], [], [], []
    seen4 = found4 = false = 0
    cpu, wall = [], []
    for _ in range(n_sets):
        poses = random_poses(rng, scene, ids, scene.robot_radius_m)
        frames = {}
        seen = {rid: set() for rid in ids}
        for cid, model in models.items():
            frames[cid] = Frame(cid, 10.0, model.render(poses, rng))
            v = model.visible_leds(poses)
            k_robot = {}
            for k, rid in enumerate(v["robot"]):
                j = k_robot.setdefault(rid, 0)
                k_robot[rid] = j + 1
                px = v["pixel"][k]
                inside = (
                    MARGIN_PX <= px[0] <= model.width_px - 1 - MARGIN_PX
                    and MARGIN_PX <= px[1] <= model.height_px - 1 - MARGIN_PX
                )
                if inside and not v["hidden"][k]:
                    seen[rid].add(j)
        ts_cpu, ts_wall = [], []
        for _ in range(repeat):
            t0, c0 = time.perf_counter(), time.thread_time()
            result = localize_frame_set(rig, frames)
            ts_cpu.append(time.thread_time() - c0)
            ts_wall.append(time.perf_counter() - t0)
        cpu.append(min(ts_cpu))
        wall.append(min(ts_wall))
        for rid, f in result.fixes.items():
            x, y, th = poses[rid]
            e = math.hypot(f.x_m - x, f.y_m - y)
            if e > FALSE_M:
                false += 1
                continue
            errs.append(e)
            bounds.append(f.bound_m)
            leds.append(f.leds_used)
            herrs.append(abs((f.heading_rad - th + math.pi) % (2 * math.pi) - math.pi))
        for rid in ids:
            if len(seen[rid]) >= 4:
                seen4 += 1
                found4 += rid in result.fixes
    return {
        "errs": np.array(errs),
        "herrs": np.array(herrs),
        "bounds": np.array(bounds),
        "leds": np.array(leds),
        "seen4": seen4,
        "found4": found4,
        "false": false,
        "cpu": cpu,
        "wall": wall,
    }


def pooled(results: list[dict]) -> dict:
    """The figures of several runs (seeds) as one."""
    return {
        k: (
            np.concatenate([r[k] for r in results])
            if isinstance(results[0][k], np.ndarray)
            else sum(r[k] for r in results)
            if isinstance(results[0][k], int)
            else [v for r in results for v in r[k]]
        )
        for k in results[0]
    }


def report(name, r):
    e, b = r["errs"], r["bounds"]
    if len(e) == 0:
        print(f"{name}: no fixes")
        return
    print(
        f"{name:<22} fixes {len(e):>4}  pos rms {1e3 * math.sqrt(np.mean(e**2)):6.3f} mm"
        f" (p99 {1e3 * np.percentile(e, 99):.3f})  heading rms "
        f"{math.degrees(math.sqrt(np.mean(r['herrs'] ** 2))):6.4f} deg  id (>=4 seen) "
        f"{r['found4']}/{r['seen4']} = {100 * r['found4'] / max(r['seen4'], 1):.1f} %  false {r['false']}"
    )
    print(
        f"{'':<22} within bound {100 * np.mean(e <= b):6.2f} %  median bound {1e3 * np.median(b):.3f} mm"
        f"  median error {1e3 * np.median(e):.3f} mm  ratio {np.median(b) / np.median(e):.2f}"
        f"  fixes with 3/4/5+ LEDs {np.sum(r['leds'] == 3)}/{np.sum(r['leds'] == 4)}/{np.sum(r['leds'] >= 5)}"
    )
    print(
        f"{'':<22} time per frame set: median {1e3 * statistics.median(r['cpu']):.2f} ms CPU"
        f" ({1e3 * statistics.median(r['wall']):.2f} ms wall), p90 "
        f"{1e3 * float(np.percentile(r['cpu'], 90)):.2f} ms CPU"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", type=int, default=300, help="frame sets per case (default 300)")
    ap.add_argument("--bits", type=int, nargs="+", default=[8, 16], choices=(8, 16))
    ap.add_argument(
        "--seed", type=int, nargs="+", default=[0], help="seeds (several: also pooled figures)"
    )
    ap.add_argument("--repeat", type=int, default=3, help="timings per frame set (min taken)")
    ap.add_argument(
        "--cases",
        nargs="+",
        default=["exact", "declared", "perturbed"],
        choices=("exact", "declared", "perturbed"),
        help="exact cameras; the simulator's calibration error, declared in the files (floor "
        "rms_m) or not",
    )
    ap.add_argument(
        "--speed", action="store_true", help="time this tree against --against, side by side"
    )
    ap.add_argument("--against", default=BASELINE, metavar="REV", help="the older commit")
    ap.add_argument("--rounds", type=int, default=5, help="--speed: rounds per tree")
    ap.add_argument(
        "--instructions",
        action="store_true",
        help="--speed: also the instructions per frame set of each tree (callgrind)",
    )
    ap.add_argument(
        "--sunlit",
        action="store_true",
        help="--speed on the sets with and without a sunlit floor patch (240x160 px) in each "
        "camera's image: robots found by each tree",
    )
    args = ap.parse_args()
    cv2.setNumThreads(1)  # one core, as the target says
    rig_file = load_rig(RIG)
    scene = load_scene(SCENE)
    if args.speed or args.sunlit:
        speed(rig_file, scene, args)
        return
    print(
        f"rig {RIG.relative_to(ROOT)}: {len(rig_file.cameras)} cameras "
        f"{rig_file.cameras[0].calibration.image_size[0]}x{rig_file.cameras[0].calibration.image_size[1]},"
        f" {len(rig_file.patterns)} robots x {len(rig_file.patterns[0].leds_m)} LEDs; "
        f"{args.sets} random frame sets per case and seed"
    )
    for bits in args.bits:
        for case in args.cases:
            results = [one_case(rig_file, scene, bits, case, seed, args) for seed in args.seed]
            if len(results) > 1:
                report(
                    f"{bits}-bit, {case}, seeds {','.join(map(str, args.seed))}", pooled(results)
                )


def models_of(rig_file, scene, bits: int, case: str, seed: int) -> dict:
    """The simulated cameras of one case: exact, or off by the simulator's calibration error."""
    params = IrCameraParams(bit_depth=bits, seed=seed)
    err_model = None if case == "exact" else DEFAULT_CALIBRATION_ERROR
    strays = seeded_strays(scene, params, np.random.default_rng([seed, 1]))
    models = {}
    for i, cam in enumerate(rig_file.cameras):
        true, crng = true_camera(cam.calibration, err_model, seed, i)
        models[cam.id] = IrCameraModel(true, rig_file, scene, params, strays, crng)
    return models


def speed(rig_file, scene, args) -> None:
    """This tree's localizer and `args.against`'s on the same 8-bit frame sets, side by side."""
    seed = args.seed[0]
    models = models_of(rig_file, scene, 8, "declared", seed)
    ids = [p.robot_id for p in rig_file.patterns]
    rng = np.random.default_rng([seed, 7])
    with tempfile.TemporaryDirectory() as tmp:
        frames = {}
        clear: list[set[str]] = []  # per set: the robots whose LEDs are all >= 20 px off a patch
        for k in range(args.sets):
            poses = random_poses(rng, scene, ids, scene.robot_radius_m)
            frames.update({f"{k}/{cid}": m.render(poses, rng) for cid, m in models.items()})
            if args.sunlit:
                clear.append(add_patches(frames, k, args.sets + k, models, poses, rng))
        np.savez(Path(tmp) / "frames.npz", **frames)
        old = Path(tmp) / "old"
        old.mkdir()
        archive = subprocess.run(
            ["git", "-C", str(ROOT), "archive", args.against], capture_output=True, check=True
        )
        subprocess.run(["tar", "-x", "-C", str(old)], input=archive.stdout, check=True)
        trees = {args.against: old, "this tree": ROOT}
        worker = ROOT / "benchmarks" / "tools" / "localize_worker.py"
        procs = {
            name: subprocess.Popen(
                [sys.executable, str(worker), str(tree), str(Path(tmp) / "frames.npz"), str(seed)],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                text=True,
            )
            for name, tree in trees.items()
        }
        counts = (
            {
                name: instructions(worker, tree, Path(tmp), seed) / args.sets
                for name, tree in trees.items()
            }
            if args.instructions
            else {}
        )
        rounds: dict[str, list[dict]] = {name: [] for name in trees}
        try:
            for r in range(args.rounds):
                order = list(procs) if r % 2 == 0 else list(procs)[::-1]
                for name in order:
                    procs[name].stdin.write("round\n")
                    procs[name].stdin.flush()
                    rounds[name].append(json.loads(procs[name].stdout.readline()))
        finally:
            for p in procs.values():
                p.stdin.close()
                p.wait()
    if args.sunlit:
        print_sunlit(rounds, clear, args)
    else:
        print_speed(rounds, args)
    if counts:
        (old, n_old), (new, n_new) = counts.items()
        print(
            f"  instructions per frame set (callgrind, one pass): {old} {n_old / 1e6:.2f} M, "
            f"{new} {n_new / 1e6:.2f} M; ratio {n_new / n_old:.3f}"
        )


def instructions(worker: Path, tree: Path, tmp: Path, seed: int) -> int:
    """Instructions of one pass of `tree`'s localizer over the frame sets in tmp/frames.npz."""
    if shutil.which("valgrind") is None or shutil.which("callgrind_control") is None:
        sys.exit("localize.py: --instructions needs valgrind and callgrind_control on PATH")
    out = tmp / f"callgrind.{tree.name}.out"
    subprocess.run(
        [
            "valgrind",
            "--tool=callgrind",
            "--instr-atstart=no",
            f"--callgrind-out-file={out}",
            sys.executable,
            str(worker),
            str(tree),
            str(tmp / "frames.npz"),
            str(seed),
            "--instructions",
        ],
        check=True,
        capture_output=True,
    )
    totals = [line for line in out.read_text().splitlines() if line.startswith("totals:")]
    return int(totals[0].split()[1])


#: the sunlit patch (px) and its level over the floor (8-bit counts: bright, or clipped)
PATCH_PX = (240, 160)
PATCH_LEVELS = (90.0, 400.0)
#: LEDs this far from a patch (px) must still be found
PATCH_CLEAR_PX = 20.0


def add_patches(frames: dict, k: int, k_lit: int, models: dict, poses: dict, rng) -> set[str]:
    """Frame set `k` again as set `k_lit`, a sunlit patch at a random place in each camera's
    image; the robots none of whose LEDs lies within PATCH_CLEAR_PX of a patch."""
    near: set[str] = set()
    for cid, m in models.items():
        w, h = PATCH_PX
        rect = (int(rng.integers(0, m.width_px - w)), int(rng.integers(0, m.height_px - h)), w, h)
        level = PATCH_LEVELS[k % len(PATCH_LEVELS)]
        frames[f"{k_lit}/{cid}"] = add_sunlit_patch(frames[f"{k}/{cid}"], rect, level, rng)
        v = m.visible_leds(poses)
        seen = v["in_image"] & ~v["hidden"]
        gap = distance_to_rect_px(v["pixel"], rect)
        near |= {r for r, s, g in zip(v["robot"], seen, gap) if s and g < PATCH_CLEAR_PX}
    return set(poses) - near


def print_sunlit(rounds: dict[str, list[dict]], clear: list[set[str]], args) -> None:
    """Robots found by each tree with and without a sunlit patch in every camera's image."""
    n = args.sets
    print(
        f"{n} frame sets (8-bit, declared calibration, seed {args.seed[0]}), each again with a "
        f"{PATCH_PX[0]}x{PATCH_PX[1]} px sunlit patch at a random place in every camera's image "
        f"(half {PATCH_LEVELS[0]:g} counts over the floor, half clipped)"
    )
    for name, rs in rounds.items():
        fixes = rs[-1]["fixes"]
        clean, lit = fixes[:n], fixes[n:]
        base = sum(len(set(c) & ok) for c, ok in zip(clean, clear))
        kept = sum(len(set(c) & set(f) & ok) for c, f, ok in zip(clean, lit, clear))
        print(
            f"  {name:<10} robots found: {sum(map(len, clean))} without the patch, "
            f"{sum(map(len, lit))} with it; of those >= {PATCH_CLEAR_PX:g} px from every patch "
            f"{kept}/{base}"
        )


def _least_per_set(rounds: list[dict], key: str) -> list[float]:
    """Each frame set's least time `key` (s) over the rounds of one tree."""
    return [min(times) for times in zip(*(r[key] for r in rounds))]


def print_speed(rounds: dict[str, list[dict]], args) -> None:
    """Each round's median CPU time per frame set per tree, the medians, and the fix difference."""
    print(
        f"{args.sets} frame sets (8-bit, 3 cameras 1280x1024, declared calibration, seed "
        f"{args.seed[0]}), {args.rounds} rounds alternating, thread CPU ms per frame set (median "
        f"over the sets; each set the least of 3)"
    )
    names = list(rounds)
    print(f"  {'round':<6}" + "".join(f"{n:>14}" for n in names))
    med = {n: [1e3 * statistics.median(r["cpu_s"]) for r in rounds[n]] for n in names}
    for k in range(args.rounds):
        print(f"  {k:<6}" + "".join(f"{med[n][k]:14.3f}" for n in names))
    m = {n: statistics.median(med[n]) for n in names}
    print(f"  {'median':<6}" + "".join(f"{m[n]:14.3f}" for n in names))
    print(f"  this tree / {names[0]}: {m[names[1]] / m[names[0]]:.3f}")
    # a loaded machine slows whole rounds: each set's least time over the rounds is its cost
    least = {n: _least_per_set(rounds[n], "cpu_s") for n in names}
    blobs = {n: _least_per_set(rounds[n], "blobs_cpu_s") for n in names}
    # what a faster blob detection cannot take away: the steps after it (matching, beacon and
    # overlap checks, fusion, fixes)
    rest = {n: [a - b for a, b in zip(least[n], blobs[n])] for n in names}
    for label, per_set in (
        ("each set's least over the rounds, median over the sets", least),
        ("of which blob detection (detect_blobs_in, the same way)", blobs),
        ("the steps after it (the same, less blob detection)", rest),
    ):
        ms = {n: 1e3 * statistics.median(per_set[n]) for n in names}
        print(
            f"  {label}: "
            + ", ".join(f"{n} {ms[n]:.3f} ms" for n in names)
            + f"; ratio {ms[names[1]] / ms[names[0]]:.3f}"
        )
    a, b = rounds[names[0]][-1]["fixes"], rounds[names[1]][-1]["fixes"]
    pos = head = bound = 0.0
    only = n_fix = 0
    for fa, fb in zip(a, b):
        only += len(set(fa) ^ set(fb))
        for rid in set(fa) & set(fb):
            (xa, ya, ha, ba), (xb, yb, hb, bb) = fa[rid], fb[rid]
            n_fix += 1
            pos = max(pos, math.hypot(xa - xb, ya - yb))
            head = max(head, abs((ha - hb + math.pi) % (2 * math.pi) - math.pi))
            bound = max(bound, abs(ba - bb))
    print(
        f"  fixes: {n_fix} in both, {only} in one only; largest difference: position "
        f"{pos:.3g} m, heading {head:.3g} rad, bound {bound:.3g} m"
    )


def one_case(rig_file, scene, bits: int, case: str, seed: int, args) -> dict:
    """One case's frame sets for `seed`, reported and returned."""
    err_model = None if case == "exact" else DEFAULT_CALIBRATION_ERROR
    models = models_of(rig_file, scene, bits, case, seed)
    # exact and declared: the files state their error (what calibrating the cameras measures)
    rig = rig_file if case == "perturbed" else calibrated_rig(rig_file, seed, err_model)
    if case != "exact":
        print(
            f"{bits}-bit, {case}, seed {seed}: calibration error on the LED plane (rms, mm) "
            + ", ".join(
                f"{k} {1e3 * v:.2f}" for k, v in camera_errors_m(rig_file, seed, err_model).items()
            )
            + "; the files state "
            + ", ".join(
                "none" if v is None else f"{1e3 * v:.2f}"
                for v in ((c.calibration.floor or {}).get("rms_m") for c in rig.cameras)
            )
        )
    r = run(rig, scene, models, args.sets, seed, args.repeat)
    report(f"{bits}-bit, {case}, seed {seed}", r)
    return r


if __name__ == "__main__":
    main()
