"""Closing the loop: the IR-LED localizer a run asks for fixes, built from a rig.

Which rig: `--rig`, else the fleet file's `rig:` key, else (simulated runs only) the rig shipped
for the plan's scene (`plans/rigs/<scene>.yaml`). Simulated robots get simulated cameras
(`drivers/sim/ir_camera.py`) rendering the simulator's world; real robots get the rig's camera
sources (`drivers/camera/source.py`). Either way the localizer only ever sees images.

A simulated run over a shipped rig first calibrates its simulated cameras: the shipped files
state one calibration error for every seed, the run's rig states each camera's own
(drivers/sim/calibrated_rig.py), written to the run folder (`RUN_DIR/rig/`) so that
`micad localize RUN_DIR/rig/<scene>.yaml RUN_DIR/frames` replays the run's fixes.

`build_closed_loop` returns the localizer together with the log of what the cameras saw
(`runtime/records/camera_views.py`); given the run's event stream, the localizer publishes every frame
set it processed there and the log follows the stream. `ClosedLoop.close()` stops both.
`ClosedLoop.use_cameras` swaps the camera sources before a run starts (tests inject camera
faults through it).
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # types only: the CLI starts without loading OpenCV or rerun
    from calibration.rig import Rig
    from drivers.camera.source import CameraSource
    from drivers.sim.camera_bump import CameraBump
    from drivers.sim.fleet import SimulatedFleet
    from plans.plan import Plan
    from runtime.config import Fleet
    from runtime.events import EventStream
    from runtime.execution.placement import PlacementNeeds, PlacementReport
    from runtime.localization.led_localizer import LedLocalizer
    from runtime.records.camera_views import CameraViewLog

RIGS_DIR = Path(__file__).resolve().parents[1] / "plans" / "rigs"


def shipped_rig(scene_name: str) -> Path | None:
    """The simulated rig shipped for an example scene, if there is one."""
    path = RIGS_DIR / f"{scene_name}.yaml"
    return path if path.is_file() else None


def is_shipped(rig: Rig) -> bool:
    """Whether `rig` (a loaded Rig) is one of the rigs shipped in plans/rigs/."""
    return Path(rig.source).resolve().parent == RIGS_DIR


def rig_for_run(plan: Plan, fleet: Fleet, rig_path: str | Path | None) -> Path | None:
    """The rig a run closes its loop with (see the module docstring), or None."""
    if rig_path is not None:
        return Path(rig_path)
    if getattr(fleet, "rig_path", None) is not None:
        return Path(fleet.rig_path)
    if fleet.is_sim:
        return shipped_rig(plan.scene.name)
    return None


@dataclass
class ClosedLoop:
    """The localizer of a run and the camera-view recorder feeding on it."""

    localizer: LedLocalizer
    views: CameraViewLog | None
    rig_path: Path

    async def fix(self, robot_id: str, since_s: float):
        return await self.localizer.fix(robot_id, since_s)

    def why_no_fix(self, robot_id: str) -> str | None:
        return self.localizer.why_no_fix(robot_id)

    def use_cameras(self, sources: Sequence[CameraSource]) -> None:
        """Localize from `sources` (camera sources of the same rig) instead of the cameras
        opened by `build_closed_loop`, keeping the rig, clock, fix timeout, parameters and the
        recording hook. Call it before the run asks for a fix (`on_started` of runtime/session.py):
        the seam through which tests and benchmarks run the real closed loop over cameras of
        their own making (a camera that dies mid-run, extra reflections, a ground-truth tap).
        The cameras it replaces are closed; the new ones are closed with the loop."""
        from runtime.localization.led_localizer import LedLocalizer

        old = self.localizer
        self.localizer = LedLocalizer(
            old.rig,
            list(sources),
            clock=old.clock,
            fix_timeout_s=old.fix_timeout_s,
            grace_s=old.grace_s,
            params=old.params,
            on_result=old.on_result,
            on_camera=old.on_camera,
        )
        old.close()

    def close(self) -> None:
        try:
            self.localizer.close()
        finally:
            if self.views is not None:
                self.views.close()


def load_rig_for(fleet: Fleet, rig_path: str | Path) -> Rig:
    """The rig at `rig_path`, refused (RigError, one line) when it has no LED pattern for a
    robot of `fleet`, and (real robots: their cameras are the rig's sources) when a camera
    cannot be opened (CameraError, `check_camera_sources`): checked before anything starts."""
    from calibration.rig import RigError, load_rig

    rig = load_rig(rig_path)  # RigError: one line naming the file and key
    missing = [rid for rid in fleet.ids if rid not in {p.robot_id for p in rig.patterns}]
    if missing:
        raise RigError(
            f"{rig.source}: robots: no LED pattern for {', '.join(missing)} of the fleet"
        )
    if not fleet.is_sim:
        check_camera_sources(rig)
    return rig


def check_bumps(rig: Rig | None, bumps: Sequence[CameraBump], *, simulated: bool = True) -> None:
    """Refuse camera bumps (drivers/sim/camera_bump.py) that cannot apply: real robots (their
    cameras are real), no rig (open loop), a camera the rig does not have (UsageError, one
    line, before anything starts)."""
    from runtime.arguments import UsageError

    if not bumps:
        return
    if not simulated:
        raise UsageError("--bump-camera applies to simulated cameras only; the fleet is real")
    if rig is None:
        raise UsageError("--bump-camera needs cameras: the run has no rig (open loop)")
    ids = [c.id for c in rig.cameras]
    for b in bumps:
        if b.camera_id not in ids:
            raise UsageError(
                f"--bump-camera {b.camera_id}: the rig {rig.source} has no such camera "
                f"(it has {', '.join(ids)})"
            )


def check_camera_sources(rig: Rig) -> None:
    """Open every camera of `rig` and close it again: CameraError (one line) for the first
    that cannot be opened, so that a run refuses it before it makes its run folder (the run
    opens them again in `build_closed_loop`)."""
    for source in open_rig_cameras(rig):
        source.close()


def open_rig_cameras(
    rig: Rig, *, clock: Callable[[], float] = time.monotonic
) -> list[CameraSource]:
    """The camera sources of `rig` (not `sim`: those open on a running simulator), opened:
    a camera that cannot be opened is a CameraError (one line, exit 2) with nothing left open.
    A frames folder used as a source is checked to hold images of its camera's image_size."""
    from drivers.camera.folder_source import FolderSource
    from drivers.camera.frames_folder import FramesError, check_frame_sizes
    from drivers.camera.source import CameraError, open_camera

    sources: list[CameraSource] = []
    try:
        for cam in rig.cameras:
            source = open_camera(
                cam.source,
                cam.id,
                clock=clock,
                settings=cam.settings,
                base_dir=Path(rig.source).parent,
            )
            sources.append(source)
            if isinstance(source, FolderSource):
                whose = f"the image_size of {cam.calibration_path}"
                try:
                    check_frame_sizes(
                        source.folder, source.entries, {cam.id: (cam.calibration.image_size, whose)}
                    )
                except FramesError as exc:
                    raise CameraError(f"camera {cam.id}: {exc}") from None
    except BaseException:
        for s in sources:
            s.close()
        raise
    return sources


def check_rig_scene(rig: Rig, plan: Plan) -> None:
    """Refuse (RigError, one line) a rig that names another scene than the plan's: its cameras
    look at another floor (`micad sim --write-rig` names the scene it serves)."""
    from calibration.rig import RigError

    if rig.scene is not None and rig.scene != plan.scene.name:
        raise RigError(
            f"{rig.source}: scene: the rig serves scene {rig.scene!r}, the plan "
            f"{plan.source} is for scene {plan.scene.name!r}; give the rig of that scene"
        )


def _calibrated(rig: Rig, seed: int, rig_dir: Path) -> Rig:
    """The shipped `rig` as calibrating the simulated cameras of `seed` leaves it, written to
    `rig_dir` and read back."""
    from calibration.rig import load_rig, save_rig
    from drivers.sim.calibrated_rig import calibrated_rig

    path = save_rig(
        calibrated_rig(rig, seed),
        rig_dir / Path(rig.source).name,
        header=f"# {rig.source} with the calibration error of the simulated cameras of seed "
        f"{seed} (floor.rms_m: drivers/sim/calibrated_rig.py)\n",
    )
    return load_rig(path)


def build_closed_loop(
    plan: Plan,
    fleet: Fleet,
    sim: SimulatedFleet | None,
    rig: Rig,
    *,
    views: CameraViewLog | None = None,
    events: EventStream | None = None,
    seed: int = 0,
    rig_dir: str | Path | None = None,
    bumps: Sequence[CameraBump] = (),
) -> ClosedLoop:
    """The localizer over the cameras of `rig` (from `load_rig_for`): simulated ones on `sim`
    (a running `SimulatedFleet`), else the rig's sources. A camera that cannot be opened: a
    one-line error (exit 2). With `views` (runtime/records/camera_views.py) the frame sets are
    recorded, through `events` (a `runtime.events.EventStream`) when given. Simulated over a shipped rig,
    the localizer uses the rig calibrated for `seed`, written to `rig_dir` (see the module
    docstring; `ClosedLoop.rig_path` names it). `bumps`: simulated cameras knocked out of
    place mid-run (drivers/sim/camera_bump.py). The localizer's clock is the executive's,
    time.monotonic."""
    from runtime.localization.led_localizer import LedLocalizer

    clock = time.monotonic

    if sim is not None:
        from drivers.sim.ir_camera import SimCameraFactory

        factory = SimCameraFactory(
            sim, rig, plan.scene, seed=seed, robot_ids=fleet.ids, bumps=tuple(bumps)
        )
        sources = [factory.open(cam.id, clock) for cam in rig.cameras]
        if rig_dir is not None and is_shipped(rig):
            rig = _calibrated(rig, seed, Path(rig_dir))
    else:
        sources = open_rig_cameras(rig, clock=clock)
    on_result = views
    if views is not None and events is not None:
        from runtime.events import CameraStatus, FrameSetLocalized

        def on_result(result) -> None:  # the views follow the stream
            events.publish(FrameSetLocalized(result))
            for cid, why in result.newly_moved.items():
                events.publish(CameraStatus(cid, "moved", why))

        views.follow(events)
    localizer = LedLocalizer(
        rig,
        sources,
        clock=clock,
        fix_timeout_s=fleet.gating.fix_timeout_s,
        on_result=on_result,
        on_camera=None if events is None else camera_health_messages(events),
    )
    return ClosedLoop(localizer, views, Path(rig.source))


def camera_health_messages(events: EventStream) -> Callable[[str, str | None], None]:
    """The localizer's `on_camera` hook for a run: a camera lost (skipped) and back (delivering
    on its clock again) become lines of the run's event log (`events`, a
    `runtime.events.EventStream`: the recorder keeps them), kinds `camera-lost`, `camera-back`.
    The localizer's log says the same on stderr."""

    def tell(camera_id: str, why: str | None) -> None:
        if why is None:
            events.message(
                f"camera {camera_id} is back: its frames are on its clock again",
                kind="camera-back",
                camera=camera_id,
            )
        else:
            events.message(
                f"camera {camera_id} lost: {why}",
                level="WARN",
                kind="camera-lost",
                camera=camera_id,
            )

    return tell


def measure_with_rig(plan: Plan, fleet: Fleet, rig: Rig, needs: PlacementNeeds) -> PlacementReport:
    """`measure_placement` over the cameras of `rig` (a loaded Rig, robots on the wire),
    opened for the measurement and closed after it."""
    from runtime.execution.placement import measure_placement

    loop = build_closed_loop(plan, fleet, None, rig)
    try:
        return asyncio.run(measure_placement(loop, fleet, needs))
    finally:
        loop.close()
