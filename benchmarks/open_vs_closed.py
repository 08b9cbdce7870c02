"""The paper's experiment (Sec. V) as a picture: final object error and whether the guarantee
held, open loop against closed loop, against the length of the object's path.

The scene family: the `lab` scene (plans/scenes/lab.yaml, its three simulated overhead cameras
plans/rigs/lab.yaml) with the goal moved along the shipped 13 m lab plan's path, so that the
object travels about L m (planned by `plans.planner.make_plan`, seed 0; the 13 m one is the
shipped plan). Each plan is run on three simulated Scouts as fast as the simulator goes:

* open loop: odometry only, `--no-guarantee` so that it drives every step (the discs outgrow
  the slack: the steps taken uncertified are what `guarantee_held = false` counts), and the
  fleet's hard cap on the disc radius raised from 0.1 m to OPEN_HARD_CAP_M: with the default
  cap even a 1 m open-loop run pauses after a few steps, and would give no final error;
* closed loop: the IR-LED localizer over the simulated cameras, the guarantee enforced.

For each (length, seed, loop): the object's final error (the simulator's ground truth against
the plan's goal) and whether the guarantee held at every executed step. The odometry errors are
the simulator's own (drivers/sim), not tuned to the paper's. Prints a table and writes the
picture (default docs/open_vs_closed.png).

Run: .venv/bin/python benchmarks/open_vs_closed.py [--lengths 1,4,8,13] [--seeds 1,2] [--png OUT]
(the default, 4 lengths x 2 seeds x 2 loops = 16 runs, takes several minutes on a loaded machine)
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from plans.plan import load_plan, object_path, save_plan  # noqa: E402
from plans.planner import make_plan  # noqa: E402
from runtime.config import default_fleet  # noqa: E402
from runtime.records import drawing, palette  # noqa: E402
from runtime.session import RunRequest, SimSettings, run_plan  # noqa: E402

LAB_PLAN = ROOT / "plans" / "examples" / "lab.yaml"
LOOPS = ("open", "closed")
OPEN_HARD_CAP_M = 100.0
COLORS = {"open": palette.bgr(palette.PROBLEM), "closed": palette.bgr(palette.ROBOTS[0])}


def plan_of_length(length_m: float, folder: Path) -> Path:
    """A lab plan whose object travels about `length_m` (the shipped one when it is as long)."""
    lab = load_plan(LAB_PLAN)
    path = object_path(lab)
    if length_m >= path.length_m - 0.5:
        return LAB_PLAN
    ts = np.linspace(0.0, 1.0, 2001)
    poses = np.array([path.pose(t) for t in ts])
    travelled = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poses[:, :2], axis=0).T))])
    goal = tuple(float(v) for v in poses[int(np.searchsorted(travelled, length_m))])
    scene = dataclasses.replace(lab.scene, goal=goal, name=lab.scene.name)
    plan, _ = make_plan(scene, seed=0)
    out = folder / f"lab-{length_m:g}m.yaml"
    save_plan(plan, out)
    return out


def run_once(plan_path: Path, loop: str, seed: int, runs: Path) -> dict:
    fleet = default_fleet()
    if loop == "open":
        gating = dataclasses.replace(fleet.gating, hard_cap_m=OPEN_HARD_CAP_M)
        fleet = dataclasses.replace(fleet, gating=gating)
    outcome = run_plan(
        RunRequest(
            plan_path,
            fleet=fleet,
            sim=SimSettings(speed=None, speed_given=True, seed=seed),
            runs_dir=runs,
            closed_loop=loop == "closed",
            no_guarantee=loop == "open",
        )
    )
    s = outcome.summary
    sim = s.get("sim") or {}
    return {
        "state": s["state"],
        "steps": f"{s['steps_done']}/{s['steps']}",
        "error_m": float(sim.get("object_final_error_m", math.nan)),
        "held": bool(s.get("guarantee_held")),
    }


def draw(results: list[dict], out: Path) -> None:
    """Final object error (log scale) against path length; a filled marker: guarantee held."""
    w, h, left, top, bottom, right = 1040, 560, 80, 56, 60, 320
    img = np.full((h, w, 3), 255, np.uint8)
    errors = [r["error_m"] for r in results if math.isfinite(r["error_m"]) and r["error_m"] > 0]
    lo = 10 ** math.floor(math.log10(min(errors))) if errors else 1e-3
    hi = 10 ** math.ceil(math.log10(max(errors))) if errors else 1.0
    hi = max(hi, 10 * lo)
    xmax = max(16.0, max(r["length_m"] for r in results) + 1)

    def px(x: float, y: float) -> tuple[int, int]:
        col = left + x / xmax * (w - left - right)
        frac = (math.log10(max(y, lo)) - math.log10(lo)) / (math.log10(hi) - math.log10(lo))
        return int(col), int(h - bottom - frac * (h - top - bottom))

    ink, font = drawing.BLACK, cv2.FONT_HERSHEY_SIMPLEX
    cv2.rectangle(img, px(0, hi), px(xmax, lo), (90, 90, 90), 1)
    for x in range(0, int(xmax) + 1, 2):
        c, r = px(x, lo)
        cv2.line(img, (c, r), (c, r + 5), ink, 1)
        cv2.putText(img, f"{x}", (c - 6, r + 22), font, 0.45, ink, 1, cv2.LINE_AA)
    for e in range(int(math.log10(lo)), int(math.log10(hi)) + 1):
        c, r = px(0, 10.0**e)
        cv2.line(img, (c - 5, r), (px(xmax, lo)[0], r), (230, 230, 230), 1)
        cv2.putText(img, f"{10.0**e:g}", (c - 60, r + 5), font, 0.45, ink, 1, cv2.LINE_AA)
    cv2.putText(img, "object path length (m)", (w - right - 190, h - 14), font, 0.5, ink, 1)
    cv2.putText(img, "final object error (m)", (8, top - 14), font, 0.5, ink, 1)
    title = "open loop (odometry only, --no-guarantee) vs closed loop (IR-LED fixes), lab scene"
    cv2.putText(img, title, (left, 28), font, 0.55, ink, 1, cv2.LINE_AA)
    for r in results:
        c = COLORS[r["loop"]]
        x = r["length_m"] + (0.15 if r["loop"] == "closed" else -0.15)
        if not math.isfinite(r["error_m"]):  # no final error: the run failed or paused
            cx, cy = px(x, hi)
            cv2.drawMarker(img, (cx, cy + 10), c, cv2.MARKER_TILTED_CROSS, 16, 2, cv2.LINE_AA)
            continue
        cv2.circle(img, px(x, r["error_m"]), 7, c, -1 if r["held"] else 2, cv2.LINE_AA)
    legend = [
        ("closed loop", COLORS["closed"], True),
        ("open loop", COLORS["open"], True),
        ("filled: guarantee held", ink, True),
        ("ring: steps taken uncertified", ink, False),
        ("x at the top: stopped short (robot fault)", ink, None),
    ]
    for k, (text, c, fill) in enumerate(legend):
        y = top + 20 + 26 * k
        if fill is None:
            cv2.drawMarker(img, (w - right + 24, y - 5), c, cv2.MARKER_TILTED_CROSS, 14, 2)
        else:
            cv2.circle(img, (w - right + 24, y - 5), 7, c, -1 if fill else 2, cv2.LINE_AA)
        cv2.putText(img, text, (w - right + 40, y), font, 0.45, ink, 1, cv2.LINE_AA)
    ok, buf = cv2.imencode(".png", img)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(buf.tobytes())


def read_table(path: Path) -> list[dict]:
    """The rows of a table printed by `main` (other lines are skipped)."""
    rows = []
    for line in path.read_text().splitlines():
        f = line.split()
        if len(f) == 7 and f[1] in LOOPS and f[6] in ("True", "False"):
            rows.append(
                {
                    "length_m": float(f[0]),
                    "loop": f[1],
                    "seed": int(f[2]),
                    "state": f[3],
                    "error_m": float(f[5]),
                    "held": f[6] == "True",
                }
            )
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--lengths", default="1,4,8,13", help="path lengths in m (comma separated)")
    ap.add_argument("--seeds", default="1,2", help="odometry error seeds (comma separated)")
    ap.add_argument("--png", default=str(ROOT / "docs" / "open_vs_closed.png"))
    ap.add_argument(
        "--replot",
        metavar="TABLE",
        help="only draw the picture from a table this script printed (a sweep cut short)",
    )
    args = ap.parse_args()
    if args.replot:
        draw(read_table(Path(args.replot)), Path(args.png))
        print(f"wrote {args.png}")
        return 0
    lengths = [float(v) for v in args.lengths.split(",")]
    seeds = [int(v) for v in args.seeds.split(",")]
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        print(
            f"{'length':>7} {'loop':>6} {'seed':>4}  {'state':<10} {'steps':>7} "
            f"{'error (m)':>10}  guarantee held",
            flush=True,
        )
        plans = {}
        for seed in seeds:  # every length with one seed before the next seed
            for length in lengths:
                if length not in plans:
                    plan_path = plan_of_length(length, folder)
                    plans[length] = (plan_path, object_path(load_plan(plan_path)).length_m)
                plan_path, real = plans[length]
                for loop in LOOPS:
                    r = run_once(plan_path, loop, seed, folder / "runs")
                    r.update(length_m=real, loop=loop, seed=seed)
                    results.append(r)
                    print(
                        f"{real:7.2f} {loop:>6} {seed:4d}  {r['state']:<10} {r['steps']:>7} "
                        f"{r['error_m']:10.4f}  {r['held']}",
                        flush=True,
                    )
                    draw(results, Path(args.png))  # after every run: a cut-short sweep still shows
    print(f"wrote {args.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
