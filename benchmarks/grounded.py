"""Operator mistakes against grounded sessions, on the wire: what happened to each.

    .venv/bin/python benchmarks/grounded.py [--count 20] [--seed 0] [--speed 2] [--kinds ...]

Each case starts `micad sim plans/scenes/<scene>.yaml --cameras ... --write-rig` (three
simulated Scouts on TCP, the rig's cameras as MJPEG over HTTP; tests/tools/wire_sim.py) and runs
`micad run plans/examples/open.yaml --fleet F --rig R` in its own process, as an operator does,
after one mistake drawn at random (seeded: the same cases for the same --seed):

* `misplaced`: one robot (scout-2 or scout-3, see JOGGED) jogged 0.08-0.5 m along its heading,
  away from the object (`micad scout jog --forward`), before the run: expected refused before
  anything moved (exit 2, no run folder, every robot where it was);
* `inside`: one robot jogged 0.01-0.04 m the same way (inside the placement tolerance, its disc
  free of the object): expected completed;
* `ctrl-c`: SIGINT 2-40 s into the run, then the printed resume line, verbatim: expected
  completed;
* `outside-stop`: `micad fleet stop FLEET` from another process 2-40 s into the run (repeated
  until the run obeys: a stop between motions stops nothing), then the printed resume line:
  expected completed;
* `wrong-scene`: the open plan against `micad sim` of the lab scene and the rig it wrote
  (`scene: lab`): expected refused before anything moved.

Per case it prints what happened; at the end how many of the cases ended as expected
(refused-before-moving or resumed-to-completion), whether any robot moved on a refusal, and
whether every completed run held the guarantee. A full case takes a whole plan on the wire
(about a minute at --speed 2 on a quiet machine): use --count to fit your time.
"""

from __future__ import annotations

import argparse
import math
import random
import shlex
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.tools.wire_sim import IDS, WireLab, cli, micad_command  # noqa: E402

PLAN = ROOT / "plans" / "examples" / "open.yaml"
KINDS = ("misplaced", "inside", "ctrl-c", "outside-stop", "wrong-scene")
#: How often each kind is drawn (the refusals are quick, the completed runs are not).
WEIGHTS = (5, 3, 5, 5, 2)
#: The robots a misplacement jogs. The simulator starts every robot touching the object,
#: heading +x: scout-2 and scout-3 leave it straight along their headings, but scout-1 stands on
#: the edge parallel to its heading. Driven along it, it slides along the object and presses
#: it; turned in place, the contact drags the object into the other two and their bumpers stay
#: pressed (0x10, 0x01). Either way the pre-flight refuses the run for a pressed bumper.
JOGGED = ("scout-2", "scout-3")
#: A robot "did not move" when the simulator's truth moved less than this (m).
STILL_M = 0.002


@dataclass
class Case:
    kind: str
    detail: str
    outcome: str = ""
    ok: bool = False
    moved_m: float | None = None  # refusals: the largest robot displacement (truth)
    guarantee_held: bool | None = None
    wall_s: float = 0.0


def draw_cases(rng: random.Random, count: int, kinds) -> list[dict]:
    weights = [w for k, w in zip(KINDS, WEIGHTS) if k in kinds]
    chosen = [k for k in KINDS if k in kinds]
    out = []
    for _ in range(count):
        kind = rng.choices(chosen, weights)[0]
        case = {"kind": kind}
        if kind in ("misplaced", "inside"):
            case["robot"] = rng.choice(JOGGED)
        if kind == "misplaced":
            case["distance_m"] = rng.uniform(0.08, 0.5)
        elif kind == "inside":
            case["distance_m"] = rng.uniform(0.01, 0.04)
        elif kind in ("ctrl-c", "outside-stop"):
            case["after_s"] = rng.uniform(2.0, 40.0)
        out.append(case)
    return out


def jog_away(lab: WireLab, rid: str, distance_m: float) -> None:
    """Jog `rid` `distance_m` straight along its heading, forward or backward, whichever leaves
    the object (the direction from the object's centre through the robot): its disc comes free
    of the object at once and ends `distance_m` from where it stood."""
    truth = lab.fresh_truth()
    (x, y, heading_deg), (ox, oy, _) = truth[rid], truth["object"]
    outward = math.atan2(y - oy, x - ox)
    along = math.cos(outward - math.radians(heading_deg))
    if abs(along) < 0.5:
        raise ValueError(f"{rid} cannot leave the object along its heading: see JOGGED")
    left = distance_m
    while left > 1e-3:
        lab.jog(rid, forward_m=math.copysign(min(left, 1.0), along))
        left -= min(left, 1.0)


