"""Broad glints among bright pixels: a soft reflection is one wide spot, not many LED peaks.

A diffuse glint (a reflection off the floor a few pixels wide) is flat on top, and the image
noise puts many small local maxima on it: measured as a crowd it would become a dozen LED-like
spots. Smoothed at the LED's own PSF width (a matched filter: the noise drops ~4x, an LED keeps
its shape, a glint barely changes) it is one peak again, and the curvature at that peak says how
wide the spot under it is: `-value / curvature` is sigma^2 of a Gaussian. A peak wider than an LED
can be along its sharpest direction (two merged LEDs are sharp across their axis) is a glint; its
Gaussian model is subtracted so that the LEDs beside it are measured on the image without it.

A streak off a shiny edge is narrow across but long: its smoothed peaks lie on a ridge that stays
high along its flattest direction for longer than two merged LEDs can (`streaks`); the peaks on
it are parts of it, not LEDs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class Glint:
    """A broad spot in a window: centre (x, y, px in the window), width sigma (px), peak height
    and flux (background-subtracted counts)."""

    x_px: float
    y_px: float
    sigma_px: float
    peak: float

    @property
    def flux(self) -> float:
        return 2.0 * math.pi * self.sigma_px**2 * self.peak


def broad_glints(v: np.ndarray, psf: float, max_sigma: float, floor: float) -> list[Glint]:
    """The glints in the background-subtracted float32 window `v`: peaks of `v` smoothed at
    `psf` (px) rising above half `floor` (a lone LED's smoothed peak is half its own) whose
    spot is wider than `max_sigma` (px) in every direction. A glint's neighbouring maxima within
    two of its widths are parts of it."""
    s = cv2.GaussianBlur(v, (0, 0), psf)
    h, w = s.shape
    dil = cv2.dilate(s, np.ones((3, 3), np.uint8))
    cand = np.argwhere((s >= dil) & (s > 0.5 * floor))
    cand = cand[(cand[:, 0] > 0) & (cand[:, 0] < h - 1) & (cand[:, 1] > 0) & (cand[:, 1] < w - 1)]
    out: list[Glint] = []
    for r, c in sorted(cand.tolist(), key=lambda rc: -float(s[rc[0], rc[1]])):
        if _near(out, r, c):
            continue
        glint = _broad_peak(s, r, c, psf)
        if glint is not None and glint.sigma_px > max_sigma:
            out.append(glint)
    if not out:
        return out
    # the curvature tells a glint from an LED, but is too noisy for its size: that comes from a
    # fit of each glint's Gaussian to the window away from the other peaks (the LEDs)
    others = [(r, c) for r, c in cand.tolist() if not _near(out, r, c)]
    return [_fitted(v, g, others, psf) for g in out]


def _near(glints: list[Glint], r: int, c: int) -> bool:
    return any(math.hypot(c - g.x_px, r - g.y_px) < 2.0 * g.sigma_px for g in glints)


def _fitted(v: np.ndarray, g: Glint, others, psf: float) -> Glint:
    """`g` with the width and height of the Gaussian at its centre that best fits `v` (least
    squares over widths from its curvature's estimate / 2 to x 2.5, the height linear), the
    pixels within 3 `psf` of `others` left out."""
    ys, xs = np.indices(v.shape, dtype=np.float32)
    keep = np.ones(v.shape, bool)
    for r, c in others:
        keep &= (xs - c) ** 2 + (ys - r) ** 2 > (3.0 * psf) ** 2
    d2 = ((xs - g.x_px) ** 2 + (ys - g.y_px) ** 2)[keep]
    data = v[keep].astype(np.float64)
    best = (math.inf, g)
    for sigma in np.geomspace(0.5 * g.sigma_px, 2.5 * g.sigma_px, 33).tolist():
        m = np.exp(-d2 / (2.0 * sigma * sigma)).astype(np.float64)
        mm = float(m @ m)
        a = float(m @ data) / mm if mm > 0 else 0.0
        sse = float(data @ data) - a * a * mm
        if a > 0 and sse < best[0]:
            best = (sse, Glint(g.x_px, g.y_px, sigma, a))
    return best[1]


def glint_model(shape: tuple[int, int], glints: list[Glint]) -> np.ndarray:
    """The Gaussian models of `glints` on a window of `shape` (float32)."""
    ys, xs = np.indices(shape, dtype=np.float32)
    model = np.zeros(shape, np.float32)
    for g in glints:
        d2 = (xs - g.x_px) ** 2 + (ys - g.y_px) ** 2
        model += np.float32(g.peak) * np.exp(-d2 / np.float32(2.0 * g.sigma_px**2))
    return model


def _broad_peak(s: np.ndarray, r: int, c: int, psf: float) -> Glint | None:
    """The Gaussian under the smoothed window `s`'s peak at (r, c): sub-pixel centre, width along
    its sharpest direction with the smoothing taken off, height; None if it is no peak."""
    val = float(s[r, c])
    dxx = float(s[r, c + 1] + s[r, c - 1]) - 2.0 * val
    dyy = float(s[r + 1, c] + s[r - 1, c]) - 2.0 * val
    dxy = float(s[r + 1, c + 1] - s[r + 1, c - 1] - s[r - 1, c + 1] + s[r - 1, c - 1]) / 4.0
    sharpest = (dxx + dyy) / 2.0 - math.hypot((dxx - dyy) / 2.0, dxy)
    if sharpest >= 0.0 or dxx >= 0.0 or dyy >= 0.0:
        return None
    var = -val / sharpest - psf * psf
    if var <= 0.0:
        return None
    x = c - float(s[r, c + 1] - s[r, c - 1]) / (2.0 * dxx)
    y = r - float(s[r + 1, c] - s[r - 1, c]) / (2.0 * dyy)
    # smoothing a Gaussian of variance var by psf^2 lowers its peak by var / (var + psf^2)
    return Glint(x, y, math.sqrt(var), val * (var + psf * psf) / var)


#: A ridge this long (px, end to end at half its peak) is a streak: two merged LEDs span ~6 px.
MIN_STREAK_PX = 9.0


def streaks(v: np.ndarray, psf: float, floor: float) -> list[tuple[float, float, float, float]]:
    """The streaks in the background-subtracted float32 window `v`: segments (x0, y0, x1, y1,
    px in the window) along which `v` smoothed at `psf` stays above half its peak for at least
    `MIN_STREAK_PX`."""
    s = cv2.GaussianBlur(v, (0, 0), psf)
    h, w = s.shape
    dil = cv2.dilate(s, np.ones((3, 3), np.uint8))
    cand = np.argwhere((s >= dil) & (s > 0.5 * floor))
    cand = cand[(cand[:, 0] > 0) & (cand[:, 0] < h - 1) & (cand[:, 1] > 0) & (cand[:, 1] < w - 1)]
    out: list[tuple[float, float, float, float]] = []
    for r, c in sorted(cand.tolist(), key=lambda rc: -float(s[rc[0], rc[1]])):
        if any(segment_distance(seg, c, r) < 2.0 * psf + 1.0 for seg in out):
            continue
        val = float(s[r, c])
        dxx = float(s[r, c + 1] + s[r, c - 1]) - 2.0 * val
        dyy = float(s[r + 1, c] + s[r - 1, c]) - 2.0 * val
        dxy = float(s[r + 1, c + 1] - s[r + 1, c - 1] - s[r - 1, c + 1] + s[r - 1, c - 1]) / 4.0
        # the flattest direction: the eigenvector of the Hessian's larger eigenvalue
        angle = 0.5 * math.atan2(2.0 * dxy, dxx - dyy)
        ux, uy = math.cos(angle), math.sin(angle)
        ends = []
        for sign in (1.0, -1.0):
            t = 0.0
            while t < max(h, w):
                x, y = c + sign * (t + 1.0) * ux, r + sign * (t + 1.0) * uy
                if (
                    not (0 <= round(y) < h and 0 <= round(x) < w)
                    or s[round(y), round(x)] < 0.5 * val
                ):
                    break
                t += 1.0
            ends.append((c + sign * t * ux, r + sign * t * uy))
        if math.dist(*ends) >= MIN_STREAK_PX:
            out.append((*ends[0], *ends[1]))
    return out


def segment_distance(seg: tuple[float, float, float, float], x: float, y: float) -> float:
    """Distance (px) from (x, y) to the segment (x0, y0, x1, y1)."""
    x0, y0, x1, y1 = seg
    dx, dy = x1 - x0, y1 - y0
    t = ((x - x0) * dx + (y - y0) * dy) / max(dx * dx + dy * dy, 1e-9)
    t = min(max(t, 0.0), 1.0)
    return math.hypot(x - x0 - t * dx, y - y0 - t * dy)
