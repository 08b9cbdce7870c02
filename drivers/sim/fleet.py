"""Three simulated Scouts in one physics world, served on their own thread.

    with SimulatedFleet(load_scene("plans/scenes/lab.yaml"), speed=None) as fleet:
        async with ScoutClient(fleet.urls[0]) as scout:   # from the caller's event loop
            await scout.drive(1.0)
            await scout.wait_stopped(10.0)
        truth = fleet.ground_truth()

The fleet thread runs one asyncio loop that does both the physics (a task stepping the world
at its fixed step) and the robots' I/O (TCP listeners or ptys), so robot state never needs a
lock. The caller's thread only reads `ground_truth()` snapshots, published after every batch
of steps, and only ever talks to the robots over the real protocol.

Time scaling (`speed`): K > 0 keeps simulated time at K times wall time (as far as the CPU
allows; when it cannot keep up the simulation runs slower rather than in bursts); None runs
as fast as possible while anything moves and at real time when everything is at rest, so an
idle fleet does not burn a core. Robot physics (motion, odometry, the robot clock) is in
simulated time; the watchdog and ws's timeout are in wall time, like every deadline the
controller keeps. Each simulated Scout powers on with odometry (0, 0, 0), as a real one:
call `define_pose`.
"""

from __future__ import annotations

import asyncio
import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from drivers.scout.access import AccessRules
from drivers.scout.protocol import NOMADIC_TRACK_WIDTH_M
from drivers.sim.base import DiffDriveBase
from drivers.sim.odometry import Odometry, OdometryErrors
from drivers.sim.scout import SimScout
from drivers.sim.transport import PtyEndpoint, TcpEndpoint
from drivers.sim.world import GroundTruth, World, WorldParams
from plans.scene import Scene

log = logging.getLogger("micad.sim")

TRANSPORTS = ("tcp", "pty")
#: At most this much wall time is spent stepping before the loop serves the robots' I/O.
BATCH_WALL_S = 0.002
#: Falling further behind the requested speed than this (sim seconds) drops the backlog.
MAX_LAG_S = 0.25


class SimError(Exception):
    """The simulator cannot start as asked (bad option, port in use)."""


def default_robot_starts(scene: Scene) -> list[tuple[float, float]]:
    """The scene's `robots_start`, else the MICaD contact positions of the start pose."""
    if scene.robots_start is not None:
        return [tuple(p) for p in scene.robots_start]
    from plans.geometry import to_world  # the planner is only needed for scenes without starts
    from plans.micad import compute_micads

    micads = compute_micads(scene.object.array(), scene.robot_radius_m)
    return [tuple(map(float, p)) for p in to_world(scene.start, np.asarray(micads.contacts))]


@dataclass(frozen=True)
class Serving:
    """How the simulated robots are reached: `transport` "tcp" (robot i listens on `host`,
    port `base_port` + i; 0: ephemeral ports) or "pty" (a pseudo-terminal each); `access`: the
    TCP listeners' rules (drivers/scout/access.py: how long a robot whose holder's link dropped
    stays reserved for it; the token file's secret that motion needs)."""

    transport: str = "tcp"
    host: str = "127.0.0.1"
    base_port: int = 0
    access: AccessRules = AccessRules()

    def __post_init__(self):
        if self.transport not in TRANSPORTS:
            raise SimError(f"transport {self.transport!r}: expected one of {list(TRANSPORTS)}")
        if not 0 <= self.base_port <= 65535 - 2:
            raise SimError(
                f"base port {self.base_port}: expected 0 (ephemeral) or a port number up to 65533"
            )


@dataclass
class _TruthHook:
    callback: Callable[[GroundTruth], None]
    every_s: float
    next_s: float


