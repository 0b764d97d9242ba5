"""What the estimator measures of the target: its widths along directions, its noise about
its ellipsoid, where it lies from the arm base; and the small vector helpers both modes use."""

from __future__ import annotations

import numpy as np

from egrasp_drake.estimation.cloud import upper_median
from egrasp_drake.estimation.ellipsoid import Ellipsoid
from egrasp_drake.estimation.gripper import GripperSpec
from egrasp_drake.estimation.kernels import masked_kth

#: order statistics are taken on an even sample of about this many points
_ROBUST_SAMPLE = 2048


def local_coordinates(points: np.ndarray, ell: Ellipsoid) -> np.ndarray:
    """(3, N): the points in the ellipsoid's axis frame (rows: long, middle, short)."""
    return ell.R.T @ points.T - (ell.R.T @ ell.center)[:, None]


def surface_noise(local: np.ndarray, ell: Ellipsoid) -> float:
    """Robust (MAD) spread of the points' radial distances from the ellipsoid surface, metres.
    ``local`` is (3, N) from :func:`local_coordinates`."""
    scaled = local / ell.radii[:, None]
    rho = np.sqrt(np.einsum("ij,ij->j", scaled, scaled))
    dist = np.sqrt(np.einsum("ij,ij->j", local, local)) * (1.0 - 1.0 / np.maximum(rho, 1e-9))
    return 1.4826 * upper_median(np.abs(dist - upper_median(dist)))


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (n, 3) arrays (np.cross costs more in overhead at these sizes)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def row_norms(v: np.ndarray) -> np.ndarray:
    """The Euclidean norms of float ``v`` along its last axis, kept as an axis of length 1:
    ``np.linalg.norm(v, axis=-1, keepdims=True)``'s arithmetic (the same bits), without its
    dispatch, which costs more than the norms of a few hundred rows."""
    return np.sqrt(np.add.reduce(v * v, axis=-1, keepdims=True))


def unit(v: np.ndarray) -> np.ndarray:
    """``v`` (float) scaled to unit length along its last axis."""
    return v / row_norms(v)


def base_geometry(centre: np.ndarray, T_WB: np.ndarray):
    """d, h of ``centre`` (W) in B, B's up axis and the horizontal base->centre direction, in W."""
    R_WB, p_WB = T_WB[:3, :3], T_WB[:3, 3]
    c_B = R_WB.T @ (centre - p_WB)
    d = float(np.hypot(c_B[0], c_B[1]))
    h = float(c_B[2])
    up_W = R_WB[:, 2]
    out_B = np.array([c_B[0], c_B[1], 0.0])
    out_W = R_WB @ (out_B / d) if d > 1e-9 else np.zeros(3)
    return d, h, up_W, out_W


def widths_along(tgt: np.ndarray, ell: Ellipsoid, dirs: np.ndarray):
    """Widths of the object along unit directions (rows of ``dirs``, W).

    Returns ``(width, extent, sigma)``.  ``extent`` is what the opening must
    clear: the larger of the cloud's raw 1st-99th percentile extent, which
    sensor noise only makes larger, and the fitted ellipsoid's width, which
    covers the far side a single view does not see.
    ``width`` is the best estimate of the true width, used to decide
    whether the gripper can span the object: the smaller of the
    ellipsoid's width, shrunk for the ``sigma^2 / r`` growth of a
    least-squares fit under noise, and the extent less ``2 sigma``
    (the algebraic ellipsoid of a box or a cylinder overshoots its faces).
    sigma is the robust spread of the points about the fitted surface.
    """
    # order statistics of ~2k points are as good as of all of them, and much cheaper
    stride = max(1, tgt.shape[0] // _ROBUST_SAMPLE)
    local = local_coordinates(tgt[::stride], ell)
    sigma = surface_noise(local, ell)
    # extents along many directions: a 512-point stride is plenty for a 1 % quantile
    proj = (dirs @ ell.R) @ local[:, :: max(1, local.shape[1] // 512)]  # (K, m)
    m = proj.shape[1]
    k = max(int(0.01 * (m - 1)), 0)
    # (sorted rows: a two-kth np.partition is several times slower here)
    p_lo, p_hi = masked_kth(
        None, proj, np.full(proj.shape[0], k), np.full(proj.shape[0], m - 1 - k)
    )
    extent = p_hi - p_lo
    # the pads open symmetrically about the centre: they must clear the farther side
    about_centre = 2.0 * np.maximum(np.abs(p_lo), np.abs(p_hi))
    half = ell.half_extent_along(dirs)
    w_ell = 2.0 * np.sqrt(np.maximum(half**2 - sigma**2, (0.5 * half) ** 2))
    width = np.minimum(w_ell, np.maximum(extent - 2.0 * sigma, 0.5 * w_ell))
    # a single view covers only the near side along the line of sight, where the
    # points' extent falls short of the object: the opening also clears the ellipsoid
    clear = np.maximum(np.maximum(about_centre - 2.0 * sigma, extent), 2.0 * half)
    return width, np.maximum(clear, width), sigma


def pregrasp_opening(g: GripperSpec, width, extent, extra=0.0):
    """The pre-grasp opening: the larger of the width and the extent, with the gripper's
    margin and ``extra``, within its stroke."""
    return np.minimum(g.max_opening, np.maximum(width, extent) + g.width_margin + extra)
