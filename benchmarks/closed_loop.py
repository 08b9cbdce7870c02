"""Figures of certified closed-loop execution (`micad run`, IR-LED localizer) on simulated Scouts.

    .venv/bin/python benchmarks/closed_loop.py [--seeds 5] [--corridor-seeds 2] [--quick]

Every run is `runtime.session.run_plan` as `micad run` makes it: three simulated Scouts,
the scene's simulated rig (three 15 fps IR cameras rendering the simulator's world), the
localizer seeing only images. The benchmark alone reads the simulator's ground truth, to judge.

* per example plan (lab, corridor, open), closed loop at --speed max, one run per seed: state,
  steps, guarantee_held, fixes, smallest slack margin, the object's final error, wall time; and
  whether every run completed with the guarantee held and the object within 3 cm and 3 deg;
* the same plans and seeds open loop (closed_loop=False): where each pauses, and why;
* honesty of the uncertainty discs: after every step (on_progress) and after every accepted
  fix, the true robot position's distance from the believed centre over the disc radius (and
  the true heading's error over the heading bound); a ratio > 1 is a violation;
* run overhead per step (RunResult.step_overhead_s: wall time not spent in motions, so with
  the before-step fixes), closed loop and open loop;
* fix accuracy: every accepted fix against the truth when it was returned (the robot stands
  still): rms and max position error, share within the fix's bound, median bound / median error,
  over all runs and per run;
* the runs' rig: the shipped rig calibrated for the run's seed (each camera file states that
  simulated camera's own calibration error on the LED plane, floor.rms_m, as `micad run` does:
  drivers/sim/calibrated_rig.py); with --shipped-cal the shipped files' seed-independent figure
  (a p95 over seeds) instead, to compare;
* fix latency at --speed 1 (real time) on the open plan: from the end of the last motion (the
  fleet at rest, from ground truth sampled every 10 ms) to the accepted fix, split into the
  executive noticing the stop (its heartbeat poll) and the localizer's own part (from the
  executive's standstill mark `since_s` to the fix returned). Target: <= 150 ms at 15 fps.

Medians over the runs where a figure has several runs. Progress goes to stderr; figures to stdout.
"""

from __future__ import annotations

import argparse
import math
import shutil
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# the project root first: benchmarks/calibration_accuracy.py must not shadow the calibration package
sys.path.insert(0, str(ROOT))


import runtime.localization.led_localizer as led_localizer  # noqa: E402
from calibration.rig import load_rig, save_rig  # noqa: E402
from plans.plan import load_plan  # noqa: E402
from runtime.closed_loop import shipped_rig  # noqa: E402
from runtime.execution.gating import FixStatus  # noqa: E402
from runtime.execution.grasp_geometry import closes_grasp  # noqa: E402
from runtime.session import RunHooks, RunRequest, SimSettings, run_plan  # noqa: E402

EXAMPLES = ROOT / "plans" / "examples"
#: The issue's targets for the object's final pose (m, rad) and the fix latency (s).
OBJECT_TOL_M = 0.03
OBJECT_TOL_RAD = math.radians(3.0)
LATENCY_TARGET_S = 0.150
#: Ground-truth sampling for the latency run (s of simulated time) and what counts as moving
#: between two samples (m, rad: 2 mm/s, 0.6 deg/s at 10 ms).
TRACE_EVERY_S = 0.01
MOVING_M = 2e-5
MOVING_RAD = 1e-4
#: at most this many fix requests without an accepted fix are listed
MAX_LISTED = 20


#: where the timing wrapper of localize_frame_set puts its figures (the running probe's list)
_PROCESSING: list[list] = [[]]
_localize_frame_set = led_localizer.localize_frame_set


def _timed_localize(*args, **kwargs):
    """localize_frame_set, timed (wall and this worker thread's CPU time)."""
    w, c = time.perf_counter(), time.thread_time()
    try:
        return _localize_frame_set(*args, **kwargs)
    finally:
        _PROCESSING[0].append((time.perf_counter() - w, time.thread_time() - c))


# the localizer looks the function up in its module at each frame set
led_localizer.localize_frame_set = _timed_localize


