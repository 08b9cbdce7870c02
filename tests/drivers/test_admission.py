"""One controller at a time, race-free: a waiting controller that resets its connection just as
the one before it leaves never wedges the listener (simulated Scouts and scout-bridge)."""

from __future__ import annotations

import asyncio
import threading
from urllib.parse import urlsplit

import pytest

from drivers.scout.bridge import ScoutBridge
from drivers.scout.client import ScoutClient
from drivers.sim.fleet import Serving
from tests.tools.admission_race import abortive_cycles

pytestmark = pytest.mark.timeout(120)

CYCLES = 2000


def _admitted_after(url: str) -> int:
    async def go():
        async with ScoutClient(url, reply_timeout_s=2.0) as scout:
            return (await scout.state()).reply_type

    return asyncio.run(asyncio.wait_for(go(), 10.0))


def test_resets_of_waiting_controllers_never_wedge_a_simulated_scout(make_fleet):
    fleet = make_fleet(odometry_errors=False)
    u = urlsplit(fleet.urls[0])
    survived = abortive_cycles((u.hostname, u.port), CYCLES)
    assert survived == CYCLES
    assert _admitted_after(fleet.urls[0]) == 7  # a new controller is answered (gs)


class _BridgeThread:
    """scout-bridge on its own thread and loop, relaying TCP to a simulated Scout's pty."""

    def __init__(self, serial_url: str):
        self.bridge = ScoutBridge(serial_url, port=0)
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)

    def __enter__(self):
        self.thread.start()
        asyncio.run_coroutine_threadsafe(self.bridge.start(), self.loop).result(10)
        return self

    def __exit__(self, *exc):
        asyncio.run_coroutine_threadsafe(self.bridge.close(), self.loop).result(10)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(5)
        self.loop.close()


def test_resets_of_waiting_controllers_never_wedge_scout_bridge(make_fleet):
    fleet = make_fleet(serving=Serving("pty"), odometry_errors=False)
    with _BridgeThread(fleet.urls[0]) as bt:
        survived = abortive_cycles(("127.0.0.1", bt.bridge.port), CYCLES, seed=1)
        assert survived == CYCLES
        assert _admitted_after(f"socket://127.0.0.1:{bt.bridge.port}") == 7
        assert bt.bridge.refused == 0
