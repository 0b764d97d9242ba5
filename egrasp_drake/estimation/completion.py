"""Completing a single view's target cloud behind what the camera saw.

One camera sees the front of a round object standing on a support -- a bottle, a can, an
apple -- and never its back.  The cloud's fitted centre then lies towards the camera (for a
cylinder's front half by 4 r / (3 pi), 14 mm at r = 32.5 mm), and the hand closes on a chord
instead of across the middle.  :func:`mirror_hidden_back` puts the back in: the cloud is cut
into slabs of height above the support; a slab whose seen points are a front arc (the circle
fitted to them in the horizontal plane, :func:`fit_circle`, as wide as the slab is across the
view, the points on it, none of them behind its centre) says where the axis is, and when two
or more such slabs agree on it the whole cloud is mirrored about the vertical plane through
it, square to the view.  The fitted circle's centre uses every point of the arc, which the
sensor's noise moves far less than the arc's front or its centroid.  Objects that are not
one standing round body are left as they are: a box (its front is flat, or a corner; its top
shows its depth), a top seen whole, a body whose radius changes within a slab (a sphere's,
an apple's, away from its equator).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class HiddenBackParams:
    """How :func:`mirror_hidden_back` tells a front arc (tuned on Table 2's seeds 15 and 16,
    docs/results/table2.md).

    ``slab``: height of a slab (m); ``min_points``: fewer seen points in a slab leave it
    alone; ``min_radius``: narrower slabs (m) neither (a pen, a handle, a neck: their back
    matters less than the noise).  A slab is a front arc when the circle fitted to its points
    (:func:`fit_circle`, in the horizontal plane) has a radius ``radius_ratio`` times half
    the slab's width across the view (a flat face fits a far larger one), the points lie on it
    to within ``max_noise_spread`` times the sensor's noise (a robust spread, 1.4826 x the
    median absolute deviation; a box's corner does not), their depth spans ``depth_span``
    times its radius (the upper bound widened by twice the noise; an arc from its front to
    its silhouette spans one radius, a top seen whole two), and at most ``max_behind`` of
    them lie behind its centre (slabs below the support, its noise, are not judged).  The
    object is one standing round body when at least ``min_slabs`` slabs, holding at least
    ``min_share`` of the points, are arcs and their centres lie within ``max_axis_spread``
    times the noise (plus 2 mm) of their median: then all of it is mirrored about the vertical
    plane through that median, square to the view (its neck, shoulder and top too), else
    none.  ``min_view_slope``: the camera must look from the side at least this much (the
    tangent of its line of sight's angle from the vertical: from straight above it sees tops,
    not fronts)."""

    slab: float = 0.02
    min_points: int = 30
    min_radius: float = 0.01
    max_noise_spread: float = 1.6
    radius_ratio: tuple[float, float] = (0.8, 1.25)
    depth_span: tuple[float, float] = (0.75, 1.2)
    max_behind: float = 0.1
    min_slabs: int = 2
    min_share: float = 0.3
    max_axis_spread: float = 2.0
    min_view_slope: float = 0.2
    #: the noise assumed of a cloud whose noise could not be told (m)
    min_noise: float = 0.001


def _robust_spread(x: np.ndarray) -> float:
    return 1.4826 * float(np.median(np.abs(x - np.median(x))))


def fit_circle(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """Centre (x, y) and radius of the circle through points (x, y), by Taubin's algebraic fit
    (G. Taubin, IEEE PAMI 13(11), 1991): nearly unbiased on a half circle's noisy arc, where
    the simpler Kasa fit pulls the centre towards the points (by 10 mm on a standing bottle's
    seen front at 5 mm of noise).  NaN for fewer than three points or a straight line."""
    if x.size < 3:
        return np.nan, np.nan, np.nan
    xm, ym = float(x.mean()), float(y.mean())
    u, v = x - xm, y - ym
    z = u * u + v * v
    zm = float(z.mean())
    if zm <= 0.0:
        return np.nan, np.nan, np.nan
    scale = 2.0 * np.sqrt(zm)
    _, _, vt = np.linalg.svd(np.column_stack(((z - zm) / scale, u, v)), full_matrices=False)
    a0, a1, a2 = vt[2]
    a0 = a0 / scale
    if abs(a0) < 1e-12:  # (a line: a circle of infinite radius)
        return np.nan, np.nan, np.nan
    a3 = -zm * a0
    r = float(np.sqrt(a1 * a1 + a2 * a2 - 4.0 * a0 * a3) / (2.0 * abs(a0)))
    return xm - a1 / (2.0 * a0), ym - a2 / (2.0 * a0), r


def mirror_hidden_back(
    points: np.ndarray,
    camera_position: np.ndarray,
    up: np.ndarray,
    height: np.ndarray,
    noise: float = 0.0,
    params: HiddenBackParams | None = None,
) -> np.ndarray:
    """The mirror image of ``points`` ((N, 3) in W, seen from ``camera_position``) behind
    the axis of its front arcs (module docstring); (0, 3) when it is not a standing round
    body.  ``up``: the support's unit normal; ``height``: each point's height above it;
    ``noise``: the sensor's (m; 0 when unknown)."""
    p = params or HiddenBackParams()
    if points.shape[0] < p.min_points:
        return points[:0]
    up = np.asarray(up, dtype=float)
    to_target = points.mean(axis=0) - np.asarray(camera_position, dtype=float)
    rise = float(to_target @ up)
    across = to_target - rise * up
    reach = float(np.sqrt(across @ across))
    if reach < max(p.min_view_slope * abs(rise), 1e-9):
        return points[:0]
    v = across / reach  # the view's horizontal direction, away from the camera
    u = np.cross(up, v)
    pu, pv = points @ u, points @ v
    noise = max(float(noise), p.min_noise)
    k = np.floor(height / p.slab).astype(np.int64)
    order = np.argsort(k, kind="stable")
    starts = np.flatnonzero(np.r_[True, k[order][1:] != k[order][:-1]])
    arcs = []  # (centre across, centre along the view) of the slabs that are front arcs
    for idx in np.split(order, starts[1:]):
        # (points below the support are its noise, and a slab of too few tells nothing)
        if idx.size < p.min_points or k[idx[0]] < 0:
            continue
        su, sv = pu[idx], pv[idx]
        lo, hi = np.percentile(su, [2.0, 98.0])
        half = 0.5 * float(hi - lo)
        if half < p.min_radius:
            continue
        cu, cv, r = fit_circle(su, sv)
        if not np.isfinite(r) or not p.radius_ratio[0] * half <= r <= p.radius_ratio[1] * half:
            continue  # (a flat face fits a far larger circle; a corner a smaller one)
        off = np.hypot(su - cu, sv - cv) - r
        d_lo, d_hi = np.percentile(sv, [2.0, 98.0])
        if (
            _robust_spread(off) <= p.max_noise_spread * noise
            and p.depth_span[0] * r <= d_hi - d_lo <= p.depth_span[1] * r + 2.0 * noise
            and np.mean(sv > cv) <= p.max_behind
        ):
            arcs.append((cu, cv, idx.size))
    if len(arcs) < p.min_slabs or sum(a[2] for a in arcs) < p.min_share * points.shape[0]:
        return points[:0]
    c_k = np.array([a[:2] for a in arcs])
    c_u, c = (float(x) for x in np.median(c_k, axis=0))
    # one round object standing: its arcs share one centre (within the noise)
    if float(np.max(np.hypot(c_k[:, 0] - c_u, c_k[:, 1] - c))) > p.max_axis_spread * noise + 0.002:
        return points[:0]
    # the whole object mirrored, its neck, shoulder and top too, about the vertical plane
    # through that axis square to the view
    return points + np.outer(2.0 * (c - pv), v)
