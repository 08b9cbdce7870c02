"""Camera streams that drop come back: the simulated cameras' MJPEG server stops mid-stream and a
new one starts on the same port; the camera sources reopen their streams and the IR-LED
localizer gets fixes from them again, saying when each camera was lost and when it is back."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

from calibration.rig import load_rig
from drivers.camera.source import open_camera
from drivers.sim.ir_camera import IrCameraParams, SimCameraFactory
from drivers.sim.mjpeg_server import MjpegServer
from plans.scene import load_scene
from runtime.closed_loop import camera_health_messages
from runtime.events import EventMessage, EventStream
from runtime.localization.led_localizer import LedLocalizer

ROOT = Path(__file__).resolve().parents[2]
RIG = load_rig(ROOT / "plans" / "rigs" / "lab.yaml")
SCENE = load_scene(ROOT / "plans" / "scenes" / "lab.yaml")
POSES = ((4.3, 3.2, 0.4), (2.0, 1.8, -1.2), (7.5, 4.6, 2.5))
#: Fix requests (each bounded by the fix timeout) a test makes before giving up on an outcome.
ATTEMPTS = 40


class StaticWorld:
    def __init__(self, robot_poses, object_pose=(0.0, 0.0, 0.0)):
        self.robot_poses, self.object_pose, self.sim_time_s = tuple(robot_poses), object_pose, 0.0

    def ground_truth(self):
        return self


def fixes_until(localizer: LedLocalizer, robot_id: str, wanted, attempts: int = ATTEMPTS):
    """Ask for `robot_id`'s fix from frame sets taken after each request until `wanted(fix)`;
    the fixes asked for (the last one the wanted one), or None when it never came."""

    async def ask():
        seen = []
        for _ in range(attempts):
            seen.append(await localizer.fix(robot_id, time.monotonic()))
            if wanted(seen[-1]):
                return seen
        return None

    return asyncio.run(ask())


def test_a_camera_server_that_restarts_gives_the_localizer_fixes_again():
    factory = SimCameraFactory(StaticWorld(POSES), RIG, SCENE, IrCameraParams(), seed=4)
    server = MjpegServer(factory).start()
    port = server.port
    sources = [open_camera(server.url(c.id), c.id, open_timeout_s=2.0) for c in RIG.cameras]
    health: list[tuple[str, str | None]] = []
    events = EventStream()
    log: list[EventMessage] = []
    events.subscribe(log.append, EventMessage)
    run_hook = camera_health_messages(events)

    def on_camera(cid: str, why: str | None) -> None:
        health.append((cid, why))
        run_hook(cid, why)

    localizer = LedLocalizer(RIG, sources, fix_timeout_s=1.0, on_camera=on_camera)
    try:
        first = fixes_until(localizer, "scout-1", lambda f: f is not None)
        assert first is not None, "no fix before the server stopped"
        server.close()
        # scout-1's fixes end with its own cameras; keep asking until every camera is reported
        every = {c.id for c in RIG.cameras}
        lost = fixes_until(
            localizer, "scout-1", lambda f: f is None and set(localizer.reported) == every
        )
        assert lost is not None, f"fixes went on with the server stopped: {localizer.reported}"
        assert {cid for cid, why in health if why is not None} == every
        assert all("reopening" in why or "stalled" in why for _, why in health if why)
        server = MjpegServer(factory, port=port).start()
        # every camera delivers into the frame sets again (none reported), scout-1 is fixed
        back = fixes_until(localizer, "scout-1", lambda f: f is not None and not localizer.reported)
        assert back is not None, f"not every camera came back: {localizer.reported}"
        assert all(s.reopened == 1 for s in sources)
        assert {cid for cid, why in health if why is None} == {c.id for c in RIG.cameras}
        assert back[-1].cameras_used
        # the run's event log (the recorder's) says each camera was lost, then that it is back
        for cam in RIG.cameras:
            kinds = [m.kind for m in log if m.fields.get("camera") == cam.id]
            # lost and back in turn (a stall on a loaded machine may add a pair), back at the end
            assert kinds[0::2] == ["camera-lost"] * len(kinds[0::2]), (cam.id, kinds)
            assert kinds[1::2] == ["camera-back"] * len(kinds[1::2]), (cam.id, kinds)
            assert kinds and kinds[-1] == "camera-back", (cam.id, kinds)
        assert all(m.level == "WARN" for m in log if m.kind == "camera-lost")
    finally:
        localizer.close()
        for s in sources:
            s.close()
        server.close()
