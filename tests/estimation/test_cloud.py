"""Cloud processing: Euclidean clustering, target selection, the neighbourhood
cloud P_r, voxel downsampling and support-plane RANSAC."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from egrasp_drake.estimation.cloud import (
    SupportPlane,
    euclidean_clusters,
    extract_target,
    fit_support_plane,
    neighbourhood_cloud,
    select_target_cluster,
    voxel_downsample,
)
from egrasp_drake.estimation.errors import EgraspError, PointCloudError
from egrasp_drake.estimation.frames import rot_x


def fibonacci_sphere(center, radius, n):
    """n near-uniform points on a sphere (deterministic; spacing ~ sqrt(4 pi r^2 / n))."""
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    theta = math.pi * (1 + 5**0.5) * i
    d = np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], axis=1)
    return np.asarray(center, float) + radius * d


# Two 3 cm spheres whose surfaces are 10 cm apart; 1500 points each gives a
# spacing of ~2.7 mm, well under eps = 1 cm.
SPHERE_A = fibonacci_sphere([0.0, 0.0, 0.0], 0.03, 1500)
SPHERE_B = fibonacci_sphere([0.16, 0.0, 0.0], 0.03, 1000)


@pytest.fixture()
def two_spheres():
    rng = np.random.default_rng(0)
    stray = rng.uniform([-0.5, 0.3, -0.5], [0.5, 0.8, 0.5], (5, 3))  # isolated points
    return np.vstack([SPHERE_A, SPHERE_B, stray])


def test_clusters_separate_two_spheres(two_spheres):
    labels = euclidean_clusters(two_spheres, eps=0.01, min_points=10)
    assert labels.shape == (len(two_spheres),) and labels.dtype == np.int64
    na, nb = len(SPHERE_A), len(SPHERE_B)
    # Renumbered by size: the larger sphere A is 0.
    assert (labels[:na] == 0).all()
    assert (labels[na : na + nb] == 1).all()
    assert (labels[na + nb :] == -1).all()  # singletons are below min_points


def test_min_points_one_keeps_singletons(two_spheres):
    labels = euclidean_clusters(two_spheres, eps=0.01, min_points=1)
    assert labels.max() == 2 + 5 - 1 and (labels >= 0).all()


def test_clustering_is_a_chain_not_a_density_test():
    # A thin line of points 5 mm apart: DBSCAN with a large min_points would
    # call them noise; Euclidean clustering joins the chain into one cluster.
    line = np.c_[np.arange(40) * 0.005, np.zeros(40), np.zeros(40)]
    assert (euclidean_clusters(line, eps=0.006, min_points=10) == 0).all()
    # Below the spacing every point is alone.
    assert np.unique(euclidean_clusters(line, eps=0.004, min_points=1)).size == 40


def test_prompt_picks_the_sphere_under_it(two_spheres):
    labels = euclidean_clusters(two_spheres, eps=0.01)
    na, nb = len(SPHERE_A), len(SPHERE_B)
    mask = select_target_cluster(two_spheres, labels, prompt=[0.16, 0.0, 0.05])  # above B
    assert mask.dtype == bool and mask.shape == (len(two_spheres),)
    assert mask[na : na + nb].all() and mask.sum() == nb
    # The centre of B is "inside" it: nearest clustered point is on B.
    assert select_target_cluster(two_spheres, labels, prompt=[0.16, 0, 0])[na]
    # No prompt: the largest cluster.
    assert select_target_cluster(two_spheres, labels).sum() == na


def test_extract_target(two_spheres):
    target, rest = extract_target(two_spheres, eps=0.01, prompt=SPHERE_B[17])
    np.testing.assert_array_equal(target, SPHERE_B)
    assert rest.shape == (len(SPHERE_A) + 5, 3)


def test_nan_rows_keep_alignment(two_spheres):
    pts = two_spheres.copy()
    pts[3] = np.nan
    pts[len(SPHERE_A) + 2, 1] = np.inf
    labels = euclidean_clusters(pts, eps=0.01)
    assert labels.shape == (len(pts),)
    assert labels[3] == -1 and labels[len(SPHERE_A) + 2] == -1
    assert labels[4] == 0
    mask = select_target_cluster(pts, labels, prompt=SPHERE_A[0])
    assert not mask[3] and mask[4]
    target, rest = extract_target(pts, eps=0.01)
    assert np.isfinite(target).all() and np.isfinite(rest).all()
    assert len(target) + len(rest) == len(pts) - 2


def test_selection_errors(two_spheres):
    labels = np.full(len(two_spheres), -1)
    with pytest.raises(PointCloudError, match="no cluster"):
        select_target_cluster(two_spheres, labels)
    with pytest.raises(PointCloudError, match=r"\(3,\)"):
        select_target_cluster(two_spheres, np.zeros(3, int))
    with pytest.raises(PointCloudError, match="prompt"):
        select_target_cluster(two_spheres, np.zeros(len(two_spheres), int), prompt=[0, 0])
    with pytest.raises(PointCloudError, match="no cluster"):
        extract_target(two_spheres[-5:], eps=0.01, min_points=10)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("radius", [0.02, 0.1])
def test_neighbourhood_equals_brute_force(seed, radius):
    rng = np.random.default_rng(seed)
    target = rng.normal([0, 0, 0.5], 0.03, (300, 3))
    env = rng.uniform(-0.3, 0.3, (2000, 3)) + [0, 0, 0.5]
    env[10] = np.nan
    got, mask = neighbourhood_cloud(target, env, radius, return_mask=True)
    d = np.linalg.norm(env[:, None, :] - target[None, :, :], axis=2).min(axis=1)
    expected = np.nan_to_num(d, nan=np.inf) <= radius
    np.testing.assert_array_equal(mask, expected)
    np.testing.assert_array_equal(got, env[expected])
    np.testing.assert_array_equal(neighbourhood_cloud(target, env, radius), got)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.001, 0.5))
def test_neighbourhood_brute_force_property(seed, radius):
    rng = np.random.default_rng(seed)
    target = rng.uniform(-0.2, 0.2, (rng.integers(1, 40), 3))
    env = rng.uniform(-0.4, 0.4, (rng.integers(1, 200), 3))
    _, mask = neighbourhood_cloud(target, env, radius, return_mask=True)
    d = np.linalg.norm(env[:, None] - target[None], axis=2).min(axis=1)
    np.testing.assert_array_equal(mask, d <= radius)


def test_neighbourhood_closed_ball_and_empty_environment():
    target = np.zeros((1, 3))
    env = np.array([[0.25, 0.0, 0.0], [0.0, 0.2500001, 0.0]])
    _, mask = neighbourhood_cloud(target, env, 0.25, return_mask=True)
    assert mask.tolist() == [True, False]
    got, mask = neighbourhood_cloud(target, np.zeros((0, 3)), 0.1, return_mask=True)
    assert got.shape == (0, 3) and mask.shape == (0,)
    with pytest.raises(EgraspError, match="radius"):
        neighbourhood_cloud(target, env, 0.0)


def test_voxel_downsample_matches_brute_force():
    rng = np.random.default_rng(3)
    pts = rng.uniform(-0.1, 0.1, (3000, 3))
    v = 0.02
    out = voxel_downsample(pts, v)
    groups: dict[tuple, list] = {}
    for p in pts:  # reference only
        groups.setdefault(tuple(np.floor(p / v).astype(int)), []).append(p)
    expected = np.array([np.mean(groups[k], axis=0) for k in sorted(groups)])
    np.testing.assert_allclose(out, expected, atol=1e-15)
    # Two points in one voxel collapse to their mean; another voxel stays apart.
    two = voxel_downsample([[0.001, 0.001, 0.001], [0.003, 0.005, 0.007], [0.5, 0.5, 0.5]], 0.01)
    np.testing.assert_allclose(two, [[0.002, 0.003, 0.004], [0.5, 0.5, 0.5]])


def inclined_scene(seed=0, angle_deg=30.0):
    """A plane tilted by angle_deg about x, 2 mm noise, with clutter: (points, normal, d)."""
    rng = np.random.default_rng(seed)
    R = rot_x(math.radians(angle_deg))
    n = R @ [0.0, 0.0, 1.0]
    c = np.array([0.1, 0.8, 0.3])  # a point on the plane
    uv = rng.uniform(-0.3, 0.3, (4000, 2))
    plane = c + uv @ R[:, :2].T + rng.normal(0, 0.002, (4000, 1)) * n
    # Clutter: objects on the plane and floating points, 40 % of the scene.
    obj = c + R @ [0.05, 0.0, 0.04] + rng.normal(0, 0.02, (1500, 3))
    junk = rng.uniform(c - 0.4, c + 0.4, (1200, 3))
    pts = np.vstack([plane, obj, junk])
    return pts, n, -float(n @ c), 4000


@pytest.mark.parametrize("scene_seed", range(3))
@pytest.mark.parametrize("ransac_n", [3, 5])
def test_ransac_recovers_inclined_plane(scene_seed, ransac_n):
    pts, n_true, d_true, n_plane = inclined_scene(seed=scene_seed)
    plane = fit_support_plane(pts, distance_threshold=0.006, ransac_n=ransac_n, seed=0)
    assert isinstance(plane, SupportPlane)
    assert np.linalg.norm(plane.normal) == pytest.approx(1.0)
    angle = math.degrees(math.acos(min(1.0, float(plane.normal @ n_true))))
    assert angle < 1.0
    assert plane.normal[2] > 0  # oriented to up = +z
    assert plane.offset == pytest.approx(d_true, abs=0.002)
    assert plane.inlier_mask.shape == (len(pts),)
    assert plane.inlier_mask[:n_plane].mean() > 0.95
    # Clutter rarely lies within threshold of the plane.
    assert plane.inlier_mask[n_plane:].mean() < 0.2
    np.testing.assert_allclose(plane.signed_distance(plane.point[None]), 0.0, atol=1e-12)


@pytest.mark.parametrize("scene_seed", range(3))
def test_ransac_scored_on_a_subsample_finds_the_same_plane(scene_seed):
    pts, n_true, d_true, n_plane = inclined_scene(seed=scene_seed)
    full = fit_support_plane(pts, distance_threshold=0.006, seed=0)
    sub = fit_support_plane(pts, distance_threshold=0.006, seed=0, max_score_points=700)
    angle = math.degrees(math.acos(min(1.0, float(sub.normal @ n_true))))
    assert angle < 1.0 and sub.offset == pytest.approx(d_true, abs=0.002)
    # the refit and the inliers use every point, not the 700 scored ones
    assert sub.inlier_mask.shape == (len(pts),)
    assert sub.inlier_mask[:n_plane].mean() > 0.95
    assert (sub.inlier_mask == full.inlier_mask).mean() > 0.99
    with pytest.raises(EgraspError, match="max_score_points = 2"):
        fit_support_plane(pts, max_score_points=2)


def test_ransac_up_orientation_and_determinism():
    pts, n_true, _, _ = inclined_scene(seed=1)
    down = fit_support_plane(pts, seed=3, up=(0, 0, -1))
    assert down.normal[2] < 0
    # open3d's threaded segment_plane fails this for some seeds; ours must not.
    a = fit_support_plane(pts, seed=3)
    b = fit_support_plane(pts, seed=np.random.default_rng(3))
    np.testing.assert_array_equal(a.normal, b.normal)
    np.testing.assert_array_equal(a.inlier_mask, b.inlier_mask)
    np.testing.assert_allclose(a.normal, -down.normal, atol=1e-12)
    # Heights above the plane are positive for points above it.
    above = pts[:1] + 0.1 * n_true
    assert a.signed_distance(above)[0] > 0.09


def test_ransac_nan_rows_and_errors():
    pts, _, _, n_plane = inclined_scene(seed=2)
    pts[0] = np.nan
    plane = fit_support_plane(pts)
    assert not plane.inlier_mask[0] and plane.inlier_mask.shape == (len(pts),)
    with pytest.raises(PointCloudError, match="at least 3"):
        fit_support_plane(np.zeros((2, 3)))
    with pytest.raises(EgraspError, match="up"):
        fit_support_plane(pts, up=(0, 0, 0))


ALL = {
    "euclidean_clusters": lambda p: euclidean_clusters(p, 0.01),
    "extract_target": lambda p: extract_target(p, 0.01),
    "select_target_cluster": lambda p: select_target_cluster(p, np.zeros(len(np.asarray(p)), int)),
    "neighbourhood_cloud(target)": lambda p: neighbourhood_cloud(p, np.zeros((3, 3)), 0.1),
    "voxel_downsample": lambda p: voxel_downsample(p, 0.01),
    "fit_support_plane": lambda p: fit_support_plane(p),
}
BAD = {
    "empty": (np.zeros((0, 3)), "0 finite points"),
    "all-NaN": (np.full((6, 3), np.nan), "all NaN"),
    "N x 2": (np.zeros((6, 2)), r"\(6, 2\)"),
    "1-D": (np.zeros(6), r"\(6,\)"),
}


@pytest.mark.parametrize("fn", ALL.values(), ids=ALL.keys())
@pytest.mark.parametrize("bad, word", BAD.values(), ids=BAD.keys())
def test_bad_clouds_raise_with_value(fn, bad, word):
    with pytest.raises(PointCloudError, match=word):
        fn(bad)


@pytest.mark.parametrize("key", ["all-NaN", "N x 2", "1-D"])
def test_bad_environment_raises(key):
    # An empty environment is legitimate (nothing around the target); the rest is not.
    bad, word = BAD[key]
    with pytest.raises(PointCloudError, match=word):
        neighbourhood_cloud(np.zeros((3, 3)), bad, 0.1)


def test_the_voxel_components_are_open3d_dbscans_partition():
    # euclidean_clusters' components (cloud._eps_components) against open3d's DBSCAN with
    # min_points=1, which joins exactly the points closer than eps: the same partition on
    # sparse, dense, chained and flat clouds, at several eps
    import open3d as o3d

    from egrasp_drake.estimation.cloud import _eps_components

    rng = np.random.default_rng(3)
    clouds = [np.c_[np.arange(40) * 0.005, np.zeros(40), np.zeros(40)]]  # a chain
    clouds += [rng.uniform(-0.1, 0.1, (n, 3)) * rng.uniform(0.05, 1.0, 3) for n in (1, 2, 300)]
    clouds += [rng.normal(0, 0.02, (4000, 3)) + rng.integers(0, 3, (4000, 1)) * 0.05]
    clouds += [np.c_[rng.uniform(0, 0.3, (3000, 2)), np.zeros(3000)]]  # a flat patch
    for pts in clouds:
        for eps in (0.002, 0.005, 0.01, 0.03):
            mine = _eps_components(pts, eps, chunk=1000)  # (small chunks: the loop runs)
            theirs = np.asarray(
                o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)).cluster_dbscan(eps, 1)
            )
            pairs = set(zip(mine.tolist(), theirs.tolist(), strict=True))
            assert len(pairs) == len(set(mine.tolist())) == len(set(theirs.tolist())), (
                len(pts),
                eps,
            )
