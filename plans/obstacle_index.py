"""The obstacles CLEAR tests against: every obstacle edge and the four workspace walls as
segments in a shapely STRtree (built once per scene), plus the obstacle polygons for
point-in-obstacle tests."""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import Polygon as ShapelyPolygon

from plans.ics import as_complex


class ObstacleIndex:
    """Obstacle edges and the workspace walls of a scene with their bounding boxes (built once
    per scene), plus the obstacle polygons for point-in-obstacle tests. CLEAR asks a few
    boxes and points per call: a numpy pass over the boxes answers them faster than a tree."""

    def __init__(self, scene):
        self._build([o.array() for o in scene.obstacles], scene.workspace)

    @classmethod
    def from_polygons(cls, polygons, workspace) -> ObstacleIndex:
        """From obstacle vertex arrays (each (k, 2)) and a workspace box (xmin, ymin, xmax, ymax)."""
        self = cls.__new__(cls)
        self._build([np.asarray(p, dtype=float) for p in polygons], workspace)
        return self

    def _build(self, polygons, workspace) -> None:
        x0, y0, x1, y1 = (float(a) for a in workspace)
        self.workspace = (x0, y0, x1, y1)
        walls = np.array(
            [[[x0, y0], [x1, y0]], [[x1, y0], [x1, y1]], [[x1, y1], [x0, y1]], [[x0, y1], [x0, y0]]]
        )
        segs = np.concatenate(
            [walls] + [np.stack([p, np.roll(p, -1, axis=0)], axis=1) for p in polygons]
        )
        # a zero-length edge (repeated vertex) bounds nothing; dropping it keeps the normals defined
        self.segments = segs[np.hypot(*(segs[:, 1] - segs[:, 0]).T) > 1e-12]  # (m, 2, 2)
        self.complex_segments = as_complex(self.segments)  # (m, 2)
        self.boxes = np.concatenate([self.segments.min(axis=1), self.segments.max(axis=1)], axis=1)
        self.polygons = [ShapelyPolygon(p) for p in polygons]
        self._poly_tree = shapely.STRtree(self.polygons) if self.polygons else None
        self._poly_boxes = np.array([q.bounds for q in self.polygons]).reshape(-1, 4)

    def near(self, box) -> np.ndarray:
        """Indices (ascending) of segments whose bounding box meets `box` (xmin, ymin, xmax,
        ymax), touching included."""
        x0, y0, x1, y1 = box
        b = self.boxes
        return np.flatnonzero((b[:, 0] <= x1) & (b[:, 2] >= x0) & (b[:, 1] <= y1) & (b[:, 3] >= y0))

    def blocked(self, points) -> np.ndarray:
        """(k,) bool: the point is inside (or on) an obstacle, or not strictly inside the
        workspace."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        x0, y0, x1, y1 = self.workspace
        out = ~((p[:, 0] > x0) & (p[:, 0] < x1) & (p[:, 1] > y0) & (p[:, 1] < y1))
        if self._poly_tree is not None:
            # only points in some obstacle's bounding box can be in that obstacle
            b = self._poly_boxes
            maybe = np.flatnonzero(
                (
                    (p[:, None, 0] >= b[None, :, 0])
                    & (p[:, None, 0] <= b[None, :, 2])
                    & (p[:, None, 1] >= b[None, :, 1])
                    & (p[:, None, 1] <= b[None, :, 3])
                ).any(axis=1)
            )
            if len(maybe):
                hit = self._poly_tree.query(shapely.points(p[maybe]), predicate="intersects")
                out[maybe[hit[0]]] = True
        return out
