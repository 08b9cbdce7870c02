"""Figures of who may drive a robot (median of several rounds; simulated Scouts over TCP).

    .venv/bin/python benchmarks/access.py [--rounds N]

* the holder's reconnect after its link dropped, until the robot answers: with a claim token
  into the reservation (connect, handshake, claim proved, gs) against a plain reconnect to a
  listener without reservations (connect, gs), and the ratio;
* how fast an intruder's pr is answered with NAK during the reservation;
* the holder's gs round trip alone and with four readers (other processes) polling the same
  robot without pause.
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from drivers.scout.access import AccessRules  # noqa: E402
from drivers.scout.client import AccessRequest, ScoutClient  # noqa: E402
from drivers.scout.protocol import command  # noqa: E402
from drivers.sim.fleet import Serving, SimulatedFleet  # noqa: E402
from plans.scene import load_scene  # noqa: E402

SCENE = Path(__file__).resolve().parents[1] / "plans" / "scenes" / "lab.yaml"
PR = command("pr", 200, 200, 0)


async def _reconnects(fleet: SimulatedFleet, rounds: int, claim: bool) -> tuple[list, list]:
    """ms per reconnect (cut from the robot's side, then reconnect and gs), and ms per NAK."""
    url = fleet.urls[0]
    lost = asyncio.Event()
    holder = ScoutClient(
        url, access_request=AccessRequest(claim=claim), on_lost=lambda exc: lost.set()
    )
    await holder.connect()
    await holder.set_watchdog(5.0)  # a holder-only command: a plain client takes the robot here
    admits, naks = [], []
    async with ScoutClient(url) as intruder:
        for _ in range(rounds):
            lost.clear()
            fleet.cut_link(0)
            await asyncio.wait_for(lost.wait(), 5.0)
            if claim:
                t0 = time.perf_counter()
                try:
                    await intruder.request(PR)
                except Exception:  # noqa: BLE001 - CommandRejected: the NAK being timed
                    naks.append((time.perf_counter() - t0) * 1000.0)
            t0 = time.perf_counter()
            await holder.reconnect()  # conf_tm again: the plain client takes the free robot
            admits.append((time.perf_counter() - t0) * 1000.0)
    await holder.close()
    return admits, naks


#: A reader in its own process (as another terminal's `micad scout state` loop would be): plain
#: gs requests over a raw socket, without pause, until killed.
READER = """
import socket, sys
s = socket.create_connection(("127.0.0.1", int(sys.argv[1])))
gs = bytes.fromhex("0102 0007 0A5C")
while True:
    s.sendall(gs)
    got = 0
    while got < 48:
        got += len(s.recv(48 - got))
"""


async def _polls(url: str, n: int, readers: int) -> float:
    """Median ms of the holder's gs while `readers` other processes poll gs without pause."""
    port = url.rsplit(":", 1)[1]
    procs = [subprocess.Popen([sys.executable, "-c", READER, port]) for _ in range(readers)]
    try:
        times = []
        async with ScoutClient(url, access_request=AccessRequest(claim=True)) as holder:
            for _ in range(50):  # the readers are under way
                await holder.state()
            for _ in range(n):
                t0 = time.perf_counter()
                await holder.state()
                times.append((time.perf_counter() - t0) * 1000.0)
    finally:
        for proc in procs:
            proc.kill()
            proc.wait()
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=20, help="reconnects per measurement")
    args = ap.parse_args()
    scene = load_scene(SCENE)
    with SimulatedFleet(scene, speed=1.0) as fleet:  # reserve_s: the default 10 s
        token, naks = asyncio.run(_reconnects(fleet, args.rounds, claim=True))
        alone = asyncio.run(_polls(fleet.urls[1], 300, 0))
        crowded = asyncio.run(_polls(fleet.urls[1], 300, 4))
    with SimulatedFleet(
        scene, speed=1.0, serving=Serving(access=AccessRules(reserve_s=0))
    ) as fleet:
        plain, _ = asyncio.run(_reconnects(fleet, args.rounds, claim=False))
    t, p = statistics.median(token), statistics.median(plain)
    print(f"{args.rounds} reconnects each, median:")
    print(f"  holder's reconnect with its claim token, until gs answered: {t:.2f} ms")
    print(f"  plain reconnect (no reservation, no handshake):             {p:.2f} ms")
    print(f"  ratio: {t / p:.2f}")
    print(
        f"  intruder's pr answered with NAK during the reservation:     {statistics.median(naks):.2f} ms"
    )
    print(
        f"holder's gs round trip, median of 300: alone {alone:.2f} ms, with 4 readers polling {crowded:.2f} ms"
    )


if __name__ == "__main__":
    main()
