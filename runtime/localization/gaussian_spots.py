"""Gaussian-windowed centroids of LED spots in small windows, and the deblending of spots
that touch (each measured on the window minus Gaussian models of the others).

`windowed_centroids` measures a batch of lone spots at once (the blob detector's windows of all
the images of a frame set: runtime/localization/blobs.py), with their windowed shapes
(`window_shapes`) and centroid noise (`window_noise`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Pixel integration adds 1/12 px^2 to a spot's variance per axis.
PIXEL_VAR = 1.0 / 12.0
#: Steps of the windowed centroid (each is exact for a Gaussian spot; the rest is headroom).
_STEPS = 2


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


@dataclass
class Windowed:
    """The Gaussian-windowed moments of a batch of windows (one row per window), each pair of
    arrays as (n, 2, w): x then y. The centroid (`xy`, n x 2, px from the window's centre), the
    offsets of the window's columns and rows from it (`d`), the Gaussian window along each (`g`),
    the window-weighted column and row sums times the window (`m`), the windowed flux `fw`, the
    window's variance `sw2` (px^2) and the step's scale gain = 1 + (s^2 + 1/12) / sw^2."""

    xy: np.ndarray
    d: np.ndarray
    g: np.ndarray
    m: np.ndarray
    fw: np.ndarray
    sw2: np.ndarray
    gain: np.ndarray


def _weighted_sums(v, g, out=None) -> np.ndarray:
    """(n, 2, w) the column sums of windows `v` (n, w, w) weighted by the window along y
    (g[:, 1]), then their row sums weighted along x (g[:, 0]): each by its own matmul, as for
    separate x and y arrays (the same sums to the bit)."""
    out = np.empty((len(v), 2, v.shape[2]), v.dtype) if out is None else out
    np.matmul(g[:, 1:2, :], v, out=out[:, 0:1, :])
    np.matmul(v, g[:, 0, :, None], out=out[:, 1, :, None])
    return out


def windowed_centroids(v, xy, total, peak, r: int) -> Windowed:
    """Iterated Gaussian-windowed centroids of background-subtracted windows `v` (n, 2r+1, 2r+1)
    from `xy` (n, 2: x, y px from the window's centre; float32): `_STEPS` steps, then the
    window's moments at the result. x and y are one array: numpy's cost is per call."""
    # first guess of the spot's width from flux / peak (Gaussian: flux = 2 pi sigma^2 peak; for a
    # saturated spot this is the width of its clipped profile, which is what the window must hold)
    s0 = np.sqrt(
        np.minimum(
            np.maximum(total / (2 * math.pi * np.maximum(peak, 1e-3)) - PIXEL_VAR, 0.3), 25.0
        )
    )
    sw2 = ((1.5 * s0) ** 2)[:, None]  # the window's sigma: robust, yet cutting noise
    k_exp = (-0.5 / sw2)[:, :, None]
    gain = 1.0 + (s0[:, None] ** 2 + PIXEL_VAR) / sw2
    off = np.arange(-r, r + 1, dtype=np.float32)
    lim = r - 1.0
    sums = np.empty((len(v), 2, v.shape[2]), v.dtype)
    for it in range(_STEPS + 1):
        d = off - xy[:, :, None]
        g = np.exp(d * d * k_exp)
        m = _weighted_sums(v, g, sums) * g
        fw = np.maximum(np.add.reduce(m[:, 0], axis=1, keepdims=True), 1e-3)
        if it == _STEPS:
            break
        xy = np.minimum(np.maximum(xy + gain * np.add.reduce(m * d, axis=2) / fw, -lim), lim)
    return Windowed(xy, d, g, m, fw[:, 0], sw2[:, 0], gain[:, 0])


def window_shapes(w: Windowed, v) -> tuple[np.ndarray, np.ndarray]:
    """(PSF width sigma, elongation) per window from its windowed second moments."""
    fw = w.fw[:, None]
    var = np.add.reduce(w.m * w.d * w.d, axis=2) / fw  # vxx, vyy
    gd = w.g * w.d
    vxy = np.matmul(gd[:, 1:2, :], np.matmul(v, gd[:, 0, :, None]))[:, 0, 0] / w.fw
    # the windowed variance of a Gaussian spot is s^2 sw^2 / (s^2 + sw^2): invert it for s^2
    sw2 = w.sw2[:, None]
    c = np.minimum(np.maximum(var, 1e-3), 0.95 * sw2)
    a = c * sw2 / (sw2 - c)  # axx, ayy
    q = a / np.maximum(var, 1e-3)
    axy = vxy * (q[:, 0] + q[:, 1]) / 2
    axx, ayy = a[:, 0], a[:, 1]
    half_tr = (axx + ayy) / 2
    rad = np.sqrt(np.maximum((axx - ayy) ** 2 / 4 + axy**2, 0.0))
    elong = np.sqrt((half_tr + rad) / np.maximum(half_tr - rad, 1e-3))
    sigma = np.sqrt(np.maximum(half_tr - PIXEL_VAR, 1e-4))
    return sigma, elong


def window_noise(w: Windowed, v, noise2: np.ndarray, shot_var: np.ndarray) -> np.ndarray:
    """Centroid noise (px, per axis) of the windowed estimate: the image's background noise and
    the spot's own shot noise (variance shot_var per count), linearised: gain^2 sum w^2 d^2 var."""
    g2 = w.g * w.g
    a = g2 * w.d * w.d
    s = np.add.reduce(g2, axis=2)
    sa = np.add.reduce(a, axis=2)
    lin = (sa[:, 0] * s[:, 1] + sa[:, 1] * s[:, 0]) / 2
    p = np.add.reduce(_weighted_sums(np.maximum(v, 0.0), g2) * a, axis=2)
    shot = (p[:, 0] + p[:, 1]) / 2
    return w.gain * np.sqrt(noise2 * lin + shot_var * shot) / w.fw