class SimulatedFleet:
    """The world built from `scene`, three `SimScout`s on TCP (or ptys), physics on a thread.

    `robot_starts`: three (x_m, y_m) (default `default_robot_starts(scene)`);
    `robot_headings_rad`: three headings (default 0); `speed`: K (sim seconds per wall second)
    or None for as fast as possible; `seed`: draws each robot's odometry errors and slip;
    `odometry_errors`: False for perfect encoders; `serving`: how the robots are reached
    (`Serving`: TCP on loopback, ephemeral ports, by default; the TCP listeners' `AccessRules`).
    Use as a context manager, or `start()` / `close()`.
    """

    def __init__(
        self,
        scene: Scene,
        robot_starts: Sequence[Sequence[float]] | None = None,
        *,
        robot_headings_rad: Sequence[float] | None = None,
        speed: float | None = 1.0,
        seed: int = 0,
        odometry_errors: bool = True,
        serving: Serving = Serving(),  # noqa: B008 (frozen)
        params: WorldParams = WorldParams(),  # noqa: B008 (frozen)
        object_pose: Sequence[float] | None = None,
    ):
        if speed is not None and not (speed > 0 and math.isfinite(speed)):
            raise SimError(
                f"speed {speed}: expected a positive factor, or None for as fast as possible"
            )
        starts = list(robot_starts) if robot_starts is not None else default_robot_starts(scene)
        headings = (
            list(robot_headings_rad) if robot_headings_rad is not None else [0.0] * len(starts)
        )
        if len(starts) != 3 or len(headings) != 3:
            raise SimError(
                f"expected 3 robot starts and headings, got {len(starts)} and {len(headings)}"
            )
        self.scene = scene
        self.speed = speed
        self.serving = serving
        self.host, self.base_port, self.transport = (
            serving.host,
            serving.base_port,
            serving.transport,
        )
        self.access = serving.access  # the TCP listeners' rules (drivers/scout/access.py)
        self.world = World(
            scene,
            [(p[0], p[1], h) for p, h in zip(starts, headings)],
            params,
            object_pose=object_pose,
        )
        rng = np.random.default_rng(seed)
        self.bases: list[DiffDriveBase] = []
        for _ in range(3):
            robot_rng = np.random.default_rng(rng.integers(2**63))
            errors = OdometryErrors.sample(robot_rng) if odometry_errors else OdometryErrors.none()
            self.bases.append(DiffDriveBase(Odometry(NOMADIC_TRACK_WIDTH_M, errors, robot_rng)))
        self.scouts = [
            SimScout(i, b, self.world, name=f"scout-{i + 1}") for i, b in enumerate(self.bases)
        ]
        self._endpoints: list[TcpEndpoint | PtyEndpoint] = []
        self._truth = self.world.ground_truth()
        self._hooks: list[_TruthHook] = []
        self._thread: threading.Thread | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self.steps = 0

    # -------------------------------------------------------------------- lifecycle

    def start(self) -> SimulatedFleet:
        if self._thread is not None:
            return self
        self._thread = threading.Thread(target=self._thread_main, name="micad-sim", daemon=True)
        self._thread.start()
        if not self._ready.wait(10.0):
            raise SimError("the simulator did not start within 10 s")
        if self._error is not None:
            self._thread.join(2.0)
            raise self._error
        return self

    def close(self) -> None:
        """Stop the physics, close every link and listener, join the thread. Idempotent."""
        thread, self._thread = self._thread, None
        if thread is None:
            return
        loop, stop = self._loop, self._stop
        if loop is not None and stop is not None and not loop.is_closed():
            try:
                loop.call_soon_threadsafe(stop.set)
            except RuntimeError:  # loop already gone
                pass
        thread.join(10.0)

    def __enter__(self) -> SimulatedFleet:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def urls(self) -> list[str]:
        """The three robots' URLs (socket://host:port, or pty paths), in robot order."""
        return [e.url for e in self._endpoints]

    def ground_truth(self) -> GroundTruth:
        """The latest truth snapshot (never sent over the protocol)."""
        return self._truth

    def on_ground_truth(self, callback: Callable[[GroundTruth], None], every_s: float) -> None:
        """Call `callback(truth)` every `every_s` seconds of simulated time, on the simulator's
        thread (keep it quick and thread-safe, e.g. put into a queue)."""
        if not every_s > 0:
            raise SimError(f"every_s {every_s}: expected a positive interval")
        hook = _TruthHook(callback, every_s, self.world.time_s)
        if self._loop is None:
            self._hooks.append(hook)
        else:
            self._loop.call_soon_threadsafe(self._hooks.append, hook)

    def cut_link(self, index: int) -> None:
        """Drop robot `index`'s controller connection from the robot's side (fault injection)."""

        def cut():
            link = self.scouts[index].controller
            if link is not None:
                link.abort()

        self._call(cut)

    def _call(self, fn) -> None:
        if self._loop is None:
            raise SimError("the simulator is not running")
        done = threading.Event()

        def run():
            try:
                fn()
            finally:
                done.set()

        self._loop.call_soon_threadsafe(run)
        done.wait(5.0)

    # ------------------------------------------------------------------ sim thread

    def _thread_main(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as exc:  # noqa: BLE001 - reported to start() or logged
            if not self._ready.is_set():
                self._error = exc
                self._ready.set()
            else:
                log.exception("simulator thread failed")

    async def _main(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        try:
            for i, scout in enumerate(self.scouts):
                if self.transport == "tcp":
                    port = self.base_port + i if self.base_port else 0
                    ep = TcpEndpoint(scout, self.host, port, self.access)
                else:
                    ep = PtyEndpoint(scout)
                await ep.start()
                self._endpoints.append(ep)
        except OSError as exc:
            await self._close_endpoints()
            port = (
                f"{self.host}:{self.base_port + len(self._endpoints)}"
                if self.transport == "tcp"
                else "a pty"
            )
            self._error = SimError(f"cannot listen on {port} ({exc.strerror or exc})")
            self._ready.set()
            return
        self._ready.set()
        physics = asyncio.get_running_loop().create_task(self._physics())
        await self._stop.wait()
        physics.cancel()
        for s in self.scouts:
            s.shutdown()
        await self._close_endpoints()
        try:
            await physics
        except asyncio.CancelledError:
            pass

    async def _close_endpoints(self) -> None:
        for ep in self._endpoints:
            try:
                await asyncio.wait_for(ep.close(), 2.0)
            except (TimeoutError, OSError):
                log.warning("closing %s timed out", ep.url)

    def _quiescent(self) -> bool:
        return not any(b.moving for b in self.bases) and self.world.at_rest()

    def _step(self) -> None:
        world, dt = self.world, self.world.params.step_s
        for i, base in enumerate(self.bases):
            v, w = base.control(dt)
            world.drive(i, v, w, base.limp)
        world.step()
        self.steps += 1
        for i, base in enumerate(self.bases):
            base.sense(dt, *world.robot_twist(i))
        for s in self.scouts:
            if s.waiting:
                s.check_motion()
        if self._hooks:
            truth = None
            for h in self._hooks:
                if world.time_s + 1e-9 >= h.next_s:
                    truth = truth or world.ground_truth()
                    h.next_s += h.every_s
                    try:
                        h.callback(truth)
                    except Exception:  # noqa: BLE001 - a logger must not stop the world
                        log.exception("ground-truth hook failed")

    async def _physics(self) -> None:
        loop = asyncio.get_running_loop()
        dt = self.world.params.step_s
        ref_wall, ref_sim = loop.time(), self.world.time_s
        while True:
            speed = self.speed
            if speed is None and not self._quiescent():
                until = time.perf_counter() + BATCH_WALL_S
                while time.perf_counter() < until:
                    for _ in range(8):
                        self._step()
                self._truth = self.world.ground_truth()
                ref_wall, ref_sim = loop.time(), self.world.time_s
                await asyncio.sleep(0)
                continue
            k = 1.0 if speed is None else speed  # at rest in max mode: real time, no spinning
            now = loop.time()
            behind = ref_sim + (now - ref_wall) * k - self.world.time_s
            if behind > MAX_LAG_S:  # cannot keep up: go slower rather than in bursts
                ref_wall, ref_sim = now, self.world.time_s
                behind = 0.0
            n = int(behind / dt)
            until = time.perf_counter() + BATCH_WALL_S
            for _ in range(n):
                self._step()
                if time.perf_counter() > until:
                    break
            if n:
                self._truth = self.world.ground_truth()
            due = ref_wall + (self.world.time_s + dt - ref_sim) / k
            await asyncio.sleep(max(0.0, due - loop.time()))
