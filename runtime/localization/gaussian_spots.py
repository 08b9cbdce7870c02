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
    """The Gaussian-windowed moments of a batch of windows (one row per window): the centroid
    (x, y, px from the window's centre), the offsets of the window's columns and rows from it
    (dx, dy), the Gaussian window along each (gx, gy), the window-weighted column and row sums
    times the window (mx, my), the windowed flux fw, the window's variance sw2 (px^2) and the
    step's scale gain = 1 + (s^2 + 1/12) / sw^2."""

    x: np.ndarray
    y: np.ndarray
    dx: np.ndarray
    dy: np.ndarray
    gx: np.ndarray
    gy: np.ndarray
    mx: np.ndarray
    my: np.ndarray
    fw: np.ndarray
    sw2: np.ndarray
    gain: np.ndarray


def windowed_centroids(v, x, y, total, peak, r: int) -> Windowed:
    """Iterated Gaussian-windowed centroids of background-subtracted windows `v` (n, 2r+1, 2r+1)
    from (x, y) (n, 1): `_STEPS` steps, then the window's moments at the result."""
    # first guess of the spot's width from flux / peak (Gaussian: flux = 2 pi sigma^2 peak; for a
    # saturated spot this is the width of its clipped profile, which is what the window must hold)
    s0 = np.sqrt(
        np.minimum(
            np.maximum(total / (2 * math.pi * np.maximum(peak, 1e-3)) - PIXEL_VAR, 0.3), 25.0
        )
    )
    sw2 = ((1.5 * s0) ** 2)[:, None]  # the window's sigma: robust, yet cutting noise
    k_exp = -0.5 / sw2
    gain = 1.0 + (s0[:, None] ** 2 + PIXEL_VAR) / sw2
    off = np.arange(-r, r + 1, dtype=np.float32)
    lim = r - 1.0
    for it in range(_STEPS + 1):
        dx = off - x
        dy = off - y
        gx = np.exp(dx * dx * k_exp)
        gy = np.exp(dy * dy * k_exp)
        cols = np.matmul(gy[:, None, :], v)[:, 0, :]  # window-weighted column sums
        rows = np.matmul(v, gx[:, :, None])[:, :, 0]
        mx = cols * gx
        my = rows * gy
        fw = np.maximum(mx.sum(axis=1, keepdims=True), 1e-3)
        if it == _STEPS:
            break
        x = np.clip(x + gain * (mx * dx).sum(axis=1, keepdims=True) / fw, -lim, lim)
        y = np.clip(y + gain * (my * dy).sum(axis=1, keepdims=True) / fw, -lim, lim)
    return Windowed(x[:, 0], y[:, 0], dx, dy, gx, gy, mx, my, fw[:, 0], sw2[:, 0], gain[:, 0])


def window_shapes(w: Windowed, v) -> tuple[np.ndarray, np.ndarray]:
    """(PSF width sigma, elongation) per window from its windowed second moments."""
    vxx = (w.mx * w.dx * w.dx).sum(axis=1) / w.fw
    vyy = (w.my * w.dy * w.dy).sum(axis=1) / w.fw
    vxy = np.matmul((w.gy * w.dy)[:, None, :], np.matmul(v, (w.gx * w.dx)[:, :, None]))[:, 0, 0]
    vxy = vxy / w.fw
    # the windowed variance of a Gaussian spot is s^2 sw^2 / (s^2 + sw^2): invert it for s^2
    sw2 = w.sw2
    cap = 0.95 * sw2
    cxx = np.clip(vxx, 1e-3, cap)
    cyy = np.clip(vyy, 1e-3, cap)
    axx = cxx * sw2 / (sw2 - cxx)
    ayy = cyy * sw2 / (sw2 - cyy)
    axy = vxy * (axx / np.maximum(vxx, 1e-3) + ayy / np.maximum(vyy, 1e-3)) / 2
    half_tr = (axx + ayy) / 2
    rad = np.sqrt(np.maximum((axx - ayy) ** 2 / 4 + axy**2, 0.0))
    elong = np.sqrt((half_tr + rad) / np.maximum(half_tr - rad, 1e-3))
    sigma = np.sqrt(np.maximum(half_tr - PIXEL_VAR, 1e-4))
    return sigma, elong


def window_noise(w: Windowed, v, noise2: np.ndarray, shot_var: np.ndarray) -> np.ndarray:
    """Centroid noise (px, per axis) of the windowed estimate: the image's background noise and
    the spot's own shot noise (variance shot_var per count), linearised: gain^2 sum w^2 d^2 var."""
    wx2, wy2 = w.gx * w.gx, w.gy * w.gy
    ax, ay = wx2 * w.dx * w.dx, wy2 * w.dy * w.dy
    sx, sy = wx2.sum(axis=1), wy2.sum(axis=1)
    g2 = (ax.sum(axis=1) * sy + ay.sum(axis=1) * sx) / 2
    vp = np.maximum(v, 0.0)
    shot = (
        (np.matmul(wy2[:, None, :], vp)[:, 0, :] * ax).sum(axis=1)
        + (np.matmul(vp, wx2[:, :, None])[:, :, 0] * ay).sum(axis=1)
    ) / 2
    return w.gain * np.sqrt(noise2 * g2 + shot_var * shot) / w.fw
