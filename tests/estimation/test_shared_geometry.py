"""The one implementation of each shared idea of layer 1, tested where its callers meet it:
back-projection, the target cluster, the support plane's refinement, the backend registries."""

import numpy as np
import pytest

from egrasp_drake.estimation.camera import (
    CameraIntrinsics,
    backproject_depth,
    backproject_pixels,
    project_points,
)
from egrasp_drake.estimation.cloud import (
    euclidean_clusters,
    refine_plane,
    select_target_cluster,
    target_cluster_label,
    tls_plane,
)
from egrasp_drake.estimation.rgbd import RGBDFrame
from egrasp_drake.estimation.segmentation import SegmentationError, make_segmenter
from egrasp_drake.methods.registry import method_names

K = CameraIntrinsics(64, 48, 60.0, 58.0, 31.5, 23.5)


def test_one_back_projection_for_images_and_frames():
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.4, 1.2, K.shape).astype(np.float32)
    depth[::7, ::5] = 0.0
    pts, pix = backproject_depth(depth, K, return_pixels=True)
    frame = RGBDFrame(None, depth, K)
    u, v = pix[:, 0], pix[:, 1]
    # the frame, the image function and the primitive give the same points, bit for bit
    assert np.array_equal(frame.backproject(u, v), pts)
    assert np.array_equal(backproject_pixels(u, v, depth[v, u], K), pts)
    # and projecting them back lands on their pixels
    uv, z = project_points(pts, K)
    assert np.allclose(uv, pix, atol=1e-9) and np.allclose(z, depth[v, u])


def test_target_cluster_label_is_select_target_clusters_rule():
    rng = np.random.default_rng(1)
    a = rng.normal([0, 0, 0], 0.005, (200, 3))
    b = rng.normal([0.2, 0, 0], 0.005, (300, 3))
    pts = np.vstack((a, b))
    labels = euclidean_clusters(pts, 0.02, min_points=5)
    for prompt in (None, [0.01, 0, 0], [0.15, 0, 0]):
        lab = target_cluster_label(pts, labels, prompt)
        assert np.array_equal(select_target_cluster(pts, labels, prompt), labels == lab)
    assert target_cluster_label(pts, labels) == labels[250]  # the larger cluster
    assert target_cluster_label(pts, labels, [0.01, 0, 0]) == labels[0]


def _tilted_table(n=4000, sigma=0.002, seed=0):
    rng = np.random.default_rng(seed)
    normal = np.array([0.1, -0.05, 1.0]) / np.linalg.norm([0.1, -0.05, 1.0])
    x = np.cross(normal, [1.0, 0, 0])
    x /= np.linalg.norm(x)
    y = np.cross(normal, x)
    uv = rng.uniform(-0.3, 0.3, (n, 2))
    table = uv[:, :1] * x + uv[:, 1:] * y + (rng.normal(0, sigma, n) + 0.7)[:, None] * normal
    box = rng.uniform([-0.05, -0.05, 0], [0.05, 0.05, 0.1], (800, 3)) + 0.72 * normal
    return np.vstack((table, box)), normal, -0.7


def test_refine_plane_recovers_a_noisy_support_from_a_rough_guess():
    pts, normal, offset = _tilted_table()
    guess = np.array([0.0, 0.0, 1.0])  # 6 degrees off, 1 cm too high
    r = refine_plane(pts, guess, -0.69, 0.03, iterations=8, min_points=30, floor=1e-3, tol=5e-5)
    assert r.n_fit > 3000
    assert np.degrees(np.arccos(r.normal @ normal)) < 0.3
    assert abs(r.offset - offset) < 1e-3
    assert np.allclose(r.heights, pts @ r.normal + r.offset)
    # its noise measured from the points below it: the table's 2 mm
    assert 0.0015 < np.sqrt(r.eigenvalues[0]) < 0.0025


def test_refine_plane_keeps_the_given_plane_when_it_cannot_refit():
    pts, _, _ = _tilted_table()
    n0 = np.array([0.0, 0.0, 1.0])
    r = refine_plane(pts, n0, 5.0, 0.01, iterations=3, min_points=30)  # nothing within 1 cm
    assert r.n_fit == 0 and r.inliers is None and np.array_equal(r.normal, n0) and r.offset == 5.0
    line = np.column_stack((np.linspace(0, 1, 100), np.zeros(100), np.zeros(100)))
    r = refine_plane(line, n0, 0.0, 0.01, iterations=3, min_points=30, min_spread=1e-6)
    assert r.n_fit == 0  # collinear points span no plane


def test_tls_plane_orients_the_normal():
    pts, normal, offset = _tilted_table(sigma=0.0)
    table = pts[:4000]
    for toward in (normal, -normal):
        n, d, w = tls_plane(table, toward)
        assert n @ toward > 0.999 and np.allclose(table @ n + d, 0.0, atol=1e-9)
        assert w[0] < 1e-15 < w[1] <= w[2]


def test_learned_backends_are_found_by_name_without_layer_1_importing_them():
    assert "pointnet" in method_names()
    with pytest.raises(SegmentationError, match="unknown segmenter 'sam2'; choose one of"):
        make_segmenter("sam2")
    with pytest.raises(SegmentationError, match="mobilesam"):
        make_segmenter("sam2")
