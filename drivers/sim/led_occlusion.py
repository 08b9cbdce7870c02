"""Which LEDs an overhead camera cannot see: the straight line from the LED to the camera's
centre passes through an obstacle or the object, each a vertical prism (its floor polygon, from
the floor up to its height). Metres, world frame, z up.

A robot's own body never hides its LEDs (they are on its top), and other robots are no taller
than the LED plane, so only obstacles and the object are tested. A prism no taller than an
LED cannot hide it: the line to a camera above only rises.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Prism:
    """A vertical prism: CCW floor polygon `vertices` (m, 2) from z = 0 up to `height_m`."""

    vertices: np.ndarray
    height_m: float


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (
        b[..., 0] - o[..., 0]
    )


def points_in_polygon(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """(n,) True where the (n, 2) points lie inside the polygon (even-odd ray casting)."""
    x, y = points[:, 0:1], points[:, 1:2]
    x0, y0 = vertices[:, 0], vertices[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    straddles = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return np.sum(straddles & (x < x_cross), axis=1) % 2 == 1


def segments_hit_polygon(a: np.ndarray, b: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """(n,) True where the 2-D segment a[i]-b[i] meets the polygon (starts inside or crosses
    one of its edges)."""
    e0 = vertices[None, :, :]
    e1 = np.roll(vertices, -1, axis=0)[None, :, :]
    pa, pb = a[:, None, :], b[:, None, :]
    d1, d2 = _cross(pa, pb, e0), _cross(pa, pb, e1)
    d3, d4 = _cross(e0, e1, pa), _cross(e0, e1, pb)
    crosses = np.any((d1 * d2 < 0) & (d3 * d4 < 0), axis=1)
    return crosses | points_in_polygon(a, vertices)


def occluded(leds_m: np.ndarray, camera_m: np.ndarray, prisms: list[Prism]) -> np.ndarray:
    """(n,) True for each (n, 3) LED whose line of sight to the camera centre `camera_m` (3,)
    passes through one of the prisms."""
    leds_m = np.asarray(leds_m, dtype=float).reshape(-1, 3)
    hidden = np.zeros(len(leds_m), dtype=bool)
    if not len(leds_m):
        return hidden
    rise = camera_m[2] - leds_m[:, 2]
    for prism in prisms:
        below = leds_m[:, 2] < prism.height_m
        if not np.any(below):
            continue
        # The part of the line below the prism's top, projected on the floor.
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.clip((prism.height_m - leds_m[:, 2]) / rise, 0.0, 1.0)
        s = np.where(rise > 0, s, 1.0)
        a = leds_m[:, :2]
        b = a + s[:, None] * (camera_m[None, :2] - a)
        hidden |= below & segments_hit_polygon(a, b, prism.vertices)
    return hidden
