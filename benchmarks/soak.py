"""Soak: consecutive closed-loop lab runs in simulation under random link drops and camera dropouts.

    .venv/bin/python benchmarks/soak.py [--runs N] [--quick] [--seed S] [--drop-every S]
                                        [--dropout-every S] [--resumes R]

Each run is `micad run plans/examples/lab.yaml --speed max --wait-reconnect 5` closed loop (the
IR-LED localizer over the lab rig's simulated cameras), seed i, with faults injected from a seeded
generator:

* link drops: at random (exponential gaps of mean `--drop-every`, default 8 s wall, at least
  1 s), while the run is under way or waiting for a reconnection, one robot's controller
  connection is reset from the robot's side (`SimulatedFleet.cut_link`); the executive must stop
  the others, wait for it, reconnect and do the step again;
* camera dropouts: each camera, about every `--dropout-every` s (mean, default 30 s), stops
  delivering for 0.5-2.5 s (its reads time out, as a stalled camera's do); the localizer skips
  it, and a robot no camera sees gets no fix.

A run passes when nothing is lost: it completed, or paused before moving with a reason (the step
it paused before not started, or only turned in place toward its target: nothing of it driven);
its journal's steps are 0, 1, ... with none missing or repeated; its recording reads back (not
cut short) with the journal's steps; a paused run resumes (`--resume`, faults still injected)
from the step after the last completed one, up to `--resumes` times (default 10). Prints one
line per session and a summary per run and in all.
"""

from __future__ import annotations

import argparse
import logging
import random
import statistics
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from drivers.camera.source import CameraTimeout  # noqa: E402
from drivers.sim.ir_camera import SimCameraFactory  # noqa: E402
from runtime.execution.task_state import TaskState  # noqa: E402
from runtime.records.journal import read_journal  # noqa: E402
from runtime.records.review import read_rows, review_recording  # noqa: E402
from runtime.session import RunHooks, RunRequest, SimSettings, run_plan  # noqa: E402

PLAN = ROOT / "plans" / "examples" / "lab.yaml"
WAIT_RECONNECT_S = 5.0
DROPOUT_S = (0.5, 2.5)


class DropoutCamera:
    """A camera source that, now and then, stops delivering for a while: from a seeded schedule
    (mean gap `every_s`, durations `DROPOUT_S`, on the executive's clock) its reads wait their
    timeout out and raise `CameraTimeout`, as a stalled camera's do; else it reads `inner`."""

    def __init__(self, inner, clock, rng: random.Random, every_s: float):
        self.inner, self.clock, self.rng, self.every_s = inner, clock, rng, every_s
        self.camera_id = inner.camera_id
        self.on_demand = getattr(inner, "on_demand", False)
        self.dropouts = 0
        self._until = 0.0
        self._next = clock() + rng.expovariate(1.0 / every_s)
        self._closed = threading.Event()

    def read(self, timeout_s: float):
        now = self.clock()
        if now >= self._next:
            self._until = now + self.rng.uniform(*DROPOUT_S)
            self._next = self._until + self.rng.expovariate(1.0 / self.every_s)
            self.dropouts += 1
        if now < self._until:
            self._closed.wait(timeout_s)  # no frame: the read waits its timeout out
            raise CameraTimeout(f"camera {self.camera_id}: no frame within {timeout_s:g} s")
        return self.inner.read(timeout_s)

    def close(self) -> None:
        self._closed.set()
        self.inner.close()


class LinkDropper(threading.Thread):
    """Resets a random robot's link at random (exponential gaps of mean `every_s`, at least
    1 s) while the run is under way or paused for a reconnection."""

    def __init__(self, executive, sim, rng: random.Random, every_s: float):
        super().__init__(name="link-dropper", daemon=True)
        self.executive, self.sim, self.rng, self.every_s = executive, sim, rng, every_s
        self.stop = threading.Event()
        self.drops: list[int] = []

    def run(self) -> None:
        while not self.stop.wait(max(1.0, self.rng.expovariate(1.0 / self.every_s))):
            state = self.executive.state
            if state.final or state.state not in (TaskState.UNDERWAY, TaskState.PAUSED):
                continue
            i = self.rng.randrange(len(self.sim.scouts))
            try:
                self.sim.cut_link(i)
            except Exception:  # noqa: BLE001 - the run (and its simulator) is ending
                return
            self.drops.append(i)


