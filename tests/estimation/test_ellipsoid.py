"""fit_ellipsoid on synthetic clouds with known truth.

Bounds: measured over seeds 0-19 per cell with
``python tests/estimation/fit_cases.py`` (p50 and p90 of the centre error, p90
of the long-axis angle, the range of fitted/true semi-axis ratios), then
widened by about 30 % so that the tests catch regressions, not noise.  For
boxes and cylinders the "true" semi-axes are the half extents, which an
ellipsoid through the surface exceeds (up to sqrt(3) for a cube's corners),
hence ratios above 1.  Single views (only the half facing one camera) leave
the depth of the centre poorly observed: that is where the errors are large.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from egrasp_drake import Ellipsoid, GraspEstimationError, fit_ellipsoid
from egrasp_drake.estimation.frames import make_transform, transform_points
from egrasp_drake.estimation.synthetic import ellipsoid_surface, random_rotation
from tests.estimation.fit_cases import errors, make_case

# (shape, view, sigma): centre p50 mm, centre p90 mm, angle p90 deg, ratio min, ratio max
BOUNDS = {
    ("ellipsoid", "full", 0.0): (0.5, 1.0, 0.5, 0.98, 1.02),
    ("ellipsoid", "full", 0.005): (1.0, 1.5, 2.0, 0.95, 1.4),
    ("ellipsoid", "full", 0.015): (2.0, 3.0, 6.0, 0.95, 2.5),
    ("ellipsoid", "single", 0.0): (0.5, 1.0, 0.5, 0.98, 1.02),
    ("ellipsoid", "single", 0.005): (12.0, 14.0, 10.0, 0.75, 1.4),
    ("ellipsoid", "single", 0.015): (25.0, 32.0, 25.0, 0.8, 2.3),
    ("box", "full", 0.0): (1.0, 2.0, 1.5, 1.15, 1.6),
    ("box", "full", 0.005): (1.0, 2.0, 1.5, 1.2, 1.7),
    ("box", "full", 0.015): (2.0, 3.5, 4.0, 1.1, 3.2),
    ("box", "single", 0.0): (45.0, 70.0, 25.0, 0.8, 2.4),
    ("box", "single", 0.005): (22.0, 55.0, 25.0, 0.8, 2.3),
    ("box", "single", 0.015): (16.0, 28.0, 15.0, 1.0, 3.0),
    ("cylinder", "full", 0.0): (1.0, 1.5, 0.5, 1.0, 2.4),
    ("cylinder", "full", 0.005): (1.0, 1.5, 1.2, 1.05, 1.9),
    ("cylinder", "full", 0.015): (1.5, 2.5, 5.0, 1.0, 3.6),
    ("cylinder", "single", 0.0): (35.0, 45.0, 9.0, 0.45, 2.5),
    ("cylinder", "single", 0.005): (8.0, 10.0, 7.0, 0.9, 2.0),
    ("cylinder", "single", 0.015): (17.0, 22.0, 11.0, 0.95, 3.5),
}
SEEDS = range(20)


@pytest.mark.parametrize("shape,view,sigma", sorted(BOUNDS))
def test_fit_accuracy_on_known_shapes(shape, view, sigma):
    c50, c90, a90, rmin, rmax = BOUNDS[(shape, view, sigma)]
    errs = []
    for seed in SEEDS:
        pts, centre, long_axis, truth = make_case(shape, view, sigma, seed)
        ell = fit_ellipsoid(pts)
        assert ell.method in ("algebraic", "constrained", "pca")
        errs.append(errors(ell, centre, long_axis, truth))
    e = np.array(errs)
    assert 1e3 * np.median(e[:, 0]) <= c50
    assert 1e3 * np.percentile(e[:, 0], 90) <= c90
    assert np.percentile(e[:, 1], 90) <= a90
    assert e[:, 3].min() >= rmin and e[:, 4].max() <= rmax


def test_exact_ellipsoid_recovers_centre_axes_and_radii():
    R = random_rotation(3)
    T = make_transform(R, [0.4, -0.2, 0.9])
    pts = transform_points(T, ellipsoid_surface([0.09, 0.05, 0.02], 800, 1).points)
    for method in ("algebraic", "constrained", "auto"):
        ell = fit_ellipsoid(pts, method)
        np.testing.assert_allclose(ell.center, [0.4, -0.2, 0.9], atol=1e-9)
        np.testing.assert_allclose(ell.radii, [0.09, 0.05, 0.02], atol=1e-9)
        np.testing.assert_allclose(np.abs(ell.R.T @ R), np.eye(3), atol=1e-7)
        # the fit is exact: its algebraic residual on the points themselves
        local = (pts - ell.center) @ ell.R / ell.radii
        f = np.einsum("ij,ij->i", local, local) - 1.0
        assert np.sqrt(np.mean(f * f)) < 1e-12
        # rms_residual comes from the normal equations' moments (no pass over the points),
        # whose cancellation resolves it only down to about 1e-8 (2.4e-8 here with numpy 2.4)
        assert ell.rms_residual < 1e-7
    assert fit_ellipsoid(pts, "auto").method == "algebraic"


def test_frame_conventions():
    pts, *_ = make_case("box", "single", 0.005, 4)
    for method in ("constrained", "pca", "auto"):
        ell = fit_ellipsoid(pts, method)
        assert np.all(np.diff(ell.radii) <= 0), ell.radii
        np.testing.assert_allclose(ell.R.T @ ell.R, np.eye(3), atol=1e-9)
        assert np.linalg.det(ell.R) == pytest.approx(1.0)
        np.testing.assert_allclose(ell.matrix()[:3, 3], ell.center)
        X = ell.X_WE
        np.testing.assert_allclose(X.GetAsMatrix4(), ell.matrix(), atol=1e-12)


def test_constrained_stays_an_ellipsoid_where_algebraic_fails():
    failures = 0
    for seed in range(40):
        pts, centre, _, truth = make_case("box", "single", 0.0, seed)
        try:
            fit_ellipsoid(pts, "algebraic")
            continue
        except GraspEstimationError as exc:
            assert "not an ellipsoid" in str(exc)
        failures += 1
        ell = fit_ellipsoid(pts, "constrained")
        assert ell.method in ("constrained", "pca")
        assert np.all(np.isfinite(ell.radii)) and np.all(ell.radii > 0)
        extent = np.ptp(pts, axis=0).max()
        assert ell.radii[0] <= 2.0 * extent
        assert np.linalg.norm(ell.center - centre) <= 0.1
        auto = fit_ellipsoid(pts, "auto")
        assert auto.method in ("constrained", "pca") and auto.regularization >= 0
    assert failures >= 3, "the case set no longer exercises the algebraic failure mode"


def test_small_cloud_uses_pca_under_auto():
    pts = ellipsoid_surface([0.05, 0.03, 0.02], 20, 0).points
    ell = fit_ellipsoid(pts)
    assert ell.method == "pca"
    assert np.linalg.norm(ell.center) < 0.01


@pytest.mark.parametrize(
    "points,needle",
    [
        (np.zeros((5, 3)), "at least 10"),
        (np.full((50, 3), np.nan), "all NaN"),
        (np.zeros((50, 2)), "shape (50, 2)"),
        (np.array([["a", "b", "c"]] * 20), "dtype"),
        (np.tile([0.1, 0.2, 0.3], (40, 1)), "coincident"),
        (np.outer(np.linspace(0, 1, 40), [1.0, 2.0, 3.0]), "collinear"),
    ],
)
def test_bad_input_names_the_problem(points, needle):
    with pytest.raises(GraspEstimationError, match=needle.replace("(", r"\(").replace(")", r"\)")):
        fit_ellipsoid(points)


def test_unknown_method():
    with pytest.raises(GraspEstimationError, match="unknown ellipsoid fit method 'bogus'"):
        fit_ellipsoid(np.random.default_rng(0).normal(size=(40, 3)), "bogus")


def test_nan_rows_are_dropped():
    pts = ellipsoid_surface([0.05, 0.03, 0.02], 300, 0).points
    dirty = np.vstack((pts, np.full((30, 3), np.nan), [[np.inf, 0, 0]]))
    a, b = fit_ellipsoid(pts), fit_ellipsoid(dirty)
    np.testing.assert_allclose(a.center, b.center, atol=1e-12)
    np.testing.assert_allclose(a.radii, b.radii, atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), shift=st.tuples(*[st.floats(-3, 3)] * 3))
def test_fit_is_equivariant_under_rigid_motion(seed, shift):
    pts, *_ = make_case("cylinder", "single", 0.005, seed % 50)
    R = random_rotation(seed)
    T = make_transform(R, np.array(shift))
    a = fit_ellipsoid(pts)
    b = fit_ellipsoid(transform_points(T, pts))
    assert a.method == b.method
    np.testing.assert_allclose(b.center, R @ a.center + np.array(shift), atol=1e-6)
    np.testing.assert_allclose(b.radii, a.radii, rtol=1e-6, atol=1e-9)
    # axes rotate with the cloud (up to sign)
    np.testing.assert_allclose(np.abs(np.sum(b.R * (R @ a.R), axis=0)), 1.0, atol=1e-5)


def test_support_function_and_containment():
    ell = Ellipsoid(np.zeros(3), np.array([0.1, 0.05, 0.02]), np.eye(3), "pca")
    np.testing.assert_allclose(ell.half_extent_along(np.eye(3)), [0.1, 0.05, 0.02])
    d = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
    assert ell.half_extent_along(d) == pytest.approx(np.sqrt((0.01 + 0.0025) / 2))
    assert ell.contains(np.array([[0.099, 0, 0], [0.101, 0, 0]])).tolist() == [True, False]
    surf = ell.surface_points(200)
    np.testing.assert_allclose(ell.algebraic_distance(surf), 0.0, atol=1e-12)
