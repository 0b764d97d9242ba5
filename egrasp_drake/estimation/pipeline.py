"""The pipeline from a real RGB-D frame to a grasp (paper Section 2.2;
docs/paper_notes.md, steps 2-5): frame -> target mask -> target and
environment clouds -> grasp.  The frames, their support plane and the camera
poses are :mod:`~egrasp_drake.estimation.rgbd`'s; the segmenters
:mod:`~egrasp_drake.estimation.segmentation`'s (this module sits above both).

Layer 1: numpy/scipy/open3d only; nothing here imports pydrake or torch.

The pipeline (:func:`estimate_from_frame`):

1. a :class:`~egrasp_drake.estimation.segmentation.Segmenter` turns a prompt
   (a pixel, a box) into a target mask on the colour image;
2. the mask is applied to the aligned depth: pixels without a valid depth
   are dropped (too many of them is an error), so are pixels within the
   support plane's measured noise band (or below it) when one was found;
3. Euclidean clustering (``cluster_eps``, on the organised pixels) of the
   masked points keeps the cluster of the prompt and every cluster joined to
   it through the mask (``join_gap``); the rest is spill-over;
4. the environment cloud is every valid pixel that is not the target within
   the hand's reach of it (``environment_reach``, full resolution: the hand
   test is exact), and every ``environment_stride``-th beyond;
5. both clouds are moved to W by the camera pose ``T_WC`` and handed to the
   grasp method.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from egrasp_drake.estimation.cloud import SupportPlane, target_cluster_label
from egrasp_drake.estimation.errors import PointCloudError
from egrasp_drake.estimation.frames import as_transform, transform_points
from egrasp_drake.estimation.grasp import GraspEstimator, view_argument
from egrasp_drake.estimation.rgbd import (
    DepthGrid,
    ExtractionParams,
    RGBDFrame,
    _as_mask,
    _block_upsample,
    camera_pose,
)
from egrasp_drake.estimation.segmentation import (
    RegionGrowingSegmenter,
    as_prompt,
    grid_clusters,
    support_band,
)

__all__ = [
    "TargetClouds",
    "extract_clouds",
    "FrameGrasp",
    "estimate_from_frame",
]


@dataclass
class TargetClouds:
    """What :func:`extract_clouds` produced: clouds in W, the final target
    pixel mask (H, W) bool, counts for the report, and the target's rim
    (H, W) bool (:func:`_rim`: neither target nor environment)."""

    target: np.ndarray
    environment: np.ndarray
    target_mask: np.ndarray
    T_WC: np.ndarray
    stats: dict = field(default_factory=dict)
    rim_mask: np.ndarray | None = None


def _joined_parts(
    pts: np.ndarray, labels: np.ndarray, start: int, uv: np.ndarray, mask: np.ndarray, gap: float
) -> np.ndarray:
    """Labels of the clusters joined to cluster ``start``: chained, each within ``gap`` (m)
    of one already kept and in the same image-connected part of ``mask`` (8-connected,
    dilated by 2 px to bridge a hole or a thin gap of the mask)."""
    from scipy import ndimage
    from scipy.spatial import cKDTree

    ids = np.unique(labels[labels >= 0])
    if ids.size <= 1:
        return ids.astype(np.int64) if ids.size else np.asarray([int(start)], dtype=np.int64)
    v0, u0 = max(0, int(uv[:, 1].min()) - 3), max(0, int(uv[:, 0].min()) - 3)
    v1, u1 = int(uv[:, 1].max()) + 4, int(uv[:, 0].max()) + 4
    parts, _ = ndimage.label(
        ndimage.binary_dilation(mask[v0:v1, u0:u1], iterations=2), structure=np.ones((3, 3), bool)
    )
    part = parts[uv[:, 1] - v0, uv[:, 0] - u0]
    in_part = {int(c): set(np.unique(part[labels == c]).tolist()) for c in ids}
    kept, todo = [int(start)], [int(c) for c in ids if c != start]
    changed = True
    while changed and todo:
        changed = False
        tree = cKDTree(pts[np.isin(labels, kept)])
        kept_parts = set().union(*(in_part[c] for c in kept))
        for c in list(todo):
            if not (in_part[c] & kept_parts):
                continue
            d, _ = tree.query(pts[labels == c], k=1, distance_upper_bound=gap)
            if np.isfinite(d).any():
                kept.append(c)
                todo.remove(c)
                changed = True
    return np.asarray(kept, dtype=np.int64)


def extract_clouds(
    frame: RGBDFrame,
    mask,
    T_WC=None,
    prompt_point_C=None,
    params: ExtractionParams | None = None,
    plane: SupportPlane | None = None,
    support=None,
    claimed=None,
) -> TargetClouds:
    """Target and environment clouds in W from a target ``mask`` on ``frame``.

    The paper's steps (see the module docstring): the mask on the aligned
    depth; the support's points dropped (with ``plane``, in C: those within
    its measured noise band, ``support`` a
    :class:`~egrasp_drake.estimation.segmentation.SupportBand` from the
    segmenter, or measured here near the mask; or within
    ``params.support_height`` when that is set); Euclidean clustering, keeping
    the cluster nearest ``prompt_point_C`` (a point in C; None: the largest)
    and every cluster joined to it through the mask (``join_gap``), the rest
    being spill-over; the target's rim (:func:`_rim`; ``claimed``: pixels
    the segmenter gave to other objects, which it never takes); the
    environment: every other valid pixel within the hand's reach of the
    target at full resolution, and a stride beyond.
    Raises :class:`PointCloudError` for a mask of another size, an empty
    mask, a mask whose depth is mostly holes or invalid, and a mask with no
    object above the support (naming the heights measured).
    """
    p = params or ExtractionParams()
    T_WC = np.eye(4) if T_WC is None else as_transform(T_WC)
    m = _as_mask(mask, frame)
    n_mask = int(np.count_nonzero(m))
    if n_mask == 0:
        raise PointCloudError("the target mask is empty (no nonzero pixel)")
    valid = frame.valid(p.depth_range)
    mv = m & valid
    n_valid = int(np.count_nonzero(mv))
    frac = n_valid / n_mask
    if n_valid < p.min_target_points or frac < p.min_valid_fraction:
        raise PointCloudError(
            f"the target mask covers {n_mask} pixels but only {n_valid} ({100 * frac:.1f} %) "
            f"have valid depth in [{p.depth_range[0]:g}, {p.depth_range[1]:g}] m; at least "
            f"{p.min_target_points} and "
            f"{100 * p.min_valid_fraction:.0f} % are needed (holes or invalid depth in the mask: a "
            f"reflective, black or transparent surface, or the object too close or too far)"
        )
    # a regular pixel grid of the mask, about max_target_points of them
    k = max(1, int(math.ceil(math.sqrt(n_valid / p.max_target_points))))
    sub = mv[::k, ::k]
    vi, ui = np.nonzero(sub)
    u, v = ui * k, vi * k
    pts = frame.backproject(u, v)
    keep = np.ones(pts.shape[0], bool)
    band_used = None
    if plane is not None:
        if p.support_height is not None:
            h = pts @ plane.normal + plane.offset
            band_used = float(p.support_height)
        else:
            if support is None:
                g = frame.grid(max(1, int(round(frame.size[0] / 320))), p.depth_range)
                support = support_band(
                    g.points,
                    plane,
                    np.median(pts, axis=0),
                    k=p.band_sigmas,
                    threshold=p.plane_threshold,
                )
            h = support.height(pts)
            band_used = support.band
        keep = h > band_used
        if np.count_nonzero(keep) < p.min_target_points:
            top = float(np.percentile(h, 95)) if h.size else 0.0
            noise = (
                f"; the support's points scatter by {1e3 * support.noise:.1f} mm"
                if support is not None
                else ""
            )
            raise PointCloudError(
                f"the target mask holds {int(np.count_nonzero(keep))} points higher than "
                f"{1e3 * band_used:.1f} mm above the support plane ({pts.shape[0]} in all, 95 % "
                f"of them below {1e3 * top:+.1f} mm{noise}): "
                f"the mask is on the table, not on an object"
            )
    cand = np.flatnonzero(keep)
    # Euclidean clustering of the organised points (image neighbours closer than eps, holes of a
    # grid pixel bridged; linear time), clusters smaller than min_cluster_points are noise
    labels = grid_clusters(
        DepthGrid(k, pts[cand], np.column_stack((u[cand], v[cand])), sub),
        np.arange(cand.size),
        p.cluster_eps,
    )
    counts = np.bincount(labels)
    labels = np.where(counts[labels] >= min(p.min_cluster_points, cand.size), labels, -1)
    member = labels >= 0
    if not member.any():
        raise PointCloudError(
            f"no Euclidean cluster of at least {p.min_cluster_points} points in the mask "
            f"(eps {p.cluster_eps} m): the masked depth is scattered noise"
        )
    # the cluster nearest the prompt's point, or the largest
    target_label = target_cluster_label(pts[cand], labels, prompt_point_C)
    kept = _joined_parts(
        pts[cand], labels, target_label, np.column_stack((u[cand], v[cand])), mv, p.join_gap
    )
    in_target = np.zeros(pts.shape[0], bool)
    in_target[cand[np.isin(labels, kept)]] = True
    target_C = pts[in_target]
    if target_C.shape[0] < p.min_target_points:
        raise PointCloudError(
            f"the target cluster has {target_C.shape[0]} points; at least "
            f"{p.min_target_points} are needed"
        )
    # the final target's pixels at full resolution (blocks of the k-grid inside the mask)
    small = np.zeros(sub.shape, bool)
    small[vi[in_target], ui[in_target]] = True
    target_mask = _block_upsample(small, k, frame.shape) & mv
    if band_used is not None and k > 1:
        vv, uu = np.nonzero(target_mask)
        hh = (
            frame.backproject(uu, vv) @ plane.normal + plane.offset
            if support is None
            else support.height(frame.backproject(uu, vv))
        )
        target_mask[vv[hh <= band_used], uu[hh <= band_used]] = False
    height_of = None
    if band_used is not None:
        height_of = (
            (lambda x: x @ plane.normal + plane.offset) if support is None else support.height
        )
    rim = _rim(frame, target_mask, target_C, p, height_of, band_used, claimed)
    n_rim = int(np.count_nonzero(rim))
    env_C = _environment(frame, target_mask | rim, target_C, p)
    target_W = transform_points(T_WC, target_C)
    env_W = transform_points(T_WC, env_C)
    stats = {
        "mask_pixels": n_mask,
        "valid_mask_pixels": n_valid,
        "target_stride": k,
        "target_points": int(target_C.shape[0]),
        "target_parts": int(len(kept)),
        "support_band_m": band_used,
        "support_noise_m": None if support is None else support.noise,
        "rim_points": int(n_rim),
        "spill_over_points": int(pts.shape[0] - target_C.shape[0]),
        "environment_points": int(env_W.shape[0]),
    }
    return TargetClouds(target_W, env_W, target_mask, T_WC, stats, rim)


def _window(frame: RGBDFrame, c: np.ndarray, radius: float) -> tuple[int, int, int, int]:
    """(v0, v1, u0, u1): the pixels a sphere of ``radius`` about ``c`` (in C) can project to."""
    k = frame.intrinsics
    H, W = frame.shape
    z0 = max(float(c[2]) - radius, 0.05)
    u_c, v_c = k.fx * c[0] / c[2] + k.cx, k.fy * c[1] / c[2] + k.cy
    r_px = radius * max(k.fx, k.fy) / z0
    return (
        int(max(0, math.floor(v_c - r_px))),
        int(min(H, math.ceil(v_c + r_px) + 1)),
        int(max(0, math.floor(u_c - r_px))),
        int(min(W, math.ceil(u_c + r_px) + 1)),
    )


def _rim(
    frame: RGBDFrame,
    target_mask: np.ndarray,
    target_C: np.ndarray,
    p: ExtractionParams,
    height_of=None,
    band: float | None = None,
    claimed: np.ndarray | None = None,
) -> np.ndarray:
    """The target's rim, (H, W) bool: valid pixels within ``rim_px`` of the target mask
    whose points lie within ``rim_gap`` of a target point and above the support's band,
    and that are not ``claimed`` ((H, W) bool: another object's pixels, from the
    segmenter).  These are the mixed depths a sensor returns at an object's silhouette,
    which float beside it where the fingers go: neither the target (they would bend its
    ellipsoid) nor the environment (they would wall it in)."""
    from scipy import ndimage
    from scipy.spatial import cKDTree

    out = np.zeros(frame.shape, bool)
    if p.rim_px <= 0:
        return out
    vs, us = np.nonzero(target_mask)
    v0, v1 = max(0, vs.min() - p.rim_px), min(frame.shape[0], vs.max() + p.rim_px + 1)
    u0, u1 = max(0, us.min() - p.rim_px), min(frame.shape[1], us.max() + p.rim_px + 1)
    sub = target_mask[v0:v1, u0:u1]
    ring = (
        ndimage.binary_dilation(sub, iterations=p.rim_px)
        & ~sub
        & frame.valid(p.depth_range)[v0:v1, u0:u1]
    )
    rv, ru = np.nonzero(ring)
    pts = frame.backproject(ru + u0, rv + v0)
    dist, _ = cKDTree(target_C).query(pts, k=1, distance_upper_bound=p.rim_gap)
    keep = np.isfinite(dist)
    if claimed is not None:  # (a neighbour's edge beside the target is the neighbour's)
        keep &= ~claimed[rv + v0, ru + u0]
    if height_of is not None:
        keep &= height_of(pts) > band
    out[rv[keep] + v0, ru[keep] + u0] = True
    return out


def _environment(
    frame: RGBDFrame, target_mask: np.ndarray, target_C: np.ndarray, p: ExtractionParams
):
    """The environment in C: every valid non-target pixel within ``environment_reach`` of
    the target's bounding sphere (full resolution: what the hand test needs, every point),
    and beyond it the ``environment_stride`` grid's."""
    s = max(1, int(p.environment_stride))
    c = 0.5 * (target_C.min(axis=0) + target_C.max(axis=0))
    radius = (
        float(np.sqrt(np.max(np.einsum("ij,ij->i", target_C - c, target_C - c))))
        + p.environment_reach
    )
    v0, v1, u0, u1 = _window(frame, c, radius)
    near, far = p.depth_range
    k = frame.intrinsics
    z = frame.depth[v0:v1, u0:u1].astype(np.float64)
    # |p - c|^2 <= radius^2 on the image, before back-projecting (x = (u - cx) z / fx, ...)
    xu = ((np.arange(u0, u1) - k.cx) / k.fx)[None, :]
    yv = ((np.arange(v0, v1) - k.cy) / k.fy)[:, None]
    d2 = (xu * z - c[0]) ** 2 + (yv * z - c[1]) ** 2 + (z - c[2]) ** 2
    inside = (d2 <= radius * radius) & (z >= max(near, 1e-6)) & (z <= far)
    vv, uu = np.nonzero(inside & ~target_mask[v0:v1, u0:u1])
    pts = frame.backproject(uu + u0, vv + v0)
    # beyond the reach: the stride grid (its pixels within the reach are among `pts`)
    g = frame.grid(s, p.depth_range)
    gu, gv = g.uv[:, 0], g.uv[:, 1]
    out = ~target_mask[gv, gu]
    in_win = (gv >= v0) & (gv < v1) & (gu >= u0) & (gu < u1)
    out[in_win] &= ~inside[gv[in_win] - v0, gu[in_win] - u0]
    return np.concatenate((pts, g.points[out]))