@dataclass
class Session:
    """One run_plan call of a run (the first, or a resume) and what was injected."""

    state: str
    reason: str
    steps_done: int
    steps: int
    wall_s: float
    drops: int
    dropouts: int
    fixes: dict
    guarantee_held: bool
    object_error_m: float | None


@dataclass
class RunReport:
    seed: int
    sessions: list[Session] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    reconnects: int = 0
    stop_after_fault_s: list[float] = field(default_factory=list)


class Injector:
    """`on_started` hook: dropout cameras in place of the run's simulated ones, and a link
    dropper on the simulator."""

    def __init__(self, rng: random.Random, drop_every_s: float, dropout_every_s: float):
        self.rng, self.drop_every_s, self.dropout_every_s = rng, drop_every_s, dropout_every_s
        self.cameras: list[DropoutCamera] = []
        self.dropper: LinkDropper | None = None

    def __call__(self, executive, sim) -> None:
        loop = executive.localizer  # runtime.closed_loop.ClosedLoop
        rig, clock = loop.localizer.rig, loop.localizer.clock
        factory = SimCameraFactory(
            sim,
            rig,
            executive.plan.scene,
            seed=self.rng.randrange(1 << 30),
            robot_ids=executive.fleet.ids,
        )
        self.cameras = [
            DropoutCamera(
                factory.open(cam.id, clock),
                clock,
                random.Random(self.rng.randrange(1 << 30)),
                self.dropout_every_s,
            )
            for cam in rig.cameras
        ]
        loop.use_cameras(self.cameras)
        self.dropper = LinkDropper(
            executive, sim, random.Random(self.rng.randrange(1 << 30)), self.drop_every_s
        )
        self.dropper.start()

    def finish(self) -> tuple[int, int]:
        if self.dropper is not None:
            self.dropper.stop.set()
            self.dropper.join(10)
        return (
            len(self.dropper.drops) if self.dropper else 0,
            sum(c.dropouts for c in self.cameras),
        )


def soak_run(seed: int, tmp: Path, args) -> RunReport:
    report = RunReport(seed)
    rng = random.Random(1000 * args.seed + seed)
    run_dir = None
    for _ in range(1 + args.resumes):
        inject = Injector(rng, args.drop_every, args.dropout_every)
        t0 = time.monotonic()
        try:
            out = run_plan(
                RunRequest(
                    PLAN,
                    closed_loop=True,
                    wait_reconnect_s=WAIT_RECONNECT_S,
                    runs_dir=tmp / "runs",
                    resume=run_dir,
                    sim=SimSettings(speed=None, seed=seed),
                    hooks=RunHooks(on_started=inject),
                )
            )
        finally:
            drops, dropouts = inject.finish()
        r = out.result
        run_dir = out.run_dir
        report.sessions.append(
            Session(
                r.state,
                r.reason,
                r.steps_done,
                r.steps,
                time.monotonic() - t0,
                drops,
                dropouts,
                dict(r.fixes),
                r.guarantee_held,
                (out.summary.get("sim") or {}).get("object_final_error_m"),
            )
        )
        report.problems += check_session(out, report, first_step=r.first_step)
        if r.state != TaskState.PAUSED or report.problems:
            break
    return report


def check_session(out, report: RunReport, *, first_step: int) -> list[str]:
    """What was lost in this session (nothing, when the list is empty)."""
    r = out.result
    problems = []
    if r.state not in ("completed", "paused"):
        problems.append(f"{r.state}: {r.reason}")
    journal = read_journal(out.run_dir)
    steps = [s.step for s in journal.steps]
    if steps != list(range(len(steps))):
        problems.append(f"journal steps not contiguous: {steps[:5]}...{steps[-5:]}")
    if len(steps) != r.steps_done:
        problems.append(f"journal has {len(steps)} steps, the run says {r.steps_done}")
    if r.state == "paused":
        if not r.reason:
            problems.append("paused without a reason")
        # A TURN_FIRST step pauses after its turn in place, before the drive (runtime/execution/gating.py):
        # started in the journal, the turn in the saved beliefs, nothing of the drive done.
        turned_only = "after the turn, before the drive" in r.reason
        if journal.in_progress is not None and not turned_only:
            problems.append(f"paused with step {journal.in_progress} under way (moved)")
    rv = review_recording(out.run_dir)
    if rv.truncated:
        problems.append("recording cut short")
    if rv.steps_done != r.steps_done:
        problems.append(f"recording says {rv.steps_done} steps, the journal {r.steps_done}")
    if first_step != (report.sessions[-2].steps_done if len(report.sessions) > 1 else 0):
        problems.append(f"resumed at step {first_step}, not after the last completed one")
    rows = read_rows(out.rrd)[0]
    for row in rows:
        if row.entity != "events":
            continue
        v = row.values
        if v.get("kind") == "state" and v.get("to_state") == "underway":
            report.reconnects += "reconnected" in str(v.get("reason"))
        elif v.get("kind") == "stopped" and "after_fault_s" in v:
            report.stop_after_fault_s.append(float(v["after_fault_s"]))
    return problems


