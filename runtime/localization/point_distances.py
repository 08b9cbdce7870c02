"""Distances between two small sets of image or floor points, every one to every one."""

from __future__ import annotations

import numpy as np


def distance_table(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray) -> np.ndarray:
    """(m, n) distances from each point a (x `ax`, y `ay`: (m,)) to each point b ((n,) each):
    np.linalg.norm's arithmetic, a coordinate at a time (a sum over an axis of two costs more
    than the two coordinates' own arrays)."""
    gx = ax[:, None] - bx[None, :]
    gy = ay[:, None] - by[None, :]
    return np.sqrt(gx * gx + gy * gy)
