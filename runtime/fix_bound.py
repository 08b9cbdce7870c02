"""The error bound of an LED fix: a radius (m) that contains the true position in >= 99 % of fixes.

Three parts, added (each a `quantile` radius of its own error, 99.5 % by default so that the
share of fixes within their bound stays above 99 % also where the noise model is a little off;
adding them is conservative):

1. **Noise**, from the least-squares fit itself. Each LED point has an expected noise sigma_i
   (its blob's centroid noise, in metres on the LED plane). The fit's covariance at the robot's
   origin is s^2 (J^T W J)^-1 (J: the pose Jacobian, W = 1/sigma_i^2), so the bound grows when
   few LEDs are seen or they lie on one side of the robot. The scale s^2 comes from the
   residuals: chi^2 / dof, pooled over every robot fitted in the same frame set (they share the
   cameras and the noise) and shrunk towards 1 by `prior_dof` pseudo-observations of the
   expected noise, so that three LEDs (3 degrees of freedom) cannot talk the bound down. The
   radius is the `quantile` of a 2-D error with that covariance whose scale is estimated
   with dof degrees of freedom (`noise_radius_m`).
2. **Calibration**: the camera's own error, which residuals cannot show (it moves all LEDs of a
   robot together): `cal_factor` x the calibration file's floor rms_m (the worst camera used).
3. **Floor**: what neither sees (LED height and robot tilt, PSF asymmetry): `floor_m`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import fdtri


@dataclass(frozen=True)
class BoundParams:
    """How the bound is made (metres)."""

    #: share of fixes the bound must contain
    quantile: float = 0.995
    #: pseudo-observations of the expected noise that the residual scale is shrunk towards
    prior_dof: float = 30.0
    #: 99 % radius of a 2-D Gaussian error per unit of its rms radius: sqrt(ln 100)
    cal_factor: float = 2.146
    #: what no residual shows (LED height, tilt, PSF asymmetry)
    floor_m: float = 0.00001


DEFAULT_BOUND = BoundParams()


def pose_information(leds_m: np.ndarray, heading_rad: float, weights: np.ndarray) -> np.ndarray:
    """J^T W J (3 x 3, order heading, x, y) of the rigid fit of robot-frame LEDs (n, 2)."""
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    # d(world point)/d(heading) = R(heading) perp(led), perp(x, y) = (-y, x)
    gx = -s * leds_m[:, 0] - c * leds_m[:, 1]
    gy = c * leds_m[:, 0] - s * leds_m[:, 1]
    n = len(leds_m)
    jac = np.zeros((2 * n, 3))
    jac[0::2, 0], jac[1::2, 0] = gx, gy
    jac[0::2, 1] = 1.0
    jac[1::2, 2] = 1.0
    w = np.repeat(weights, 2)
    return jac.T @ (jac * w[:, None])


def noise_radius_m(cov_pos: np.ndarray, scale2: float, dof: float, q: float) -> float:
    """The `q` radius of a 2-D Gaussian position error of covariance scale2 * cov_pos, the
    scale estimated with `dof` degrees of freedom.

    |e|^2 = l1 z1^2 + l2 z2^2 (l: the eigenvalues) is taken as c chi^2(nu) with c and nu
    matching its mean and variance (Patnaik: exact for a circular error and for a line), and the
    estimated scale turns chi^2(nu) / nu into F(nu, dof)."""
    l2, l1 = (max(float(v), 0.0) for v in np.linalg.eigvalsh(cov_pos))
    if l1 <= 0:
        return 0.0
    c = (l1 * l1 + l2 * l2) / (l1 + l2)
    nu = (l1 + l2) ** 2 / (l1 * l1 + l2 * l2)
    return math.sqrt(c * nu * float(fdtri(nu, dof, q)) * scale2)


def pooled_scale(chi2: float, dof: float, prior_dof: float) -> tuple[float, float]:
    """(s^2, dof) of the residual scale, shrunk towards 1 by `prior_dof` pseudo-observations."""
    return (chi2 + prior_dof) / (dof + prior_dof), dof + prior_dof


def fix_bound_m(
    leds_m: np.ndarray,
    heading_rad: float,
    sigmas_m: np.ndarray,
    scale2: float,
    dof: float,
    cal_rms_m: float,
    params: BoundParams = DEFAULT_BOUND,
) -> float:
    """The bound (m) of a fix fitted to robot-frame LEDs (n, 2) seen with noise `sigmas_m`.

    `scale2` and `dof` come from `pooled_scale`; `cal_rms_m` is the calibration's floor rms
    (0 when unknown)."""
    info = pose_information(np.asarray(leds_m, float), heading_rad, 1.0 / np.square(sigmas_m))
    cov = np.linalg.inv(info)[1:, 1:]
    noise = noise_radius_m(cov, scale2, dof, params.quantile)
    return noise + params.cal_factor * cal_rms_m + params.floor_m
