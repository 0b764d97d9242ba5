"""Real RGB-D frames: loading and checking, camera poses, and the pipeline
frame -> target mask -> target and environment clouds -> grasp (paper
Section 2.2; docs/paper_notes.md, steps 2-5).

Layer 1: numpy/scipy/open3d only; nothing here imports pydrake or torch.

A frame is colour registered to depth (the RealSense's aligned streams, or
:func:`~egrasp_drake.estimation.camera.align_depth_to_color` done first):
``rgb`` uint8 (H, W, 3), ``depth`` float32 (H, W) metres with 0 (or NaN)
where the sensor gave no return, and the 3x3 intrinsics ``K`` of both.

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

Camera poses (:func:`camera_pose`): an explicit ``T_WC``; eye-in-hand, the
arm's flange pose ``T_BF`` and the hand-eye calibration ``T_FC`` giving
``T_BC = T_BF T_FC`` (then W is the arm base frame B and the grasp comes out
in it); or, with neither, the *table frame* of the frame's support plane:
origin at the foot of the camera on the plane, +z the plane's normal towards
the camera (up), +x the camera's +x projected onto the plane.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from egrasp_drake.estimation.camera import CameraIntrinsics, depth_to_metres
from egrasp_drake.estimation.cloud import SupportPlane, fit_support_plane
from egrasp_drake.estimation.errors import EgraspError, PointCloudError
from egrasp_drake.estimation.frames import (
    as_transform,
    invert_transform,
    make_transform,
    transform_points,
)

__all__ = [
    "FrameError",
    "RGBDFrame",
    "DepthGrid",
    "load_rgbd",
    "ExtractionParams",
    "TargetClouds",
    "extract_clouds",
    "camera_pose",
    "table_frame_pose",
    "eye_in_hand_pose",
    "FrameGrasp",
    "estimate_from_frame",
]


class FrameError(PointCloudError):
    """An RGB-D frame cannot be used: a missing or malformed array, a bad K."""


# -- frames ------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class DepthGrid:
    """The valid depth pixels of a frame on a ``stride`` grid, back-projected to C.

    ``points`` (N, 3) float64 in C (metres), ``uv`` (N, 2) int64 full-resolution
    ``(u, v)`` of each point, ``index`` (ceil(H/s), ceil(W/s)) int64 image of the
    row of each grid pixel in ``points`` (-1: no valid depth).
    """

    stride: int
    points: np.ndarray
    uv: np.ndarray
    index: np.ndarray


class RGBDFrame:
    """One colour-registered RGB-D frame (see the module docstring).

    ``rgb`` uint8 (H, W, 3) (an alpha channel is dropped), ``depth`` (H, W)
    float metres (or an integer image with ``depth_scale`` metres per unit),
    ``K`` a 3x3 intrinsic matrix or a :class:`CameraIntrinsics` of the image's
    size.  ``source`` names where it came from (for messages).  Raises
    :class:`FrameError` naming the array and the problem.

    Grids of back-projected points and the support plane are computed once and
    cached (a frame is treated as immutable).
    """

    def __init__(self, rgb, depth, K, depth_scale: float | None = None, source: str = "frame"):
        self.source = str(source)
        try:
            d = depth_to_metres(depth, depth_scale)
        except EgraspError as exc:
            raise FrameError(f"{self.source}: 'depth': {exc}") from None
        h, w = d.shape
        if rgb is None:
            rgb = np.zeros((h, w, 3), np.uint8)
        rgb = np.asarray(rgb)
        if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] not in (3, 4):
            raise FrameError(
                f"{self.source}: 'rgb' must be uint8 (H, W, 3), got {rgb.dtype} {rgb.shape}"
            )
        if rgb.shape[:2] != (h, w):
            raise FrameError(
                f"{self.source}: 'rgb' is {rgb.shape[1]}x{rgb.shape[0]} but 'depth' is {w}x{h}; "
                f"colour must be registered to depth (align it first)"
            )
        if K is None:
            raise FrameError(
                f"{self.source}: no intrinsics 'K'; a frame needs the 3x3 K of its camera "
                f"to turn depth into points"
            )
        if isinstance(K, CameraIntrinsics):
            if K.shape != (h, w):
                raise FrameError(
                    f"{self.source}: the intrinsics are for {K.width}x{K.height} but the "
                    f"images are {w}x{h}"
                )
            intr = K
        else:
            try:
                intr = CameraIntrinsics.from_K(K, width=w, height=h)
            except EgraspError as exc:
                raise FrameError(f"{self.source}: 'K': {exc}") from None
        with np.errstate(invalid="ignore"):
            d = np.where(np.isfinite(d) & (d > 0.0), d, 0.0).astype(np.float32)
        self.rgb = np.ascontiguousarray(rgb[:, :, :3])
        self.depth = d
        self.intrinsics = intr
        self._grids: dict = {}
        self._planes: dict = {}

    @classmethod
    def from_arrays(
        cls, rgb, depth, K, depth_scale: float | None = None, source: str = "arrays"
    ) -> RGBDFrame:
        return cls(rgb, depth, K, depth_scale=depth_scale, source=source)

    @property
    def K(self) -> np.ndarray:
        return self.intrinsics.K

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width)."""
        return self.depth.shape

    @property
    def size(self) -> tuple[int, int]:
        """(width, height)."""
        return (self.depth.shape[1], self.depth.shape[0])

    def valid(self, depth_range=(0.1, 2.0)) -> np.ndarray:
        """(H, W) bool: pixels whose depth lies in ``depth_range`` (metres; cached, read-only)."""
        near, far = (float(x) for x in depth_range)
        key = ("valid", near, far)
        m = self._grids.get(key)
        if m is None:
            m = (self.depth >= max(near, 1e-6)) & (self.depth <= far)
            m.flags.writeable = False
            self._grids[key] = m
        return m

    def grid(self, stride: int = 1, depth_range=(0.1, 2.0)) -> DepthGrid:
        """Valid pixels every ``stride``-th row and column, back-projected to C (cached)."""
        key = (int(stride), float(depth_range[0]), float(depth_range[1]))
        g = self._grids.get(key)
        if g is None:
            s = key[0]
            sub = self.depth[::s, ::s]
            near, far = key[1], key[2]
            ok = (sub >= max(near, 1e-6)) & (sub <= far)
            vi, ui = np.nonzero(ok)
            index = np.full(sub.shape, -1, dtype=np.int64)
            index[vi, ui] = np.arange(vi.size)
            u, v = ui * s, vi * s
            uv = np.stack((u, v), axis=1).astype(np.int64)
            g = DepthGrid(s, self.backproject(u, v), uv, index)
            self._grids[key] = g
        return g

    def backproject(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(N, 3) float64 points in C of full-resolution pixels ``(u, v)`` (their depths)."""
        k = self.intrinsics
        z = self.depth[v, u].astype(np.float64)
        pts = np.empty((z.size, 3))
        pts[:, 0] = (u - k.cx) * (z / k.fx)
        pts[:, 1] = (v - k.cy) * (z / k.fy)
        pts[:, 2] = z
        return pts

    def support_plane(
        self,
        threshold: float = 0.01,
        depth_range=(0.1, 2.0),
        stride: int = 4,
        max_points: int = 2000,
        iterations: int = 100,
        seed: int = 0,
        min_inlier_fraction: float = 0.15,
    ) -> SupportPlane | None:
        """The dominant plane (the table) in C by RANSAC, or None when there is none.

        RANSAC runs on at most ``max_points`` points of the ``stride`` grid (an
        even subsample; the plane is then refitted to the inliers by
        :func:`fit_support_plane`); the normal points towards the camera, so a
        point's signed distance is its height above the table.  None when
        fewer than ``min_inlier_fraction`` of the sampled points are inliers.
        ``inlier_mask`` is over the sampled points and is not meant for use.
        Cached per argument set.
        """
        key = (
            threshold,
            tuple(depth_range),
            stride,
            max_points,
            iterations,
            seed,
            min_inlier_fraction,
        )
        if key in self._planes:
            return self._planes[key]
        pts = self.grid(stride, depth_range).points
        plane = None
        if pts.shape[0] >= 50:
            sample = pts[:: max(1, -(-pts.shape[0] // max_points))]
            try:
                plane = fit_support_plane(
                    sample, distance_threshold=threshold, iterations=iterations, seed=seed
                )
            except PointCloudError:
                plane = None
            if plane is not None:
                if plane.inlier_mask.mean() < min_inlier_fraction:
                    plane = None
                elif plane.offset < 0.0:  # orient: the camera (origin of C) on the positive side
                    plane = SupportPlane(-plane.normal, -plane.offset, plane.inlier_mask)
        self._planes[key] = plane
        return plane


def _stored_depth_scale(value: np.ndarray, p: Path) -> float:
    """A frame file's ``depth_scale`` entry: one real number (its sign and
    finiteness are checked with the depth)."""
    if (
        value.size != 1
        or value.dtype == bool
        or not (np.issubdtype(value.dtype, np.floating) or np.issubdtype(value.dtype, np.integer))
    ):
        raise FrameError(
            f"{p}: 'depth_scale' must be one number (metres per depth unit), got a {value.dtype} "
            f"array of shape {value.shape}"
        )
    return float(value.reshape(()))


def load_rgbd(path, depth_scale: float | None = None) -> RGBDFrame:
    """An :class:`RGBDFrame` from an ``.npz`` holding ``depth`` (float metres, or
    integers with a ``depth_scale`` entry or argument), ``rgb`` (uint8
    (H, W, 3)) and ``K`` (3x3).  Raises :class:`FrameError` naming the file and
    what is missing or wrong."""
    p = Path(path)
    if not p.is_file():
        raise FrameError(f"{p}: no such RGB-D frame file")
    try:
        with np.load(p, allow_pickle=False) as f:
            data = {k: f[k] for k in f.files}
    except Exception as exc:  # zip errors, pickled objects, ...
        raise FrameError(
            f"{p}: cannot read an RGB-D frame (.npz with depth, rgb, K): {exc}"
        ) from None
    if "depth" not in data:
        raise FrameError(f"{p}: no 'depth' array (float32 metres, H x W); it holds {sorted(data)}")
    if "rgb" not in data:
        raise FrameError(f"{p}: no 'rgb' array (uint8 H x W x 3); it holds {sorted(data)}")
    if "K" not in data:
        raise FrameError(
            f"{p}: no intrinsics 'K' (3 x 3); it holds {sorted(data)}: a frame without K "
            f"cannot be back-projected"
        )
    if depth_scale is None and "depth_scale" in data:
        depth_scale = _stored_depth_scale(data["depth_scale"], p)
    return RGBDFrame(data["rgb"], data["depth"], data["K"], depth_scale=depth_scale, source=str(p))


# -- camera poses --------------------------------------------------------------------------
def table_frame_pose(plane: SupportPlane) -> np.ndarray:
    """T_WC for the table frame W of a support plane given in C (see the module docstring)."""
    n = np.asarray(plane.normal, float)
    d = float(plane.offset)
    if d < 0.0:
        n, d = -n, -d
    x = np.array([1.0, 0.0, 0.0]) - n[0] * n
    if np.linalg.norm(x) < 1e-6:  # camera x along the normal: use its z instead
        x = np.array([0.0, 0.0, 1.0]) - n[2] * n
    x /= np.linalg.norm(x)
    y = np.cross(n, x)
    T_CW = make_transform(np.column_stack((x, y, n)), -d * n)
    return invert_transform(T_CW)


def eye_in_hand_pose(T_BF, T_FC) -> np.ndarray:
    """T_BC = T_BF T_FC: the camera in the arm base frame from the flange pose
    (forward kinematics) and the hand-eye calibration (camera in the flange frame)."""
    return as_transform(T_BF) @ as_transform(T_FC)


def _check_transform(T, name: str) -> np.ndarray:
    try:
        T = as_transform(T)
    except ValueError as exc:
        raise EgraspError(f"{name}: {exc}") from None
    R = T[:3, :3]
    if (
        not np.isfinite(T).all()
        or not np.allclose(R.T @ R, np.eye(3), atol=1e-5)
        or np.linalg.det(R) < 0
    ):
        raise EgraspError(
            f"{name} is not a rigid transform (finite, R^T R = I, det R = +1): {T.tolist()}"
        )
    if not np.allclose(T[3], [0, 0, 0, 1]):
        raise EgraspError(f"{name}'s last row must be [0, 0, 0, 1], got {T[3].tolist()}")
    return T


def camera_pose(
    frame: RGBDFrame,
    T_WC=None,
    T_BF=None,
    T_FC=None,
    plane: SupportPlane | None = None,
    plane_threshold: float = 0.01,
) -> tuple[np.ndarray, str]:
    """``(T_WC, how)``: the camera pose to use and a word on where it came from.

    Exactly one of: ``T_WC``; ``T_BF`` with ``T_FC`` (eye-in-hand; W = B); or
    neither, for the table frame of ``plane`` (or of the frame's support
    plane); the identity (W = C) when no plane is found.
    """
    if T_WC is not None and (T_BF is not None or T_FC is not None):
        raise EgraspError("give either T_WC or the eye-in-hand pair T_BF, T_FC, not both")
    if T_WC is not None:
        return _check_transform(T_WC, "T_WC"), "given"
    if (T_BF is None) != (T_FC is None):
        raise EgraspError(
            "an eye-in-hand camera pose needs both T_BF (flange in base) and T_FC (hand-eye)"
        )
    if T_BF is not None:
        return eye_in_hand_pose(
            _check_transform(T_BF, "T_BF"), _check_transform(T_FC, "T_FC")
        ), "eye-in-hand"
    if plane is None:
        plane = frame.support_plane(plane_threshold)
    if plane is None:
        return np.eye(4), "camera frame (no support plane found)"
    return table_frame_pose(plane), "table frame"


# -- mask -> clouds ----------------------------------------------------------------------------
@dataclass
class ExtractionParams:
    """How a target mask becomes target and environment clouds.

    Attributes:
        depth_range: valid depths, metres (the D455 works from 0.5 to 2 m+).
        cluster_eps: Euclidean clustering threshold epsilon (m).
        min_cluster_points: clusters smaller than this are noise.
        min_target_points: fewer valid target pixels than this is an error.
        min_valid_fraction: a mask whose pixels have valid depth less often than
            this is an error (holes, a mask on a glossy or black surface).
        plane_threshold: the support plane's RANSAC inlier distance (m).
        support_height: points this close to the support plane (m), or below
            it, are the support's, not the target's; None (default): the
            support's measured noise band (``band_sigmas`` sigma of its own
            points near the target, :func:`~egrasp_drake.estimation.segmentation.support_band`).
        band_sigmas: the band's width in sigmas of the support's noise.
        join_gap: clusters of the mask within this distance (m) of the
            prompt's cluster, chained, and joined to it through the mask's
            pixels, are parts of the object (a mallet's handle, the other half
            of a pair of pliers); clusters farther away are spill-over.
        max_target_points: the target is subsampled on a regular pixel grid to
            about this many points (the ellipsoid fit needs no more).
        environment_reach: every valid pixel that is not the target and lies
            within this distance (m) of the target's bounding sphere is an
            environment point, at full resolution: the hand test is exact
            and a hand can only touch what is within its reach of its grasp
            frame, which lies inside the target (0.26 m: the largest preset
            gripper's bounding radius and tip offset, 0.23 m, and 2 cm).
        environment_stride: beyond that reach, every n-th valid pixel each
            way (for collision checks of the arm, and pictures).
        rim_px, rim_gap: the target's rim, pixels within ``rim_px`` of the
            target mask and ``rim_gap`` (m) of a target point, above the band:
            the sensor's mixed depths at its silhouette, neither target nor
            environment (see :func:`_rim`).
    """

    depth_range: tuple[float, float] = (0.1, 2.0)
    cluster_eps: float = 0.01
    min_cluster_points: int = 20
    min_target_points: int = 30
    min_valid_fraction: float = 0.3
    plane_threshold: float = 0.01
    support_height: float | None = None
    band_sigmas: float = 3.0
    join_gap: float = 0.02
    max_target_points: int = 4000
    environment_reach: float = 0.26
    environment_stride: int = 3
    rim_px: int = 2
    rim_gap: float = 0.01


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


def _as_mask(mask, frame: RGBDFrame, name: str = "mask") -> np.ndarray:
    m = np.asarray(mask)
    if m.ndim == 3 and m.shape[2] == 1:
        m = m[:, :, 0]
    if m.ndim != 2:
        raise PointCloudError(f"{name} has shape {m.shape}; expected a (height, width) image")
    if m.shape != frame.shape:
        raise PointCloudError(
            f"{name} is {m.shape[1]}x{m.shape[0]} but the frame is {frame.size[0]}x"
            f"{frame.size[1]}; the mask must be on the frame's colour image"
        )
    if m.dtype != bool:
        if not (np.issubdtype(m.dtype, np.integer) or np.issubdtype(m.dtype, np.floating)):
            raise PointCloudError(
                f"{name} has dtype {m.dtype}; expected bool or numbers (nonzero = target)"
            )
        m = np.nan_to_num(m) != 0
    return m


def _block_upsample(small: np.ndarray, s: int, shape) -> np.ndarray:
    if s == 1:
        return small[: shape[0], : shape[1]]
    return np.repeat(np.repeat(small, s, axis=0), s, axis=1)[: shape[0], : shape[1]]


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
    from egrasp_drake.estimation.segmentation import support_band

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
            f"the target mask covers {n_mask} pixels but only {n_valid} ({100 * frac:.1f} %) have "
            f"valid depth in [{p.depth_range[0]:g}, {p.depth_range[1]:g}] m; at least "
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
                f"{1e3 * band_used:.1f} mm above the support plane ({pts.shape[0]} in all, "
                f"95 % of them below {1e3 * top:+.1f} mm{noise}): "
                f"the mask is on the table, not on an object"
            )
    cand = np.flatnonzero(keep)
    # Euclidean clustering of the organised points (image neighbours closer than eps, holes of a
    # grid pixel bridged; linear time), clusters smaller than min_cluster_points are noise
    from egrasp_drake.estimation.segmentation import grid_clusters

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
    if prompt_point_C is None:
        target_label = int(np.argmax(np.where(counts > 0, counts, 0)))  # the largest
    else:
        q = np.asarray(prompt_point_C, float)
        idx = np.flatnonzero(member)
        diff = pts[cand[idx]] - q
        target_label = labels[idx[np.argmin(np.einsum("ij,ij->i", diff, diff))]]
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
    from egrasp_drake.estimation.grasp import GraspEstimator
    from egrasp_drake.estimation.segmentation import RegionGrowingSegmenter, as_prompt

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
    grasp = method.estimate(clouds.target, clouds.environment, X_WB=X_WB)
    t3 = time.perf_counter()
    timings = {"segment": t1 - t0, "clouds": t2 - t1, "estimate": t3 - t2, "total": t3 - t0}
    return FrameGrasp(grasp, clouds, seg, T, how, timings)
