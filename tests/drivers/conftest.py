"""Shared helpers for the driver tests: scenes and a simulated fleet per test."""

from __future__ import annotations

import asyncio
import sys
from pathlib import Path

import pytest

from drivers.sim.fleet import SimulatedFleet
from plans.scene import load_scene

SCENES = Path(__file__).resolve().parents[2] / "plans" / "scenes"


@pytest.fixture(scope="session")
def lab_scene():
    return load_scene(SCENES / "lab.yaml")


@pytest.fixture
def make_fleet(lab_scene):
    """Factory for fleets that are always closed at the end of the test."""
    fleets = []

    def make(scene=None, **kwargs):
        kwargs.setdefault("speed", None)
        fleet = SimulatedFleet(scene or lab_scene, **kwargs).start()
        fleets.append(fleet)
        return fleet

    yield make
    for f in fleets:
        f.close()


def run(coro, timeout_s: float = 20.0):
    """Run a coroutine on a fresh event loop with an overall deadline."""

    async def bounded():
        return await asyncio.wait_for(coro, timeout_s)

    return asyncio.run(bounded())


@pytest.fixture
def aio():
    """`aio(coro)` runs a coroutine to completion with a deadline (see `run`)."""
    return run


# The test tools (tests/tools: the fault-injection relay) are imported as `tests.tools.*`.
ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
