"""Real RGB-D frames: loading and checking, the back-projected pixel grids and
the support plane of a frame, camera poses, and the parameters of the
extraction of target and environment clouds (the pipeline itself, frame ->
mask -> clouds -> grasp, is :mod:`~egrasp_drake.estimation.pipeline`, above
the segmenters that need these frames).

Layer 1: numpy/scipy/open3d only; nothing here imports pydrake or torch.

A frame is colour registered to depth (the RealSense's aligned streams, or
:func:`~egrasp_drake.estimation.camera.align_depth_to_color` done first):
``rgb`` uint8 (H, W, 3), ``depth`` float32 (H, W) metres with 0 (or NaN)
where the sensor gave no return, and the 3x3 intrinsics ``K`` of both.

Camera poses (:func:`camera_pose`): an explicit ``T_WC``; eye-in-hand, the
arm's flange pose ``T_BF`` and the hand-eye calibration ``T_FC`` giving
``T_BC = T_BF T_FC`` (then W is the arm base frame B and the grasp comes out
in it); or, with neither, the *table frame* of the frame's support plane:
origin at the foot of the camera on the plane, +z the plane's normal towards
the camera (up), +x the camera's +x projected onto the plane.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from egrasp_drake.estimation.camera import CameraIntrinsics, backproject_pixels, depth_to_metres
from egrasp_drake.estimation.cloud import SupportPlane, fit_support_plane
from egrasp_drake.estimation.errors import EgraspError, PointCloudError
from egrasp_drake.estimation.frames import (
    as_transform,
    invert_transform,
    make_transform,
)

__all__ = [
    "FrameError",
    "RGBDFrame",
    "DepthGrid",
    "load_rgbd",
    "ExtractionParams",
    "camera_pose",
    "table_frame_pose",
    "eye_in_hand_pose",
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
        return backproject_pixels(u, v, self.depth[v, u], self.intrinsics)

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
            environment (see :func:`~egrasp_drake.estimation.pipeline._rim`).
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
