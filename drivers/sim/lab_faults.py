"""A simulated lab that is not as its files say: frame sets rendered with the faults of a real lab.

`FaultyLab(rig, scene, seed, fault)` renders frame sets of the rig's cameras (their seeded
calibration error, strays, noise: drivers/sim/ir_camera.py) with one `LabFault`:

* `bump`: a camera rolled and tilted after its calibration (drivers/sim/camera_bump.py);
* `led_height_offset_m`: every robot's LEDs that much higher than the rig's `height_m`;
* `lean_rad`: every robot leaning that much (about a horizontal axis through its floor centre,
  towards a seeded direction per frame set);
* `frame_spacing_s` with `speed_m_s`: camera k's frame exposed k x spacing after the first,
  the robots driving straight ahead at that speed meanwhile;
* `mirror_ghosts`: each robot is hidden and a mirror image of its LEDs (a reflection in a glossy
  vertical surface beside it: chirality flipped, 3 or 4 of its LEDs visible) is seen instead.

`render(poses, rng)` gives the frames (camera id -> Frame) and the truth: robot id -> its pose
at each frame's time (`truth[robot][camera]`). Used by the tests and benchmarks of camera
integrity; the localizer only ever sees the frames.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from calibration.rig import Rig
from drivers.camera.frame import Frame
from drivers.sim.camera_bump import CameraBump, bumped_calibration
from drivers.sim.ir_camera import (
    DEFAULT_CALIBRATION_ERROR,
    CalibrationErrorModel,
    IrCameraModel,
    IrCameraParams,
    true_camera,
)
from drivers.sim.stray_reflections import StrayReflection, seeded_strays
from plans.geometry import to_world
from plans.scene import Scene


@dataclass(frozen=True)
class LabFault:
    """What differs from the rig's files (see the module docstring); the default: nothing."""

    bump: CameraBump | None = None
    led_height_offset_m: float = 0.0
    lean_rad: float = 0.0
    frame_spacing_s: float = 0.0
    speed_m_s: float = 0.0
    mirror_ghosts: bool = False


class _PhysicalCamera(IrCameraModel):
    """A simulated camera whose robots' LEDs sit where the lab put them, not the rig."""

    lab: LabFault = LabFault()
    lean_dirs: Mapping[str, float] = {}

    def led_points(self, poses):
        ids, pts = super().led_points(poses)
        f = self.lab
        if not len(pts) or (f.led_height_offset_m == 0 and f.lean_rad == 0):
            return ids, pts
        pts = pts.copy()
        pts[:, 2] += f.led_height_offset_m
        for rid in set(ids):
            rows = np.array([i for i, r in enumerate(ids) if r == rid])
            x, y, _ = poses[rid]
            d = self.lean_dirs.get(rid, 0.0)
            u = np.array([math.cos(d), math.sin(d)])  # leans towards u
            rel = pts[rows]
            along = (rel[:, :2] - (x, y)) @ u
            # turn about the floor line through (x, y) normal to u: height z goes sideways
            c, s = math.cos(f.lean_rad), math.sin(f.lean_rad)
            new_along = along * c + rel[:, 2] * s
            new_z = -along * s + rel[:, 2] * c
            pts[rows, :2] += np.outer(new_along - along, u)
            pts[rows, 2] = new_z
        return ids, pts


class FaultyLab:
    """The rig's simulated cameras (seed `seed`) rendering with `fault` (module docstring)."""

    def __init__(
        self,
        rig: Rig,
        scene: Scene | None,
        seed: int,
        fault: LabFault = LabFault(),
        params: IrCameraParams | None = None,
        calibration_error: CalibrationErrorModel | None = DEFAULT_CALIBRATION_ERROR,
    ):
        self.rig, self.scene, self.fault = rig, scene, fault
        self.params = params or IrCameraParams(seed=seed)
        strays = seeded_strays(scene, self.params, np.random.default_rng([seed, 1]))
        self.models: dict[str, _PhysicalCamera] = {}
        for i, cam in enumerate(rig.cameras):
            cal, rng = true_camera(cam.calibration, calibration_error, seed, i)
            b = fault.bump
            if b is not None and b.camera_id == cam.id:
                cal = bumped_calibration(cal, b.roll_rad, b.tilt_rad)
            model = _PhysicalCamera(cal, rig, scene, self.params, strays, rng)
            model.lab = fault
            self.models[cam.id] = model
        self._extra: list[StrayReflection] = []

    def ghosts(self, poses: Mapping[str, Sequence[float]], rng) -> list[StrayReflection]:
        """Mirror images of the robots' LEDs in a glossy vertical surface 0.25-0.45 m beside
        each, 3 or 4 of them visible, as LED-like reflections (60-90 % of an LED's light)."""
        out = []
        for rid, (x, y, th) in poses.items():
            p = self.rig.pattern(rid)
            leds = to_world((x, y, th), p.leds_m)
            normal = rng.uniform(-math.pi, math.pi)
            n = np.array([math.cos(normal), math.sin(normal)])
            plane = np.array([x, y]) + rng.uniform(0.25, 0.45) * n
            mirrored = leds - 2.0 * np.outer((leds - plane) @ n, n)
            keep = rng.choice(len(leds), size=int(rng.integers(3, 5)), replace=False)
            for k in keep:
                flux = self.params.led_flux_dn * rng.uniform(0.6, 0.9)
                xyz = (float(mirrored[k, 0]), float(mirrored[k, 1]), p.height_m)
                out.append(StrayReflection(xyz, flux, self.params.psf_sigma_px))
        return out

    def render(
        self, poses: Mapping[str, Sequence[float]], rng: np.random.Generator, t_s: float = 0.0
    ) -> tuple[dict[str, Frame], dict[str, dict[str, tuple[float, float, float]]]]:
        """One frame set of robots at `poses` (at the first frame's time `t_s`) and the truth of
        each frame: truth[robot][camera] = the robot's pose when that camera exposed."""
        f = self.fault
        for m in self.models.values():
            m.lean_dirs = {rid: float(rng.uniform(-math.pi, math.pi)) for rid in poses}
        ghosts = self.ghosts(poses, rng) if f.mirror_ghosts else []
        frames: dict[str, Frame] = {}
        truth: dict[str, dict[str, tuple[float, float, float]]] = {rid: {} for rid in poses}
        for k, (cid, model) in enumerate(self.models.items()):
            dt = k * f.frame_spacing_s
            now = {
                rid: (x + f.speed_m_s * dt * math.cos(th), y + f.speed_m_s * dt * math.sin(th), th)
                for rid, (x, y, th) in poses.items()
            }
            for rid, pose in now.items():
                truth[rid][cid] = pose
            if ghosts:
                model = _with_strays(model, ghosts)
                now = {}  # the robots themselves are hidden: only their reflections show
            frames[cid] = Frame(cid, t_s + dt, model.render(now, rng))
        return frames, truth


def _with_strays(model: IrCameraModel, strays: Sequence[StrayReflection]) -> IrCameraModel:
    """`model` with `strays` added to its static image (a copy: the reflections of one set)."""
    out = model.moved(model.cal)
    light = out._static.astype(np.float64)
    for s in strays:
        out._add_stray(light, s, model.params.gain)
    out._static = light.astype(np.float32)
    return out
