"""Bright blobs in an IR camera image: sub-pixel LED centroids with shape checks.

`detect_blobs(image)` finds the images of the robots' IR LEDs in one 8-bit or 16-bit grayscale
frame and returns one `Blob` per LED with a background-subtracted, intensity-weighted sub-pixel
centroid (pixel coordinates, OpenCV convention: the centre of pixel (0, 0) is (0.0, 0.0)).

Speed matters (three 1280x1024 frames in a few ms), so the only full-image work is one pass
taking each row's maximum (on the image's own 8- or 16-bit counts, never converted); only the
rows holding a bright pixel are thresholded, and the bright pixels (a few hundred) are binned
into small cells, touching cells joined by OpenCV's connected components (a large bright region,
sunlight on the floor, is one group, rejected, taking in only the spots whose cells touch it).
The background and noise come from a sparse sample; the grouping and all per-blob arithmetic
run once for all the images of a frame set (`detect_blobs_in`: numpy's cost is per call).

Per blob:
- the local background is the median of its window's border, subtracted before any moment;
- the centroid of an unsaturated spot is the iterated Gaussian-windowed centroid (the window
  follows the spot, so noise far from it does not pull it; the step is scaled by
  1 + sigma_psf^2 / sigma_window^2, which makes it converge in one or two steps on a Gaussian
  spot, and its fixed point is the centre of any symmetric spot);
- a saturated spot uses its clipped core together with its unsaturated wings (plain weighted
  centroid over both): the clipping is symmetric about the true centre, so the centroid stays
  unbiased (the flux does not; the blob is flagged);
- two LEDs merged into one component (elongated, two peaks with a dip between them) are split by
  deblending with Gaussian models, or rejected when they cannot be;
- size and shape checks reject what an LED cannot look like: area, elongation, PSF width and the
  peak-to-flux ratio (a Gaussian-like spot has flux ~= 2 pi sigma^2 peak; a reflection off a
  surface is flatter or larger);
- the centroid's noise (`sigma_xy_px`) is propagated from the image noise (background and read
  noise, measured from neighbouring-pixel differences) and the spot's own shot noise (the
  sensor's `shot_var_8bit`): a bright LED's centroid is mostly limited by its own photons.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace

import cv2
import numpy as np

from runtime.localization.gaussian_spots import PIXEL_VAR as _PIXEL_VAR
from runtime.localization.gaussian_spots import (
    deblend,
    window_noise,
    window_shapes,
    windowed_centroid,
    windowed_centroids,
)
from runtime.localization.glints import Glint, broad_glints, glint_model, segment_distance, streaks

#: Sparse sample (every n-th row, every m-th pixel along it) for the image's background and noise.
_SAMPLE_ROWS = 48
_SAMPLE_COLS = 6
#: Components up to this size (px, bounding box side) are measured in one batch of windows of
#: half-width `_BATCH_HALF_PX` (an LED's spot; larger ones are measured one by one).
_BATCH_BOX_PX = 9
_BATCH_HALF_PX = 7
#: Bright pixels are grouped in cells of this size (px); touching cells form one group.
_CELL_PX = 4
_LINE_TS = np.linspace(0.0, 1.0, 11).tolist()  #: samples of the line between two peaks


@dataclass(frozen=True)
class Blob:
    """One bright spot in an image (pixel units, image counts).

    `flux` is the background-subtracted flux, `peak` the brightest background-subtracted value,
    `sigma_px` the PSF width from the second moments (pixel integration removed), `elongation`
    the ratio of the moments' principal axes (1 for a round spot), `sigma_xy_px` the centroid's
    expected noise per axis (px) from the image noise. `merged` marks one of two spots split out
    of one component. `rejected` is None for an accepted blob, else why it is not taken as an
    LED (only returned with ``keep_rejected=True``).
    """

    x_px: float
    y_px: float
    flux: float
    area_px: int
    saturated: bool
    peak: float = 0.0
    sigma_px: float = 0.0
    elongation: float = 1.0
    merged: bool = False
    sigma_xy_px: float = 0.0
    rejected: str | None = None


@dataclass(frozen=True)
class BlobParams:
    """Thresholds of the blob detector (pixels, image counts)."""

    #: detection threshold: background + this many noise sigmas (the image's rms noise: at the
    #: darker corners, where the dimmest LEDs are, the noise is ~10 % lower, so ~7 sigmas there)
    snr_threshold: float = 6.5
    #: least threshold above the background, in counts of an 8-bit image (x256 for 16-bit):
    #: an MJPEG frame's ringing around a bright LED reaches 6-13 counts (quality 90), and a lower
    #: threshold joins it and the LEDs into crowds
    min_contrast_8bit: float = 10.0
    min_area_px: int = 1
    max_area_px: int = 900
    #: PSF width (second-moment sigma, px) an LED spot can have
    min_sigma_px: float = 0.45
    max_sigma_px: float = 4.0
    max_elongation: float = 1.6
    #: a spot wider than this times the image's typical LED spot is a glint, not an LED
    max_sigma_ratio: float = 1.8
    #: flux / (2 pi sigma^2 peak): ~1 for a Gaussian-like spot
    min_peak_ratio: float = 0.6
    max_peak_ratio: float = 1.6
    #: saturation level in image counts; None: the dtype's maximum
    saturation: int | None = None
    #: shot noise: variance (8-bit counts^2) per count of signal, the sensor's conversion gain
    #: in counts per electron (x256 for 16-bit); the simulated cameras' (drivers/sim/ir_camera.py:
    #: gain / electrons_per_dn) by default. A bright LED's centroid noise is mostly its own.
    shot_var_8bit: float = 0.25


DEFAULT_PARAMS = BlobParams()


def background_level(image: np.ndarray) -> tuple[float, float]:
    """(background, noise sigma) of an image in counts, from a sparse sample of its rows.

    The background is the sample's median. The noise comes from the differences of samples
    `_SAMPLE_COLS` apart along a row: a smooth falloff of the background across the image does
    not count as noise, and neither does JPEG's smoothing of neighbouring pixels hide it (the
    differences of adjacent pixels of an MJPEG frame see a third less). It is their rms once
    the few bright ones (LEDs, reflections: beyond 5 robust sigmas) are left out: an rms, not a
    MAD, because a MAD of the integer counts of an 8-bit image is 1 or 2, never in between.
    Floored at half a count (a noiseless image)."""
    return _background_levels([image])[0]


def _background_levels(images: Sequence[np.ndarray]) -> list[tuple[float, float]]:
    """`background_level` of images of one shape and dtype, in one pass over all their samples
    (the counts are integers, so every sum is exact and the figures are each image's own)."""
    # a few whole rows, sampled along them: few cache lines for many pixels
    sample = np.stack([im[_SAMPLE_ROWS // 2 :: _SAMPLE_ROWS, ::_SAMPLE_COLS] for im in images])
    # the counts, their differences and the sum of their squares in integers (exact, as the
    # float sum was), the narrowest that hold that sum: fewer bytes to move and compare; and
    # numpy's partition of int32 is vectorized where that of uint8 is not (a third the time)
    top = int(np.iinfo(sample.dtype).max)
    count = sample.shape[1] * sample.shape[2]
    wide = sample.astype(np.int32 if count * top * top < 2**31 else np.int64)
    bg = np.partition(wide.reshape(len(images), -1), count // 2, axis=1)[:, count // 2]
    d = np.diff(wide, axis=2).reshape(len(images), -1)
    ad = np.abs(d)
    mad = np.partition(ad, ad.shape[1] // 2, axis=1)[:, ad.shape[1] // 2]
    # within 5 robust sigmas: the differences are integers, so the bound's floor is the same test
    ok = ad <= np.floor(5.0 * 1.4826 * np.maximum(mad, 1.0)).astype(wide.dtype)[:, None]
    n_kept = np.count_nonzero(ok, axis=1)
    d *= ok  # the bright ones' differences to 0 (np.where with a scalar takes a slow path)
    sq = np.einsum("ij,ij->i", d, d)
    return [
        (float(b), max(math.sqrt(float(q) / (2 * int(n))) if n else 0.0, 0.5))
        for b, q, n in zip(bg, sq, n_kept)
    ]


def detect_blobs(
    image: np.ndarray, params: BlobParams = DEFAULT_PARAMS, *, keep_rejected: bool = False
) -> list[Blob]:
    """The LED-like bright spots of a 2-D uint8 or uint16 image.

    Rejected spots (too small or large, elongated, flat, cut by the border, ...) are left out
    unless `keep_rejected`, in which case they come back with `rejected` saying why.
    """
    return detect_blobs_in([image], params, keep_rejected=keep_rejected)[0]


def detect_blobs_in(
    images: Sequence[np.ndarray],
    params: BlobParams = DEFAULT_PARAMS,
    *,
    keep_rejected: bool = False,
) -> list[list[Blob]]:
    """`detect_blobs` of several images (a frame set), the same blobs: their bright pixels are
    grouped, and the lone spots of all of them measured, in one batch (the per-spot arithmetic
    costs per numpy call, not per spot)."""
    ctxs, boxes, which = _scan(images, params, keep_rejected)
    out: list[list[Blob]] = [[] for _ in images]
    if len(boxes) == 0:
        return out
    # a lone spot's window lies in its image: measured in the batch; the rest one by one
    r = _BATCH_HALF_PX
    small = np.maximum(boxes[:, 2], boxes[:, 3]) <= _BATCH_BOX_PX
    centre = boxes[:, :2] + boxes[:, 2:] // 2  # (x, y) px
    lo = centre - r >= 0
    hi = centre + r < np.array([im.shape[::-1] for im in images])[which]
    batch = small & lo[:, 0] & lo[:, 1] & hi[:, 0] & hi[:, 1]
    found, split = _measure_batch(images, ctxs, boxes[batch], which[batch], centre[batch])
    # per image: its larger components, then its lone spots at the border, then the split ones
    big: list[list] = [[] for _ in images]
    edge: list[list] = [[] for _ in images]
    for box, k, is_small, is_batch in zip(
        boxes.tolist(), which.tolist(), small.tolist(), batch.tolist()
    ):
        if not is_small:
            big[k].append(box)
        elif not is_batch:
            edge[k].append(box)
    for k in sorted(set(which.tolist())):
        out[k] = _finish(ctxs[k], found[k], big[k] + edge[k] + split[k])
    return out


def pixels_read(
    images: Sequence[np.ndarray], params: BlobParams = DEFAULT_PARAMS
) -> list[np.ndarray]:
    """Per image, a bool mask holding every pixel `detect_blobs_in` reads: the background
    sample, and each group of bright pixels with the windows measured around it (a margin past
    any window's reach; a group too large for an LED only itself). Every other pixel may be
    anything at or below the background: the blobs come out the same."""
    out = []
    _, boxes, which = _scan(images, params, True)
    for k, image in enumerate(images):
        mask = np.zeros(image.shape, bool)
        mask[_SAMPLE_ROWS // 2 :: _SAMPLE_ROWS, ::_SAMPLE_COLS] = True
        for x, y, w, h in boxes[which == k].tolist():
            m = 0 if w * h > 4 * params.max_area_px else max(16, max(w, h) // 2 + 2)
            mask[max(0, y - m) : y + h + m, max(0, x - m) : x + w + m] = True
        out.append(mask)
    return out


def _scan(images: Sequence[np.ndarray], params: BlobParams, keep_rejected: bool):
    """(per image its context, None where nothing rises above its threshold; the boxes (k, 4:
    x, y, w, h) of the groups of bright pixels of all the images, image after image, each in
    the raster order of its first cell; each box's image index (k,))."""
    for image in images:
        if not isinstance(image, np.ndarray) or image.ndim != 2:
            shape = getattr(image, "shape", image)
            raise ValueError(f"expected a 2-D grayscale image, got {shape!r}")
        if image.dtype not in (np.uint8, np.uint16):
            raise ValueError(f"expected a uint8 or uint16 image, got {image.dtype}")
    alike = len({(im.shape, im.dtype) for im in images}) == 1
    levels = _background_levels(images) if alike else [background_level(im) for im in images]
    ctxs: list[_Context | None] = []
    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    # the images' rows one above the other, cell rows apart: one grouping for all of them
    stride = (-(-max(im.shape[0] for im in images) // _CELL_PX) + 2) * _CELL_PX
    for k, (image, (bg, noise)) in enumerate(zip(images, levels)):
        eight = image.dtype == np.uint8
        sat = float(np.iinfo(image.dtype).max if params.saturation is None else params.saturation)
        contrast = params.min_contrast_8bit * (1.0 if eight else 256.0)
        thr = bg + max(params.snr_threshold * noise, contrast)
        # the one full-image pass: each row's maximum; only the rows with a bright pixel are
        # thresholded (spots cover a few rows each), one image at a time (a few small
        # temporaries, not one large one: large ones cost page faults)
        r = (image.max(axis=1) > thr).nonzero()[0] if thr < sat else np.zeros(0, np.int64)
        ctxs.append(_Context(image, bg, noise, thr, sat, params, keep_rejected) if len(r) else None)
        if len(r):
            # every such row holds a pixel above the threshold: never None
            xy = cv2.findNonZero(cv2.compare(image[r], thr, cv2.CMP_GT)).reshape(-1, 2)
            xs.append(xy[:, 0])
            ys.append(r[xy[:, 1]] + k * stride)
    if not xs:
        return ctxs, np.zeros((0, 4), np.int64), np.zeros(0, np.int64)
    width = max(im.shape[1] for im in images)
    boxes = _bright_groups(np.concatenate(xs).astype(np.int64), np.concatenate(ys), width)
    which = boxes[:, 1] // stride
    boxes[:, 1] -= which * stride
    return ctxs, boxes, which


def _finish(ctx: _Context, out: list[Blob], later: list[list[int]]) -> list[Blob]:
    """An image's blobs: its batch-measured spots `out`, then the components left for one-by-one
    measurement `later`, and the check of every width against the image's typical spot."""
    params = ctx.p
    # the PSF width of this image, from its clean single spots, for deblending crowded ones
    widths = [b.sigma_px for b in out if b.rejected is None]
    psf = statistics.median(widths) if widths else 1.2  # a few floats: numpy's call costs more
    for box in later:
        out.extend(_measure_one(ctx, box, psf, len(widths) >= 3))
    # an LED's spot is as wide as the optics make it: much wider ones are glints off surfaces
    if len(widths) >= 3:
        top = params.max_sigma_ratio * psf
        out = [
            b
            if b.rejected is not None or b.merged or b.sigma_px <= top
            else replace(b, rejected=f"PSF width {b.sigma_px:.2f} px > {top:.2f} (glint?)")
            for b in out
        ]
        if not ctx.keep_rejected:
            out = [b for b in out if b.rejected is None]
    return out


def _bright_groups(x: np.ndarray, y: np.ndarray, width: int) -> np.ndarray:
    """Boxes (k, 4: x, y, w, h) of the groups of above-threshold pixels (x, y: in raster
    order, of an image `width` px wide), pixels less than about `_CELL_PX` apart in one group
    (a spot, or spots whose wings overlap: a crowd to deblend), in the raster order of their
    first cell.

    The bright pixels are few: they are binned into cells of `_CELL_PX`, and touching cells
    (8-connected) joined by OpenCV's connected components on a grid of the occupied cell rows
    and columns only (an empty one between rows or columns that are not adjacent). A large
    bright region is one group of its own: it takes in only the spots whose cells touch it."""
    cx = x // _CELL_PX
    # in raster order the cell rows never decrease: a grid row per cell row
    gr = _packed(y // _CELL_PX)
    used = np.zeros(width // _CELL_PX + 1, np.int64)
    used[cx] = 1
    cols = used.nonzero()[0]
    used[cols] = _packed(cols)
    gc = used[cx]
    grid = np.zeros((int(gr[-1]) + 1, int(gc.max()) + 1), np.uint8)
    grid[gr, gc] = 1
    labels = cv2.connectedComponents(grid, connectivity=8, ltype=cv2.CV_32S)[1][gr, gc]
    order = np.argsort(labels, kind="stable")
    g, x, y, first = labels[order], x[order], y[order], (gr * len(used) + cx)[order]
    starts = np.concatenate(([0], (g[1:] != g[:-1]).nonzero()[0] + 1))
    x0, x1 = np.minimum.reduceat(x, starts), np.maximum.reduceat(x, starts)
    y0, y1 = np.minimum.reduceat(y, starts), np.maximum.reduceat(y, starts)
    boxes = np.column_stack([x0, y0, x1 - x0 + 1, y1 - y0 + 1])
    return boxes[np.argsort(np.minimum.reduceat(first, starts))]


def _packed(v: np.ndarray) -> np.ndarray:
    """Non-decreasing cell indices `v` renumbered from 0 with no empty index between
    neighbours and one between indices that are not adjacent: touching cells still touch, far
    ones stay apart, on a smaller grid."""
    step = np.empty_like(v)
    step[0] = 0
    np.subtract(v[1:], v[:-1], out=step[1:])
    return np.cumsum(np.minimum(step, 2))


@dataclass
class _Context:
    image: np.ndarray
    bg: float
    noise: float
    thr: float
    sat: float
    p: BlobParams
    keep_rejected: bool

    def wants(self, rejected: str | None) -> bool:
        """Whether a blob rejected for `rejected` (None: an LED) is returned."""
        return rejected is None or self.keep_rejected

    def keep(self, blob: Blob) -> list[Blob]:
        return [blob] if self.wants(blob.rejected) else []

    def reject(self, box: tuple[int, int, int, int], why: str, *args) -> list[Blob]:
        """A component rejected as a whole (`box`: x, y, w, h; `why.format(*args)` says why),
        kept only when rejects are asked for: the others are not built at all."""
        return [_box_blob(*box, why.format(*args))] if self.keep_rejected else []

    @property
    def numbers(self) -> tuple[float, float, float, float]:
        """What the batch measurement needs of its image: saturation, threshold over the
        background, noise variance and shot variance (counts)."""
        return (self.sat, self.thr - self.bg, self.noise**2, self.shot_var)

    @property
    def shot_var(self) -> float:
        """Variance (counts^2) per count of signal in this image's counts."""
        return self.p.shot_var_8bit * (1.0 if self.image.dtype == np.uint8 else 256.0)


def _border_median(win: np.ndarray) -> np.ndarray:
    """The median of the border pixels of each window of `win` (..., h, w), in its dtype: a
    batch of windows, or one window of image counts (exact in float32, so the same value)."""
    border = np.concatenate(
        [win[..., 0, :], win[..., -1, :], win[..., 1:-1, 0], win[..., 1:-1, -1]], -1
    )
    k = border.shape[-1] // 2
    return np.partition(border, k, axis=-1)[..., k]


def _measure_batch(images, ctxs, boxes, which, centre) -> tuple[list[list[Blob]], list[list]]:
    """Lone spots of the images of a frame set, all at once, in windows of half-width
    `_BATCH_HALF_PX` centred on `centre` ((k, 2) x, y px, inside their image): iterated
    Gaussian-windowed centroids. `boxes` (k, 4) and their image indices `which` (rising).

    A saturated spot is measured the same way: its clipped core and its wings are symmetric
    about its centre, which is still the fixed point of the windowed centroid (only the flux is
    lost). Returns per image its blobs and the boxes left for one-by-one measurement (more than
    one peak)."""
    found: list[list[Blob]] = [[] for _ in images]
    split: list[list] = [[] for _ in images]
    if len(boxes) == 0:
        return found, split
    r = _BATCH_HALF_PX
    n = 2 * r + 1
    ends = np.searchsorted(which, np.arange(len(images) + 1)).tolist()
    wins = []
    for image, lo, hi in zip(images, ends, ends[1:]):
        if hi > lo:
            # every window of the image as a view: the fancy index copies only the ones asked for
            h, w = image.shape
            view = np.lib.stride_tricks.as_strided(
                image, (h - n + 1, w - n + 1, n, n), image.strides * 2, writeable=False
            )
            wins.append(view[centre[lo:hi, 1] - r, centre[lo:hi, 0] - r].astype(np.float32))
    win = np.concatenate(wins)
    owner = which.tolist()
    ctx = next(c for c in ctxs if c is not None)  # the parameters, the same for every image
    # each window's image's numbers
    zero = (0.0,) * 4
    table = np.array([zero if c is None else c.numbers for c in ctxs])[which]
    sat, rel_thr = table[:, 0].astype(np.float32), table[:, 1].astype(np.float32)
    noise2, shot_var = table[:, 2], table[:, 3]
    sat_px = win >= sat[:, None, None]
    nsat = sat_px.sum(axis=(1, 2))
    v = win - _border_median(win)[:, None, None]
    flat = v.reshape(len(boxes), -1)
    peak = flat.max(axis=1)
    area = (flat > rel_thr[:, None]).sum(axis=1)
    total = np.maximum(flat.sum(axis=1), 1e-3)
    # start at the component's box centre (the brightest pixel of the window may be another's)
    xy0 = (boxes[:, :2] + (boxes[:, 2:] - 1) / 2 - centre).astype(np.float32)
    w = windowed_centroids(v, xy0, total, peak, r)
    sigma, elong = window_shapes(w, v)
    s2 = sigma**2 + _PIXEL_VAR
    flux = np.where(nsat > 0, total, w.fw * (1.0 + s2 / w.sw2))
    ratio = flux / np.maximum(2 * math.pi * s2 * peak, 1e-3)
    sig_xy = window_noise(w, v, noise2, shot_var)
    # a clipped core hides the profile: allow for a slightly asymmetric PSF
    sig_xy = np.where(nsat > 0, np.maximum(sig_xy, 0.015), sig_xy)
    p, wants = ctx.p, ctx.wants
    splits = (elong > p.max_elongation).tolist()  # two spots in one component? one by one
    # the unsaturated spots that pass `_shape_problem`, its tests on all at once (in float64,
    # as Python compares the floats): only the others are asked why
    fine = _shape_fine(p, area, sigma, elong, ratio).tolist()
    boxes_l = boxes.tolist()
    at = (centre + w.xy).tolist()
    columns = (flux, area, nsat, peak, sigma, elong, sig_xy, ratio)
    for i, ((bx, by), f, a, ns, pk, sg, el, sxy, rt) in enumerate(
        zip(at, *(c.tolist() for c in columns))
    ):
        if splits[i]:
            split[owner[i]].append(boxes_l[i])
            continue
        if ns:
            why = _saturated_problem(p, a, ns, el, sat_px[i])
        else:
            why = None if fine[i] else _shape_problem(p, a, sg, el, rt)
        if wants(why):
            found[owner[i]].append(_new_blob(bx, by, f, a, bool(ns), pk, sg, el, False, sxy, why))
    return found, split


#: Blob's fields, in order (`_new_blob`)
_BLOB_FIELDS = tuple(f.name for f in fields(Blob))


def _new_blob(*values) -> Blob:
    """Blob(*values), every field in order, without the frozen dataclass's __init__: its
    object.__setattr__ per field is most of the cost of a frame set's ~50 blobs."""
    blob = object.__new__(Blob)
    blob.__dict__.update(zip(_BLOB_FIELDS, values))
    return blob


def _saturated_problem(p: BlobParams, area: int, n_core: int, elong: float, core) -> str | None:
    """Why a saturated spot (`n_core` clipped pixels, `core` their mask) is not an LED's image,
    or None."""
    if area > p.max_area_px:
        return f"area {area} px > {p.max_area_px}"
    # a core of a few pixels is ragged: only a larger one has a meaningful shape of its own
    core_elong = _core_elongation(core) if n_core >= 8 else 1.0
    if elong > p.max_elongation or core_elong > p.max_elongation + 0.4:
        return f"saturated spot not round ({elong:.2f})"
    return None


def _shape_problem(p: BlobParams, area: int, sigma: float, elong: float, ratio: float):
    """Why an unsaturated spot is not an LED's image, or None."""
    if area < p.min_area_px:
        return f"area {area} px < {p.min_area_px}"
    if area > p.max_area_px:
        return f"area {area} px > {p.max_area_px}"
    if elong > p.max_elongation:
        return f"elongated ({elong:.2f} > {p.max_elongation})"
    if not p.min_sigma_px <= sigma <= p.max_sigma_px:
        return f"PSF width {sigma:.2f} px outside [{p.min_sigma_px}, {p.max_sigma_px}]"
    if not p.min_peak_ratio <= ratio <= p.max_peak_ratio:
        return (
            f"flux/peak {ratio:.2f} not that of an LED spot "
            f"(expected {p.min_peak_ratio}..{p.max_peak_ratio})"
        )
    return None


def _shape_fine(p: BlobParams, area, sigma, elong, ratio) -> np.ndarray:
    """Per spot, whether `_shape_problem` finds nothing (arrays of the same length)."""
    sigma, elong, ratio = (np.asarray(a, np.float64) for a in (sigma, elong, ratio))
    return (
        (area >= p.min_area_px)
        & (area <= p.max_area_px)
        & (elong <= p.max_elongation)
        & (sigma >= p.min_sigma_px)
        & (sigma <= p.max_sigma_px)
        & (ratio >= p.min_peak_ratio)
        & (ratio <= p.max_peak_ratio)
    )


def _measure_one(ctx: _Context, box: Sequence[int], psf: float, psf_known: bool) -> list[Blob]:
    """One component or crowd in a window fitted to it: wide spots, crowded or merged spots."""
    p = ctx.p
    x0, y0, w, h = (int(t) for t in box)
    h_img, w_img = ctx.image.shape
    if w * h > 4 * p.max_area_px:
        return ctx.reject((x0, y0, w, h), "larger than an LED")
    pad = max(4, int(math.ceil(3 * psf)) + 1, max(w, h) // 2)
    if x0 - pad < 0 or y0 - pad < 0 or x0 + w + pad > w_img or y0 + h + pad > h_img:
        # an LED cut by the image border has a biased centroid; another camera may see it whole
        return ctx.reject((x0, y0, w, h), "on the image border")
    ox, oy = x0 - pad, y0 - pad
    raw = ctx.image[oy : y0 + h + pad, ox : x0 + w + pad]
    win = raw.astype(np.float32)
    v = win - float(_border_median(raw))
    core = win >= ctx.sat
    area = int(np.count_nonzero(v > (ctx.thr - ctx.bg)))  # a bool sum without its int copy
    if area > p.max_area_px:
        return ctx.reject((x0, y0, w, h), "area {} px > {}", area, p.max_area_px)
    n_core = int(np.count_nonzero(core))
    if not n_core and psf_known:
        # a few LED spots give flux / peak up to ~3 x 2 pi psf^2; a glint or streak far more
        width = math.sqrt(max(float(v.sum()), 0.0) / (2 * math.pi * max(float(v.max()), 1e-3)))
        if width > 1.25 * p.max_sigma_ratio * psf:
            return ctx.reject((x0, y0, w, h), "spread {:.1f} px: a glint, not LEDs", width)
    cores: list[np.ndarray] = []
    free = v
    if n_core:
        n_parts, labels = cv2.connectedComponents(core.astype(np.uint8), connectivity=8)
        cores = [labels == k for k in range(1, n_parts)]
        k = 2 * int(math.ceil(3 * psf)) + 1
        near = cv2.dilate(
            core.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
        )
        free = np.where(near > 0, 0.0, v).astype(np.float32)
    peaks = _separate_peaks(free, ctx.thr - ctx.bg)
    if len(cores) + len(peaks) == 0:
        return ctx.reject((x0, y0, w, h), "no peak")
    if len(cores) + len(peaks) >= 2:
        glints = broad_glints(free, psf, p.max_sigma_ratio * psf, ctx.thr - ctx.bg)
        lines = streaks(free, psf, ctx.thr - ctx.bg)
        if not glints and not lines:
            return _split_crowd(ctx, v, cores, peaks, psf, ox, oy, area)
        # one glint or streak, not its noise peaks; the LEDs beside it measured without it
        model = glint_model(v.shape, glints)
        peaks = _separate_peaks(free - model - 5 * np.sqrt(ctx.shot_var * model), ctx.thr - ctx.bg)
        # (an LED in the window outside this group is measured in its own)
        peaks = [
            (r, c)
            for r, c in peaks
            if pad <= r < pad + h
            and pad <= c < pad + w
            and all(segment_distance(seg, c, r) >= 2 * psf + 1 for seg in lines)
        ]
        out = [_glint_blob(ox, oy, g) for g in glints if ctx.keep_rejected]
        out += [_streak_blob(ox, oy, seg) for seg in lines if ctx.keep_rejected]
        leds = _split_crowd(ctx, v - model, cores, peaks, psf, ox, oy, area)
        return out + (leds if peaks or cores else [])
    # core + wings: every pixel clearly above the noise, weighted by its value
    m = cv2.moments(np.where(v > 3.0 * ctx.noise, v, 0.0).astype(np.float32))
    if m["m00"] <= 0:
        return ctx.reject((x0, y0, w, h), "no flux")
    mu20, mu02, mu11 = m["mu20"] / m["m00"], m["mu02"] / m["m00"], m["mu11"] / m["m00"]
    half_tr = (mu20 + mu02) / 2
    rad = math.sqrt(max((mu20 - mu02) ** 2 / 4 + mu11**2, 0.0))
    elong = math.sqrt((half_tr + rad) / max(half_tr - rad, 1e-3))
    sigma = math.sqrt(max(half_tr - _PIXEL_VAR, 1e-4))
    peak = float(v.max())
    flux = float(m["m00"])
    if n_core:
        why = _saturated_problem(p, area, n_core, elong, core)
    else:
        ratio = flux / max(2 * math.pi * (sigma**2 + _PIXEL_VAR) * peak, 1e-3)
        why = _shape_problem(p, area, sigma, elong, ratio)
    if not ctx.wants(why):  # measured no further: nothing of it is returned
        return []
    spread = max(half_tr, 0.25)
    sig_xy = math.sqrt(ctx.noise**2 * max(area, 1) * spread + ctx.shot_var * flux * spread) / flux
    x, y = m["m10"] / m["m00"], m["m01"] / m["m00"]
    if not n_core:  # the windowed centroid is less noisy than the plain one
        ys, xs = np.indices(v.shape, dtype=np.float32)
        s = min(max(sigma, 0.5), 4.0)
        wx, wy, _ = windowed_centroid(v[None], xs, ys, np.array([x]), np.array([y]), s, steps=4)
        x, y = float(wx[0]), float(wy[0])
    # the clipped core hides the profile: allow for a slightly asymmetric PSF
    sig_xy = float(max(sig_xy, 0.015 if n_core else 0.0))
    blob = Blob(ox + x, oy + y, flux, area, bool(n_core), peak, sigma, elong, False, sig_xy, why)
    return ctx.keep(blob)


def _glint_blob(ox: int, oy: int, g: Glint) -> Blob:
    why = f"PSF width {g.sigma_px:.2f} px: a glint, not an LED"
    return Blob(ox + g.x_px, oy + g.y_px, g.flux, 0, False, g.peak, g.sigma_px, rejected=why)


def _streak_blob(ox: int, oy: int, seg) -> Blob:
    x0, y0, x1, y1 = seg
    why = f"streak {math.hypot(x1 - x0, y1 - y0):.0f} px long: a reflection, not LEDs"
    return Blob(ox + (x0 + x1) / 2, oy + (y0 + y1) / 2, 0.0, 0, False, rejected=why)


def _box_blob(x0: int, y0: int, w: int, h: int, why: str) -> Blob:
    return Blob(x0 + (w - 1) / 2, y0 + (h - 1) / 2, 0.0, w * h, False, rejected=why)


def _core_elongation(core: np.ndarray) -> float:
    ys, xs = np.nonzero(core)
    if len(xs) < 3:
        return 1.0
    c = np.cov(np.vstack([xs, ys]).astype(np.float64)) + np.eye(2) * _PIXEL_VAR
    ev = np.linalg.eigvalsh(c)
    return float(math.sqrt(ev[1] / max(ev[0], 1e-9)))


def _separate_peaks(v: np.ndarray, floor: float) -> list[tuple[int, int]]:
    """(row, col) of the local maxima above `floor` that are separate spots: at least 2 px apart
    with a dip of at least 15 % on the line to the nearest kept one (plain Python: a few dozen)."""
    dil = cv2.dilate(v, np.ones((3, 3), np.uint8))
    cand = np.argwhere((v >= dil) & (v > floor))
    if len(cand) < 2:
        return [(int(r), int(c)) for r, c in cand]
    vals = v[cand[:, 0], cand[:, 1]]
    order = np.argsort(-vals, kind="stable")  # brightest first, ties in raster order
    cand, dip = cand[order].tolist(), (vals[order] * 0.85).tolist()  # float32, as v is
    rows = v.tolist()
    kept = [tuple(cand[0])]
    for (r, c), limit in zip(cand[1:], dip[1:]):
        k = min(kept, key=lambda k: math.hypot(r - k[0], c - k[1]))
        if math.hypot(r - k[0], c - k[1]) < 2.0:
            continue
        line = [rows[round(k[0] + t * (r - k[0]))][round(k[1] + t * (c - k[1]))] for t in _LINE_TS]
        if min(line) < limit:
            kept.append((r, c))
    return kept


def _split_crowd(ctx: _Context, v, cores, peaks, psf: float, ox: int, oy: int, area: int):
    """Several spots in one window: unsaturated ones deblended against Gaussian models of their
    unsaturated neighbours, saturated ones at their core's centroid (a neighbour's wings shift
    that a little). All are flagged merged, with a larger centroid noise."""
    out: list[Blob] = []
    parts = deblend(v, peaks, psf) if peaks else []
    if parts is None:
        return []
    for x, y, f, pk in parts:
        # background noise over the spot's ~4 pi psf^2 pixels and its own shot noise, doubled
        # for the neighbour's wings left in it
        f = max(f, 1e-3)
        bg_part = ctx.noise * 4.0 * math.pi * psf * psf
        sig = 2.0 * math.sqrt(bg_part**2 + ctx.shot_var * f * psf * psf) / f
        part_area = area // (len(parts) + len(cores))
        sig = float(max(sig, 0.05))
        out.extend(ctx.keep(Blob(ox + x, oy + y, f, part_area, False, pk, psf, 1.0, True, sig)))
    for core in cores:
        ys, xs = np.nonzero(core)
        x, y, f, pk = ox + xs.mean(), oy + ys.mean(), v[ys, xs].sum(), v[ys, xs].max()
        why = None if len(xs) >= 2 else "tiny saturated core beside another spot"
        blob = Blob(
            float(x), float(y), float(f), len(xs), True, float(pk), 0.0, 1.0, True, 0.15, why
        )
        out.extend(ctx.keep(blob))
    return out
