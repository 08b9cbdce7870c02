"""Static stray reflections a simulated IR camera sees: glints off the floor and obstacle tops."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from plans.scene import Scene

if TYPE_CHECKING:
    from drivers.sim.ir_camera import IrCameraParams


@dataclass(frozen=True)
class StrayReflection:
    """A static bright spot: at `xyz_m` (world, m), total `flux_dn` (8-bit DN at unit gain),
    Gaussian of `sigma_px`; a streak of `length_px` along image angle `angle_rad` when > 0."""

    xyz_m: tuple[float, float, float]
    flux_dn: float
    sigma_px: float
    length_px: float = 0.0
    angle_rad: float = 0.0


def seeded_strays(
    scene: Scene | None, params: IrCameraParams, rng: np.random.Generator
) -> list[StrayReflection]:
    """`params.stray_reflections` static spots: on the floor of the workspace, or on obstacle
    tops; a third LED-like, a third larger blobs, a third streaks."""
    if scene is None or params.stray_reflections <= 0:
        return []
    xmin, ymin, xmax, ymax = scene.workspace
    heights = scene.obstacle_heights_m()
    out = []
    for k in range(params.stray_reflections):
        if scene.obstacles and rng.random() < 0.25:
            i = int(rng.integers(len(scene.obstacles)))
            v = scene.obstacles[i].array()
            w = rng.dirichlet(np.ones(len(v)))
            x, y = w @ v
            z = heights[i]
        else:
            x, y, z = rng.uniform(xmin, xmax), rng.uniform(ymin, ymax), 0.0
        kind = k % 3
        if kind == 0:  # looks like an LED
            s = StrayReflection(
                (x, y, z),
                params.led_flux_dn * rng.uniform(0.3, 1.2),
                params.psf_sigma_px * rng.uniform(1.0, 1.4),
            )
        elif kind == 1:  # a larger, softer glint
            s = StrayReflection(
                (x, y, z), params.led_flux_dn * rng.uniform(1.0, 4.0), rng.uniform(2.5, 5.0)
            )
        else:  # a streak off a shiny edge
            s = StrayReflection(
                (x, y, z),
                params.led_flux_dn * rng.uniform(1.0, 3.0),
                params.psf_sigma_px * 1.5,
                length_px=rng.uniform(8.0, 24.0),
                angle_rad=rng.uniform(0.0, math.pi),
            )
        out.append(s)
    return out
