"""Figures of the links under faults, through the fault-injection relay (tests/tools): median of
several runs.

    .venv/bin/python benchmarks/faults.py [--quick] [--only admission,pushes,corrupt,stop]
                                          [--plans K [--run-args "..."]]

* admission (issue 12, item 2): controller A connected, B waiting, A closes, B resets (RST) at
  once; cycles survived (a cycle fails when the next controller is refused) and cycles per
  second, against a simulated Scout's TCP listener and against scout-bridge;
* progress-judged motions at real time (item 1): a 10 cm push of objects of growing mass through
  a relay adding 20 ms each way, at --speed 1: how long it took, the fixed deadline motions had
  before (speed profile + 2 s) and the outcome;
* corrupted and torn links: gs requests through a relay corrupting (or dropping) 1 byte in N:
  how many were answered, reported (ProtocolError / ReplyTimeout / NAK / LinkLost) and the
  longest call against its deadline (a hang would show here);
* stop latency on link loss (item 5): the open plan at real time through fault relays, default
  timeouts (heartbeat 0.2 s); one robot's relay is reset (abortive close) 0.05-0.25 s after one
  of its motion commands, refusing reconnections for 0.2 s (the run waits for it and goes on),
  over and over: from just before the reset to the other two robots' st acknowledged (the
  executive's clock), median and max of >= 20 cuts;
* `--plans K [--run-args "..."]`: the shipped open plan run K times at real time against
  `micad sim` (real time) through relays delaying 20 ms each way: runs completed
  (`micad run` takes no --speed with a fleet file: the simulator keeps real time).
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import logging
import math
import os
import statistics
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from pathlib import Path
from urllib.parse import urlsplit

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from drivers.scout.bridge import ScoutBridge  # noqa: E402
from drivers.scout.client import (  # noqa: E402
    CommandRejected,
    LinkLost,
    ProtocolError,
    ReplyTimeout,
    ScoutClient,
)
from drivers.sim.fleet import Serving, SimulatedFleet  # noqa: E402
from drivers.sim.world import WorldParams  # noqa: E402
from plans.scene import load_scene  # noqa: E402
from runtime.config import default_fleet  # noqa: E402
from runtime.execution.fleet_link import MotionTiming, RobotLink, profile_time_s  # noqa: E402
from runtime.execution.robot_fault import RobotFault  # noqa: E402
from tests.tools.admission_race import abortive_cycles  # noqa: E402
from tests.tools.fault_relay import FaultRelay, Faults, ThreadedRelay  # noqa: E402
from tests.tools.link_cut import LinkCutProbe, relays_for, socket_fleet  # noqa: E402

SCENE = load_scene(ROOT / "plans" / "scenes" / "lab.yaml")
PUSHER = (1.6, 1.311 - SCENE.robot_radius_m - 0.01, math.pi / 2)


def _addr(url: str) -> tuple[str, int]:
    u = urlsplit(url)
    return u.hostname, u.port


def admission(cycles: int, runs: int) -> None:
    print(f"admission: A connected, B waiting, A closes, B resets; {cycles} cycles x {runs} runs")
    for target in ("simulated Scout (TCP)", "scout-bridge (TCP -> pty)"):
        survived, rates = [], []
        for run in range(runs):
            if target.startswith("simulated"):
                fleet = SimulatedFleet(SCENE, speed=None, odometry_errors=False).start()
                addr, stop = _addr(fleet.urls[0]), fleet.close
            else:
                fleet = SimulatedFleet(SCENE, speed=None, serving=Serving("pty")).start()
                bridge = ScoutBridge(fleet.urls[0], port=0)
                loop = asyncio.new_event_loop()
                thread = threading.Thread(target=loop.run_forever, daemon=True)
                thread.start()
                asyncio.run_coroutine_threadsafe(bridge.start(), loop).result(10)
                addr = ("127.0.0.1", bridge.port)

                def stop(fleet=fleet, bridge=bridge, loop=loop, thread=thread):
                    asyncio.run_coroutine_threadsafe(bridge.close(), loop).result(10)
                    loop.call_soon_threadsafe(loop.stop)
                    thread.join(5)
                    fleet.close()

            t0 = time.perf_counter()
            n = abortive_cycles(addr, cycles, seed=run)
            rates.append(n / (time.perf_counter() - t0))
            survived.append(n)
            stop()
        print(
            f"  {target:28s} survived {min(survived)}/{cycles} (worst run), "
            f"{statistics.median(rates):.0f} cycles/s (median)"
        )


def _link(url: str) -> RobotLink:
    fleet = default_fleet()
    robot = dataclasses.replace(fleet.robots[0], url=url)
    return RobotLink(robot, url, fleet.timeouts, poll_s=0.05, timing=MotionTiming(slack_s=2.0))


async def _push(url: str, distance_m: float) -> tuple[float, str]:
    link = _link(url)
    await link.connect()
    await link.configure(watchdog_s=2)
    await link.define_pose(*PUSHER)
    t0 = time.monotonic()
    try:
        short = await link.move_to((PUSHER[0], PUSHER[1] + distance_m))
        outcome = "completed" if short is None else short
    except RobotFault as fault:
        outcome = f"fault: {fault}"
    took = time.monotonic() - t0
    await link.stop()
    await link.close()
    return took, outcome


def real_time_pushes(masses: list[float], runs: int) -> None:
    distance = 0.10
    lim = default_fleet().robots[0].limits
    old = profile_time_s(distance, lim.speed_mps, lim.accel_mps2) + 2.0
    print(
        f"real-time pushes of {distance * 100:.0f} cm through a relay (+20 ms each way), "
        f"--speed 1, {runs} runs; the old fixed deadline was {old:.2f} s"
    )
    for mass in masses:
        took, outcomes = [], []
        for _ in range(runs):
            fleet = SimulatedFleet(
                SCENE,
                [PUSHER[:2], (2.6, 0.6), (0.6, 3.0)],
                robot_headings_rad=[PUSHER[2], 0.0, 0.0],
                speed=1.0,
                odometry_errors=False,
                params=WorldParams(object_mass_kg=mass),
            ).start()

            async def go(fleet=fleet):
                relay = FaultRelay(*_addr(fleet.urls[0]), Faults(delay_s=0.02))
                await relay.start()
                try:
                    return await _push(relay.url, distance)
                finally:
                    await relay.close()

            t, outcome = asyncio.run(go())
            fleet.close()
            took.append(t)
            outcomes.append(outcome.split(":")[0] if outcome.startswith("fault") else outcome)
        resist = 0.15 * mass * 9.81
        print(
            f"  object {mass:4.1f} kg ({resist:3.0f} N of the robot's 80 N): "
            f"{statistics.median(took):.2f} s median, max {max(took):.2f} s; "
            f"{', '.join(sorted(set(outcomes)))}"
            f"{'  (the old deadline would have failed it)' if max(took) > old else ''}"
        )


async def _requests(url: str, faults: Faults, n: int, reply_s: float):
    relay = FaultRelay(*_addr(url), faults)
    await relay.start()
    counts: dict[str, int] = {}
    slowest = 0.0
    scout = ScoutClient(relay.url, reply_timeout_s=reply_s)
    await scout.connect()
    for _ in range(n):
        t0 = time.monotonic()
        try:
            await scout.state()
            kind = "answered"
        except (ProtocolError, ReplyTimeout, CommandRejected, LinkLost) as exc:
            kind = type(exc).__name__
            if isinstance(exc, LinkLost):
                await scout.reconnect()
        slowest = max(slowest, time.monotonic() - t0)
        counts[kind] = counts.get(kind, 0) + 1
    await scout.close()
    await relay.close()
    return counts, slowest


def corrupted_links(n: int) -> None:
    reply_s = 0.2
    print(f"gs through a corrupting / tearing relay: {n} requests each, deadline {reply_s} s")
    fleet = SimulatedFleet(SCENE, speed=None, odometry_errors=False).start()
    try:
        for label, faults in [
            ("corrupt 1 in 1000", Faults(corrupt_one_in=1000, seed=1)),
            ("corrupt 1 in 100", Faults(corrupt_one_in=100, seed=2)),
            ("drop 1 in 1000", Faults(drop_one_in=1000, seed=3)),
            ("drop 1 in 100", Faults(drop_one_in=100, seed=4)),
        ]:
            counts, slowest = asyncio.run(_requests(fleet.urls[0], faults, n, reply_s))
            summary = ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
            print(f"  {label:18s} {summary}; longest call {slowest:.3f} s")
    finally:
        fleet.close()


def stop_latency(cuts: int, per_run: int = 10) -> None:
    """Cut robot 2's link again and again during the open plan at real time; st latencies."""
    from runtime.session import RunHooks, RunRequest, run_plan

    plan_path = ROOT / "plans" / "examples" / "open.yaml"
    from plans.plan import load_plan

    plan = load_plan(plan_path)
    print(
        f"stop latency on link loss: open plan at real time through relays, robot 2's link reset "
        f"0.05-0.25 s after its motion commands, {cuts} cuts ({per_run} per run)"
    )
    latencies: list[float] = []
    detected: list[float] = []
    moving = 0
    run = 0
    while len(latencies) < cuts:
        n = min(per_run, cuts - len(latencies))
        starts = [tuple(p) for p in plan.steps[0].robots]
        with SimulatedFleet(plan.scene, starts, speed=1.0) as sim, relays_for(sim.urls) as relays:
            probe = LinkCutProbe(relays, victim=1, cuts=n, seed=run, interrupt_after_s=0.5)
            with tempfile.TemporaryDirectory() as tmp:
                outcome = run_plan(
                    RunRequest(
                        plan_path,
                        fleet=socket_fleet([r.url for r in relays]),
                        runs_dir=Path(tmp) / "runs",
                        wait_reconnect_s=5.0,
                        no_guarantee=True,
                        hooks=RunHooks(on_started=probe),
                    )
                )
            probe.cancel()
        got = probe.latencies_s
        latencies += got
        detected += [c.detected_s for c in probe.cuts if c.detected_s is not None]
        moving += sum(c.others_moving for c in probe.cuts)
        run += 1
        print(
            f"  run {run}: {len(got)} cuts, {outcome.result.state} after "
            f"{outcome.result.steps_done} steps; "
            + ", ".join(f"{1000 * x:.0f}" for x in got)
            + " ms"
        )
        if not got:
            print("  no cut measured in this run: giving up")
            break
    if latencies:
        print(
            f"  cut -> both other robots' st acknowledged: median "
            f"{1000 * statistics.median(latencies):.1f} ms, max {1000 * max(latencies):.1f} ms "
            f"over {len(latencies)} cuts (others moving at {moving} of them); goal <= 100 ms"
        )
        print(
            f"  of which cut -> link reported lost: median {1000 * statistics.median(detected):.1f}"
            f" ms, max {1000 * max(detected):.1f} ms; load average "
            + " ".join(f"{v:.1f}" for v in os.getloadavg())
            + f" on {os.cpu_count()} cores"
        )


