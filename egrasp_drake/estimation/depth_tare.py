"""A depth image's scale error measured on a plane of known pose: a *tare*.

A depth camera's depth may be off by a scale (RealSense-class stereo: a few per cent before
calibration; the VGN / GIGA protocol's noise multiplies the whole image by one Gamma draw of
3.2 % spread, which at 0.6 m moves the cloud 1.9 cm along the camera's rays).  Where the robot
knows a plane the camera sees -- the table, in the robot's frame -- the scale is measurable, as
RealSense's own *tare calibration* measures it against a target at a known distance: each pixel
that sees the plane has the depth ``z_plane`` the ray meets it at, and its measured depth is
``s * z_plane`` (plus the sensor's noise).  Pixels of objects on the plane are nearer
(``depth / z_plane < s``), so the ratio's densest value, refined by the median near it, is
``s``; dividing the image by it removes the error.

Layer-2 helper with no pydrake (:class:`~egrasp_drake.systems.perception.TargetExtractionParams`
``tare_plane`` applies it in the pick).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from egrasp_drake.estimation.camera import CameraIntrinsics
from egrasp_drake.estimation.errors import EgraspError

__all__ = ["DepthTare", "measure_depth_scale", "tare_depth"]


@dataclass(frozen=True)
class DepthTare:
    """What :func:`measure_depth_scale` found: the depth image's ``scale`` (measured depth /
    true depth; 1.0 when it could not be measured), the ``pixels`` of the plane it rests on and
    the share of the sampled valid pixels they are; ``error`` is "" when measured, else why
    not."""

    scale: float = 1.0
    pixels: int = 0
    share: float = 0.0
    error: str = ""

    @property
    def measured(self) -> bool:
        return not self.error


def _plane_depths(intrinsics: CameraIntrinsics, T_WC, point_W, normal_W, v, u) -> np.ndarray:
    """The depth (along the optical axis) at which pixels (v, u)'s rays meet the plane through
    ``point_W`` with ``normal_W`` (world); NaN where a ray runs parallel to it or away."""
    T = np.asarray(T_WC, dtype=float)
    R_WC, p_WC = T[:3, :3], T[:3, 3]
    n_C = R_WC.T @ normal_W
    # the plane in the camera frame: n_C . x = d_C
    d_C = float(n_C @ (R_WC.T @ (point_W - p_WC)))
    rays = np.stack(
        (
            (u - intrinsics.cx) / intrinsics.fx,
            (v - intrinsics.cy) / intrinsics.fy,
            np.ones(u.shape),
        ),
        axis=1,
    )
    denom = rays @ n_C
    with np.errstate(divide="ignore", invalid="ignore"):
        z = d_C / denom
    return np.where((np.abs(denom) > 1e-9) & (z > 0.0), z, np.nan)


def measure_depth_scale(
    depth,
    intrinsics: CameraIntrinsics,
    T_WC,
    point_W,
    normal_W,
    *,
    stride: int = 4,
    max_error: float = 0.2,
    window: float = 0.01,
    min_share: float = 0.05,
    min_pixels: int = 200,
) -> DepthTare:
    """The scale of ``depth`` (H x W metres, 0 invalid) against the plane through ``point_W``
    with ``normal_W`` (world frame; ``T_WC`` the camera's pose, a 4x4), from every
    ``stride``-th pixel each way (see the module docstring).

    Scales within ``max_error`` of 1 are looked for; the plane's pixels are those within
    ``window`` (relative) of the ratio's densest bin, and at least ``min_pixels`` of them,
    ``min_share`` of the sampled valid pixels, must agree, else the result names why and its
    scale is 1.0 (the image is left alone)."""
    d = np.asarray(depth, dtype=float)
    if d.shape != intrinsics.shape:
        raise EgraspError(
            f"depth image is {d.shape[1]}x{d.shape[0]}; the camera is "
            f"{intrinsics.width}x{intrinsics.height}"
        )
    normal = np.asarray(normal_W, dtype=float).reshape(3)
    norm = float(np.linalg.norm(normal))
    if not (np.isfinite(norm) and norm > 0.0):
        raise EgraspError(f"the tare plane's normal must be a non-zero vector, got {normal_W!r}")
    point = np.asarray(point_W, dtype=float).reshape(3)
    if not np.isfinite(point).all():
        raise EgraspError(f"the tare plane's point must be finite, got {point_W!r}")
    if not (0.0 < max_error < 1.0 and 0.0 < window < max_error):
        raise EgraspError(
            f"measure_depth_scale: need 0 < window ({window!r}) < max_error ({max_error!r}) < 1"
        )
    k = max(1, int(stride))
    sub = d[::k, ::k]
    v, u = np.nonzero(np.isfinite(sub) & (sub > 0.0))
    if v.size == 0:
        return DepthTare(error="no valid depth pixels")
    z = sub[v, u]
    z_plane = _plane_depths(intrinsics, T_WC, point, normal / norm, v * k, u * k)
    ok = np.isfinite(z_plane)
    ratio = z[ok] / z_plane[ok]
    ratio = ratio[np.abs(ratio - 1.0) <= max_error]
    if ratio.size < min_pixels:
        return DepthTare(
            share=ratio.size / v.size,
            error=f"{ratio.size} pixels within {max_error:.0%} of the plane; {min_pixels} needed",
        )
    # the densest ratio: a histogram of window-wide bins, at two offsets (a peak on a bin's
    # edge is split between two bins of one of them, not of both)
    best, best_count = 1.0, -1
    for start in (1.0 - max_error, 1.0 - max_error + 0.5 * window):
        edges = np.arange(start, 1.0 + max_error + window, window)
        counts, _ = np.histogram(ratio, edges)
        i = int(np.argmax(counts))
        if counts[i] > best_count:
            best, best_count = 0.5 * (edges[i] + edges[i + 1]), int(counts[i])
    # the window re-centred on the median of the bin's neighbourhood (the plane's own noise is
    # symmetric about its scale), and the scale the median of that window
    near = ratio[np.abs(ratio - best) <= window]
    near = ratio[np.abs(ratio - float(np.median(near))) <= window]
    share = near.size / v.size
    if near.size < min_pixels or share < min_share:
        return DepthTare(
            pixels=int(near.size),
            share=share,
            error=(
                f"{near.size} pixels ({share:.1%} of those sampled) agree on a scale; "
                f"{min_pixels} and {min_share:.0%} needed: is the plane in view?"
            ),
        )
    return DepthTare(float(np.median(near)), int(near.size), share)


def tare_depth(depth, tare: DepthTare) -> np.ndarray:
    """``depth`` divided by the measured scale (float32; invalid pixels stay 0)."""
    d = np.asarray(depth, dtype=np.float32)
    if not tare.measured or tare.scale == 1.0:
        return d
    return (d / np.float32(tare.scale)).astype(np.float32)
