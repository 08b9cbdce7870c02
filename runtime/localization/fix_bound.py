"""The error bound of an LED fix: a radius (m) that contains the true position in >= 99 % of fixes.

The error model. A fix is a weighted least-squares rigid fit (weights w_i = 2 / trace N_i) of
the robot's LED pattern to its LED points on their plane; linearised, its position moves by
sum_i G_i delta_i when point i moves by delta_i (G_i: point i's 2 x 2 block of the position rows
of (J^T W J)^-1 J^T W, J the pose Jacobian). The position error is the sum of two independent
2-D errors:

1. **Noise** e_n: point i's centroid noise, covariance N_i (m^2 on the LED plane: the blob's
   pixel noise through the lens and the plane, runtime/localization/led_localizer.py). cov(e_n) = s^2 sum_i
   G_i N_i G_i^T (the sandwich: the weights are scalars, N_i need not be round), so it grows
   when few LEDs are seen or they lie on one side of the robot. The scale s^2 comes from the
   residuals (chi^2 / dof, pooled over every robot of the frame set: they share the cameras and
   the noise), shrunk towards 1 by `prior_dof` pseudo-observations so that three LEDs (3
   degrees of freedom) cannot talk the bound down. Its radius r_n: the `quantile` radius of
   that Gaussian, widened by F(nu, dof) / (chi^2(nu) / nu) for the estimated scale (nu:
   Patnaik's degrees of freedom of its shape).
2. **Calibration** e_c: where a camera's file puts a point of the LED plane differs from where
   the true camera sees it by d_c, which no residual shows (over a robot's 0.3 m footprint d_c
   is one vector: all its LEDs move together). The file states its size, floor.rms_m = rho_c
   (the rms of |d_c| over the image); d_c is modelled as a 2-D circular Gaussian of that rms
   (covariance rho_c^2 / 2 I), independent between cameras, scaled by k_c(u): smaller inside,
   larger towards the image corners, its rms over the image 1 as the file's figure means it
   (runtime/localization/calibration_scale.py). A fused point i moves
   by S_ic d_c (S_ic = cov_i info_ic k_c(u_i): camera c's share of it), so e_c = sum_c A_c d_c
   with A_c = sum_i G_i S_ic and cov(e_c) = sum_c A_c A_c^T rho_c^2 / 2. Its radius r_c: seen
   by one camera A = k I and r_c = sqrt(ln(1 / (1 - q))) k rho = 2.146 k rho at q = 99 %
   (`cal_factor`; k = 0.91 inside the lab lenses' corners); a robot seen by two cameras
   averages their independent errors
   (down to rho / sqrt(2)).

The bound is sqrt(r_n^2 + r_c^2) + `floor_m` (what neither part sees: LED height, robot tilt).
For independent 2-D Gaussian errors the root sum of squares of the exact `quantile` radii is
never below the `quantile` radius of their sum (exact when both are circular; checked in
tests/runtime/test_led_fix_bound.py), so the worst-case sum r_n + 2.146 rho_max that the bound
used to be, at 99.5 % and with the worst camera's rms for every fix, is not needed. Radii are
exact for every shape: the CDF of |e|^2 integrated over the angle, the radius tabulated once per
quantile against the eigenvalue ratio (Patnaik's moment match is up to 2 % low in between a
line and a circle).

Against the simulator (drivers/sim/ir_camera.py: the true pose refit by solvePnP to perturbed
intrinsics, plus 0.2 mm / 0.004 deg of pose error; 30 seeds x 100 frame sets of
benchmarks/localize.py): the noise part's |e_n|^2 over its variance follows chi^2(2) (mean 1.95,
99th percentile 9.0 for 9.2); the calibration error is mostly a per-camera offset (the refit
moves the camera's centre, which the LED plane 0.45 m above the floor sees), 0.84-0.97 rho rms
inside image radius 1, but 1.2-3.3 rho in the corners (radius 1.05-1.3); one-camera fixes have
|e_c| / rho at 1.86 (99th percentile, the model: 2.146). Without the corner scale 13 of 14 fixes
beyond their bound were in the corners (99.77 % honest, seeds down to 98.9 %). With it, scaled
to the file's figure over the image (`benchmarks/localize.py --sets 200 --seed 0 1 2`, files
stating each camera's own error): 99.83 % of fixes within their bound (8-bit; seeds 99.75-100 %)
and 99.92 % (16-bit), median bound / median error 2.8.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq
from scipy.special import chdtri, fdtri


@dataclass(frozen=True)
class BoundParams:
    """How the bound is made (metres)."""

    #: share of fixes the bound must contain
    quantile: float = 0.99
    #: pseudo-observations of the expected noise that the residual scale is shrunk towards
    prior_dof: float = 30.0
    #: what no residual shows (LED height, tilt, PSF asymmetry)
    floor_m: float = 0.00001

    def __post_init__(self):
        if not 0.5 < self.quantile < 1.0:
            raise ValueError(f"quantile {self.quantile}: expected a share in (0.5, 1)")

    @property
    def cal_factor(self) -> float:
        """The calibration radius of a fix seen by one camera per unit of its floor rms_m:
        the `quantile` radius of a circular 2-D Gaussian per unit of its rms radius."""
        return math.sqrt(-math.log1p(-self.quantile))


DEFAULT_BOUND = BoundParams()

#: Angles of the trapezoid rule for the CDF of |e|^2 (periodic and smooth: exact to ~1e-12).
_ANGLES = np.linspace(0.0, math.pi / 2, 64, endpoint=False) + math.pi / 256
#: Nodes (eigenvalue ratio l2 / l1 in [0, 1], evenly spaced) of the tabulated quantile radius.
_RATIOS = np.linspace(0.0, 1.0, 65)


def _cdf(r2: float, l1: float, l2: float) -> float:
    """P(l1 z1^2 + l2 z2^2 <= r2) for standard normal z1, z2: in polar coordinates of z the
    radius^2 is chi^2(2) (exp-distributed), the angle uniform."""
    v = l1 * np.cos(_ANGLES) ** 2 + l2 * np.sin(_ANGLES) ** 2
    return float(np.mean(-np.expm1(-r2 / (2 * v))))


@functools.lru_cache(maxsize=8)
def _radius_table(q: float) -> np.ndarray:
    """The `q` radius of a 2-D Gaussian with eigenvalues (1, t) at each t of `_RATIOS`."""
    out = [math.sqrt(float(chdtri(1, 1 - q)))]  # t = 0: a line
    for t in _RATIOS[1:]:
        hi = 1.01 * float(chdtri(2, 1 - q))  # the circle of variance 1 per axis lies within
        out.append(math.sqrt(brentq(lambda r2, t=t: _cdf(r2, 1.0, t) - q, 0.5, hi, xtol=1e-12)))
    return np.array(out)


def _eigenvalues(cov: np.ndarray) -> tuple[float, float]:
    """(smaller, larger) eigenvalue of a symmetric 2 x 2 matrix, floored at 0."""
    return _eigen2(float(cov[0, 0]), 0.5 * float(cov[0, 1] + cov[1, 0]), float(cov[1, 1]))


def _eigen2(a: float, b: float, d: float) -> tuple[float, float]:
    """`_eigenvalues` of [[a, b], [b, d]]."""
    half_tr = 0.5 * (a + d)
    rad = math.sqrt(0.25 * (a - d) ** 2 + b * b)
    return max(half_tr - rad, 0.0), max(half_tr + rad, 0.0)


@functools.lru_cache(maxsize=8)
def _radius_list(q: float) -> tuple[float, ...]:
    """`_radius_table` as plain floats (a lookup per fix)."""
    return tuple(_radius_table(q).tolist())


def gaussian_radius_m(cov: np.ndarray, q: float) -> float:
    """The `q` radius (m) of a zero-mean 2-D Gaussian error of covariance `cov` (m^2).

    Linear interpolation in the eigenvalue ratio: the radius is convex in it, so the chords
    lie above (by < 0.1 % with 65 nodes), never below."""
    return _radius_of(*_eigenvalues(cov), q)


def _radius_of(lo: float, hi: float, q: float) -> float:
    """`gaussian_radius_m` of a covariance of eigenvalues lo <= hi (m^2)."""
    if hi <= 0:
        return 0.0
    table = _radius_list(q)
    at = min(lo / hi, 1.0) * (len(table) - 1)
    k = min(int(at), len(table) - 2)
    return math.sqrt(hi) * (table[k] + (at - k) * (table[k + 1] - table[k]))


def noise_radius_m(cov_pos: np.ndarray, scale2: float, dof: float, q: float) -> float:
    """The `q` radius of a 2-D Gaussian position error of covariance scale2 * cov_pos, the
    scale estimated with `dof` degrees of freedom: the exact radius for a known scale, widened
    by F(nu, dof) / (chi^2(nu) / nu) (nu: Patnaik's degrees of freedom of the shape)."""
    a, d = float(cov_pos[0, 0]), float(cov_pos[1, 1])
    return _noise_radius(a, float(cov_pos[0, 1]), float(cov_pos[1, 0]), d, scale2, dof, q)


def _noise_radius(a, b, c, d, scale2: float, dof: float, q: float) -> float:
    """`noise_radius_m` of the covariance [[a, b], [c, d]] (m^2)."""
    l2, l1 = _eigen2(a, 0.5 * (b + c), d)
    if l1 <= 0:
        return 0.0
    nu = (l1 + l2) ** 2 / (l1 * l1 + l2 * l2)
    widen = float(fdtri(nu, dof, q)) * nu / float(chdtri(nu, 1 - q)) if math.isfinite(dof) else 1.0
    lo, hi = _eigen2(a * scale2, 0.5 * (b * scale2 + c * scale2), d * scale2)
    return _radius_of(lo, hi, q) * math.sqrt(max(widen, 1.0))


def pooled_scale(chi2: float, dof: float, prior_dof: float) -> tuple[float, float]:
    """(s^2, dof) of the residual scale, shrunk towards 1 by `prior_dof` pseudo-observations."""
    return (chi2 + prior_dof) / (dof + prior_dof), dof + prior_dof


def calibration_cov_m2(gain: np.ndarray, shares: np.ndarray, rms_m: Sequence[float]) -> np.ndarray:
    """cov(e_c) (2 x 2, m^2) of a fix's position from the cameras' calibration errors.

    `gain`: (2, 2n) the fit's position response to the points (rows x, y; columns x0, y0, ...);
    `shares`: (n, m, 2, 2) each point's share of each of m cameras (cov_i info_ic: the fused
    point moves by share @ d when camera c's points move by d; they sum to I over c);
    `rms_m`: (m,) each camera's calibration rms on the LED plane."""
    g = np.asarray(gain, float).reshape(2, -1, 2).transpose(1, 0, 2)  # (n, 2, 2): G_i
    blocks = [tuple(gi.reshape(4).tolist()) for gi in g]
    xx, xy, yy = _calibration_plain(blocks, np.asarray(shares, float).tolist(), rms_m)
    return np.array([[xx, xy], [xy, yy]])


def fix_bound_m(
    leds_m: np.ndarray,
    heading_rad: float,
    point_cov_m2: np.ndarray,
    scale2: float,
    dof: float,
    cal_shares: np.ndarray,
    cal_rms_m: Sequence[float],
    params: BoundParams = DEFAULT_BOUND,
) -> float:
    """The bound (m) of a fix fitted to robot-frame LEDs (n, 2).

    `point_cov_m2`: (n, 2, 2) each LED point's noise covariance; the fit weighs point i by
    2 / trace(cov_i), as `runtime.localization.led_matching.identify` does. `scale2` and `dof` come from
    `pooled_scale`. `cal_shares`: (n, m, 2, 2) each point's share of each of the m cameras that
    saw it, `cal_rms_m` (m,) those cameras' calibration rms on the LED plane (floor.rms_m)."""
    leds = np.asarray(leds_m, float).tolist()
    n = len(leds)
    cov_pts = np.asarray(point_cov_m2, float).reshape(n, 2, 2).tolist()
    cov, blocks = _fit_plain(leds, heading_rad, cov_pts)
    noise = _noise_radius(*cov, scale2, dof, params.quantile)
    shares = np.asarray(cal_shares, float).reshape(n, -1, 2, 2).tolist()
    cal = _radius_of(*_eigen2(*_calibration_plain(blocks, shares, cal_rms_m)), params.quantile)
    return math.hypot(noise, cal) + params.floor_m


def _fit_plain(leds: list, heading_rad: float, cov_pts: list):
    """`fit_position_cov_m2` in plain floats (numpy's cost is per call, and a fit has 3 to 10
    LEDs): the covariance as (xx, xy, yx, yy) and each point's gain block G_i as
    (g00, g01, g10, g11)."""
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    w = [2.0 / max(q[0][0] + q[1][1], 1e-18) for q in cov_pts]
    g = [(-s * lx - c * ly, c * lx - s * ly) for lx, ly in leds]
    # the four sums in one pass, each added up in order (as sum() does)
    a = b = e = sw = 0.0
    for wi, (gx, gy) in zip(w, g):
        a += wi * (gx * gx + gy * gy)
        b += wi * gx
        e += wi * gy
        sw += wi
    # the position rows of [[a, b, e], [b, sw, 0], [e, 0, sw]]^-1, by cofactors
    det = a * sw - b * b - e * e
    m0 = (-b / det, (a * sw - e * e) / (sw * det), b * e / (sw * det))
    m1 = (-e / det, b * e / (sw * det), (a * sw - b * b) / (sw * det))
    blocks = []
    xx = xy = yx = yy = 0.0
    for wi, (gx, gy), ((c00, c01), (c10, c11)) in zip(w, g, cov_pts):
        g00, g01 = wi * (m0[0] * gx + m0[1]), wi * (m0[0] * gy + m0[2])
        g10, g11 = wi * (m1[0] * gx + m1[1]), wi * (m1[0] * gy + m1[2])
        blocks.append((g00, g01, g10, g11))
        # G C G^T
        t00, t01 = g00 * c00 + g01 * c10, g00 * c01 + g01 * c11
        t10, t11 = g10 * c00 + g11 * c10, g10 * c01 + g11 * c11
        xx += t00 * g00 + t01 * g01
        xy += t00 * g10 + t01 * g11
        yx += t10 * g00 + t11 * g01
        yy += t10 * g10 + t11 * g11
    return (xx, xy, yx, yy), blocks


def _calibration_plain(blocks: list, shares: list, rms_m: Sequence[float]):
    """`calibration_cov_m2` in plain floats from `_fit_plain`'s blocks and the shares (n, m, 2,
    2, nested lists): (xx, xy, yy) of the covariance."""
    xx = xy = yy = 0.0
    for c, rho in enumerate(rms_m):
        a00 = a01 = a10 = a11 = 0.0
        for (g00, g01, g10, g11), point in zip(blocks, shares):
            (s00, s01), (s10, s11) = point[c]
            a00 += g00 * s00 + g01 * s10
            a01 += g00 * s01 + g01 * s11
            a10 += g10 * s00 + g11 * s10
            a11 += g10 * s01 + g11 * s11
        rho2 = float(rho) ** 2 / 2
        xx += (a00 * a00 + a01 * a01) * rho2
        xy += (a00 * a10 + a01 * a11) * rho2
        yy += (a10 * a10 + a11 * a11) * rho2
    return xx, xy, yy


def fit_position_cov_m2(
    leds_m: np.ndarray, heading_rad: float, point_cov_m2: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The fit's position covariance (2 x 2, m^2, unit noise scale) and its position gain
    (2, 2n: the response of x, y to the points x0, y0, x1, ...), for robot-frame LEDs (n, 2)
    whose points have noise covariances (n, 2, 2) and are weighted by 2 / trace (the sandwich
    sum G_i cov_i G_i^T: the scalar weights are not the inverse covariances).

    Point i's rows of the pose Jacobian are [g_i, I] (g_i = R(heading) perp(led_i)), so
    J^T W J and G_i = [(J^T W J)^-1]_xy J_i^T w_i are written out (n is 3 to 10)."""
    leds = np.asarray(leds_m, float).tolist()
    cov_pts = np.asarray(point_cov_m2, float).reshape(len(leds), 2, 2).tolist()
    (xx, xy, yx, yy), blocks = _fit_plain(leds, heading_rad, cov_pts)
    g = np.array(blocks).reshape(-1, 2, 2)  # (n, 2, 2): G_i
    return np.array([[xx, xy], [yx, yy]]), g.transpose(1, 0, 2).reshape(2, -1)
