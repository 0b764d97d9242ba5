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

from egrasp_drake.estimation import kernels
from egrasp_drake.estimation.errors import EgraspError, PointCloudError
from egrasp_drake.estimation.validation import as_points

__all__ = [
    "euclidean_clusters",
    "select_target_cluster",
    "target_cluster_label",
    "extract_target",
    "neighbourhood_cloud",
    "voxel_downsample",
    "SupportPlane",
    "fit_support_plane",
    "ransac_plane",
    "tls_plane",
    "refine_plane",
    "PlaneRefit",
    "support_noise",
    "upper_median",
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


#: the voxel offsets (half of the 5 x 5 x 5 block about a voxel) whose points can lie within eps
_NEIGHBOUR_VOXELS = np.array(
    [
        (i, j, k)
        for i in range(-2, 3)
        for j in range(-2, 3)
        for k in range(-2, 3)
        if (i, j, k) > (0, 0, 0)
    ],
    dtype=np.int64,
)


def _eps_components(pts: np.ndarray, eps: float, chunk: int = 1 << 20) -> np.ndarray:
    """The connected components of the graph joining finite points ``pts`` (N, 3) closer than
    ``eps`` (squared distances below ``eps**2``, open3d's radius test): a component id a point.

    Exact, without listing the millions of pairs of a dense cloud: points in one voxel of
    side ``eps / sqrt(3)`` are all joined; two voxels at most two apart along each axis are
    joined when their first points are within ``eps`` (sufficient), and the pairs of voxels
    still in different components after that are tested point by point (``chunk`` point
    pairs at a time)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = pts.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    eps2 = eps * eps
    side = eps / math.sqrt(3.0) * (1.0 - 1e-9)  # (a voxel's diagonal is shorter than eps)
    keys = np.floor((pts - pts.min(axis=0)) / side).astype(np.int64) + 2
    dims = keys.max(axis=0) + 3
    lin = (keys[:, 0] * dims[1] + keys[:, 1]) * dims[2] + keys[:, 2]
    voxels, first, inverse, counts = np.unique(
        lin, return_index=True, return_inverse=True, return_counts=True
    )
    inverse = inverse.reshape(-1)
    nv = voxels.size
    vkeys = keys[first]
    a_list, b_list = [], []
    for off in _NEIGHBOUR_VOXELS:
        k = vkeys + off
        target = (k[:, 0] * dims[1] + k[:, 1]) * dims[2] + k[:, 2]
        j = np.searchsorted(voxels, target)
        j[j == nv] = 0
        hit = voxels[j] == target
        a_list.append(np.flatnonzero(hit))
        b_list.append(j[hit])
    a, b = np.concatenate(a_list), np.concatenate(b_list)

    def components(ea, eb):
        graph = coo_matrix((np.ones(ea.size, dtype=bool), (ea, eb)), shape=(nv, nv))
        return connected_components(graph, directed=False)[1]

    near = ((pts[first[a]] - pts[first[b]]) ** 2).sum(axis=1) < eps2
    comp = components(a[near], b[near])
    open_ = ~near & (comp[a] != comp[b])
    ua, ub = a[open_], b[open_]
    if ua.size:
        order = np.argsort(inverse, kind="stable")  # the points voxel by voxel
        starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
        sizes = counts[ua] * counts[ub]
        joined = np.zeros(ua.size, dtype=bool)
        lo = 0
        while lo < ua.size:  # chunks of voxel pairs holding about ``chunk`` point pairs
            hi = lo + max(1, int(np.searchsorted(np.cumsum(sizes[lo:]), chunk)))
            sz = sizes[lo:hi]
            pair = np.repeat(np.arange(lo, hi), sz)
            within = np.arange(sz.sum()) - np.repeat(np.cumsum(sz) - sz, sz)
            cb = counts[ub[pair]]
            pa = order[starts[ua[pair]] + within // cb]
            pb = order[starts[ub[pair]] + within % cb]
            close = ((pts[pa] - pts[pb]) ** 2).sum(axis=1) < eps2
            joined[np.unique(pair[close])] = True
            lo = hi
        comp = components(
            np.concatenate((a[near], ua[joined])), np.concatenate((b[near], ub[joined]))
        )
    return comp[inverse].astype(np.int64)


def euclidean_clusters(points, eps: float, min_points: int = 10) -> np.ndarray:
    """Euclidean clustering: label each point with its cluster, -1 for noise.

    Two points are in the same cluster when a chain of points, each closer
    than ``eps`` metres to the next, joins them (the connected components of
    the ``eps``-neighbourhood graph, the paper's clustering with threshold
    epsilon; open3d's DBSCAN with ``min_points=1``, where every point is a core
    point, gives the same partition, computed here by :func:`_eps_components`
    several times faster; DBSCAN's own ``min_points`` would instead demote
    sparse border points to noise and could split thin parts).  Afterwards
    clusters with fewer than ``min_points`` points are relabelled -1.

    Labels are renumbered by decreasing cluster size (0 = largest; ties by the
    first point's index) so they do not depend on open3d's thread scheduling.

    ``points`` (N, 3) metres; ``eps`` metres (> 0); ``min_points`` >= 1.
    Returns (N,) int64 labels aligned with the input rows (non-finite rows are
    -1).  open3d's console output is suppressed.
    """
    pts, finite = _validated(points, "points")
    eps = _positive(eps, "eps")
    min_points = _count(min_points, "min_points", 1)
    raw = _eps_components(pts, eps)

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


def target_cluster_label(points, labels, prompt=None) -> int:
    """The label of the target cluster of :func:`select_target_cluster` (the same
    arguments, checks and rule): the cluster of the clustered point nearest ``prompt``,
    or the largest cluster (ties: the lowest label) without one."""
    return _target_cluster(points, labels, prompt)[1]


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
    member, target = _target_cluster(points, labels, prompt)
    return member & (np.asarray(labels) == target)


def _target_cluster(points, labels, prompt) -> tuple[np.ndarray, int]:
    """(the (N,) mask of clustered finite rows, the target's label): see
    :func:`select_target_cluster`."""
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
    return member, int(target)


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


def support_noise(h: np.ndarray, threshold: float) -> float:
    """sigma of a support's points from their heights ``h`` above it: only its own noise lies
    (a little) below it, so the half-normal median of the points within 3 cm below; the MAD
    of the points within ``threshold`` when too few are below."""
    below = -h[(h < 0) & (h > -0.03)]
    if below.size >= 10:
        return upper_median(below) / 0.6745
    inl = h[np.abs(h) <= threshold]
    return 1.4826 * upper_median(np.abs(inl - upper_median(inl))) if inl.size else 0.0


def upper_median(x: np.ndarray) -> float:
    """The median of a non-empty 1-D array in linear time (a partition; of an even count the
    upper of the middle two, no mean of them)."""
    k = x.size // 2
    return float(np.partition(x, k)[k])


def tls_plane(points: np.ndarray, toward: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """The total-least-squares plane of finite (N, 3) ``points`` (N >= 3): ``(normal, offset,
    eigenvalues)``, the normal the smallest eigenvector of their covariance turned to
    ``normal @ toward >= 0``, ``normal . x + offset = 0`` through their centroid, and the
    covariance's eigenvalues (ascending; ``sqrt(eigenvalues[1] * N)`` is the second singular
    value of the centred points: near 0, they are collinear and the normal is arbitrary)."""
    centroid = points.mean(axis=0)
    c = points - centroid
    w, vecs = np.linalg.eigh(c.T @ c / points.shape[0])
    n = vecs[:, 0] if vecs[:, 0] @ toward >= 0 else -vecs[:, 0]
    return n, -float(n @ centroid), w


@dataclass(frozen=True, eq=False)
class PlaneRefit:
    """What :func:`refine_plane` found: the plane ``normal . x + offset = 0``, ``heights``
    (N,) of the points above it, ``n_fit`` the points of the last refit (0: none, the plane
    is the one given), ``eigenvalues`` of their covariance (None without a refit) and
    ``inliers`` (N,) bool, the points the last refit was taken from (None without one)."""

    normal: np.ndarray
    offset: float
    heights: np.ndarray
    n_fit: int
    eigenvalues: np.ndarray | None
    inliers: np.ndarray | None


def refine_plane(
    points: np.ndarray,
    normal: np.ndarray,
    offset: float,
    width: float | None,
    iterations: int,
    min_points: int,
    floor: float = 0.0,
    noise_threshold: float | None = None,
    max_fit_points: int | None = None,
    min_spread: float | None = None,
    tol: float | None = None,
) -> PlaneRefit:
    """A support plane refitted to its own points: the one refinement of every support fit.

    ``iterations`` times: the plane (:func:`tls_plane`) of the finite (N, 3) ``points``
    within ``width`` of the current plane (every ``count // max_fit_points``-th of the
    ``count`` of them, when given), oriented like it; then the next window is
    ``max(3 sigma, floor)``, sigma the support's noise about the new plane
    (:func:`support_noise`, its MAD fallback within ``noise_threshold``, or within the
    current window when None).  ``width`` None: the first window is that noise band too
    (then ``noise_threshold`` is needed).  Stops early when fewer than ``min_points``
    lie in the window, when their second singular value is at most ``min_spread`` (m;
    collinear points), or when a refit moved the plane less than ``tol`` (m: the change of
    the offset plus the normal's over 0.3 m).
    """
    n, d = np.asarray(normal, dtype=float), float(offset)
    h = points @ n + d
    if width is None:
        if noise_threshold is None:
            raise EgraspError("refine_plane: width=None (from the noise) needs a noise_threshold")
        width = max(3.0 * support_noise(h, noise_threshold), floor)
    n_fit, w, inliers = 0, None, None
    for i in range(iterations):
        on = np.abs(h) <= width
        count = int(np.count_nonzero(on))
        if count < min_points:
            break
        sel = points[on]
        if max_fit_points is not None:
            sel = sel[:: max(1, count // max_fit_points)]
        n_new, d_new, w_new = tls_plane(sel, n)
        if min_spread is not None and np.sqrt(max(w_new[1] * sel.shape[0], 0.0)) <= min_spread:
            break
        moved = abs(d_new - d) + 0.3 * float(np.abs(n_new - n).max())
        n, d, w, n_fit, inliers = n_new, d_new, w_new, sel.shape[0], on
        h = points @ n + d
        if tol is not None and moved < tol:
            break
        if i + 1 < iterations:
            fallback = width if noise_threshold is None else noise_threshold
            width = max(3.0 * support_noise(h, fallback), floor)
    return PlaneRefit(n, d, h, n_fit, w, inliers)


def _no_plane(tilted: bool, iterations: int, n_pts: int, up: np.ndarray, max_tilt) -> None:
    """Raise :func:`ransac_plane`'s error: every sample degenerate, or (``tilted``) none
    within ``max_tilt`` of ``up``."""
    if tilted:
        raise PointCloudError(
            f"no plane within {np.degrees(float(max_tilt)):.0f} deg of up = {up.tolist()} "
            f"among {iterations} samples"
        )
    raise PointCloudError(
        f"no plane: all {iterations} samples of {n_pts} points are degenerate (collinear?)"
    )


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
    kern = kernels.compiled() if ransac_n == 3 else None
    if kern is not None:
        status, n, d, count = kern.ransac_plane3(
            scored, idx, thr, up, -1.0 if max_tilt is None else np.cos(float(max_tilt)),
            max_tilt is not None,
        )  # fmt: skip
        if status == 0:
            return n, float(d), int(count)
        _no_plane(status == 2, iterations, n_pts, up, max_tilt)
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
        _no_plane(False, iterations, n_pts, up, max_tilt)
    if max_tilt is not None:
        ok &= np.abs(normals @ up) >= np.cos(float(max_tilt))
        if not ok.any():
            _no_plane(True, iterations, n_pts, up, max_tilt)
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

    # one total-least-squares refit on the best hypothesis' inliers (unless they are collinear)
    refit = refine_plane(pts, n, d, thr, iterations=1, min_points=3, min_spread=1e-9 * scale)
    n, d = refit.normal, refit.offset
    inlier_clean = np.abs(pts @ n + d) <= thr
    if n @ up_v < 0.0:
        n, d = -n, -d
    mask = np.zeros(finite.shape[0], dtype=bool)
    mask[np.flatnonzero(finite)[inlier_clean]] = True
    return SupportPlane(normal=n, offset=float(d), inlier_mask=mask)
