"""Planar geometry on numpy arrays: rigid transforms, edges, normals, grown objects.

Conventions: polygons are (n, 2) arrays of vertices, counter-clockwise, metres; edge i runs
from vertex i to vertex i+1 (mod n); a pose is (x_m, y_m, theta_rad) of the object frame in
the world frame.
"""

from __future__ import annotations

import numpy as np
from shapely.geometry import Polygon as ShapelyPolygon

#: Segments per quarter circle when shapely rounds a buffered corner.
QUAD_SEGS = 32


def rotation(theta_rad: float) -> np.ndarray:
    """2x2 rotation matrix."""
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    return np.array([[c, -s], [s, c]])


def to_world(pose, points) -> np.ndarray:
    """Map object-frame points (n, 2) or (2,) to the world frame at `pose` (x, y, theta)."""
    p = np.asarray(points, dtype=float)
    return p @ rotation(pose[2]).T + np.asarray(pose[:2], dtype=float)


def edges(vertices: np.ndarray) -> np.ndarray:
    """Edges as an (n, 2, 2) array [start, end]; edge i runs from vertex i to vertex i+1."""
    v = np.asarray(vertices, dtype=float)
    return np.stack([v, np.roll(v, -1, axis=0)], axis=1)


def inward_normals(vertices: np.ndarray) -> np.ndarray:
    """Unit inward normal of every edge of a CCW polygon, (n, 2)."""
    e = edges(vertices)
    d = e[:, 1] - e[:, 0]
    n = np.stack([-d[:, 1], d[:, 0]], axis=1)  # left of the edge direction = inside for CCW
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def grown_edges(vertices: np.ndarray, radius_m: float) -> np.ndarray:
    """The straight edges of the object grown by `radius_m` (each edge offset outward), (n, 2, 2)."""
    return edges(vertices) - radius_m * inward_normals(vertices)[:, None, :]


def grown_polygon(
    vertices: np.ndarray, radius_m: float, quad_segs: int = QUAD_SEGS
) -> ShapelyPolygon:
    """The object grown by the robot radius: straight edges offset, corners rounded (shapely buffer).

    The rounded corners are polygonal chords inside the true arcs, so this shape is contained in
    the exact grown object (by at most radius_m * (1 - cos(pi / (4 quad_segs))))."""
    return ShapelyPolygon(np.asarray(vertices, dtype=float)).buffer(radius_m, quad_segs=quad_segs)


def angle_of(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return np.arctan2(v[..., 1], v[..., 0])


def positively_span(vectors: np.ndarray, tol: float = 1e-12) -> bool:
    """True when the 2-D vectors positively span the plane (0 is strictly inside their cone hull).

    For directions sorted by angle this holds exactly when every angular gap is below pi."""
    a = np.sort(np.mod(angle_of(vectors), 2 * np.pi))
    gaps = np.diff(np.concatenate([a, [a[0] + 2 * np.pi]]))
    return bool(np.all(gaps < np.pi - tol))


def project_to_line(
    point: np.ndarray, start: np.ndarray, end: np.ndarray
) -> tuple[np.ndarray, float]:
    """Orthogonal projection of `point` on the line through a segment, and its parameter
    (0 at `start`, 1 at `end`)."""
    d = end - start
    u = float(np.dot(point - start, d) / np.dot(d, d))
    return start + u * d, u
