"""Figures of the Scout driver and the simulator (median of several runs).

    .venv/bin/python benchmarks/driver.py [--quick]

* gs round trip through ScoutClient to a simulated Scout over TCP loopback and over a pty
  (median and p99), and the sequential commands per second that implies;
* stream parser throughput (framing only, and framing + reply decoding) in MB/s;
* physics world steps per second with three robots pushing the object (World alone, and the
  whole simulated fleet step: firmware, physics and odometry).
"""

from __future__ import annotations

import argparse
import asyncio
import math
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from drivers.scout.client import ScoutClient  # noqa: E402
from drivers.scout.protocol import FrameParser, StatePacket, decode_reply  # noqa: E402
from drivers.sim.fleet import Serving, SimulatedFleet  # noqa: E402
from drivers.sim.world import World  # noqa: E402
from plans.scene import load_scene  # noqa: E402

SCENE = Path(__file__).resolve().parents[1] / "plans" / "scenes" / "lab.yaml"


def percentile(values, q):
    s = sorted(values)
    return s[min(len(s) - 1, int(math.ceil(q * len(s))) - 1)]


def round_trips(transport: str, n: int, runs: int) -> tuple[float, float, float]:
    """(median ms, p99 ms, commands/s) over `runs` runs of `n` sequential gs()."""
    scene = load_scene(SCENE)
    medians, p99s, rates = [], [], []
    with SimulatedFleet(scene, speed=1.0, serving=Serving(transport)) as fleet:

        async def one_run():
            async with ScoutClient(fleet.urls[0]) as scout:
                for _ in range(50):
                    await scout.state()
                times = []
                t_start = time.perf_counter()
                for _ in range(n):
                    t0 = time.perf_counter()
                    await scout.state()
                    times.append((time.perf_counter() - t0) * 1000.0)
                return times, n / (time.perf_counter() - t_start)

        for _ in range(runs):
            times, rate = asyncio.run(one_run())
            medians.append(statistics.median(times))
            p99s.append(percentile(times, 0.99))
            rates.append(rate)
    return statistics.median(medians), statistics.median(p99s), statistics.median(rates)


def parser_throughput(packets: int, runs: int) -> tuple[float, float]:
    """(framing MB/s, framing + decode MB/s)."""
    data = b"".join(
        StatePacket(
            sonar_in=tuple((i + k) % 256 for k in range(16)), x=i % 30000, time_ms=i
        ).encode()
        for i in range(packets)
    )
    chunks = [data[i : i + 4096] for i in range(0, len(data), 4096)]

    def run(decode: bool) -> float:
        parser = FrameParser()
        t0 = time.perf_counter()
        count = 0
        for c in chunks:
            parser.feed(c)
            while (f := parser.next_frame()) is not None:
                if decode:
                    decode_reply(f)
                count += 1
        assert count == packets
        return len(data) / (time.perf_counter() - t0) / 1e6

    return (
        statistics.median(run(False) for _ in range(runs)),
        statistics.median(run(True) for _ in range(runs)),
    )


def world_steps(steps: int, runs: int) -> float:
    scene = load_scene(SCENE)
    rates = []
    for _ in range(runs):
        # three robots behind the triangle at (1.6, 1.6), pushing it along +x
        world = World(scene, [(0.85, 1.45, 0.0), (0.85, 1.05, 0.0), (0.75, 1.85, 0.0)])
        t0 = time.perf_counter()
        for _ in range(steps):
            for i in range(3):
                world.drive(i, 0.3, 0.0)
            world.step()
        rates.append(steps / (time.perf_counter() - t0))
    return statistics.median(rates)


def fleet_steps(steps: int, runs: int) -> float:
    """The simulator's whole step (3 firmware controllers, physics, 3 odometries), robots moving."""
    scene = load_scene(SCENE)
    rates = []
    for _ in range(runs):
        fleet = SimulatedFleet(scene, [(0.85, 1.45), (0.85, 1.05), (0.75, 1.85)], speed=None)
        for b in fleet.bases:
            b.right.run_at(0.3)
            b.left.run_at(0.3)
        t0 = time.perf_counter()
        for _ in range(steps):
            fleet._step()
        rates.append(steps / (time.perf_counter() - t0))
    return statistics.median(rates)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer samples")
    args = ap.parse_args()
    n, runs = (300, 3) if args.quick else (2000, 5)
    print(f"Scout driver figures (median of {runs} runs)")
    for transport in ("tcp", "pty"):
        med, p99, rate = round_trips(transport, n, runs)
        print(
            f"  gs round trip over {transport:3s}: median {med:.3f} ms, p99 {p99:.3f} ms, "
            f"{rate:.0f} commands/s sequential (sim at real time, {n} requests per run)"
        )
    framing, decoding = parser_throughput(5000 if args.quick else 20000, runs)
    print(
        f"  stream parser: {framing:.1f} MB/s framing only, {decoding:.1f} MB/s framing + decoding "
        f"(48-byte state packets in 4 KiB chunks)"
    )
    steps = 1200 if args.quick else 4800
    print(
        f"  world: {world_steps(steps, runs):.0f} steps/s (pymunk, 3 robots pushing the object, 240 Hz step)"
    )
    fs = fleet_steps(steps, runs)
    print(
        f"  fleet step (firmware + world + odometry): {fs:.0f} steps/s = {fs / 240:.0f}x real time at most"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