def median(values):
    return statistics.median(values) if values else float("nan")


def p90(values):
    s = sorted(values)
    return s[min(len(s) - 1, int(math.ceil(0.9 * len(s))) - 1)] if s else float("nan")


def rms(values):
    return math.sqrt(sum(v * v for v in values) / len(values)) if values else float("nan")


def say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def wrap(a: float) -> float:
    return math.remainder(a, 2 * math.pi)


@dataclass
class FixRecord:
    """One localizer request as the gate made it, with the truth when it was answered."""

    robot: str
    step: int
    phase: str
    status: str
    since_s: float  # the executive's standstill mark (its clock: time.monotonic)
    returned_s: float
    fix: object  # runtime.localization.localizer.Fix | None
    truth: tuple[float, float, float]  # the robot's true pose when the answer came (m, rad)
    radius_after_m: float
    centre_after: tuple[float, float, float]
    heading_bound_after_rad: float
    why: str = ""  # for a request without an accepted fix: what the localizer's frame set held


@dataclass
class DiscSample:
    """The true pose against a belief: position error / radius, heading error / heading bound."""

    where: str  # "step" (after a step) or "fix" (after an accepted fix)
    step: int
    contact: bool  # a grasp-closing step: robots end pressing on the object
    robot: str
    error_m: float
    radius_m: float
    heading_error_rad: float
    heading_bound_rad: float

    @property
    def ratio(self) -> float:
        return self.error_m / self.radius_m if self.radius_m > 0 else math.inf

    @property
    def heading_ratio(self) -> float:
        if self.heading_bound_rad > 0:
            return self.heading_error_rad / self.heading_bound_rad
        return 0.0 if self.heading_error_rad == 0 else math.inf


@dataclass
class Probe:
    """Watches one run: wraps the gate's fix requests, samples truth against beliefs after every
    step, and (optionally) keeps a ground-truth trace of the robots."""

    trace: bool = False
    executive: object = None
    sim: object = None
    fixes: list[FixRecord] = field(default_factory=list)
    discs: list[DiscSample] = field(default_factory=list)
    truth_trace: list[tuple[float, tuple]] = field(default_factory=list)
    #: per frame set the localizer gathered: (since_s, frames in - since_s, cameras delivered)
    gathers: list[tuple[float, float, int]] = field(default_factory=list)
    #: per frame set: (wall s, thread CPU s) of localize_frame_set
    processing: list[tuple[float, float]] = field(default_factory=list)
    last_note: float = 0.0
    label: str = ""

    def on_started(self, executive, sim) -> None:
        self.executive, self.sim = executive, sim
        ids = list(executive.fleet.ids)
        gate = executive.gate
        ask = gate.ask  # the gate's one place where a fix is asked and judged
        led = getattr(executive.localizer, "localizer", None)  # ClosedLoop -> LedLocalizer
        if not isinstance(led, led_localizer.LedLocalizer):
            led = None

        async def probed_ask(belief, step, phase, since_s):
            since = gate.clock() if since_s is None else float(since_s)
            after, attempt = await ask(belief, step, phase, since)
            returned = gate.clock()
            truth = tuple(sim.ground_truth().robot_poses[ids.index(belief.robot_id)])
            self.fixes.append(
                FixRecord(
                    belief.robot_id,
                    step,
                    phase,
                    attempt.status,
                    since,
                    returned,
                    attempt.fix,
                    truth,
                    after.radius_m,
                    (after.x_m, after.y_m, after.heading_rad),
                    after.heading_bound_rad,
                    ""
                    if attempt.status == FixStatus.ACCEPTED
                    else _why(led, since, belief.robot_id),
                )
            )
            if attempt.status == FixStatus.ACCEPTED:
                self._sample("fix", step, after, truth)
            return after, attempt

        gate.ask = probed_ask
        if led is not None:
            gather = led._gather

            async def probed_gather(since_s):
                frames, missing = await gather(since_s)
                self.gathers.append((since_s, led.clock() - since_s, len(frames)))
                return frames, missing

            led._gather = probed_gather
            _PROCESSING[0] = self.processing
        if self.trace:
            sim.on_ground_truth(
                lambda t: self.truth_trace.append((time.monotonic(), t.robot_poses)),
                TRACE_EVERY_S,
            )

    def on_progress(self, done: int, steps: int, first: int, elapsed_s: float) -> None:
        truth = self.sim.ground_truth()
        for b, pose in zip(self.executive.beliefs, truth.robot_poses):
            self._sample("step", done - 1, b, pose)
        now = time.monotonic()
        if now - self.last_note >= 15.0 or done == steps:
            self.last_note = now
            say(f"  {self.label}: step {done}/{steps}, {elapsed_s:.0f} s")

    def _sample(self, where, step, belief, pose) -> None:
        self.discs.append(
            DiscSample(
                where,
                step,
                closes_grasp(self.executive.plan, step),
                belief.robot_id,
                math.hypot(pose[0] - belief.x_m, pose[1] - belief.y_m),
                belief.radius_m,
                abs(wrap(pose[2] - belief.heading_rad)),
                belief.heading_bound_rad,
            )
        )