def refused(lab: WireLab, args: list[str], runs: Path, case: Case) -> None:
    before = lab.fresh_truth()
    done = cli(args)
    after = lab.fresh_truth()
    case.moved_m = max(math.dist(before[r][:2], after[r][:2]) for r in IDS)
    left = list(runs.iterdir()) if runs.exists() else []
    first = (done.stderr.strip().splitlines() or ["?"])[0]
    case.outcome = f"exit {done.returncode}: {first[:150]}"
    case.ok = done.returncode == 2 and not left and case.moved_m < STILL_M


def completed(lab: WireLab, runs: Path, case: Case, stop=None, after_s: float = 0.0) -> None:
    """Run the plan; with `stop` ("ctrl-c" / "outside-stop") cut it short `after_s` in, then
    run the printed resume line, verbatim, until the run completes (at most 3 resumes)."""
    proc = subprocess.Popen(
        [*micad_command(), *lab.run_args(PLAN, runs)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    try:
        out, _ = proc.communicate(timeout=after_s if stop else 900)
    except subprocess.TimeoutExpired:
        if stop == "ctrl-c":
            proc.send_signal(signal.SIGINT)
            out, _ = proc.communicate()
        else:
            out, _ = _press_stop(lab, proc)
    codes = [proc.returncode]
    first = _line(out, "state:")
    while codes[-1] != 0 and len(codes) < 4 and _line(out, "resume:"):
        done = cli(shlex.split(_line(out, "resume:"))[1:])
        codes.append(done.returncode)
        out = done.stdout
    state, guarantee = _line(out, "state:") or "?", _line(out, "guarantee:") or ""
    case.guarantee_held = guarantee.startswith("held")
    case.ok = codes[-1] == 0 and state.startswith("completed") and case.guarantee_held
    cut = "" if len(codes) == 1 else f"first session {first[:90]}; "
    case.outcome = f"exit {codes}: {cut}last {state[:40]}, guarantee {guarantee[:4] or '?'}"


def _press_stop(lab: WireLab, proc: subprocess.Popen):
    """`micad fleet stop` until the run obeys (a stop between two motions stops nothing)."""
    while True:
        lab.fleet_stop()
        try:
            return proc.communicate(timeout=1.0)
        except subprocess.TimeoutExpired:
            continue


def _line(out: str, key: str) -> str | None:
    """The text after `key` on the summary line that starts with it."""
    for line in out.splitlines():
        if line.startswith(key):
            return line[len(key) :].strip()
    return None


def run_case(spec: dict, tmp: Path, speed: float) -> Case:
    kind = spec["kind"]
    detail = ", ".join(
        f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}"
        for k, v in spec.items()
        if k != "kind"
    )
    case = Case(kind, detail)
    t0 = time.perf_counter()
    scene = "lab" if kind == "wrong-scene" else "open"
    runs = tmp / "runs"
    with WireLab(tmp / "lab", scene, speed=speed) as lab:
        if kind in ("misplaced", "inside"):
            jog_away(lab, spec["robot"], spec["distance_m"])
        if kind in ("misplaced", "wrong-scene"):
            refused(lab, lab.run_args(PLAN, runs), runs, case)
        elif kind == "inside":
            completed(lab, runs, case)
        else:
            completed(lab, runs, case, stop=kind, after_s=spec["after_s"])
    case.wall_s = time.perf_counter() - t0
    return case


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--speed", type=float, default=2.0, help="micad sim --speed (default 2)")
    ap.add_argument("--kinds", default=",".join(KINDS), help="which mistakes to draw from")
    args = ap.parse_args()
    kinds = [k for k in args.kinds.split(",") if k]
    specs = draw_cases(random.Random(args.seed), args.count, kinds)
    cases = []
    for i, spec in enumerate(specs):
        with tempfile.TemporaryDirectory(prefix="micad-grounded-") as tmp:
            case = run_case(spec, Path(tmp), args.speed)
        cases.append(case)
        moved = "" if case.moved_m is None else f"; robots moved {1000 * case.moved_m:.1f} mm"
        print(
            f"{i + 1:2d} {case.kind:12s} {case.detail}: {'ok  ' if case.ok else 'FAIL'} "
            f"{case.outcome}{moved} ({case.wall_s:.0f} s)",
            flush=True,
        )
    good = sum(c.ok for c in cases)
    refusals = [c for c in cases if c.moved_m is not None]
    runs = [c for c in cases if c.guarantee_held is not None]
    print(
        f"\n{good}/{len(cases)} refused-before-moving or resumed-to-completion (seed {args.seed}, "
        f"micad sim --speed {args.speed:g}); refusals: {len(refusals)}, a robot moved in "
        f"{sum(c.moved_m >= STILL_M for c in refusals)}; completed runs: {len(runs)}, "
        f"guarantee held in {sum(bool(c.guarantee_held) for c in runs)}"
    )
    return 0 if good == len(cases) else 1


if __name__ == "__main__":
    sys.exit(main())
