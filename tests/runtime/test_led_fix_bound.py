"""The error bound of an LED fix (runtime/localization/fix_bound.py): exact Gaussian quantile radii, root sum
of squares of the noise and calibration parts, cameras' independent errors averaged, and the
whole bound honest (>= 99 %) and not wasteful (median <= 3x the median error) on fits of the
error model it assumes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from runtime.localization.fix_bound import (
    DEFAULT_BOUND,
    BoundParams,
    calibration_cov_m2,
    fit_position_cov_m2,
    fix_bound_m,
    gaussian_radius_m,
    noise_radius_m,
)
from runtime.localization.led_matching import rigid_fit, transform

LEDS = np.array([[0.117, -0.02], [-0.075, 0.09], [0.034, 0.13], [-0.004, -0.159], [0.136, 0.084]])


def circular(n: int, sigma_m: float) -> np.ndarray:
    return np.repeat((np.eye(2) * sigma_m**2)[None], n, axis=0)


def one_camera(n: int) -> np.ndarray:
    return np.repeat(np.eye(2)[None, None], n, axis=0)


def sample_radius(cov: np.ndarray, q: float, n: int, rng) -> float:
    z = rng.multivariate_normal([0.0, 0.0], cov, n)
    return float(np.quantile(np.linalg.norm(z, axis=1), q))


@pytest.mark.parametrize("ratio", [0.0, 0.1, 0.3, 0.6, 1.0])
def test_the_gaussian_radius_is_the_exact_quantile_for_every_shape(ratio):
    rng = np.random.default_rng(3)
    angle = 0.7
    r = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    cov = r @ np.diag([4e-6, 4e-6 * ratio]) @ r.T
    mc = sample_radius(cov, 0.99, 400_000, rng)
    radius = gaussian_radius_m(cov, 0.99)
    assert radius == pytest.approx(mc, rel=0.01)
    assert radius >= mc * 0.995  # never below (the interpolation's chords lie above)


def test_a_circular_error_has_radius_sqrt_ln_100_times_its_rms():
    rho = 0.001
    assert gaussian_radius_m(np.eye(2) * rho**2 / 2, 0.99) == pytest.approx(2.146 * rho, rel=1e-3)
    assert DEFAULT_BOUND.cal_factor == pytest.approx(math.sqrt(math.log(100.0)))


def test_the_root_sum_of_squares_of_two_radii_contains_the_sum_of_the_errors():
    rng = np.random.default_rng(5)
    for _ in range(12):
        a, b = rng.normal(size=(2, 2)), rng.normal(size=(2, 2))
        c1, c2 = a @ a.T * rng.uniform(0.01, 1.0), b @ b.T
        rss = math.hypot(gaussian_radius_m(c1, 0.99), gaussian_radius_m(c2, 0.99))
        z = rng.multivariate_normal([0.0, 0.0], c1 + c2, 200_000)
        assert np.mean(np.linalg.norm(z, axis=1) <= rss) >= 0.9895


def test_an_estimated_noise_scale_widens_the_radius_and_many_dof_do_not():
    cov = np.diag([1e-8, 4e-9])
    known = gaussian_radius_m(cov, 0.99)
    assert noise_radius_m(cov, 1.0, math.inf, 0.99) == pytest.approx(known)
    assert noise_radius_m(cov, 1.0, 1e6, 0.99) == pytest.approx(known, rel=1e-3)
    assert noise_radius_m(cov, 1.0, 10.0, 0.99) > 1.1 * known
    assert noise_radius_m(cov, 4.0, 1e6, 0.99) == pytest.approx(2 * known, rel=1e-3)


def test_the_fit_covariance_is_the_sandwich_of_the_weighted_least_squares_fit():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(5, 2, 2)) * 1e-4
    cov_pts = a @ a.transpose(0, 2, 1) + np.eye(2) * 1e-10
    heading = 0.4
    cov, gain = fit_position_cov_m2(LEDS, heading, cov_pts)
    # the generic form: J (2n x 3) rows (d point / d heading, x, y), W = 2 / trace per point
    c, s = math.cos(heading), math.sin(heading)
    jac = np.zeros((10, 3))
    jac[0::2, 0] = -s * LEDS[:, 0] - c * LEDS[:, 1]
    jac[1::2, 0] = c * LEDS[:, 0] - s * LEDS[:, 1]
    jac[0::2, 1] = jac[1::2, 2] = 1.0
    w = np.repeat(2.0 / np.trace(cov_pts, axis1=1, axis2=2), 2)
    g = (np.linalg.inv(jac.T @ (jac * w[:, None])) @ (jac.T * w))[1:]
    blocks = g.reshape(2, 5, 2).transpose(1, 0, 2)
    assert np.allclose(gain, g)
    assert np.allclose(cov, np.einsum("nij,njk,nlk->il", blocks, cov_pts, blocks), rtol=1e-9)
    # and it is what the fit does: the position moves by gain @ (point displacements)
    d = rng.normal(size=10) * 1e-4
    pts = transform(LEDS, 1.0, 2.0, heading)
    _, t0, _ = rigid_fit(LEDS, pts, 2.0 / np.trace(cov_pts, axis1=1, axis2=2))
    _, t1, _ = rigid_fit(LEDS, pts + d.reshape(5, 2), 2.0 / np.trace(cov_pts, axis1=1, axis2=2))
    assert np.allclose(t1 - t0, gain @ d, atol=1e-8)


def test_one_camera_gives_cal_factor_times_its_rms_and_two_cameras_average_their_errors():
    tiny = circular(5, 1e-9)
    rho = 0.001
    one = fix_bound_m(LEDS, 0.3, tiny, 1.0, 100.0, one_camera(5), [rho])
    assert one == pytest.approx(DEFAULT_BOUND.cal_factor * rho + DEFAULT_BOUND.floor_m, rel=1e-3)
    halves = np.repeat((np.eye(2) * 0.5)[None, None], 5, axis=0).repeat(2, axis=1)
    two = fix_bound_m(LEDS, 0.3, tiny, 1.0, 100.0, halves, [rho, rho])
    cal = DEFAULT_BOUND.cal_factor * rho / math.sqrt(2)
    assert two == pytest.approx(cal + DEFAULT_BOUND.floor_m, rel=1e-3)


def test_fewer_leds_or_more_noise_give_a_larger_bound():
    cam = one_camera(5)
    five = fix_bound_m(LEDS, 0.0, circular(5, 1e-4), 1.0, 60.0, cam, [0.0])
    three = fix_bound_m(LEDS[:3], 0.0, circular(3, 1e-4), 1.0, 60.0, cam[:3], [0.0])
    noisier = fix_bound_m(LEDS, 0.0, circular(5, 1e-4), 2.0, 60.0, cam, [0.0])
    assert three > five and noisier == pytest.approx(
        math.sqrt(2) * (five - DEFAULT_BOUND.floor_m) + DEFAULT_BOUND.floor_m
    )


def test_a_bad_quantile_is_refused():
    with pytest.raises(ValueError, match="quantile"):
        BoundParams(quantile=1.0)


def test_the_bound_holds_99_percent_of_fits_of_its_error_model_and_is_not_wasteful():
    """Fits of robots seen by one or two cameras: each point with its own anisotropic noise,
    each camera off by a 2-D Gaussian of its rms, the fit by led_matching.rigid_fit."""
    rng = np.random.default_rng(11)
    errors, bounds = [], []
    for trial in range(3000):
        n = int(rng.integers(3, 6))
        leds = LEDS[rng.permutation(5)[:n]]
        heading = rng.uniform(-math.pi, math.pi)
        truth = transform(leds, 5.0, 3.0, heading)
        a = rng.normal(size=(n, 2, 2)) * rng.uniform(2e-5, 2e-4)
        cov_pts = a @ a.transpose(0, 2, 1) + np.eye(2) * 1e-12
        noise = np.array([rng.multivariate_normal([0, 0], c) for c in cov_pts])
        rms = rng.uniform(0.0002, 0.0015, 2)
        offsets = rng.normal(size=(2, 2)) * (rms[:, None] / math.sqrt(2))
        if trial % 2:  # one camera
            shares = one_camera(n)
            rms = rms[:1]
            seen = truth + noise + offsets[0]
        else:  # both cameras see every point, in random proportions
            w = rng.uniform(0.1, 0.9, n)
            shares = np.stack([w, 1 - w], axis=1)[:, :, None, None] * np.eye(2)
            seen = truth + noise + w[:, None] * offsets[0] + (1 - w[:, None]) * offsets[1]
        weights = 2.0 / np.trace(cov_pts, axis1=1, axis2=2)
        _, t, _ = rigid_fit(leds, seen, weights)
        errors.append(math.hypot(t[0] - 5.0, t[1] - 3.0))
        bounds.append(fix_bound_m(leds, heading, cov_pts, 1.0, 1e6, shares, rms))
    errors, bounds = np.array(errors), np.array(bounds)
    assert np.mean(errors <= bounds) >= 0.99
    assert np.median(bounds) <= 3.0 * np.median(errors)


def test_the_calibration_covariance_sums_each_cameras_share_through_the_fit():
    """cov(e_c) = sum_c A_c A_c^T rho_c^2 / 2 with A_c = sum_i G_i S_ic (written out here with
    numpy, against the plain-float code the bound runs)."""
    rng = np.random.default_rng(4)
    gain = rng.normal(size=(2, 10))
    shares = rng.normal(size=(5, 2, 2, 2))
    rms = [0.001, 0.0015]
    g = gain.reshape(2, 5, 2).transpose(1, 0, 2)
    a = np.einsum("nij,ncjk->cik", g, shares)
    expected = sum(a[c] @ a[c].T * rms[c] ** 2 / 2 for c in range(2))
    assert np.allclose(calibration_cov_m2(gain, shares, rms), expected, rtol=1e-12, atol=0)