def _why(led, since_s: float, robot_id: str) -> str:
    """What the frame set behind a request without an accepted fix held (the localizer's own
    account: cameras delivered, cameras skipped and why, candidates refused)."""
    if led is None:
        return "no LED localizer"
    latest = led.latest
    if latest is None or latest.t_s < since_s:
        return "no frame set at or after since_s (no camera delivered in time)"
    parts = [f"cameras in {sorted(latest.views)}"]
    if latest.missing:
        parts.append("skipped " + "; ".join(f"{c}: {w}" for c, w in sorted(latest.missing.items())))
    parts.append(f"robots found {sorted(latest.fixes)}")
    if latest.refused:
        parts.append("refused " + "; ".join(latest.refused))
    if robot_id in latest.fixes:
        parts.append("this robot was found (the fix was judged, see the status)")
    return ", ".join(parts)


@dataclass
class Run:
    plan: str
    seed: int
    closed: bool
    summary: dict
    result: object
    probe: Probe
    wall_s: float


def shipped_cal_rig(plan: str, into: Path) -> Path:
    """A copy of the plan's shipped rig in `into`: not shipped, so the run uses its files'
    seed-independent calibration figure as they are, instead of calibrating its cameras."""
    rig = load_rig(shipped_rig(load_plan(EXAMPLES / f"{plan}.yaml").scene.name))
    return save_rig(rig, into / Path(rig.source).name)


def one_run(
    plan: str,
    seed: int,
    closed: bool,
    runs_dir: Path,
    *,
    speed=None,
    trace=False,
    shipped_cal: bool = False,
) -> Run:
    probe = Probe(trace=trace, label=f"{plan} seed {seed} {'closed' if closed else 'open'} loop")
    say(f"{probe.label}, --speed {'max' if speed is None else speed}: starting")
    rig = shipped_cal_rig(plan, runs_dir / f"rig-{plan}") if shipped_cal else None
    t0 = time.perf_counter()
    outcome = run_plan(
        RunRequest(
            EXAMPLES / f"{plan}.yaml",
            runs_dir=runs_dir,
            closed_loop=closed,
            rig_path=rig,
            sim=SimSettings(speed=speed, seed=seed),
            hooks=RunHooks(on_started=probe.on_started, on_progress=probe.on_progress),
        )
    )
    wall = time.perf_counter() - t0
    shutil.rmtree(outcome.run_dir, ignore_errors=True)  # a lab run records ~200 MB of frames
    s = outcome.summary
    say(f"{probe.label}: {s['state']} {s['steps_done']}/{s['steps']} in {wall:.1f} s")
    return Run(plan, seed, closed, s, outcome.result, probe, wall)


def object_error(s: dict) -> tuple[float, float]:
    """The object's final error from the goal (m, rad) of a completed run, else NaN."""
    e = s.get("sim") or {}
    return e.get("object_final_error_m", math.nan), e.get("object_final_error_rad", math.nan)