def plans(k: int, run_args: list[str]) -> None:
    """The open plan at real time through delaying relays to `micad sim`, k times."""
    micad = str(Path(sys.executable).parent / "micad")
    print(f"open plan at real time through relays (+20 ms each way) to micad sim, {k} runs")
    done, took = 0, []
    for i in range(k):
        base = 47600 + 10 * i
        sim = subprocess.Popen(
            [micad, "sim", str(ROOT / "plans/scenes/open.yaml"), "--base-port", str(base)],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        try:
            for _ in range(4):  # three robot lines and the scene line: the sim is listening
                sim.stdout.readline()
            relays = [ThreadedRelay("127.0.0.1", base + j, Faults(delay_s=0.02)) for j in range(3)]
            for r in relays:
                r.__enter__()
            with tempfile.TemporaryDirectory() as tmp:
                fleet = Path(tmp) / "fleet.yaml"
                robots = "".join(
                    f"  - {{id: scout-{j + 1}, url: '{r.url}'}}\n" for j, r in enumerate(relays)
                )
                fleet.write_text(
                    textwrap.dedent("format: micad-fleet/1\nrobots:\n") + robots, encoding="utf-8"
                )
                t0 = time.monotonic()
                res = subprocess.run(
                    [
                        micad,
                        "run",
                        str(ROOT / "plans/examples/open.yaml"),
                        "--fleet",
                        str(fleet),
                        *run_args,
                    ],
                    cwd=tmp,
                    capture_output=True,
                    text=True,
                    env={**os.environ, "PYTHONUNBUFFERED": "1"},
                )
                took.append(time.monotonic() - t0)
            for r in relays:
                r.__exit__(None, None, None)
            ok = res.returncode == 0
            done += ok
            last = (res.stdout.strip().splitlines() or [""])[-1]
            print(f"  run {i + 1}: exit {res.returncode} in {took[-1]:.0f} s  {'' if ok else last}")
        finally:
            sim.terminate()
            sim.wait(10)
    print(f"  completed {done}/{k}; median {statistics.median(took):.0f} s per run")


SECTIONS = ("admission", "pushes", "corrupt", "stop")


def main() -> None:
    logging.basicConfig(level=logging.ERROR)  # the injected faults are logged by the thousand
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer cycles and runs")
    ap.add_argument("--plans", type=int, default=0, metavar="K", help="run the open plan K times")
    ap.add_argument(
        "--run-args", default="", help="more options for micad run (e.g. --no-guarantee)"
    )
    ap.add_argument(
        "--only",
        default=",".join(SECTIONS),
        metavar="LIST",
        help=f"comma-separated sections to run (default all: {','.join(SECTIONS)})",
    )
    args = ap.parse_args()
    only = set(args.only.split(","))
    if only - set(SECTIONS):
        ap.error(f"--only {args.only}: expected sections of {','.join(SECTIONS)}")
    runs = 3 if args.quick else 5
    if "admission" in only:
        admission(1000 if args.quick else 5000, 3)
    if "pushes" in only:
        real_time_pushes([3.0, 50.0, 54.0, 54.5], runs)
    if "corrupt" in only:
        corrupted_links(100 if args.quick else 300)
    if "stop" in only:
        stop_latency(20 if args.quick else 40)
    if args.plans:
        plans(args.plans, args.run_args.split())


if __name__ == "__main__":
    main()
