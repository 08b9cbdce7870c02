"""Gaussian-windowed centroids of LED spots in small windows, and the deblending of spots
that touch (each measured on the window minus Gaussian models of the others)."""

from __future__ import annotations

import math

import numpy as np

#: Pixel integration adds 1/12 px^2 to a spot's variance per axis.
PIXEL_VAR = 1.0 / 12.0


def _sq_dist(xs, ys, x, y) -> np.ndarray:
    """(k, h, w) float32 squared distances of a window's pixels (grids xs, ys) from (x, y) (k,),
    from its column and row offsets: the values over the whole grid, in fewer operations."""
    dx = xs[None, :1, :] - x.astype(np.float32)[:, None, None]
    dy = ys[None, :, :1] - y.astype(np.float32)[:, None, None]
    return dx**2 + dy**2


def windowed_centroid(v, xs, ys, x, y, s: float, steps: int):
    """Iterated Gaussian-windowed centroids of spots of PSF width `s` (px) from (x, y): spot k in
    window v[k] (k, h, w), all at once (x, y: (k,) float64). (x, y, flux) arrays; when a spot's
    windowed flux is not positive, the centroids reached and no flux (zeros)."""
    sw2 = (1.5 * s) ** 2
    gain = 1.0 + (s * s + PIXEL_VAR) / sw2
    n = len(x)
    for _ in range(steps):
        wts = (v * np.exp(-_sq_dist(xs, ys, x, y) / (2 * sw2))).reshape(n, -1)
        fw = wts.sum(axis=1).astype(np.float64)
        if (fw <= 0).any():
            return x, y, np.zeros(n)
        x = x + gain * ((wts * xs.reshape(-1)).sum(axis=1) / fw - x)
        y = y + gain * ((wts * ys.reshape(-1)).sum(axis=1) / fw - y)
    return x, y, fw * gain


def deblend(v: np.ndarray, peaks, psf: float):
    """Split a component made of several LED spots of PSF width `psf` (px): each spot's centroid
    is measured on the image minus Gaussian models of the others, a few times over.
    [(x, y, flux, peak)] in window pixels, or None if a spot loses its flux."""
    ys, xs = np.indices(v.shape, dtype=np.float32)
    s2 = psf * psf + PIXEL_VAR
    x = np.array([float(c) for _, c in peaks])
    y = np.array([float(r) for r, _ in peaks])
    f = np.array([float(v[r, c]) * 2 * math.pi * s2 for r, c in peaks])
    for _ in range(4):
        height = (f / (2 * math.pi * s2)).astype(np.float32)[:, None, None]
        models = height * np.exp(-_sq_dist(xs, ys, x, y) / (2 * s2))
        total = 0 + models[0]
        for m in models[1:]:
            total = total + m
        x, y, f = windowed_centroid(v - (total - models), xs, ys, x, y, psf, steps=2)
        if (f <= 0).any():
            return None
    return [
        (a, b, c, c / (2 * math.pi * s2)) for a, b, c in zip(x.tolist(), y.tolist(), f.tolist())
    ]
