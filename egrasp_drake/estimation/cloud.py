"""Point-cloud processing for target extraction (paper, Section 2.2): Euclidean
clustering, target-cluster selection, the neighbourhood cloud P_r, voxel
downsampling and support-plane fitting.

Layer 1: numpy, scipy and open3d; no pydrake.  open3d does the clustering;
plane RANSAC is numpy (see :func:`fit_support_plane` for why).

Clouds are (N, 3) arrays in metres, in any one frame (the functions are
frame-agnostic except where a direction such as ``up`` is given, which must
be in the cloud's frame).  Every function validates its clouds with
:func:`~egrasp_drake.estimation.validation.as_points`; an empty, all-NaN or
wrongly shaped cloud raises :class:`PointCloudError` naming the value.
Labels and masks returned here are aligned with the rows of the array the
caller passed in, including rows with NaN or inf (which are never in a
cluster, never inliers and never selected), so ``points[mask]`` works on the
original array.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from egrasp_drake.estimation.errors import EgraspError, PointCloudError
from egrasp_drake.estimation.validation import as_points

__all__ = [
    "euclidean_clusters",
    "select_target_cluster",
    "extract_target",
    "neighbourhood_cloud",
    "voxel_downsample",
    "SupportPlane",
    "fit_support_plane",
]


def _validated(points, name: str, min_points: int = 1):
    """(finite points, finite-row mask of the raw input) after ``as_points`` checks."""
    clean = as_points(points, name=name, min_points=min_points)
    raw = np.asarray(points, dtype=np.float64)
    finite = np.isfinite(raw).all(axis=1)
    return clean, finite


def _positive(value, name: str) -> float:
    try:
        f = float(value)
    except (TypeError, ValueError):
        raise EgraspError(f"{name} = {value!r} is not a number") from None
    if not math.isfinite(f) or f <= 0.0:
        raise EgraspError(f"{name} = {value!r} must be a positive finite length in metres")
    return f


def _count(value, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise EgraspError(f"{name} = {value!r} must be an integer >= {minimum}")
    return int(value)


def _o3d_cloud(points: np.ndarray):
    # open3d is imported where it is used: the estimator needs none of it, and it costs ~0.5 s
    import open3d as o3d

    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))


def euclidean_clusters(points, eps: float, min_points: int = 10) -> np.ndarray:
    """Euclidean clustering: label each point with its cluster, -1 for noise.

    Two points are in the same cluster when a chain of points, each closer
    than ``eps`` metres to the next, joins them (the connected components of
    the ``eps``-neighbourhood graph, the paper's clustering with threshold
    epsilon).  Implemented as open3d's DBSCAN with ``min_points=1``: then every
    point is a core point and DBSCAN reduces exactly to these connected
    components (DBSCAN's own ``min_points`` would instead demote sparse
    border points to noise and could split thin parts).  Afterwards clusters
    with fewer than ``min_points`` points are relabelled -1.

    Labels are renumbered by decreasing cluster size (0 = largest; ties by the
    first point's index) so they do not depend on open3d's thread scheduling.

    ``points`` (N, 3) metres; ``eps`` metres (> 0); ``min_points`` >= 1.
    Returns (N,) int64 labels aligned with the input rows (non-finite rows are
    -1).  open3d's console output is suppressed.
    """
    pts, finite = _validated(points, "points")
    eps = _positive(eps, "eps")
    min_points = _count(min_points, "min_points", 1)
    import open3d as o3d

    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        raw = np.asarray(
            _o3d_cloud(pts).cluster_dbscan(eps, 1, print_progress=False), dtype=np.int64
        )

    labels = np.full(pts.shape[0], -1, dtype=np.int64)
    clustered = raw >= 0  # always all of them with min_points=1; kept for safety
    if clustered.any():
        ids, first, counts = np.unique(raw[clustered], return_index=True, return_counts=True)
        first = np.flatnonzero(clustered)[first]
        keep = counts >= min_points
        order = np.lexsort((first[keep], -counts[keep]))
        new_id = np.full(ids.size, -1, dtype=np.int64)
        new_id[np.flatnonzero(keep)[order]] = np.arange(order.size)
        labels[clustered] = new_id[np.searchsorted(ids, raw[clustered])]

    out = np.full(finite.shape[0], -1, dtype=np.int64)
    out[finite] = labels
    return out


def _prompt_point(prompt) -> np.ndarray:
    p = np.asarray(prompt, dtype=float).reshape(-1) if prompt is not None else None
    if p is None or p.shape != (3,) or not np.isfinite(p).all():
        raise PointCloudError(f"prompt = {prompt!r} must be a finite 3-D point (x, y, z) in metres")
    return p


def select_target_cluster(points, labels, prompt=None) -> np.ndarray:
    """Boolean mask of the target cluster.

    With a ``prompt`` (a 3-D point in the cloud's frame, metres, e.g. the
    back-projected centre of the segmentation mask or a clicked point), the
    target is the cluster of the clustered point nearest the prompt -- which
    is the cluster containing the prompt when the prompt is one of its points,
    and the nearest cluster otherwise.  Without a prompt it is the largest
    cluster (ties: the lowest label).

    ``points`` (N, 3); ``labels`` (N,) ints as from :func:`euclidean_clusters`
    (-1 = noise).  Returns an (N,) bool mask aligned with the input rows.
    Raises :class:`PointCloudError` when the shapes disagree or no point is in
    a cluster.
    """
    _validated(points, "points")
    raw = np.asarray(points, dtype=np.float64)
    lab = np.asarray(labels)
    if lab.shape != (raw.shape[0],) or not np.issubdtype(lab.dtype, np.integer):
        raise PointCloudError(
            f"labels has shape {lab.shape} and dtype {lab.dtype}; expected ({raw.shape[0]},) "
            f"integers, one per row of points"
        )
    finite = np.isfinite(raw).all(axis=1)
    member = (lab >= 0) & finite
    if not member.any():
        raise PointCloudError(
            f"no cluster: all {raw.shape[0]} points are noise (label -1) or non-finite; "
            f"increase eps or lower min_points"
        )
    if prompt is None:
        ids, counts = np.unique(lab[member], return_counts=True)
        target = ids[np.argmax(counts)]  # argmax takes the first (lowest label) on ties
    else:
        p = _prompt_point(prompt)
        idx = np.flatnonzero(member)
        nearest = idx[np.argmin(np.einsum("ij,ij->i", raw[idx] - p, raw[idx] - p))]
        target = lab[nearest]
    return member & (lab == target)


def extract_target(points, eps: float, prompt=None, min_points: int = 10):
    """Split a (masked) cloud into the target cluster and the rest.

    Runs :func:`euclidean_clusters` then :func:`select_target_cluster`: the
    paper's removal of mask spill-over onto the background.  Returns
    ``(target, rest)``, two (M, 3) and (K, 3) float64 arrays in the input's
    frame: the target cluster's points, and every other finite point (other
    clusters and noise).  Non-finite rows are dropped from both.
    """
    labels = euclidean_clusters(points, eps, min_points=min_points)
    mask = select_target_cluster(points, labels, prompt=prompt)
    raw = np.asarray(points, dtype=np.float64)
    finite = np.isfinite(raw).all(axis=1)
    return raw[mask].copy(), raw[finite & ~mask].copy()


def neighbourhood_cloud(target, environment, radius: float, return_mask: bool = False):
    """The paper's neighbourhood cloud P_r: environment points within ``radius`` of the target.

    A point ``q`` of ``environment`` is kept when ``min_i |q - t_i| <= radius``
    over the target points ``t_i`` (a k-d tree on the target, one
    nearest-neighbour query per environment point).  Both clouds (N, 3) in
    the same frame, metres; ``radius`` metres (> 0).

    ``target`` must hold at least one finite point; ``environment`` may be
    empty (an uncluttered scene), giving an empty result.  Returns the (M, 3)
    float64 neighbourhood points, in the environment's row order; with
    ``return_mask`` also the (K,) bool mask over the environment's input rows
    (non-finite rows False).
    """
    tgt = as_points(target, name="target")
    env, finite = _validated(environment, "environment", min_points=0)
    r = _positive(radius, "radius")
    if env.shape[0] == 0:
        near = np.zeros(0, dtype=bool)
    else:
        # The bound only prunes the search; the closed-ball test is ours, so
        # a point at exactly `radius` is kept whatever scipy does at the bound.
        dist, _ = cKDTree(tgt).query(env, k=1, distance_upper_bound=np.nextafter(r, np.inf))
        near = dist <= r
    result = env[near]
    if return_mask:
        mask = np.zeros(finite.shape[0], dtype=bool)
        mask[np.flatnonzero(finite)[near]] = True
        return result, mask
    return result


def voxel_downsample(points, voxel_size: float) -> np.ndarray:
    """Replace the points in each cubic voxel by their centroid.

    Voxels are axis-aligned cubes of edge ``voxel_size`` metres on a grid
    anchored at the frame's origin (voxel index ``floor(p / voxel_size)``), so
    the result does not depend on the cloud's extent.  Returns (M, 3) float64
    centroids, one per occupied voxel, sorted by voxel index
    (lexicographically x, y, z) -- deterministic.  Non-finite rows are
    dropped first.
    """
    pts = as_points(points)
    v = _positive(voxel_size, "voxel_size")
    keys = np.floor(pts / v).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.stack(
        [np.bincount(inverse, weights=pts[:, k], minlength=counts.size) for k in range(3)],
        axis=1,
    )
    return sums / counts[:, None]


# eq=False: the fields are arrays, and dataclass equality on arrays is ambiguous.
@dataclass(frozen=True, eq=False)
class SupportPlane:
    """A plane ``n . x + d = 0``: ``normal`` (3,) unit vector, ``offset`` d in metres.

    ``inlier_mask`` (N,) bool over the rows of the cloud it was fitted to.
    The normal points into the half-space of the ``up`` direction given to
    :func:`fit_support_plane`, so ``signed_distance`` is the height above
    the plane.
    """

    normal: np.ndarray
    offset: float
    inlier_mask: np.ndarray

    def signed_distance(self, points) -> np.ndarray:
        """(N,) signed distances ``n . x + d`` in metres of (N, 3) points (positive = above)."""
        pts = as_points(points, min_points=0, drop_nonfinite=False)
        return pts @ self.normal + self.offset

    @property
    def point(self) -> np.ndarray:
        """The point of the plane nearest the origin, ``-d n``."""
        return -self.offset * self.normal


def ransac_plane(
    scored: np.ndarray,
    thr: float,
    iterations: int,
    rng: np.random.Generator,
    up: np.ndarray,
    ransac_n: int = 3,
    max_tilt: float | None = None,
):
    """The RANSAC core of :func:`fit_support_plane` on finite (N, 3) ``scored`` points (unit
    ``up``): the best hypothesis ``(normal, offset, inlier count)``, before any refit."""
    n_pts = scored.shape[0]
    # Sampling with replacement is vectorised; a sample with a repeated index
    # is degenerate (rank < 2) and discarded below like a collinear one.
    idx = rng.integers(0, n_pts, size=(iterations, ransac_n))
    samples = scored[idx]
    centroids = samples.mean(axis=1)
    scale = max(float((scored.max(axis=0) - scored.min(axis=0)).max()), thr)
    if ransac_n == 3:
        # the plane through three points: a cross product (the same plane an SVD gives, cheaper)
        a, b = samples[:, 1] - samples[:, 0], samples[:, 2] - samples[:, 0]
        cr = np.column_stack(
            (
                a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
                a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0],
            )
        )
        norm = np.sqrt(np.einsum("ij,ij->i", cr, cr))
        normals = cr / np.maximum(norm, 1e-300)[:, None]
        # |cross| is twice the triangle's area: the second singular value's scale squared
        ok = norm > 1e-9 * scale * scale
    else:
        _, sv, vt = np.linalg.svd(samples - centroids[:, None, :], full_matrices=False)
        normals = vt[:, -1, :]
        ok = sv[:, 1] > 1e-9 * scale  # two independent directions span a plane
    offsets = -np.einsum("ij,ij->i", normals, centroids)
    if not ok.any():
        raise PointCloudError(
            f"no plane: all {iterations} samples of {n_pts} points are degenerate (collinear?)"
        )
    if max_tilt is not None:
        ok &= np.abs(normals @ up) >= np.cos(float(max_tilt))
        if not ok.any():
            raise PointCloudError(
                f"no plane within {np.degrees(float(max_tilt)):.0f} deg of up = {up.tolist()} "
                f"among {iterations} samples"
            )
    normals, offsets = normals[ok], offsets[ok]

    # Score hypotheses in blocks so the (hypotheses x points) residual matrix
    # stays around 4 M entries whatever the cloud size.
    counts = np.empty(normals.shape[0], dtype=np.int64)
    block = max(1, 4_000_000 // n_pts)
    for start in range(0, normals.shape[0], block):
        res = scored @ normals[start : start + block].T + offsets[start : start + block]
        counts[start : start + block] = (np.abs(res) <= thr).sum(axis=0)
    best = int(np.argmax(counts))
    return normals[best], float(offsets[best]), int(counts[best])


def fit_support_plane(
    points,
    distance_threshold: float = 0.005,
    ransac_n: int = 3,
    iterations: int = 200,
    seed: int | np.random.Generator = 0,
    up=(0.0, 0.0, 1.0),
    max_score_points: int | None = None,
    max_tilt: float | None = None,
) -> SupportPlane:
    """Fit the dominant plane (a table, an inclined support) by RANSAC.

    ``iterations`` hypotheses, each the plane through ``ransac_n`` random
    points (total least squares when ``ransac_n > 3``), are scored by the
    number of points within ``distance_threshold`` metres; the best one
    (ties: the first drawn) is refitted by total least squares (SVD) to its
    inliers, and the inliers are re-selected with the refitted plane, which
    removes the jitter of the best sample.

    ``max_score_points``: sample and score the hypotheses on an even stride
    subsample of at most this many points (the refit and the inliers still
    use every point).  A dominant plane wins on a few thousand points as it
    does on all of them, at a fraction of the cost on 50k-point clouds;
    None scores on all points.

    ``max_tilt`` (radians, optional): only planes whose normal lies within
    this angle of ``up`` (or of ``-up``) are hypotheses, so that a wall or a
    neighbour's side that holds more points than the table does not win.

    This is open3d's ``segment_plane`` algorithm, done in numpy (vectorised
    over hypotheses and points) because open3d's parallel RANSAC is not
    reproducible: with more than one OpenMP thread it returns different
    planes for the same ``o3d.utility.random.seed``.  Here an int ``seed`` (or
    a ``numpy.random.Generator``) fixes the result.

    ``points`` (N, 3) metres with at least ``max(3, ransac_n)`` finite
    points; ``ransac_n`` >= 3; ``iterations`` >= 1; ``up`` a nonzero direction
    in the cloud's frame (W's +z by default; ``(0, -1, 0)``, i.e. -y, for a
    level camera's optical frame C) that orients the normal: ``n . up >= 0``.
    Returns a :class:`SupportPlane`, whose ``inlier_mask`` is aligned with the
    input rows.  Raises :class:`PointCloudError` for too few points or when
    every sample is degenerate (all points collinear).
    """
    ransac_n = _count(ransac_n, "ransac_n", 3)
    pts, finite = _validated(points, "points", min_points=max(3, ransac_n))
    thr = _positive(distance_threshold, "distance_threshold")
    iterations = _count(iterations, "iterations", 1)
    if not isinstance(seed, np.random.Generator):
        seed = _count(seed, "seed", 0)
    rng = np.random.default_rng(seed)
    up_v = np.asarray(up, dtype=float).reshape(-1)
    if up_v.shape != (3,) or not np.isfinite(up_v).all() or np.linalg.norm(up_v) == 0.0:
        raise EgraspError(f"up = {up!r} must be a nonzero finite 3-vector")

    scored = pts  # the points hypotheses are drawn from and scored on
    if max_score_points is not None:
        scored = pts[:: -(-pts.shape[0] // _count(max_score_points, "max_score_points", 3))]
    if max_tilt is not None and not 0.0 < float(max_tilt) <= np.pi / 2:
        raise EgraspError(f"max_tilt = {max_tilt!r} must be in (0, pi/2] rad")
    n, d, _ = ransac_plane(
        scored, thr, iterations, rng, up_v / np.linalg.norm(up_v), ransac_n, max_tilt
    )
    scale = max(float(np.ptp(scored, axis=0).max()), thr)

    sel = pts[np.abs(pts @ n + d) <= thr]
    centroid = sel.mean(axis=0)
    centred = sel - centroid
    # the smallest eigenvector of the inliers' scatter = the TLS normal (the SVD's last
    # right-singular vector, from a 3 x 3 matrix)
    w_in, v_in = np.linalg.eigh(centred.T @ centred)
    if sel.shape[0] >= 3 and np.sqrt(max(w_in[1], 0.0)) > 1e-9 * scale:
        n_ls = v_in[:, 0]
        n = n_ls if n_ls @ n >= 0.0 else -n_ls
        d = -float(n @ centroid)
    inlier_clean = np.abs(pts @ n + d) <= thr
    if n @ up_v < 0.0:
        n, d = -n, -d
    mask = np.zeros(finite.shape[0], dtype=bool)
    mask[np.flatnonzero(finite)[inlier_clean]] = True
    return SupportPlane(normal=n, offset=float(d), inlier_mask=mask)