# -- frame -> grasp ---------------------------------------------------------------------------
@dataclass
class FrameGrasp:
    """The result of :func:`estimate_from_frame`: the grasp (in W), the clouds
    it came from, the segmentation, the camera pose and per-stage timings (s)."""

    grasp: object
    clouds: TargetClouds
    segmentation: object
    T_WC: np.ndarray
    pose_source: str
    timings: dict

    @property
    def target(self) -> np.ndarray:
        return self.clouds.target

    @property
    def environment(self) -> np.ndarray:
        return self.clouds.environment

    @property
    def camera_position(self) -> np.ndarray:
        return self.T_WC[:3, 3].copy()

    def to_dict(self) -> dict:
        out = self.grasp.to_dict()
        out["T_WC"] = self.T_WC.tolist()
        out["camera_pose"] = self.pose_source
        out["segmenter"] = getattr(self.segmentation, "backend", "")
        out["segmentation_score"] = float(getattr(self.segmentation, "score", 1.0))
        out["extraction"] = dict(self.clouds.stats)
        out["frame_timings"] = {k: float(v) for k, v in self.timings.items()}
        return out


def estimate_from_frame(
    frame: RGBDFrame,
    prompt=None,
    segmenter=None,
    method=None,
    T_WC=None,
    T_BF=None,
    T_FC=None,
    X_WB=None,
    params: ExtractionParams | None = None,
) -> FrameGrasp:
    """Frame to grasp: segment, extract clouds, estimate (see the module docstring).

    ``prompt``: a :class:`~egrasp_drake.estimation.segmentation.Prompt`, a
    ``(u, v)`` pixel or a ``(u0, v0, u1, v1)`` box (None for a mask segmenter);
    ``segmenter``: a ``Segmenter`` (default: the plane-and-cluster one);
    ``method``: anything with ``estimate(target, environment, X_WB)``
    (default ``GraspEstimator()``); the camera pose as in :func:`camera_pose`;
    ``X_WB`` the arm base in W (default: W's origin, which is B for an
    eye-in-hand pose).  Raises :class:`PointCloudError` for a bad frame, mask
    or prompt and :class:`GraspEstimationError` when no grasp is feasible.
    """
    p = params or ExtractionParams()
    segmenter = segmenter if segmenter is not None else RegionGrowingSegmenter.from_params(p)
    method = method if method is not None else GraspEstimator()
    t0 = time.perf_counter()
    seg = segmenter.segment(frame, as_prompt(prompt))
    t1 = time.perf_counter()
    plane = (
        seg.plane
        if seg.plane is not None
        else frame.support_plane(p.plane_threshold, p.depth_range)
    )
    T, how = camera_pose(
        frame, T_WC=T_WC, T_BF=T_BF, T_FC=T_FC, plane=plane, plane_threshold=p.plane_threshold
    )
    clouds = extract_clouds(
        frame, seg.mask, T, seg.prompt_point, p, plane, support=seg.support, claimed=seg.claimed
    )
    t2 = time.perf_counter()
    grasp = method.estimate(
        clouds.target, clouds.environment, X_WB=X_WB, **view_argument(method, T)
    )
    t3 = time.perf_counter()
    timings = {"segment": t1 - t0, "clouds": t2 - t1, "estimate": t3 - t2, "total": t3 - t0}
    return FrameGrasp(grasp, clouds, seg, T, how, timings)