def object_text(s: dict) -> str:
    """The object's error as the run's summary gives it (against the goal, or against the plan's
    pose at the last completed step of a run that stopped early)."""
    e = s.get("sim")
    if not e:
        return "object error - (no step completed)"
    if e.get("against") == "goal":
        m, rad, where = e["object_final_error_m"], e["object_final_error_rad"], "goal"
    else:
        m, rad, where = e["object_error_m"], e["object_error_rad"], e.get("against", "?")
    return f"object error {100 * m:.2f} cm {math.degrees(rad):.2f} deg (vs {where})"


def first_words(reason: str | None, n: int = 150) -> str:
    text = (reason or "").strip()
    return text if len(text) <= n else text[:n].rstrip() + " ..."


def print_closed(plan: str, runs: list[Run]) -> None:
    print(f"\n{plan} plan, closed loop, --speed max ({len(runs)} seeds):")
    for r in runs:
        s = r.summary
        f = s["fixes"]
        margin = s["smallest_slack_margin_m"]
        print(
            f"  seed {r.seed}: {s['state']} {s['steps_done']}/{s['steps']}, guarantee_held "
            f"{s['guarantee_held']}, fixes asked {f.get('asked', 0)} accepted "
            f"{f.get('accepted', 0)} rejected {f.get('rejected', 0)} none {f.get('none', 0)}, "
            f"smallest slack margin {'-' if margin is None else f'{1000 * margin:.3f} mm'}, "
            f"max disc {1000 * s['max_disc_radius_m']:.1f} mm, {object_text(s)}, "
            f"wall {r.wall_s:.1f} s"
        )
        if s["state"] != "completed":
            print(f"    reason: {s.get('reason')}")
    errors = [object_error(r.summary) for r in runs]
    done = [e for e in errors if not math.isnan(e[0])]  # completed runs: judged against the goal
    completed = sum(r.summary["state"] == "completed" for r in runs)
    held = sum(bool(r.summary["guarantee_held"]) for r in runs)
    within = sum(em <= OBJECT_TOL_M and er <= OBJECT_TOL_RAD for em, er in done)
    within_m = sum(em <= OBJECT_TOL_M for em, _ in done)
    print(
        f"  summary: completed {completed}/{len(runs)}, guarantee held {held}/{len(runs)}, "
        f"object within 3 cm and 3 deg {within}/{len(runs)} (within 3 cm {within_m}/{len(runs)}); "
        f"final object error of the completed runs median "
        f"{100 * median([e[0] for e in done]):.2f} cm, "
        f"{math.degrees(median([e[1] for e in done])):.2f} deg, max "
        f"{100 * max([e[0] for e in done], default=math.nan):.2f} cm, "
        f"{math.degrees(max([e[1] for e in done], default=math.nan)):.2f} deg; "
        f"wall median {median([r.wall_s for r in runs]):.1f} s"
    )
    print(
        f"  all completed: {completed == len(runs)}; guarantee held in all: {held == len(runs)}; "
        f"object <= 3 cm and <= 3 deg in all: {within == len(runs)}"
    )


def print_open(plan: str, runs: list[Run]) -> None:
    print(f"{plan} plan, open loop (same seeds, for comparison):")
    for r in runs:
        s = r.summary
        where = (
            "completed"
            if s["state"] == "completed"
            else f"{s['state']} before step {s['steps_done']} of {s['steps']}"
        )
        print(
            f"  seed {r.seed}: {where}, guarantee_held {s['guarantee_held']}, max disc "
            f"{1000 * s['max_disc_radius_m']:.1f} mm, {object_text(s)}, wall {r.wall_s:.1f} s"
        )
        if s["state"] != "completed":
            print(f"    reason: {first_words(s.get('reason'))}")


