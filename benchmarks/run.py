"""Figures of the fleet executive (`micad run`) on simulated Scouts (median of several runs).

    .venv/bin/python benchmarks/run.py [--quick]

* executive overhead per step: wall time of a step not spent waiting for the robots' motions
  (gating, journal fsyncs, recording), on the `open` example plan at --speed max;
* simulation speed-up over real time (simulated seconds / wall seconds) at --speed max on the `lab`
  example plan, with the default fleet (open loop pauses at the hard cap) and with the cap lifted
  (the whole plan open loop), and on `open`; the object's final error from ground truth;
* Ctrl-C to all stopped: SIGINT sent (os.kill from another thread) at a random moment of a motion
  -> every robot's st acknowledged (the executive's figure plus the handler delay), and -> the
  simulated robots at rest (ground truth; braking at the fleet's accel_mps2), at real time;
* recording size per minute of run at real time, and at --speed max.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import random
import shutil
import signal
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from runtime.config import default_fleet  # noqa: E402
from runtime.records.final_error import format_object_error  # noqa: E402
from runtime.session import RunHooks, RunRequest, SimSettings, run_plan  # noqa: E402

EXAMPLES = ROOT / "plans" / "examples"


def median(values):
    return statistics.median(values) if values else float("nan")


def p90(values):
    s = sorted(values)
    return s[min(len(s) - 1, int(math.ceil(0.9 * len(s))) - 1)] if s else float("nan")


class Capture:
    def __init__(self):
        self.sim = None
        self.executive = None

    def __call__(self, executive, sim):
        self.executive, self.sim = executive, sim


def _object_error(summary: dict) -> tuple[float, float]:
    """(m, rad) of the object against the goal (completed) or the last completed step's pose
    (runtime/records/final_error.py); NaN for a run that did nothing."""
    e = summary.get("sim") or {}
    kind = "object_final_error" if e.get("against") == "goal" else "object_error"
    return e.get(f"{kind}_m", math.nan), e.get(f"{kind}_rad", math.nan)


def timed_run(plan: Path, runs: Path, *, speed=None, fleet=None, seed=0):
    cap = Capture()
    outcome = run_plan(
        RunRequest(
            plan,
            runs_dir=runs,
            fleet=fleet,
            sim=SimSettings(speed=speed, seed=seed),
            hooks=RunHooks(on_started=cap),
        )
    )
    sim_s = cap.sim.ground_truth().sim_time_s
    return outcome, sim_s


def overhead_and_speedup(tmp: Path, runs_n: int) -> None:
    plan = EXAMPLES / "open.yaml"
    overheads, speedups, errors = [], [], []
    for i in range(runs_n):
        outcome, sim_s = timed_run(plan, tmp / "open", seed=i)
        r = outcome.result
        overheads.extend(r.step_overhead_s)
        speedups.append(sim_s / r.session_s)
        errors.append((*_object_error(outcome.summary), r.state))
    print(f"open plan ({len(errors)} runs, seeds 0..{runs_n - 1}), --speed max:")
    print(
        f"  executive overhead per step: median {1000 * median(overheads):.1f} ms, p90 {1000 * p90(overheads):.1f} ms "
        f"({len(overheads)} steps)"
    )
    print(f"  simulation speed-up: median x{median(speedups):.1f} real time")
    print(
        f"  object final error: median {median([e[0] for e in errors]):.4f} m, "
        f"{median([e[1] for e in errors]):.4f} rad; states {sorted({e[2] for e in errors})}; "
        f"all: {[(round(a, 4), round(b, 4)) for a, b, _ in errors]}"
    )


def lab(tmp: Path, runs_n: int) -> None:
    plan = EXAMPLES / "lab.yaml"
    if not plan.is_file():
        print("lab plan: plans/examples/lab.yaml missing, skipped")
        return
    base = default_fleet()
    lifted = dataclasses.replace(base, gating=dataclasses.replace(base.gating, hard_cap_m=10.0))
    for name, fleet in (
        ("default fleet (hard cap 0.1 m)", base),
        ("hard cap lifted to 10 m", lifted),
    ):
        speedups, rows = [], []
        for i in range(runs_n):
            outcome, sim_s = timed_run(plan, tmp / "lab", fleet=fleet, seed=i)
            r = outcome.result
            speedups.append(sim_s / r.session_s)
            rows.append(
                f"{r.state} at {r.steps_done}/{r.steps} steps, {sim_s:.0f} s simulated in {r.session_s:.1f} s, "
                f"max disc {r.max_disc_radius_m:.3f} m; "
                f"{format_object_error(outcome.summary.get('sim')) or 'no object error'}"
            )
        print(f"lab plan, --speed max, {name}: speed-up median x{median(speedups):.1f}")
        for row in rows:
            print(f"  {row}")


def ctrl_c(tmp: Path, runs_n: int, speed) -> None:
    plan = EXAMPLES / "open.yaml"
    acks, handler_delays, rests = [], [], []
    for i in range(runs_n):
        cap = Capture()
        fired = {}
        rng = random.Random(i)

        def on_progress(done, steps, first, elapsed, fired=fired, rng=rng, cap=cap):
            if done == 3 and "t" not in fired:

                def fire(cap=cap):
                    fired["t"] = time.perf_counter()
                    os.kill(os.getpid(), signal.SIGINT)
                    fired["rest"] = wait_rest(cap.sim)

                # into the next step's motion: a few tenths of its seconds of robot time
                delay = (
                    rng.uniform(0.2, 0.8)
                    / (1.0 if speed is None else speed)
                    * (0.05 if speed is None else 1)
                )
                threading.Timer(delay, fire).start()

        outcome = run_plan(
            RunRequest(
                plan,
                runs_dir=tmp / "ctrlc",
                sim=SimSettings(speed=speed, seed=i),
                hooks=RunHooks(on_progress=on_progress, on_started=cap),
            )
        )
        r = outcome.result
        if r.state != "canceled" or "t" not in fired:
            print(f"  run {i}: not interrupted ({r.state}), skipped")
            continue
        delay = r.signal_received_perf_s - fired["t"]
        handler_delays.append(delay)
        acks.append(delay + r.stop_latency_s)
        if fired.get("rest") is not None:
            rests.append(fired["rest"] - fired["t"])
    pace = "max" if speed is None else f"x{speed:g}"
    print(
        f"Ctrl-C at --speed {pace} ({len(acks)} runs): SIGINT -> every robot acknowledged st: median "
        f"{1000 * median(acks):.1f} ms, max {1000 * max(acks, default=float('nan')):.1f} ms "
        f"(of which signal -> handler median {1000 * median(handler_delays):.2f} ms)"
    )
    if rests:
        print(
            f"  SIGINT -> simulated robots at rest (ground truth): median {1000 * median(rests):.0f} ms wall, "
            f"max {1000 * max(rests):.0f} ms (braking at the fleet's accel_mps2)"
        )


def wait_rest(sim, timeout_s: float = 5.0):
    """perf_counter() when no simulated robot has moved by 0.1 mm over 20 ms of simulated time."""
    deadline = time.perf_counter() + timeout_s
    ref = sim.ground_truth()
    ref_t = time.perf_counter()
    while time.perf_counter() < deadline:
        time.sleep(0.001)
        now = sim.ground_truth()
        if now.sim_time_s - ref.sim_time_s < 0.02:
            continue
        moved = max(
            math.hypot(a[0] - b[0], a[1] - b[1]) for a, b in zip(ref.robot_poses, now.robot_poses)
        )
        if moved < 1e-4:
            return ref_t
        ref, ref_t = now, time.perf_counter()
    return None


def recording_rate(tmp: Path, seconds: float) -> None:
    plan = EXAMPLES / "open.yaml"
    state = {}

    def on_progress(done, steps, first, elapsed):
        if done == 1 and "timer" not in state:
            state["timer"] = threading.Timer(seconds, lambda: os.kill(os.getpid(), signal.SIGINT))
            state["timer"].start()

    outcome = run_plan(
        RunRequest(
            plan,
            runs_dir=tmp / "size",
            sim=SimSettings(speed=1.0),
            hooks=RunHooks(on_progress=on_progress),
        )
    )
    size = outcome.rrd.stat().st_size
    d = outcome.result.duration_s
    print(
        f"recording at real time: {size / 1e6:.2f} MB for {d:.0f} s of run: {size / 1e6 / d * 60:.1f} MB/min "
        f"(3 robots polled at {1 / default_fleet().timeouts.heartbeat_s:g} Hz, ground truth at 5 Hz)"
    )
    outcome, _ = timed_run(plan, tmp / "size-max")
    size = outcome.rrd.stat().st_size
    d = outcome.result.duration_s
    print(
        f"recording at --speed max: {size / 1e6:.2f} MB for {d:.1f} s of run: {size / 1e6 / d * 60:.1f} MB/min"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer runs")
    args = ap.parse_args()
    n = 1 if args.quick else 3
    tmp = Path(tempfile.mkdtemp(prefix="micad-bench-run-"))
    try:
        overhead_and_speedup(tmp, n)
        lab(tmp, 1)
        ctrl_c(tmp, 3 if args.quick else 7, 1.0)
        ctrl_c(tmp, 3 if args.quick else 5, None)
        recording_rate(tmp, 10.0 if args.quick else 30.0)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
