"""Noise models: the paper's per-point Gaussian and the stereo depth model."""

from __future__ import annotations

import numpy as np
import pytest

from egrasp_drake.estimation.errors import EgraspError, PointCloudError
from egrasp_drake.estimation.noise import (
    StereoDepthNoise,
    add_gaussian_noise,
    stereo_depth_sigma,
)

N = 30_000


@pytest.fixture(scope="module")
def cloud():
    return np.random.default_rng(7).uniform(-0.2, 0.2, (N, 3)) + [0, 0, 1.0]


@pytest.mark.parametrize("sigma", [0.005, 0.010, 0.015])  # the paper's three levels
def test_gaussian_noise_statistics(cloud, sigma):
    noisy = add_gaussian_noise(cloud, sigma, seed=0)
    e = noisy - cloud
    # Per axis, n = 30 000 samples: the sample std has relative standard error
    # 1/sqrt(2n) = 0.41 %, the mean has standard error sigma/sqrt(n); 5 standard
    # errors (false-failure odds ~ 1e-6 per check, and the seed is fixed anyway).
    np.testing.assert_allclose(e.std(axis=0), sigma, rtol=5 / np.sqrt(2 * N))
    assert np.all(np.abs(e.mean(axis=0)) < 5 * sigma / np.sqrt(N))
    # Independent axes: correlation coefficients have standard error 1/sqrt(n).
    corr = np.corrcoef(e.T)
    assert np.all(np.abs(corr[np.triu_indices(3, 1)]) < 5 / np.sqrt(N))


def test_gaussian_noise_reproducible_and_pure(cloud):
    before = cloud.copy()
    a = add_gaussian_noise(cloud, 0.01, seed=3)
    b = add_gaussian_noise(cloud, 0.01, seed=3)
    c = add_gaussian_noise(cloud, 0.01, seed=4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    np.testing.assert_array_equal(cloud, before)  # input untouched
    assert a is not cloud and a.dtype == np.float64
    # A Generator is used as is (so one can be threaded through a trial).
    g1, g2 = np.random.default_rng(9), np.random.default_rng(9)
    np.testing.assert_array_equal(
        add_gaussian_noise(cloud, 0.01, g1), add_gaussian_noise(cloud, 0.01, g2)
    )
    zero = add_gaussian_noise(cloud, 0.0, seed=1)
    np.testing.assert_array_equal(zero, cloud)
    assert zero is not cloud


def test_gaussian_noise_validation():
    with pytest.raises(PointCloudError, match=r"\(5, 2\)"):
        add_gaussian_noise(np.zeros((5, 2)), 0.01)
    with pytest.raises(PointCloudError, match="0 finite points"):
        add_gaussian_noise(np.zeros((0, 3)), 0.01)
    with pytest.raises(EgraspError, match="sigma"):
        add_gaussian_noise(np.zeros((5, 3)), -0.01)
    with pytest.raises(EgraspError, match="seed"):
        add_gaussian_noise(np.zeros((5, 3)), 0.01, seed=1.5)
    pts = np.zeros((4, 3))
    pts[1] = np.nan
    assert add_gaussian_noise(pts, 0.01, seed=0).shape == (3, 3)  # NaN rows dropped


def test_stereo_sigma_formula():
    f = 430.0
    s1 = stereo_depth_sigma(1.0, f)
    assert s1 == pytest.approx(0.08 / (f * 0.095))
    assert stereo_depth_sigma(2.0, f) == pytest.approx(4 * s1)
    z = np.array([[0.5, 1.0], [1.5, 2.0]])
    np.testing.assert_allclose(
        stereo_depth_sigma(z, f, baseline=0.05, subpixel=0.1), z**2 * 0.1 / (f * 0.05)
    )
    with pytest.raises(EgraspError, match="focal_px"):
        stereo_depth_sigma(1.0, 0.0)


def test_stereo_noise_std_grows_as_z_squared():
    model = StereoDepthNoise(dropout=0.0)
    f = 430.0
    n = 200 * 200
    stds = {}
    for z in (1.0, 2.0):
        depth = np.full((200, 200), z, np.float32)
        out = model.apply(depth, f, seed=11)
        assert out.dtype == np.float32 and (out > 0).all()
        stds[z] = float(np.std(out.astype(np.float64) - z))
        # Relative standard error of a std estimate: 1/sqrt(2n) = 0.35 %; 5 of them.
        assert stds[z] == pytest.approx(model.sigma(z, f), rel=5 / np.sqrt(2 * n))
    assert stds[2.0] / stds[1.0] == pytest.approx(4.0, rel=0.03)


def test_stereo_noise_dropout_exact_fraction_and_invalid_stay_zero():
    depth = np.full((100, 120), 1.2, np.float32)
    depth[:10] = 0.0
    depth[10, :5] = np.nan
    n_valid = 100 * 120 - 10 * 120 - 5
    out = StereoDepthNoise(dropout=0.05).apply(depth, 430.0, seed=2)
    assert (out[:10] == 0).all() and (out[10, :5] == 0).all()
    assert np.isfinite(out).all()
    assert int((out == 0).sum()) == 10 * 120 + 5 + round(0.05 * n_valid)


def test_stereo_noise_deterministic_per_seed():
    depth = np.random.default_rng(0).uniform(0.5, 2.0, (60, 80)).astype(np.float32)
    model = StereoDepthNoise(edge_dropout=0.5)
    a = model.apply(depth, 430.0, seed=5)
    b = model.apply(depth, 430.0, seed=5)
    c = model.apply(depth, 430.0, seed=6)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_stereo_noise_edge_dropout_only_at_discontinuities():
    depth = np.full((50, 60), 1.0, np.float32)
    depth[:, 30:] = 1.5  # a 0.5 m step at column 30
    out = StereoDepthNoise(dropout=0.0, edge_dropout=1.0, subpixel=0.0).apply(depth, 430.0, seed=0)
    assert (out[:, 29:31] == 0).all()
    assert (out[:, :29] == 1.0).all() and (out[:, 31:] == 1.5).all()


def test_stereo_noise_uint16_edge_and_validation():
    mm = np.full((20, 30), 1000, np.uint16)
    out = StereoDepthNoise(dropout=0.0, subpixel=0.0).apply(mm, 430.0, seed=0, depth_scale=0.001)
    np.testing.assert_array_equal(out, np.float32(1.0))
    with pytest.raises(PointCloudError, match="uint16"):
        StereoDepthNoise().apply(mm, 430.0)
    with pytest.raises(EgraspError, match="dropout"):
        StereoDepthNoise(dropout=1.5)
