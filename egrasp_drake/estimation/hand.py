"""The hand model: one test of the open hand against the scene, for every method.

The hand is the gripper's boxes in G (:meth:`GripperSpec.hand_boxes`: two
fingers and the housing), inflated by ``clearance``.  The scene is a
:class:`Surroundings`: obstacles and, where the cloud has one, the support
plane.  The ellipsoid estimator (both modes), the antipodal baseline and the
Drake validator all test hands with :class:`HandModel`.

**Contract.**  A hand passes :meth:`HandModel.test` (and a depth returned by
:meth:`HandModel.free_shift` is one at which it passes) only if

* no environment point lies inside its finger or housing boxes inflated by
  ``clearance``: every point is tested (none skipped, none subsampled away);
* every corner of those boxes lies at least ``clearance`` above the support
  plane: the support is an exact half-space, not a set of points;
* its approach does not point away from the support (it never comes from the
  support's far side).

**Objects rest on the support.**  With a support plane, each environment
point (up to ``max_column`` above it) stands for the column below it, down to
the plane: what rests on a
support is solid under what the camera sees of it (a single view's hidden
side of a neighbour, the inside of a body).  Obstacles are then vertical
segments, and a point below another's top in the same ``map_cell`` of the
plane lies in (the inflated) column of that one: only the highest point of
each cell is kept, at the cell's centre, and the boxes are inflated by the
cell's half diagonal (:attr:`Surroundings.inflation`) -- no occupied cell is
lost.  Without a plane the points are tested as points.

**Sensor noise** is modelled, not ignored.  The support's own points scatter
about the plane by its noise sigma (measured on the points *below* the plane,
where nothing but the support's noise can be); the ones within
``band = max(4 sigma, clearance)`` of it are explained by the half-space.  An
object lower than the band would hide among them, so the band's points are
binned in cells of ``cell`` metres on the plane, and a cell whose mean height
exceeds ``4 sigma / sqrt(count)`` (what noise alone cannot do) keeps its points
as obstacles.  A thing lower than the clearance cannot touch a hand that stays
the clearance above the plane.  The plane's own error (``uncertainty``, three
standard errors of its fit) is added to the clearance above it.

Layer 1: numpy (its hot loops compiled by numba where installed: :mod:`.kernels`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from egrasp_drake.estimation import kernels
from egrasp_drake.estimation.cloud import ransac_plane, refine_plane, support_noise, upper_median
from egrasp_drake.estimation.errors import GraspEstimationError, PointCloudError
from egrasp_drake.estimation.gripper import GripperSpec

__all__ = ["HandModel", "Surroundings", "SupportFit", "fit_support", "segment_box_shifts"]

#: Without a support plane, more obstacle points than this are reduced to occupied voxels.
MAX_EXACT_POINTS = 12000
#: :meth:`HandModel.highest_free` steps down at most this many intervals (then no depth is free)
_MAX_STEPS = 48


def _plane_frame(n: np.ndarray) -> np.ndarray:
    """(3, 2): two unit vectors spanning the plane normal to the unit vector ``n``.

    The last normal's frame is kept and handed out again (callers must not write to it; it
    stays writeable because a read-only array is another type to the compiled kernels): an
    estimate asks for its support's several times (the height map, the sensor noise), and a
    dozen small numpy calls each time add up."""
    global _last_plane_frame
    key = np.asarray(n, dtype=float).tobytes()
    last = _last_plane_frame  # (one tuple: another thread's update replaces it whole)
    if last[0] == key:
        return last[1]
    x, y, z = (float(v) for v in n)
    # n x e_x or n x e_y, whichever is better conditioned (np.cross costs more at this size)
    u = np.array([0.0, z, -y]) if abs(x) < 0.9 else np.array([-z, 0.0, x])
    u /= np.sqrt(u @ u)
    v = np.array([y * u[2] - z * u[1], z * u[0] - x * u[2], x * u[1] - y * u[0]])
    frame = np.column_stack((u, v))
    _last_plane_frame = (key, frame)
    return frame


#: (normal's bytes, frame) of the last :func:`_plane_frame`
_last_plane_frame: tuple = (b"", None)


@dataclass(frozen=True)
class SupportFit:
    """A support plane ``normal . x + offset = 0`` (normal on the target's side), the sigma of
    its points about it (``noise``), the error of the fit (``uncertainty``: three standard
    errors of its height under a hand, m) and the number of points it was fitted to."""

    normal: np.ndarray
    offset: float
    noise: float
    uncertainty: float
    n_points: int

    def height(self, points: np.ndarray) -> np.ndarray:
        return points @ self.normal + self.offset


def fit_support(
    points: np.ndarray,
    up,
    target: np.ndarray | None = None,
    max_tilt: float = np.radians(60.0),
    max_gap: float = 0.30,
    threshold: float = 0.006,
    seed: int = 0,
    max_points: int = 1200,
) -> SupportFit | None:
    """The plane ``target`` rests on, among environment ``points`` (both (N, 3) in W), or None.

    RANSAC (:func:`~egrasp_drake.estimation.cloud.ransac_plane`, normal within ``max_tilt`` of
    ``up``) among the points no higher than the target's bottom + 2 cm (so that a
    taller neighbour's top cannot win); then refitted on its points within 3
    sigma, on an even stride of at most ``max_points``, until it moves less
    than 0.05 mm (RANSAC's inliers are a slab about one noisy hypothesis).  Accepted when the bulk
    of the target lies above it and its lowest points at most ``max_gap`` above.
    """
    pts = np.asarray(points, dtype=float)
    if pts.shape[0] < 30:
        return None
    up = np.asarray(up, dtype=float)
    if up.shape != (3,) or not np.all(np.isfinite(up)) or not np.linalg.norm(up) > 0.0:
        raise GraspEstimationError(
            f"fit_support: up must be a finite nonzero 3-vector (the base's up axis in W), got "
            f"an array of shape {up.shape}" + (f": {up.tolist()}" if up.size <= 3 else "")
        )
    up = up / np.linalg.norm(up)
    # (RANSAC and the refits use even samples: one of 2 * max_points is where both come from)
    cand = pts[:: max(1, -(-pts.shape[0] // (2 * max_points)))]
    if target is not None and len(target):
        th = target[:: max(1, len(target) // 512)] @ up
        cand = cand[cand @ up <= float(np.partition(th, len(th) // 50)[len(th) // 50]) + 0.02]
    # RANSAC only has to find the plane (it scores 384 points); the refits below make it exact
    cand = cand[:: max(1, -(-cand.shape[0] // 640))]
    if cand.shape[0] < 30:
        return None
    try:
        # (the RANSAC core alone: the refits below replace fit_support_plane's own)
        n, d, count = ransac_plane(
            cand[:: max(1, -(-cand.shape[0] // 384))],
            threshold,
            48,
            np.random.default_rng(seed),
            up,
            max_tilt=max_tilt,
        )
    except PointCloudError:
        return None
    if n @ up < 0.0:
        n, d = -n, -d
    if int((np.abs(cand @ n + d) <= threshold).sum()) < 30:
        return None
    sample = pts[:: max(1, -(-pts.shape[0] // max_points))]
    # refitted within 3 sigma until the plane stops moving (0.05 mm; the tilt's change counts
    # over 0.3 m, as in the uncertainty below): RANSAC's plane can lie several millimetres off
    # (a very noisy target's bottom lets only the support's lower tail through the filter
    # above), and each refit on the window about it moves it only part of the way back
    refit = refine_plane(sample, n, d, None, 8, 30, floor=1e-3, noise_threshold=threshold, tol=5e-5)
    n, d, n_fit = refit.normal, refit.offset, refit.n_fit
    spread = float(np.sqrt(max(refit.eigenvalues[1], 1e-12))) if n_fit else 1.0
    sigma = support_noise(refit.heights, threshold)
    if target is not None and len(target):
        tgt_h = target[:: max(1, len(target) // 512)] @ n + d
        # the target's bulk lies above its support (its noisy lowest points may not)
        if (
            upper_median(tgt_h) < 0
            or np.partition(tgt_h, len(tgt_h) // 50)[len(tgt_h) // 50] > max_gap
        ):
            return None
    # three standard errors of the plane's height, offset and tilt (over 0.3 m)
    uncertainty = 3.0 * sigma / np.sqrt(max(n_fit, 1)) * (1.0 + 0.3 / spread) if n_fit else 0.0
    return SupportFit(n, d, float(sigma), float(uncertainty), int(n_fit))


@dataclass(frozen=True, eq=False)
class Surroundings:
    """What the hand must avoid, in W.

    ``points`` (m, 3) and ``columns`` (m,): obstacles, each the segment from
    the point ``columns`` metres down the support's normal (zeros without a
    support), tested with the hand's boxes inflated by ``inflation`` more than
    the clearance.  ``normal``, ``offset``: the support plane
    ``normal . x + offset = 0`` with ``normal`` on the target's side (None: no
    support found); ``noise`` its points' sigma, ``band`` the height up to
    which its points are its own, ``uncertainty`` the error of the fitted plane.
    """

    points: np.ndarray
    columns: np.ndarray
    normal: np.ndarray | None = None
    offset: float = 0.0
    noise: float = 0.0
    band: float = 0.0
    inflation: float = 0.0
    uncertainty: float = 0.0
    n_support: int = 0
    n_raised_cells: int = 0

    @property
    def has_plane(self) -> bool:
        return self.normal is not None

    def height(self, points: np.ndarray) -> np.ndarray:
        """Signed heights of (N, 3) points above the support plane."""
        return points @ self.normal + self.offset

    def height_noise(self, points: np.ndarray, cell: float = 0.02, min_points: int = 12) -> float:
        """The sensor's noise on ``points`` (N, 3) of an object resting on the support, in m
        (0 without a plane or with too few points to tell).

        The spread of the points about a fitted shape also holds the shape's misfit (an
        ellipsoid's about a can or a bottle is 8-10 mm at 5 mm of noise); their heights above
        the support within a ``cell``-wide column vary by little more than the noise where
        the surface faces up (a lid, a cap, a box's face: a sphere's of 37 mm radius varies
        by 1.4 mm over 2 cm).  Side walls spread their columns' heights widely, so the noise
        is the lower decile of the columns' robust (MAD) spreads, over the columns holding
        at least ``min_points`` points (a standing can's lid is a few columns among its
        wall's)."""
        if not self.has_plane or points.shape[0] < 4 * min_points:
            return 0.0
        kern = kernels.compiled()
        if kern is not None:
            return kern.height_noise(
                points, self.normal, self.offset, _plane_frame(self.normal), cell, min_points
            )
        h = self.height(points)
        ij = np.floor(points @ _plane_frame(self.normal) / cell).astype(np.int64)
        ij -= ij.min(axis=0)
        key = ij[:, 0] * (int(ij[:, 1].max()) + 1) + ij[:, 1]
        # each column's median and MAD from two sorts by (column, value), no loop over columns
        order = np.lexsort((h, key))
        key, h = key[order], h[order]
        starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        counts = np.diff(np.r_[starts, key.size])
        group = np.repeat(np.arange(starts.size), counts)
        dev = np.abs(h - h[starts + counts // 2][group])
        dev = dev[np.lexsort((dev, group))]
        mad = 1.4826 * dev[starts + counts // 2]
        spreads = mad[counts >= min_points]
        if spreads.size < 3:
            return 0.0
        return float(np.quantile(spreads, 0.1))

    @classmethod
    def from_cloud(
        cls,
        points: np.ndarray,
        up=(0.0, 0.0, 1.0),
        target: np.ndarray | None = None,
        support: SupportFit | None | str = "fit",
        clearance: float = 0.0015,
        cell: float = 0.01,
        map_cell: float = 0.002,
        max_column: float = 0.20,
        **fit_options,
    ) -> Surroundings:
        """The surroundings of ``target`` from environment ``points`` (both (N, 3) in W).

        ``support``: a :class:`SupportFit` (from :func:`fit_support`), None for
        none, or "fit" to fit one here (``up``, ``target`` and ``fit_options``
        go to :func:`fit_support`).  See the module docstring for the noise
        model and the columns.  Points more than ``max_column`` above the
        support (a shelf, a robot's arm over the table) stand for themselves,
        not for a column down to it.
        """
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        if isinstance(support, str):
            support = fit_support(pts, up, target, **fit_options)
        if support is None:
            return cls._points(pts)
        n, d, sigma = support.normal, support.offset, support.noise
        band = max(4.0 * sigma, clearance)
        kern = kernels.compiled()
        obstacles = kern.support_obstacles if kern is not None else cls._support_obstacles
        tops, heights, n_support, n_cells = obstacles(
            pts, n, d, sigma, band, clearance, _plane_frame(n), cell, map_cell, max_column
        )
        return cls(
            tops,
            heights,
            n,
            d,
            sigma,
            band,
            0.5 * np.sqrt(2.0) * map_cell,
            support.uncertainty,
            int(n_support),
            int(n_cells),
        )

    @classmethod
    def _support_obstacles(
        cls, pts, n, d, sigma, band, clearance, uv_frame, cell, map_cell, max_column
    ):
        """:meth:`from_cloud`'s obstacles on a support (the numpy path): (points, columns,
        the number of the support's own points, the number of raised cells in its band)."""
        h = pts @ n + d
        in_band = h <= band
        keep = ~in_band
        n_cells = 0
        if 4.0 * sigma > clearance and in_band.any():
            # an obstacle lower than the band: a cell whose mean height noise cannot explain
            sel = np.flatnonzero(in_band & (h >= -band))
            uv = np.floor(pts[sel] @ uv_frame / cell).astype(np.int64)
            uv -= uv.min(axis=0)
            key = uv[:, 0] * (int(uv[:, 1].max()) + 1) + uv[:, 1]
            count = np.bincount(key)
            mean = np.bincount(key, weights=h[sel]) / np.maximum(count, 1)
            raised = mean > 4.0 * sigma / np.sqrt(np.maximum(count, 1))
            keep[sel[raised[key] & (h[sel] >= 0.0)]] = True
            n_cells = int(raised[count > 0].sum())
        resting = keep & (h <= max_column)
        tops, heights = cls._height_map(pts[resting], h[resting], n, d, uv_frame, map_cell)
        high = pts[keep & ~resting]
        if high.shape[0]:
            tops, heights = (
                np.concatenate((tops, high)),
                np.concatenate((heights, np.zeros(high.shape[0]))),
            )
        return tops, heights, int((~keep).sum()), n_cells

    @staticmethod
    def _height_map(
        pts: np.ndarray, h: np.ndarray, n: np.ndarray, d: float, uv_frame: np.ndarray, cell: float
    ):
        """The highest point of each ``cell`` of the plane, moved to the cell's centre, and its
        height (the column below it).  Any point of the cell lies within the cell's half
        diagonal, horizontally, of that column."""
        if pts.shape[0] == 0:
            return pts.reshape(0, 3), np.zeros(0)
        uv = pts @ (uv_frame / cell)
        # (one column at a time: a reduction along axis 0 of an (m, 2) array is several times
        # slower)
        i, j = np.floor(uv[:, 0]).astype(np.int64), np.floor(uv[:, 1]).astype(np.int64)
        lo = np.array([i.min(), j.min()])
        i -= lo[0]
        j -= lo[1]
        width = int(j.max()) + 1
        key = i * width + j
        order = np.argsort(key)
        ks = key[order]
        start = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
        top_h = np.maximum(np.maximum.reduceat(h[order], start), 0.0)
        cells = ks[start]
        centres = (np.column_stack((cells // width, cells % width)) + lo + 0.5) * cell
        return centres @ uv_frame.T + np.outer(top_h - d, n), top_h

    @classmethod
    def _points(cls, pts: np.ndarray, voxel: float = 0.003) -> Surroundings:
        """No support: the points as they are, or, beyond :data:`MAX_EXACT_POINTS`, one point
        per occupied ``voxel`` cube (its centre) with the boxes inflated by the cube's half
        diagonal: every point of a cell lies within that of its centre."""
        if pts.shape[0] <= MAX_EXACT_POINTS:
            return cls(
                np.ascontiguousarray(pts, dtype=float).reshape(-1, 3), np.zeros(pts.shape[0])
            )
        keys = np.unique(np.floor(pts / voxel).astype(np.int64), axis=0)
        return cls(
            (keys + 0.5) * voxel, np.zeros(keys.shape[0]), inflation=0.5 * np.sqrt(3.0) * voxel
        )


def _clip_to_slab(t0, t1, q, d, lo, hi):
    """Narrow the parameter intervals [t0, t1] of segments ``q + t d`` to where that coordinate
    lies in [lo, hi] (arrays broadcast; a segment parallel to the slab keeps all or nothing)."""
    # a parallel segment's coordinate is constant (to 1e-12 of its length): dividing by a tiny
    # positive d instead gives bounds far beyond any length, of the right signs (all t inside
    # the slab, none outside it), and keeps every bound finite
    d_safe = np.where(np.abs(d) < 1e-12, 1e-200, d)
    ta, tb = (lo - q) / d_safe, (hi - q) / d_safe  # q + t d = bound
    return np.maximum(t0, np.minimum(ta, tb)), np.minimum(t1, np.maximum(ta, tb))


def segment_box_shifts(q, dvec, L, x_range, y_range, z_range, c: float):
    """Shifts s along z_G at which segments meet a box of the hand.

    Segments ``q + t d``, t in [0, L], in a hand's frame: ``q`` and ``dvec``
    are (x, y, z) triples of arrays of one shape (or broadcastable), ``L``
    their lengths; the box spans ``x_range``, ``y_range`` and ``z_range`` + s
    (pairs of arrays or scalars), inflated by ``c``.  Returns (lo, hi): the
    segment meets the box for s in [lo, hi] (lo = +inf, hi = -inf where it
    never does).  Exact: the part of a segment within the box's x and y slabs
    is one interval of t, along which z is linear.
    """
    t0 = np.zeros(np.broadcast(q[0], L).shape)
    t1 = np.broadcast_to(L, t0.shape).astype(float)
    for k, (a, b) in ((0, x_range), (1, y_range)):
        t0, t1 = _clip_to_slab(t0, t1, q[k], dvec[k], a - c, b + c)
    meets = t0 <= t1
    z_a, z_b = q[2] + t0 * dvec[2], q[2] + t1 * dvec[2]
    lo = np.where(meets, np.minimum(z_a, z_b) - z_range[1] - c, np.inf)
    hi = np.where(meets, np.maximum(z_a, z_b) - z_range[0] + c, -np.inf)
    return lo, hi


class HandModel:
    """The open hand of ``gripper`` with ``clearance`` (m) around its boxes.

    Every test reduces to the interval of shifts along z_G at which an
    obstacle segment meets a box (:func:`segment_box_shifts`), so the depth
    search and the fixed-pose test are one computation.  Pairs of hands and
    obstacles are first culled by one GEMM: a segment whose projection on
    x_G, y_G cannot reach the hand's widest box is not looked at further.
    """

    def __init__(self, gripper: GripperSpec, clearance: float = 0.0015):
        if not (np.isfinite(clearance) and clearance >= 0):
            raise ValueError(f"clearance must be finite and >= 0, got {clearance!r}")
        self.gripper, self.clearance = gripper, float(clearance)

    @staticmethod
    def local(R: np.ndarray, origins: np.ndarray, points: np.ndarray) -> np.ndarray:
        """(m, 3) points in W in each of n hand frames (rotations R (n, 3, 3), origins (n, 3)):
        (n, 3, m), each coordinate a contiguous row (one GEMM for all frames)."""
        n = R.shape[0]
        big = R.transpose(0, 2, 1).reshape(3 * n, 3)
        Q = (big @ points.T).reshape(n, 3, points.shape[0])
        return Q - (origins[:, None, :] @ R).reshape(n, 3, 1)

    @staticmethod
    def _down(R: np.ndarray, surroundings: Surroundings) -> np.ndarray:
        """(n, 3): the support's downward normal in each hand frame (any unit vector without one:
        the columns are then empty)."""
        if surroundings.has_plane:
            return -(surroundings.normal @ R)
        return np.tile([0.0, 0.0, 1.0], (R.shape[0], 1))

    def _obstacles_local(self, R, origins, surroundings: Surroundings):
        """(loc (n, 3, m), o_local (n, 3), D (n, 3)): every obstacle in every hand's frame (one
        GEMM), the hands' origins in their frames (to subtract) and the columns' direction."""
        P, n = surroundings.points, R.shape[0]
        loc = (R.transpose(0, 2, 1).reshape(3 * n, 3) @ P.T).reshape(n, 3, P.shape[0])
        return loc, (origins[:, None, :] @ R)[:, 0], self._down(R, surroundings)

    def _pairs(self, R, origins, openings, surroundings: Surroundings):
        """The (hand, obstacle) pairs whose segment can meet the hand: hand indices k (sorted),
        and each pair's local segment start q, direction d and length L."""
        g = self.gripper
        L = surroundings.columns
        c = self.clearance + surroundings.inflation
        loc, o_local, D = self._obstacles_local(R, origins, surroundings)
        xy = loc[:, :2]
        half_x = np.maximum(0.5 * openings + g.finger_thickness, 0.5 * g.housing[0]) + c
        half_y = max(0.5 * g.pad_width, 0.5 * g.housing[1]) + c
        # how far a column moves across x_G, y_G along its length
        reach = np.outer(np.hypot(D[:, 0], D[:, 1]), L)
        near = (np.abs(xy[:, 0] - o_local[:, 0:1]) <= half_x[:, None] + reach) & (
            np.abs(xy[:, 1] - o_local[:, 1:2]) <= half_y + reach
        )
        k, j = np.nonzero(near)
        z = loc[k, 2, j] - o_local[k, 2]
        q = (xy[k, 0, j] - o_local[k, 0], xy[k, 1, j] - o_local[k, 1], z)
        dvec = (D[k, 0], D[k, 1], D[k, 2])
        return k, q, dvec, L[j]

    def forbidden_shifts(self, R, origins, openings, surroundings: Surroundings):
        """(k, lo, hi): for each (hand k, obstacle) pair that can meet, the shifts along z_G at
        which its segment is in the inflated finger column (both fingers and the space between
        them, which must hold nothing but the target) or in the housing.  At shift s the column
        spans z in [s + tip - finger_length, s + tip], the housing the ``housing[2]`` behind it."""
        g = self.gripper
        k, q, dvec, L = self._pairs(R, origins, openings, surroundings)
        c = self.clearance + surroundings.inflation
        tip, fl, hz = g.tip_offset, g.finger_length, g.housing[2]
        col_x = 0.5 * openings[k] + g.finger_thickness
        lo_c, hi_c = segment_box_shifts(
            q, dvec, L, (-col_x, col_x), (-0.5 * g.pad_width, 0.5 * g.pad_width), (tip - fl, tip), c
        )
        hx, hy = 0.5 * g.housing[0], 0.5 * g.housing[1]
        lo_h, hi_h = segment_box_shifts(
            q, dvec, L, (-hx, hx), (-hy, hy), (tip - fl - hz, tip - fl), c
        )
        return np.concatenate((k, k)), np.concatenate((lo_c, lo_h)), np.concatenate((hi_c, hi_h))

    @staticmethod
    def highest_free(
        k: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        s_hi: np.ndarray,
        s_lo: np.ndarray,
        max_steps: int = _MAX_STEPS,
    ) -> np.ndarray:
        """(n,): for each hand, the largest s in [s_lo, s_hi] inside none of its intervals
        [lo, hi] (those with index k); NaN where there is none.  Steps below each interval that
        holds s in turn."""
        s = np.asarray(s_hi, dtype=float).copy()
        s_lo = np.asarray(s_lo, dtype=float)
        n = s.shape[0]
        active = (hi >= s_lo[k]) & (lo <= s[k])
        k, lo, hi = k[active], lo[active], hi[active]
        for _ in range(max_steps):
            sk = s[k]
            inside = (lo <= sk) & (hi >= sk)
            if not inside.any():
                break
            step = np.full(n, np.inf)
            np.minimum.at(step, k[inside], lo[inside])
            blocked = np.isfinite(step)
            s = np.where(blocked, step - 1e-7, s)
            s = np.where(s < s_lo, -np.inf, s)
        else:
            sk = s[k]
            stuck = np.zeros(n, dtype=bool)
            stuck[k[(lo <= sk) & (hi >= sk)]] = True
            s = np.where(stuck, -np.inf, s)
        return np.where(np.isfinite(s) & (s >= s_lo), s, np.nan)

    def free_shift(
        self,
        R: np.ndarray,
        origins: np.ndarray,
        openings: np.ndarray,
        surroundings: Surroundings,
        s_hi: np.ndarray,
        s_lo: np.ndarray,
        plane: bool = True,
    ) -> np.ndarray:
        """(n,): the largest shift s along z_G in [s_lo, s_hi] at which the hand passes the
        contract (no obstacle segment in its inflated boxes, clear of the support plane);
        NaN where there is none.  ``plane=False``: ``s_hi`` already holds :meth:`plane_limit`."""
        s_top = (
            np.minimum(s_hi, self.plane_limit(R, origins, openings, surroundings))
            if plane
            else s_hi
        )
        if surroundings.points.shape[0] == 0:
            return np.where(s_top >= s_lo, s_top, np.nan)
        kern = kernels.compiled()
        if kern is not None:
            g = self.gripper
            loc, o_local, D = self._obstacles_local(R, origins, surroundings)
            return kern.free_shift(
                loc,
                o_local,
                D,
                np.asarray(surroundings.columns, dtype=float),
                np.asarray(openings, dtype=float),
                np.asarray(s_top, dtype=float),
                np.asarray(s_lo, dtype=float),
                g.finger_thickness,
                g.pad_width,
                np.asarray(g.housing, dtype=float),
                g.tip_offset,
                g.finger_length,
                self.clearance + surroundings.inflation,
                _MAX_STEPS,
            )
        k, lo, hi = self.forbidden_shifts(R, origins, openings, surroundings)
        return self.highest_free(k, lo, hi, s_top, s_lo, _MAX_STEPS)

    def free_run(
        self,
        R: np.ndarray,
        origins: np.ndarray,
        openings: np.ndarray,
        surroundings: Surroundings,
        s_end: float,
    ) -> np.ndarray:
        """(n,): the largest s in [0, s_end] such that the hand passes the contract all along
        its push from shift 0 to s (GPD's "deepen while free"); NaN where it does not at 0."""
        n = R.shape[0]
        s = np.minimum(
            np.full(n, float(s_end)), self.plane_limit(R, origins, openings, surroundings)
        )
        if surroundings.points.shape[0]:
            k, lo, hi = self.forbidden_shifts(R, origins, openings, surroundings)
            at_start = np.zeros(n, dtype=bool)
            at_start[k[(lo <= 0) & (hi >= 0)]] = True
            ahead = lo > 0
            first = np.full(n, np.inf)
            np.minimum.at(first, k[ahead], lo[ahead])
            s = np.where(at_start, -np.inf, np.minimum(s, first - 1e-7))
        return np.where(s >= 0, s, np.nan)

    def plane_limit(
        self, R: np.ndarray, origins: np.ndarray, openings: np.ndarray, surroundings: Surroundings
    ) -> np.ndarray:
        """(n,): the largest shift along z_G at which every corner of the hand stays the
        clearance (and the plane's uncertainty) above the support plane: +inf without a plane,
        -inf for an approach from the support's far side or one parallel to it that is already
        too low."""
        n = R.shape[0]
        if not surroundings.has_plane:
            return np.full(n, np.inf)
        g, nrm = self.gripper, surroundings.normal
        # the lowest corner of a box (centre c, half sizes e, in G) above the plane: the normal
        # in G, m, gives c . m - |m| . e; the column (both fingers and the space between them)
        # and the housing of GripperSpec.hand_boxes
        m = nrm @ R  # (n, 3): R^T n
        am = np.abs(m)
        tip = g.tip_offset
        z_col, z_hou = tip - 0.5 * g.finger_length, tip - g.finger_length - 0.5 * g.housing[2]
        low_col = z_col * m[:, 2] - (
            am[:, 0] * (0.5 * openings + g.finger_thickness)
            + am[:, 1] * (0.5 * g.pad_width)
            + am[:, 2] * (0.5 * g.finger_length)
        )
        low_hou = z_hou * m[:, 2] - (am @ (0.5 * np.asarray(g.housing, dtype=float)))
        h_min = (
            np.minimum(low_col, low_hou)
            + origins @ nrm
            + surroundings.offset
            - self.clearance
            - surroundings.uncertainty
        )
        a_n = m[:, 2]  # the approach along the normal: < 0 comes down onto the support
        down = a_n < -1e-9
        # a nanometre inside the limit, so that a hand placed at it passes the test there
        limit = np.where(
            down, (h_min - 1e-9) / np.where(down, -a_n, 1.0), np.where(h_min >= 0, np.inf, -np.inf)
        )
        return np.where(a_n > 1e-9, -np.inf, limit)

    def sweep_segments(
        self,
        Q: np.ndarray,
        D: np.ndarray,
        columns: np.ndarray,
        shifts: np.ndarray,
        grow: float = 0.0,
    ):
        """The parts of segments within the fingers' sweep: the slab |y_G| <= pad_width / 2 +
        clearance (+ ``grow``), with z_G over the fingers' length at each hand's shift.

        ``Q`` (n, 3, m): segment starts in the hands' frames, ``D`` (n, 3) their
        direction, ``columns`` (m,) their lengths.  Returns (xa, xb, meets), each
        (n, m): the x_G at the two ends of each segment's part in the sweep, and
        whether it enters the sweep at all.
        """
        g, c = self.gripper, self.clearance + grow
        n, m = Q.shape[0], Q.shape[2]
        tip = shifts[:, None] + g.tip_offset
        t0 = np.zeros((n, m))
        t1 = np.broadcast_to(columns, (n, m)).astype(float)
        for k, (lo_k, hi_k) in (
            (1, (-0.5 * g.pad_width - c, 0.5 * g.pad_width + c)),
            (2, (tip - g.finger_length - c, tip + c)),
        ):
            t0, t1 = _clip_to_slab(t0, t1, Q[:, k], D[:, k][:, None], lo_k, hi_k)
        meets = t0 <= t1
        dx = D[:, 0][:, None]
        xa = Q[:, 0] + t0 * dx
        xb = Q[:, 0] + t1 * dx
        return xa, xb, meets

    def sweep_extent(
        self,
        Q: np.ndarray,
        D: np.ndarray,
        columns: np.ndarray,
        shifts: np.ndarray,
        quantile: float = 0.02,
        grow: float = 0.0,
    ):
        """Where along x_G segments reach within the fingers' sweep (:meth:`sweep_segments`):
        (x_lo, x_hi), the ``quantile`` and 1 - ``quantile`` of the x_G they span (robust to a
        few noisy points), NaN where none enters it.  Pads centred at (x_lo + x_hi) / 2 clear
        all of it when opened to x_hi - x_lo."""
        kern = kernels.compiled()
        if kern is not None:
            g, c = self.gripper, self.clearance + grow
            return kern.sweep_extent(
                Q,
                D,
                np.asarray(columns, dtype=float),
                np.asarray(shifts, dtype=float),
                -0.5 * g.pad_width - c,
                0.5 * g.pad_width + c,
                g.tip_offset,
                g.finger_length,
                c,
                quantile,
            )
        n, m = Q.shape[0], Q.shape[2]
        xa, xb, meets = self.sweep_segments(Q, D, columns, shifts, grow)
        lo = np.sort(np.where(meets, np.minimum(xa, xb), np.inf), axis=1)
        hi = np.sort(np.where(meets, np.maximum(xa, xb), -np.inf), axis=1)
        count = meets.sum(axis=1)
        j = np.floor(quantile * np.maximum(count - 1, 0)).astype(int)
        rows = np.arange(n)
        x_lo = lo[rows, np.minimum(j, m - 1)]
        x_hi = hi[rows, np.clip(m - 1 - j, 0, m - 1)]
        none = count == 0
        return np.where(none, np.nan, x_lo), np.where(none, np.nan, x_hi)

    def sweep_run(
        self,
        Q: np.ndarray,
        D: np.ndarray,
        columns: np.ndarray,
        shifts: np.ndarray,
        grow: float = 0.0,
    ):
        """(x_lo, x_hi), each (n,): the run of what lies in the fingers' sweep
        (:meth:`sweep_segments`) joined to the closing centre along x_G, ended by a gap a
        finger fits in (the hole of a ring, the loop of a handle); NaN where nothing is there."""
        g, c = self.gripper, self.clearance
        gap = g.finger_thickness + 2.0 * c
        xa, xb, meets = self.sweep_segments(Q, D, columns, shifts, grow)
        n = Q.shape[0]
        lo, hi = np.full(n, np.nan), np.full(n, np.nan)
        for k in range(n):
            a = np.sort(np.concatenate((xa[k, meets[k]], xb[k, meets[k]])))
            if a.size == 0:
                continue
            i = int(np.clip(np.searchsorted(a, 0.0), 0, a.size - 1))
            breaks = np.flatnonzero(np.diff(a) > gap)
            left, right = breaks[breaks < i], breaks[breaks >= i]
            lo[k] = a[left[-1] + 1] if left.size else a[0]
            hi[k] = a[right[0]] if right.size else a[-1]
        return lo, hi

    def finger_gap(
        self,
        Q: np.ndarray,
        D: np.ndarray,
        columns: np.ndarray,
        shifts: np.ndarray,
        openings: np.ndarray,
        grow: float = 0.0,
        tolerance: int = 2,
    ) -> np.ndarray:
        """(n,): the smallest opening, at least ``openings`` and within the stroke, at which no
        segment (:meth:`sweep_segments`) lies in either finger's slab (|x_G| from o/2 to
        o/2 + finger_thickness, with the clearance), NaN where there is none.  What lies beyond
        the fingers (the far side of a ring or a handle's loop) is not in the way; ``tolerance``
        segment ends (stray noise) may be."""
        g, c = self.gripper, self.clearance + grow
        xa, xb, meets = self.sweep_segments(Q, D, columns, shifts, grow)
        t = g.finger_thickness
        out = np.full(Q.shape[0], np.nan)
        for k in range(Q.shape[0]):
            v = np.sort(np.concatenate((np.abs(xa[k, meets[k]]), np.abs(xb[k, meets[k]]))))
            r0 = 0.5 * openings[k]
            if v.size == 0:
                out[k] = openings[k]
                continue
            allowed = tolerance
            # the pads' half opening: the wanted one, or just beyond each point past it
            r = np.concatenate(([r0], v[v + c > r0] + c + 1e-6))
            r = r[r <= 0.5 * g.max_opening + 1e-12]
            if r.size == 0:
                continue
            inside = np.searchsorted(v, r + t + c, "right") - np.searchsorted(v, r - c, "left")
            free = np.flatnonzero(inside <= allowed)
            if free.size:
                out[k] = 2.0 * r[free[0]]
        return out

    def test(self, R: np.ndarray, origins: np.ndarray, openings, surroundings: Surroundings):
        """The contract at fixed poses: (ok (n,), reasons (n,) strings, '' where ok)."""
        R = np.asarray(R, dtype=float).reshape(-1, 3, 3)
        origins = np.asarray(origins, dtype=float).reshape(-1, 3)
        n = R.shape[0]
        openings = np.broadcast_to(np.asarray(openings, dtype=float), (n,)).copy()
        reasons = np.full(n, "", dtype=object)
        if surroundings.points.shape[0]:
            k, lo, hi = self.forbidden_shifts(R, origins, openings, surroundings)
            reasons[np.unique(k[(lo <= 0) & (hi >= 0)])] = "environment inside the hand"
        if surroundings.has_plane:
            # (a nanometre of slack: a hand placed at plane_limit, which keeps one, passes here)
            reasons[self.plane_limit(R, origins, openings, surroundings) < -1e-9] = (
                "the hand reaches into the support"
            )
            reasons[R[:, :, 2] @ surroundings.normal > 1e-9] = (
                "approach from the support's far side"
            )
        return reasons == "", reasons
