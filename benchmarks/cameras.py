"""Figures of the simulated IR cameras and the camera sources (medians of several runs).

    .venv/bin/python benchmarks/cameras.py

- render time of one 1280x1024 frame with the three lab robots in view (15 LEDs), 8 and 16 bit;
- sub-pixel truth of the rendering: noise-free LED images' centroids vs the true projection;
- the MJPEG server read through open_camera (cv2.VideoCapture over HTTP on 127.0.0.1):
  frames per second received and the delay from the frame's tick to its grab stamp.
"""

from __future__ import annotations

import dataclasses
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the project before this folder (benchmarks/calibration_accuracy.py)

from calibration.projection import project_points  # noqa: E402
from calibration.rig import load_rig  # noqa: E402
from drivers.camera.source import open_camera  # noqa: E402
from drivers.sim.fleet import default_robot_starts  # noqa: E402
from drivers.sim.ir_camera import IrCameraParams, SimCameraFactory  # noqa: E402
from drivers.sim.mjpeg_server import MjpegServer  # noqa: E402
from plans.scene import load_scene  # noqa: E402


class StandingWorld:
    def __init__(self, poses, object_pose):
        self.robot_poses, self.object_pose, self.sim_time_s = tuple(poses), object_pose, 0.0

    def ground_truth(self):
        return self


def main() -> None:
    rig = load_rig(ROOT / "plans/rigs/lab.yaml")
    scene = load_scene(ROOT / "plans/scenes/lab.yaml")
    poses = [(x, y, 0.3 * i) for i, (x, y) in enumerate(default_robot_starts(scene))]
    world = StandingWorld(poses, scene.start)
    rng = np.random.default_rng(0)
    for bits in (8, 16):
        params = IrCameraParams(bit_depth=bits)
        factory = SimCameraFactory(world, rig, scene, params)
        model = factory.models["cam-1"]
        truth = factory.poses(world)
        leds = model.visible_leds(truth, scene.start)
        n = int((leds["in_image"] & ~leds["hidden"]).sum())
        times = []
        for _ in range(40):
            t0 = time.perf_counter()
            model.render(truth, rng, scene.start)
            times.append(time.perf_counter() - t0)
        print(
            f"render 1280x1024 {bits:2d}-bit, {n} LEDs, strays: median "
            f"{statistics.median(times) * 1e3:.2f} ms, p90 "
            f"{np.percentile(times, 90) * 1e3:.2f} ms (40 frames)"
        )

    clean = IrCameraParams(
        bit_depth=16,
        read_noise_dn=0,
        background_dn=0,
        black_level_dn=0,
        electrons_per_dn=1e12,
        stray_reflections=0,
        led_flux_dn=800,
    )
    errs = []
    for cam in rig.cameras:
        model = SimCameraFactory(world, rig, scene, clean, calibration_error=None).models[cam.id]
        for seed in range(40):
            r = np.random.default_rng(seed)
            ws = scene.workspace
            pose = {"scout-1": (r.uniform(ws[0], ws[2]), r.uniform(ws[1], ws[3]), r.uniform(-3, 3))}
            img = model.render(pose, r).astype(float)
            leds = model.visible_leds(pose)
            ok = leds["in_image"] & ~leds["hidden"]
            for u, v in project_points(cam.calibration, leds["world_m"][ok]):
                x0, y0 = int(round(u)) - 5, int(round(v)) - 5
                if x0 < 0 or y0 < 0 or x0 + 11 > img.shape[1] or y0 + 11 > img.shape[0]:
                    continue
                w = img[y0 : y0 + 11, x0 : x0 + 11]
                ys, xs = np.mgrid[y0 : y0 + 11, x0 : x0 + 11]
                errs.append(np.hypot((w * xs).sum() / w.sum() - u, (w * ys).sum() / w.sum() - v))
    print(
        f"noise-free LED centroid vs true projection: median {np.median(errs):.4f} px, "
        f"max {np.max(errs):.4f} px ({len(errs)} LEDs)"
    )

    factory = SimCameraFactory(
        world, rig, scene, dataclasses.replace(IrCameraParams(), drop_prob=0, late_prob=0)
    )
    with MjpegServer(factory) as server:
        cam = open_camera(server.url("cam-1"), "cam-1")
        try:
            frames = [cam.read(2.0) for _ in range(46)][1:]
        finally:
            cam.close()
    t = np.array([f.t_s for f in frames])
    fps = (len(t) - 1) / (t[-1] - t[0])
    period = 1.0 / 15.0
    phase = factory.open("cam-1").phase_s
    delay = (t - phase) % period
    print(
        f"MJPEG over HTTP on 127.0.0.1 via cv2.VideoCapture: {fps:.2f} fps received (camera "
        f"15 fps), tick-to-grab delay median {np.median(delay) * 1e3:.1f} ms, "
        f"p90 {np.percentile(delay, 90) * 1e3:.1f} ms ({len(t)} frames)"
    )


if __name__ == "__main__":
    main()