def main() -> None:
    logging.basicConfig(level=logging.CRITICAL)  # injected faults are logged by the hundred
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10, help="consecutive runs (default 10)")
    ap.add_argument("--quick", action="store_true", help="2 runs")
    ap.add_argument("--seed", type=int, default=0, help="seed of the fault schedules")
    ap.add_argument(
        "--drop-every", type=float, default=8.0, metavar="S", help="mean s between link drops"
    )
    ap.add_argument(
        "--dropout-every",
        type=float,
        default=30.0,
        metavar="S",
        help="mean s between a camera's dropouts",
    )
    ap.add_argument("--resumes", type=int, default=10, help="resumes of a paused run (default 10)")
    args = ap.parse_args()
    n = 2 if args.quick else args.runs
    print(
        f"soak: {n} closed-loop lab runs at --speed max, --wait-reconnect {WAIT_RECONNECT_S:g}; "
        f"a link drop every ~{args.drop_every:g} s, each camera out for "
        f"{DROPOUT_S[0]:g}-{DROPOUT_S[1]:g} s every ~{args.dropout_every:g} s"
    )
    reports = []
    t_all = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="micad-soak-") as tmp:
        for i in range(n):
            rep = soak_run(i, Path(tmp), args)
            reports.append(rep)
            for k, s in enumerate(rep.sessions):
                err = (
                    f"; object error {1000 * s.object_error_m:.1f} mm"
                    if s.object_error_m is not None and s.state == "completed"
                    else ""
                )
                print(
                    f"  run {i}{'' if k == 0 else f' resume {k}'}: {s.state:9s} "
                    f"{s.steps_done:3d}/{s.steps} steps in {s.wall_s:5.1f} s; "
                    f"{s.drops} link drops, {s.dropouts} camera dropouts; fixes "
                    f"{s.fixes.get('accepted', 0)} accepted, {s.fixes.get('none', 0)} none, "
                    f"{s.fixes.get('rejected', 0)} rejected; guarantee "
                    f"{'held' if s.guarantee_held else 'NOT held'}{err}"
                    + ("" if s.state == "completed" else f"\n      reason: {s.reason[:240]}")
                )
            stops = rep.stop_after_fault_s
            print(
                f"    {rep.reconnects} reconnections; fault -> st answered "
                + (f"max {1000 * max(stops):.0f} ms" if stops else "-")
                + (
                    "; NOTHING LOST"
                    if not rep.problems
                    else "; PROBLEMS: " + "; ".join(rep.problems)
                )
            )
    finals = [r.sessions[-1] for r in reports]
    completed = sum(s.state == "completed" for s in finals)
    paused = sum(s.state == "paused" for s in finals)
    resumed = sum(len(r.sessions) > 1 for r in reports)
    stops = [x for r in reports for x in r.stop_after_fault_s]
    print(
        f"summary: {n} runs in {(time.monotonic() - t_all) / 60:.1f} min; {completed} completed, "
        f"{paused} paused (resumable), {n - completed - paused} neither; {resumed} needed a resume; "
        f"{sum(not r.problems for r in reports)}/{n} with nothing lost"
    )
    print(
        f"  injected {sum(s.drops for r in reports for s in r.sessions)} link drops and "
        f"{sum(s.dropouts for r in reports for s in r.sessions)} camera dropouts; "
        f"{sum(r.reconnects for r in reports)} reconnections"
        + (
            f"; fault -> st answered median {1000 * statistics.median(stops):.1f} ms, "
            f"max {1000 * max(stops):.1f} ms over {len(stops)} stops"
            if stops
            else ""
        )
    )
    if any(r.problems for r in reports):
        sys.exit(1)


if __name__ == "__main__":
    main()