def print_discs(closed: list[Run], opened: list[Run]) -> None:
    print("\nHonesty of the uncertainty discs (true position vs believed centre and radius):")
    groups = (
        ("step", False, "after each step that ends free (no contact)"),
        ("step", True, "after each grasp-closing step (robots end pressing on the object)"),
        ("fix", None, "after each accepted fix"),
    )
    for name, runs in (("closed loop", closed), ("open loop", opened)):
        samples = [(r, d) for r in runs for d in r.probe.discs]
        if samples:
            print(
                f"  {name}, all {len(samples)} samples: error/radius max "
                f"{max(d.ratio for _, d in samples):.3f}, VIOLATIONS "
                f"{sum(d.ratio > 1.0 for _, d in samples)} (must be 0); heading violations "
                f"{sum(d.heading_ratio > 1.0 for _, d in samples)}"
            )
        for where, contact, label in groups:
            sel = [
                (r, d)
                for r, d in samples
                if d.where == where and (contact is None or d.contact == contact)
            ]
            if not sel:
                continue
            worst_r, worst = max(sel, key=lambda rd: rd[1].ratio)
            bad = [(r, d) for r, d in sel if d.ratio > 1.0]
            heading_viol = sum(d.heading_ratio > 1.0 for _, d in sel)
            ratios = [d.ratio for _, d in sel]
            print(
                f"  {name}, {label}: {len(sel)} robot samples, error/radius median "
                f"{median(ratios):.3f}, p90 {p90(ratios):.3f}, max {worst.ratio:.3f} "
                f"({worst_r.plan} seed {worst_r.seed}, step {worst.step}, {worst.robot}: error "
                f"{1000 * worst.error_m:.2f} mm, radius {1000 * worst.radius_m:.2f} mm); "
                f"VIOLATIONS {len(bad)}; heading error/bound max "
                f"{max(d.heading_ratio for _, d in sel):.3f}, heading violations {heading_viol}"
            )
            for r, d in bad[:12]:
                _, er = object_error(r.summary)
                print(
                    f"    violation: {r.plan} seed {r.seed} step {d.step} {d.robot}: error "
                    f"{1000 * d.error_m:.2f} mm > radius {1000 * d.radius_m:.2f} mm (object "
                    f"final angle error {math.degrees(er):.2f} deg)"
                )


def print_overhead(closed: list[Run], opened: list[Run]) -> None:
    print("\nRun overhead per step (wall time not spent in motions; --speed max):")
    for plan in dict.fromkeys(r.plan for r in closed):
        runs = [r for r in closed if r.plan == plan]
        per_step, with_fix, without = [], [], []
        for r in runs:
            asked = {f.step for f in r.probe.fixes if f.phase == "before-step"}
            first = r.result.first_step
            for j, o in enumerate(r.result.step_overhead_s):
                per_step.append(o)
                (with_fix if first + j in asked else without).append(o)
        line = (
            f"  {plan}, closed loop ({len(per_step)} steps): median {1000 * median(per_step):.1f} ms, "
            f"p90 {1000 * p90(per_step):.1f} ms; steps with a fix before them "
            f"({len(with_fix)}): median {1000 * median(with_fix):.1f} ms, p90 "
            f"{1000 * p90(with_fix):.1f} ms; without ({len(without)}): median "
            f"{1000 * median(without):.1f} ms"
        )
        print(line)
        proc = [p for r in runs for p in r.probe.processing]
        gathers = [g[1] for r in runs for g in r.probe.gathers]
        if proc:
            print(
                f"    {len(proc)} frame sets: localize_frame_set wall median "
                f"{1000 * median([p[0] for p in proc]):.1f} ms, p90 "
                f"{1000 * p90([p[0] for p in proc]):.1f} ms (thread CPU median "
                f"{1000 * median([p[1] for p in proc]):.1f} ms); since_s -> frames in median "
                f"{1000 * median(gathers):.0f} ms, p90 {1000 * p90(gathers):.0f} ms"
            )
        open_steps = [o for r in opened if r.plan == plan for o in r.result.step_overhead_s]
        if open_steps:
            print(
                f"  {plan}, open loop ({len(open_steps)} steps until the pause): median "
                f"{1000 * median(open_steps):.1f} ms, p90 {1000 * p90(open_steps):.1f} ms"
            )


def print_fix_accuracy(closed: list[Run]) -> None:
    recs = [f for r in closed for f in r.probe.fixes]
    acc = [f for f in recs if f.status == FixStatus.ACCEPTED and f.fix is not None]
    print(
        f"\nFix accuracy in the closed-loop runs ({len(recs)} requests: {len(acc)} accepted, "
        f"{sum(f.status == 'rejected' for f in recs)} rejected, "
        f"{sum(f.status == 'none' for f in recs)} none):"
    )
    missed = [(r, f) for r in closed for f in r.probe.fixes if f.status != FixStatus.ACCEPTED]
    for r, f in missed[:MAX_LISTED]:
        print(f"  {f.status}: {r.plan} seed {r.seed} step {f.step} {f.robot} ({f.phase}): {f.why}")
    if len(missed) > MAX_LISTED:
        print(f"  ... and {len(missed) - MAX_LISTED} more")
    if not acc:
        return
    err = [math.hypot(f.fix.x_m - f.truth[0], f.fix.y_m - f.truth[1]) for f in acc]
    herr = [abs(wrap(f.fix.heading_rad - f.truth[2])) for f in acc]
    bounds = [f.fix.bound_m for f in acc]
    within = sum(e <= f.fix.bound_m for e, f in zip(err, acc))
    print(
        f"  position error rms {1000 * rms(err):.2f} mm, max {1000 * max(err):.2f} mm; heading "
        f"rms {math.degrees(rms(herr)):.3f} deg, max {math.degrees(max(herr)):.3f} deg"
    )
    print(
        f"  within the fix's bound: {within}/{len(acc)} ({100 * within / len(acc):.1f} %); "
        f"bound median {1000 * median(bounds):.2f} mm, median error {1000 * median(err):.2f} mm "
        f"(bound / error {median(bounds) / max(median(err), 1e-12):.2f}x)"
    )
    for r in closed:
        mine = [f for f in r.probe.fixes if f.status == FixStatus.ACCEPTED and f.fix is not None]
        if not mine:
            continue
        e = [math.hypot(f.fix.x_m - f.truth[0], f.fix.y_m - f.truth[1]) for f in mine]
        b = [f.fix.bound_m for f in mine]
        inside = sum(x <= y for x, y in zip(e, b))
        print(
            f"    {r.plan} seed {r.seed}: {inside}/{len(mine)} within "
            f"({100 * inside / len(mine):.1f} %), bound median {1000 * median(b):.2f} mm, error "
            f"median {1000 * median(e):.2f} mm ({median(b) / max(median(e), 1e-12):.2f}x)"
        )
    phases = sorted({f.phase for f in acc})
    print(
        "  accepted by phase: " + ", ".join(f"{p} {sum(f.phase == p for f in acc)}" for p in phases)
    )


def rest_time(trace: list[tuple[float, tuple]], before_s: float) -> float | None:
    """The wall time (monotonic) at which the fleet last came to rest before `before_s`: the
    sample ending the last interval in which any robot moved; None if none moved."""
    for i in range(len(trace) - 1, 0, -1):
        t, poses = trace[i]
        if t > before_s:
            continue
        _, prev = trace[i - 1]
        if any(
            math.hypot(a[0] - b[0], a[1] - b[1]) > MOVING_M or abs(wrap(a[2] - b[2])) > MOVING_RAD
            for a, b in zip(poses, prev)
        ):
            return t
    return None


def latency(runs_dir: Path, seed: int) -> None:
    run = one_run("open", seed, True, runs_dir, speed=1.0, trace=True)
    s = run.summary
    trace = list(run.probe.truth_trace)
    acc = [f for f in run.probe.fixes if f.status == FixStatus.ACCEPTED and f.fix is not None]
    notice, local, frame_wait, after_frame = [], [], [], []
    totals = []  # per accepted fix: end of motion -> fix (s), None when no motion preceded it
    for f in acc:
        rest = rest_time(trace, f.since_s)
        local.append(f.returned_s - f.since_s)
        frame_wait.append(f.fix.time_s - f.since_s)
        after_frame.append(f.returned_s - f.fix.time_s)
        totals.append(None if rest is None else f.returned_s - rest)
        if rest is not None:
            notice.append(f.since_s - rest)
    total = [t for t in totals if t is not None]

    def line(name, v):
        return (
            f"  {name}: median {1000 * median(v):.0f} ms, p90 {1000 * p90(v):.0f} ms, "
            f"max {1000 * max(v, default=math.nan):.0f} ms ({len(v)} fixes)"
        )

    print(
        f"\nFix latency at --speed 1 (real time), open plan, seed {seed}: {s['state']} "
        f"{s['steps_done']}/{s['steps']}, fixes {s['fixes']}, wall {run.wall_s:.1f} s; "
        f"cameras 15 fps; target <= {1000 * LATENCY_TARGET_S:.0f} ms"
    )
    print(line("end of the last motion (ground truth) -> accepted fix", total))
    print(
        f"    met: {sum(v <= LATENCY_TARGET_S for v in total)}/{len(total)} within "
        f"{1000 * LATENCY_TARGET_S:.0f} ms"
    )
    for phase in sorted({f.phase for f in acc}):
        mine = [t for t, f in zip(totals, acc) if f.phase == phase and t is not None]
        print(line(f"  {phase} fixes", mine))
    print(line("  of which the executive noticing the stop (rest -> since_s)", notice))
    print(line("  of which the localizer (since_s -> fix returned)", local))
    print(line("    since_s -> frame time (the next frame of the 15 fps cameras)", frame_wait))
    print(line("    frame time -> fix returned (render/transfer, grace, localize)", after_frame))
    gathers = [g[1] for g in run.probe.gathers]
    proc = run.probe.processing
    print(
        f"  per frame set ({len(proc)}): since_s -> all frames in median "
        f"{1000 * median(gathers):.0f} ms, p90 {1000 * p90(gathers):.0f} ms; localize_frame_set "
        f"wall median {1000 * median([p[0] for p in proc]):.1f} ms, p90 "
        f"{1000 * p90([p[0] for p in proc]):.1f} ms, thread CPU median "
        f"{1000 * median([p[1] for p in proc]):.1f} ms; cameras delivered "
        f"{sorted({g[2] for g in run.probe.gathers})}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=5, help="seeds 0..N-1 for lab and open (5)")
    ap.add_argument(
        "--corridor-seeds", type=int, default=2, help="seeds for the 316-step corridor plan (2)"
    )
    ap.add_argument("--quick", action="store_true", help="1 seed, open and lab plans only")
    ap.add_argument("--no-latency", action="store_true", help="skip the real-time latency run")
    ap.add_argument(
        "--plans",
        default="lab,corridor,open",
        help="comma-separated example plans to run (default lab,corridor,open)",
    )
    ap.add_argument(
        "--shipped-cal",
        action="store_true",
        help="the rig's files state the shipped seed-independent calibration error (a p95 over "
        "seeds) instead of each simulated camera's own for the seed",
    )
    ap.add_argument("--no-open", action="store_true", help="skip the open-loop runs")
    args = ap.parse_args()
    seeds = {"lab": args.seeds, "corridor": args.corridor_seeds, "open": args.seeds}
    if args.quick:
        seeds = {"lab": 1, "open": 1}
    wanted = [p.strip() for p in args.plans.split(",") if p.strip()]
    unknown = [p for p in wanted if p not in ("lab", "corridor", "open")]
    if unknown:
        ap.error(f"--plans: unknown plan(s) {', '.join(unknown)}; expected lab, corridor, open")
    seeds = {p: n for p, n in seeds.items() if p in wanted}
    tmp = Path(tempfile.mkdtemp(prefix="micad-bench-closed-loop-"))
    t0 = time.perf_counter()
    closed: list[Run] = []
    opened: list[Run] = []
    try:
        for plan, n in seeds.items():
            c = [one_run(plan, s, True, tmp, shipped_cal=args.shipped_cal) for s in range(n)]
            o = [] if args.no_open else [one_run(plan, s, False, tmp) for s in range(n)]
            print_closed(plan, c)
            if o:
                print_open(plan, o)
            sys.stdout.flush()
            closed += c
            opened += o
        print_discs(closed, opened)
        print_overhead(closed, opened)
        print_fix_accuracy(closed)
        sys.stdout.flush()
        if not args.no_latency:
            latency(tmp, 0)
        print(f"\n(benchmark wall time {time.perf_counter() - t0:.0f} s)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
