"""The ellipsoid grasp estimator (paper Sections 2.3.1-2.3.3) and its adaptive mode.

``GraspEstimator(params).estimate(target, environment, X_WB) -> Grasp``.

Both modes start from :func:`fit_ellipsoid` of the target cloud and the
neighbourhood cloud P_r (environment points within ``neighbourhood_radius``
of the target; approximated here by the target's ellipsoid grown by r, which
is exact for an ellipsoidal target and costs one vectorised pass instead of
a k-d tree).

``mode="paper"`` does what the paper says, read as NOTES.md says:
  1. initial pose from the ellipsoid frame C_t: closing (prismatic) axis along
     the short axis, approach along -y of C_t (the middle axis), tilt axis
     along the long axis (a quarter turn about x of C_t);
  2. pitch: rotation by theta(d, h) (eq. 2.3.2's 2-D Gaussian) about the tilt
     axis, d and h measured in the arm base frame B;
  3. yaw: rotation by alpha about the closing axis, alpha minimising
     J(alpha) = Var{z_i(alpha)} of P_r projected on the approach axis.  J is a
     quadratic form in (cos alpha, sin alpha), so the minimiser is the
     eigenvector of the 2x2 covariance of P_r in the (approach, tilt) plane:
     solved exactly instead of by gradient descent.  J does not tell the two
     signs of the approach apart; the sign is chosen so the gripper comes
     from the empty side (P_r's centroid lies beyond the object).
  The grasp centre is the ellipsoid centre; nothing is checked for collision.

``mode="adaptive"`` (default):
  * every ellipsoid axis the gripper can span (width + margin <= opening) is
    a closing axis;
  * about each, approach directions are sampled over 360 degrees and scored
    by ``J(alpha)`` (normalised), the pitch prior (the Gaussian theta(d, h)
    read as the preferred elevation of the approach below B's horizontal),
    a penalty for approaching towards the arm base, and the closing width;
  * an optional approach cone is a hard constraint;
  * candidates are tested in cost order against the environment points with
    the gripper's boxes in G; a candidate whose fingertips would hit the
    support backs off along -z_G (as far as the pads still overlap the object);
  * the best collision-free candidates are returned, ranked.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from .ellipsoid import Ellipsoid, fit_ellipsoid
from .errors import GraspEstimationError
from .frames import as_transform, make_transform, to_rigid_transform
from .gripper import AG95, GripperSpec
from .validation import as_points

_ROBUST_SAMPLE = 2048
#: environment points kept within the hand's reach (an even stride beyond this)
_MAX_NEAR_POINTS = 6000

MODES = ("adaptive", "paper")


@dataclass(frozen=True)
class ApproachCone:
    """Approach directions (+z_G, in W) within ``half_angle`` of ``direction``."""

    direction: np.ndarray
    half_angle: float

    def __post_init__(self):
        d = np.asarray(self.direction, dtype=float)
        if d.shape != (3,) or not np.isfinite(d).all() or np.linalg.norm(d) < 1e-9:
            raise ValueError(f"ApproachCone direction must be a non-zero 3-vector, got {self.direction!r}")
        if not 0 < self.half_angle <= np.pi:
            raise ValueError(f"ApproachCone half_angle must be in (0, pi] rad, got {self.half_angle!r}")
        object.__setattr__(self, "direction", d / np.linalg.norm(d))

    @classmethod
    def from_above(cls, half_angle_deg: float = 60.0) -> "ApproachCone":
        """Top-down grasps: the approach within ``half_angle_deg`` of -z_W."""
        return cls(np.array([0.0, 0.0, -1.0]), np.radians(half_angle_deg))

    def admits(self, approaches: np.ndarray) -> np.ndarray:
        return approaches @ self.direction >= np.cos(self.half_angle) - 1e-12


@dataclass
class GraspEstimatorParams:
    """Parameters of :class:`GraspEstimator` (SI units, radians).

    Pitch Gaussian (paper eq. in 2.3.2):
    ``theta(h, d) = theta0 * exp(-(d-d0)^2/(2 sigma_d^2) - (h-h0)^2/(2 sigma_h^2))``
    with d the target's horizontal distance from the arm base and h its height
    above it.  The paper gives no values; the defaults suit a 1.3 m-reach arm
    on a table at base height: theta is 70 deg at 0.5 m, 55 deg at 0.8 m and
    26 deg at 1.2 m (steep near the base, flatter far out so the arm can
    reach).  For a short arm such as the Elfin5 (0.8 m reach) use d0 = 0.3,
    sigma_d = 0.35.
    """

    gripper: GripperSpec = AG95
    mode: str = "adaptive"
    fit_method: str = "auto"
    theta0: float = np.radians(70.0)
    d0: float = 0.5
    h0: float = 0.0
    sigma_d: float = 0.5
    sigma_h: float = 0.4
    neighbourhood_radius: float = 0.05
    yaw_samples: int = 36
    closing_step: float = np.radians(22.5)
    approach_cone: ApproachCone | None = None
    num_candidates: int = 5
    # single views: extrude the target down to a support plane it rests on
    complete_to_support: bool = True
    # the target's lowest visible point may lie this far below the plane (noise)
    support_gap: float = -0.02
    max_support_gap: float = 0.30
    # a support plane noisier than this is not trusted
    max_support_noise: float = 0.012
    # adaptive cost weights: J in units of neighbourhood_radius^2, |pitch error|
    # in units of pitch_tolerance, approach towards the base (0-1), width / opening.
    weight_variance: float = 1.0
    weight_pitch: float = 0.1
    pitch_tolerance: float = np.radians(45.0)
    weight_base: float = 0.5
    weight_width: float = 0.1
    # collision test
    collision_clearance: float = 0.0015
    collision_outliers: int = 2
    min_pad_overlap: float = 0.5
    # adaptive: move the hand along y_G (up to a pad width) to the middle of the
    # target in the pads' depth band before the collision test
    recentre_pads: bool = True

    def validate(self) -> None:
        if self.mode not in MODES:
            raise GraspEstimationError(f"unknown mode {self.mode!r}; choose one of {MODES}")
        if not isinstance(self.gripper, GripperSpec):
            raise GraspEstimationError(f"gripper must be a GripperSpec, got {type(self.gripper).__name__}")
        for key in ("sigma_d", "sigma_h", "pitch_tolerance"):
            if not getattr(self, key) > 0:
                raise GraspEstimationError(f"{key} must be > 0, got {getattr(self, key)!r}")
        if not self.neighbourhood_radius >= 0:
            raise GraspEstimationError(f"neighbourhood_radius must be >= 0, got {self.neighbourhood_radius!r}")
        if int(self.yaw_samples) < 4:
            raise GraspEstimationError(f"yaw_samples must be >= 4, got {self.yaw_samples!r}")
        if int(self.num_candidates) < 1:
            raise GraspEstimationError(f"num_candidates must be >= 1, got {self.num_candidates!r}")

    def pitch_angle(self, d: float, h: float) -> float:
        """theta(h, d) of the paper's 2-D Gaussian, radians."""
        return float(self.theta0 * np.exp(-((d - self.d0) ** 2) / (2 * self.sigma_d**2)
                                          - ((h - self.h0) ** 2) / (2 * self.sigma_h**2)))


@dataclass
class Grasp:
    """A grasp: the pose of G in W and what it took to find it.

    ``X_WG`` is a pydrake RigidTransform; ``T_WG`` the same pose as a 4x4 array.
    ``pitch`` is the elevation of the approach below the base's horizontal
    (rad, positive: downwards); ``yaw`` the rotation about the closing axis from
    the initial pose (rad); ``cost`` the estimator's score, lower is better.
    ``depth_shift`` is how far the hand backed off along -z_G from the
    ellipsoid centre to keep the fingertips out of the environment.
    """

    T_WG: np.ndarray
    width: float
    ellipsoid: Ellipsoid
    pitch: float
    yaw: float
    cost: float
    closing_axis: int = 2
    depth_shift: float = 0.0
    mode: str = "adaptive"
    candidates: list["Grasp"] = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    gripper: GripperSpec | None = None

    @property
    def X_WG(self):
        return to_rigid_transform(self.T_WG)

    @property
    def position(self) -> np.ndarray:
        return self.T_WG[:3, 3].copy()

    @property
    def approach(self) -> np.ndarray:
        """+z_G in W."""
        return self.T_WG[:3, 2].copy()

    @property
    def closing(self) -> np.ndarray:
        """+x_G in W."""
        return self.T_WG[:3, 0].copy()

    @property
    def score(self) -> float:
        """1 / (1 + cost), in (0, 1], higher is better."""
        return float(1.0 / (1.0 + max(self.cost, 0.0)))

    def fingertip_positions(self) -> np.ndarray:
        """(2, 3): the pad centres at the grasp width, in W."""
        half = 0.5 * self.width
        return self.position + np.outer([-half, half], self.closing)

    def to_graspnet_array(self, object_id: int = -1) -> np.ndarray:
        """The 17-column graspnetAPI row
        ``[score, width, height, depth, R (9, row-major), t (3), object_id]``.

        graspnet's gripper frame has x = approach and y = closing, so
        ``R = [z_G, x_G, y_G]``; ``t`` is the origin of G and the fingertips lie
        ``depth`` beyond it along the approach (half a pad length); ``height``
        is the pad width.
        """
        g = self.gripper or AG95
        R = np.column_stack((self.T_WG[:3, 2], self.T_WG[:3, 0], self.T_WG[:3, 1]))
        return np.concatenate((
            [self.score, self.width, g.pad_width, g.tip_offset],
            R.reshape(-1), self.T_WG[:3, 3], [float(object_id)],
        ))

    def to_dict(self) -> dict:
        return {
            "T_WG": self.T_WG.tolist(),
            "width": float(self.width),
            "pitch": float(self.pitch),
            "yaw": float(self.yaw),
            "cost": float(self.cost),
            "closing_axis": int(self.closing_axis),
            "depth_shift": float(self.depth_shift),
            "mode": self.mode,
            "ellipsoid": self.ellipsoid.to_dict(),
            "timings": {k: float(v) for k, v in self.timings.items()},
            "num_candidates": len(self.candidates),
        }




def _local_coordinates(points: np.ndarray, ell: Ellipsoid) -> np.ndarray:
    """(3, N): the points in the ellipsoid's axis frame (rows: long, middle, short)."""
    return ell.R.T @ points.T - (ell.R.T @ ell.center)[:, None]


def _median(x: np.ndarray) -> float:
    k = x.size // 2
    return float(np.partition(x, k)[k])


def _surface_noise(local: np.ndarray, ell: Ellipsoid) -> float:
    """Robust (MAD) spread of the points' radial distances from the ellipsoid surface, metres.
    ``local`` is (3, N) from :func:`_local_coordinates`."""
    scaled = local / ell.radii[:, None]
    rho = np.sqrt(np.einsum("ij,ij->j", scaled, scaled))
    dist = np.sqrt(np.einsum("ij,ij->j", local, local)) * (1.0 - 1.0 / np.maximum(rho, 1e-9))
    return 1.4826 * _median(np.abs(dist - _median(dist)))


def _cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (n, 3) arrays (np.cross costs more in overhead at these sizes)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


class GraspEstimator:
    """Estimate a parallel-jaw grasp from a target cloud and its environment.

    >>> est = GraspEstimator(GraspEstimatorParams(gripper=ROBOTIQ_2F85))
    >>> est = GraspEstimator(ROBOTIQ_2F85, mode="paper")     # the same, with overrides
    >>> grasp = est.estimate(target_W, environment_W, X_WB=np.eye(4))
    """

    def __init__(self, params: GraspEstimatorParams | GripperSpec | None = None, **overrides):
        # a bare gripper is the common case in a notebook: GraspEstimator(ROBOTIQ_2F85)
        if isinstance(params, GripperSpec):
            params = GraspEstimatorParams(gripper=params)
        elif params is not None and not isinstance(params, GraspEstimatorParams):
            raise GraspEstimationError(f"params = {params!r} must be a GraspEstimatorParams or a GripperSpec")
        params = params or GraspEstimatorParams()
        if overrides:
            params = replace(params, **overrides)
        params.validate()
        self.params = params

    # -- inputs ---------------------------------------------------------------
    def _near_target(self, env: np.ndarray, ell: Ellipsoid, max_points: int | None = _MAX_NEAR_POINTS):
        """Environment points, relative to the ellipsoid centre, within the hand's
        reach of the target, and their squared distances.  One pass over the
        environment serves the neighbourhood and the collision test."""
        g = self.params.gripper
        reach = max(g.bounding_radius + ell.radii[0] + g.tip_offset, ell.radii[0] + self.params.neighbourhood_radius)
        if env.shape[0] == 0:
            return env, np.zeros(0), reach
        c = ell.center
        # |p - c|^2 = |p|^2 - 2 p.c + |c|^2 through BLAS: no (N, 3) temporaries
        d2 = np.square(env) @ np.ones(3) - 2.0 * (env @ c) + c @ c
        idx = np.flatnonzero(d2 <= reach * reach)
        # everything downstream works on strided samples; bound the work here once
        if max_points:
            idx = idx[:: max(1, -(-idx.size // max_points))]
        return env[idx] - c, d2[idx], reach

    def _neighbourhood(self, near: np.ndarray, d2: np.ndarray, ell: Ellipsoid) -> np.ndarray:
        """P_r relative to the ellipsoid centre: the points inside the ellipsoid grown by r."""
        r = self.params.neighbourhood_radius
        if near.shape[0] == 0 or r == 0:
            return near[:0]
        cand = np.compress(d2 <= (ell.radii[0] + r) ** 2, near, axis=0)
        q = cand @ (ell.R / (ell.radii + r))
        return np.compress(np.square(q) @ np.ones(3) <= 1.0, cand, axis=0)

    def estimate(self, target, environment=None, X_WB=None) -> Grasp:
        """Grasp for ``target`` ((N, 3) in W) among ``environment`` ((M, 3) in W or None).

        ``X_WB`` is the arm base pose (4x4 or RigidTransform; identity if None).
        Raises :class:`GraspEstimationError` on bad input or when no feasible
        grasp exists (the message says why).
        """
        p = self.params
        t0 = time.perf_counter()
        tgt = as_points(target, "target cloud", min_points=10, error=GraspEstimationError)
        if environment is None:
            env = np.zeros((0, 3))
        else:
            env = as_points(environment, "environment cloud", min_points=0, error=GraspEstimationError)
        T_WB = as_transform(X_WB)
        t1 = time.perf_counter()
        ell = fit_ellipsoid(tgt, p.fit_method if p.mode == "adaptive" else "auto")
        t2 = time.perf_counter()
        # paper mode: the exact P_r of the paper; adaptive: a bounded stride sample
        near, d2, _ = self._near_target(env, ell, None if p.mode == "paper" else _MAX_NEAR_POINTS)
        nbr = self._neighbourhood(near, d2, ell) + ell.center
        t3 = time.perf_counter()
        if p.mode == "paper":
            grasp = self._paper(tgt, ell, nbr, T_WB)
        else:
            # the support may lie further than r below a target seen from above: look in the hand's reach
            plane = self._support_plane(near)
            if plane is not None:  # back from centre-relative to W
                plane = (plane[0], plane[1] + float(plane[0] @ ell.center), plane[2])
            completed = self._complete_to_support(tgt, plane) if p.complete_to_support else None
            if completed is not None:
                tgt = completed
                ell = fit_ellipsoid(tgt, p.fit_method)
                near, d2, _ = self._near_target(env, ell)
                nbr = self._neighbourhood(near, d2, ell) + ell.center
            env_noise = plane[2] if plane is not None else 0.0
            grasp = self._adaptive(tgt, near, d2, ell, nbr, T_WB, env_noise)
        t4 = time.perf_counter()
        grasp.timings = {
            "input": t1 - t0, "fit": t2 - t1, "neighbourhood": t3 - t2,
            "pose": t4 - t3, "total": t4 - t0,
        }
        return grasp

    def _support_plane(self, nbr: np.ndarray):
        """The plane the points ``nbr`` mostly lie on: (unit normal n, offset d with
        n.x = d, noise sigma) in the points' own coordinates, or None when they are
        not mostly planar (clutter, a bin, too few points).

        PCA, then a refit on the points within 3 sigma (robust, MAD) of the
        first plane, so that a wall or a neighbour beside the target does not
        tilt it; planar when at least 80 % of the points are inliers and sigma
        is at most ``max_support_noise``.
        """
        p = self.params
        nbr = nbr[:: max(1, nbr.shape[0] // 800)]
        n_pts = nbr.shape[0]
        if n_pts < 30:
            return None
        w = np.ones(n_pts)
        S = nbr.T @ nbr                       # moments: no centred (N, 3) copies
        for _ in range(2):
            m = float(w.sum())
            mean = (w @ nbr) / m
            _, vecs = np.linalg.eigh(S / m - np.outer(mean, mean))
            n = vecs[:, 0]
            dist = nbr @ n - mean @ n
            sigma = 1.4826 * _median(np.abs(dist - _median(dist)))
            inlier = np.abs(dist) <= 3.0 * sigma + 1e-4
            if inlier.sum() < 30:
                return None
            w = inlier.astype(float)
            inl = np.compress(inlier, nbr, axis=0)
            S = inl.T @ inl
        if inlier.mean() < 0.8 or sigma > p.max_support_noise:
            return None
        return n, float(mean @ n), float(sigma)

    def _complete_to_support(self, tgt: np.ndarray, plane) -> np.ndarray | None:
        """Add the visible points' shadows on the support plane under the target.

        One camera sees an object's top and front, never how far it reaches
        down: a box seen from above is a flat square to the estimator, which
        would then close across its (zero) height, and a box seen from one
        side hides the bottom edge of its far face, which decides how wide it
        is across a tilted closing direction.  Objects rest on something: when
        the neighbourhood is a plane below the target whose lowest visible
        point is ``support_gap`` (slightly below, for noise) to
        ``max_support_gap`` above it, the target is extruded to that plane by
        adding the orthogonal projections of (a sample of) its points.
        Returns None when no such support exists.
        """
        p = self.params
        if plane is None:
            return None
        n, offset, _ = plane
        t_mean = np.ones(tgt.shape[0]) @ tgt / tgt.shape[0]
        if t_mean @ n - offset < 0:
            n, offset = -n, -offset
        stride = max(1, tgt.shape[0] // 600)
        sample = tgt[::stride]
        h = sample @ n - offset
        k = max(int(0.02 * (h.size - 1)), 0)
        h_low = float(np.partition(h, k)[k])
        if not (p.support_gap <= h_low <= p.max_support_gap):
            return None
        return np.concatenate((tgt, sample - np.outer(h, n)))

    # -- shared pieces ----------------------------------------------------------
    def _base_geometry(self, ell: Ellipsoid, T_WB: np.ndarray):
        """d, h of the target in B, B's up axis and the horizontal base->target direction, in W."""
        R_WB, p_WB = T_WB[:3, :3], T_WB[:3, 3]
        c_B = R_WB.T @ (ell.center - p_WB)
        d = float(np.hypot(c_B[0], c_B[1]))
        h = float(c_B[2])
        up_W = R_WB[:, 2]
        out_B = np.array([c_B[0], c_B[1], 0.0])
        out_W = R_WB @ (out_B / d) if d > 1e-9 else np.zeros(3)
        return d, h, up_W, out_W

    def _widths_along(self, tgt: np.ndarray, ell: Ellipsoid, dirs: np.ndarray):
        """Widths of the object along unit directions (rows of ``dirs``, W).

        Returns ``(width, extent)``.  ``extent`` is what the opening must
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
        local = _local_coordinates(tgt[::stride], ell)
        sigma = _surface_noise(local, ell)
        # extents along many directions: a 512-point stride is plenty for a 1 % quantile
        proj = (dirs @ ell.R) @ local[:, :: max(1, local.shape[1] // 512)]  # (K, m)
        m = proj.shape[1]
        k = max(int(0.01 * (m - 1)), 0)
        part = np.sort(proj, axis=1)  # a two-kth np.partition is several times slower here
        extent = part[:, m - 1 - k] - part[:, k]
        half = ell.half_extent_along(dirs)
        w_ell = 2.0 * np.sqrt(np.maximum(half**2 - sigma**2, (0.5 * half) ** 2))
        width = np.minimum(w_ell, np.maximum(extent - 2.0 * sigma, 0.5 * w_ell))
        # a single view covers only the near side along the line of sight, where the
        # points' extent falls short of the object: the opening also clears the ellipsoid
        return width, np.maximum(np.maximum(extent, width), 2.0 * half)

    def _opening(self, width, extent):
        g = self.params.gripper
        return np.minimum(g.max_opening, np.maximum(width, extent) + g.width_margin)

    # -- paper mode -------------------------------------------------------------
    def _paper(self, tgt, ell: Ellipsoid, nbr: np.ndarray, T_WB) -> Grasp:
        p, g = self.params, self.params.gripper
        Rt = ell.R
        x_t, y_t, z_t = Rt[:, 0], Rt[:, 1], Rt[:, 2]
        widths, _ = self._widths_along(tgt, ell, Rt.T)
        if widths[2] + g.width_margin > g.max_opening:
            raise GraspEstimationError(
                f"object too wide for the gripper: short-axis width {widths[2]:.3g} m "
                f"+ margin {g.width_margin:.3g} m > opening {g.max_opening:.3g} m of {g.name} "
                "(paper mode closes across the short axis only)"
            )
        # initial pose: G = C_t turned a quarter about its x axis.
        closing, approach = z_t, -y_t
        d, h, up_W, _ = self._base_geometry(ell, T_WB)
        theta = p.pitch_angle(d, h)
        # pitch about the tilt axis (the long axis)
        tilt = x_t
        c, s = np.cos(theta), np.sin(theta)
        approach, closing = c * approach + s * np.cross(tilt, approach), c * closing + s * np.cross(tilt, closing)
        # yaw about the closing axis, minimising J(alpha)
        yaw = 0.0
        u = approach
        v = np.cross(closing, approach)  # the axis approach turns into for alpha > 0
        if nbr.shape[0] >= 3:
            uv = (nbr - nbr.mean(axis=0)) @ np.column_stack((u, v))
            cov = uv.T @ uv / uv.shape[0]
            w, vecs = np.linalg.eigh(cov)
            a_u, a_v = vecs[:, 0]
            yaw = float(np.arctan2(a_v, a_u))
            approach = a_u * u + a_v * v
            if (nbr.mean(axis=0) - ell.center) @ approach < 0:
                approach, yaw = -approach, yaw + np.pi
            J = float(w[0])
        else:
            J = 0.0
        approach = _unit(approach)
        closing = _unit(closing - (closing @ approach) * approach)
        R = np.column_stack((closing, np.cross(approach, closing), approach))
        elevation = float(np.arcsin(np.clip(-approach @ up_W, -1, 1)))
        yaw = float((yaw + np.pi) % (2 * np.pi) - np.pi)
        # the pitch turned the closing axis away from the short axis: measure again
        width, extent = self._widths_along(tgt, ell, closing[None])
        if width[0] + g.width_margin > g.max_opening:
            raise GraspEstimationError(
                f"object too wide for the gripper: width {width[0]:.3g} m along the pitched closing axis "
                f"+ margin {g.width_margin:.3g} m > opening {g.max_opening:.3g} m of {g.name} "
                f"(paper mode: short axis {widths[2]:.3g} m, pitch {np.degrees(theta):.1f} deg)"
            )
        grasp = Grasp(make_transform(R, ell.center), float(self._opening(width, extent)[0]),
                      ell, elevation, yaw, J, closing_axis=2, mode="paper", gripper=g)
        grasp.candidates = [replace(grasp)]
        return grasp

    # -- adaptive mode -----------------------------------------------------------
    def _closing_directions(self, tgt, ell: Ellipsoid):
        """Closing directions the gripper can span, with the width along each.

        The ellipsoid's axes, plus directions every ``closing_step`` in each
        plane of two axes: for a can or an apple two semi-axes are nearly equal,
        their eigenvectors are arbitrary, and the useful closing direction
        (horizontal, say) lies between them.  Returns the directions (W), the
        width and the pre-grasp opening along each (see :meth:`_widths_along`),
        the nearest ellipsoid axis and an approach basis vector u for each.
        """
        g = self.params.gripper
        steps = max(int(round(np.pi / self.params.closing_step)), 1)
        phi = np.arange(1, steps) * (np.pi / steps)
        dirs_local = [np.eye(3)]
        for i, j in ((0, 1), (0, 2), (1, 2)):
            d = np.zeros((phi.size, 3))
            d[:, i], d[:, j] = np.cos(phi), np.sin(phi)
            dirs_local.append(d)
        dl = np.concatenate(dirs_local)
        widths, extents = self._widths_along(tgt, ell, dl @ ell.R.T)
        fits = widths + g.width_margin <= g.max_opening
        if not fits.any():
            raise GraspEstimationError(
                f"object too wide for the gripper: smallest width {widths.min():.3g} m "
                f"+ margin {g.width_margin:.3g} m > opening {g.max_opening:.3g} m of {g.name}"
            )
        dl, widths, extents = dl[fits], widths[fits], extents[fits]
        # nearest ellipsoid axis, to report which axis the fingers close across
        nearest = np.argmax(np.abs(dl), axis=1)
        # the approach basis u starts from the ellipsoid axis most nearly normal
        # to the closing direction, so that the sampled approaches turn with the
        # cloud (a world-fixed helper axis would break rotation equivariance)
        k = np.argmin(np.abs(dl) + 1e-9 * np.arange(3), axis=1)
        u = np.eye(3)[k]
        u = _unit(u - np.sum(u * dl, axis=1, keepdims=True) * dl)
        return dl @ ell.R.T, widths, self._opening(widths, extents), nearest, u @ ell.R.T

    def _adaptive(self, tgt, near, d2, ell: Ellipsoid, nbr: np.ndarray, T_WB, env_noise: float = 0.0) -> Grasp:
        p, g = self.params, self.params.gripper
        closings, widths, openings_c, nearest_axis, u = self._closing_directions(tgt, ell)
        d, h, up_W, out_W = self._base_geometry(ell, T_WB)
        theta = p.pitch_angle(d, h)
        K = int(p.yaw_samples)
        alpha = np.arange(K) * (2 * np.pi / K)
        ca, sa = np.cos(alpha), np.sin(alpha)

        # an orthonormal (u, v) about each closing direction; approach(alpha) = cos u + sin v
        v = _cross_rows(closings, u)
        C = closings.shape[0]
        A = (ca[None, :, None] * u[:, None, :] + sa[None, :, None] * v[:, None, :]).reshape(C * K, 3)
        X = np.repeat(closings, K, axis=0)
        W = np.repeat(widths, K)
        O = np.repeat(openings_c, K)
        axis_idx = np.repeat(nearest_axis, K)
        yaw = np.tile(alpha, C)

        # J(alpha): variance of P_r along each approach
        if nbr.shape[0] >= 3:
            mean = np.ones(nbr.shape[0]) @ nbr / nbr.shape[0]
            nbr_c = nbr - mean
            cov = nbr_c.T @ nbr_c / nbr_c.shape[0]
            # in units of r^2, so that J keeps its physical meaning (how deep the
            # surroundings reach along the approach) whatever their shape
            J = np.einsum("ij,jk,ik->i", A, cov, A) / max(p.neighbourhood_radius, 1e-3) ** 2
            # the gripper should come from the empty side: P_r's centroid beyond the object
            J = J + ((A @ (mean - ell.center)) < 0)
        else:
            J = np.zeros(len(A))
        elevation = np.arcsin(np.clip(-(A @ up_W), -1.0, 1.0))
        # linear, not quadratic: a steady pull towards the preferred elevation that
        # J (a table's normal, clutter) can override, and small width differences cannot
        pitch_cost = np.abs(elevation - theta) / p.pitch_tolerance
        # approaching towards the base puts the wrist beyond the object
        base_cost = np.maximum(0.0, -(A @ out_W))
        cost = (p.weight_variance * J + p.weight_pitch * pitch_cost
                + p.weight_base * base_cost + p.weight_width * W / g.max_opening)

        admissible = np.ones(len(A), dtype=bool)
        if p.approach_cone is not None:
            admissible = p.approach_cone.admits(A)
            if not admissible.any():
                best = np.degrees(np.arccos(np.clip(A @ p.approach_cone.direction, -1, 1)).min())
                raise GraspEstimationError(
                    f"no candidate within the approach cone ({np.degrees(p.approach_cone.half_angle):.1f} deg "
                    f"about {np.round(p.approach_cone.direction, 3).tolist()}): the closest feasible approach "
                    f"is {best:.1f} deg away"
                )
        order = np.flatnonzero(admissible)[np.argsort(cost[admissible], kind="stable")]

        checker = _HandCollisionChecker(near, d2, tgt, ell, g, p, opening=float(O.max()), env_noise=env_noise)
        found: list[Grasp] = []
        reasons: dict[str, int] = {}
        bounds = [0, p.num_candidates + _FIRST_CHUNK_EXTRA]
        while bounds[-1] < len(order):
            bounds.append(bounds[-1] + _CHUNK)
        for start, stop in zip(bounds[:-1], bounds[1:]):
            idx = order[start:stop]
            Ai, Xi = A[idx], X[idx]
            R = np.stack((Xi, _cross_rows(Ai, Xi), Ai), axis=2)  # (n, 3, 3), columns x, y, z
            openings = O[idx]
            # the approach line through the centre can pass beside the part the pads
            # reach (a tilted hand over a bottle's neck): recentre moves the hand over it
            ok, shifts, why, lateral = checker.test(R, openings, recentre=p.recentre_pads)
            for k, j in enumerate(idx):
                if not ok[k]:
                    reasons[why[k]] = reasons.get(why[k], 0) + 1
                    continue
                T = make_transform(R[k], ell.center + shifts[k] * A[j] + lateral[k] * R[k][:, 1])
                found.append(Grasp(T, float(openings[k]), ell, float(elevation[j]), float(yaw[j]), float(cost[j]),
                                   closing_axis=int(axis_idx[j]), depth_shift=float(-shifts[k]),
                                   mode="adaptive", gripper=g))
                if len(found) >= p.num_candidates:
                    break
            if len(found) >= p.num_candidates:
                break
        if not found:
            detail = ", ".join(f"{k}: {v}" for k, v in sorted(reasons.items(), key=lambda kv: -kv[1]))
            raise GraspEstimationError(
                f"no collision-free grasp among {len(order)} candidates ({detail}); "
                f"{checker.n_near} environment points lie within the hand's reach of the target"
            )
        best = replace(found[0])
        best.candidates = found
        return best


_FIRST_CHUNK_EXTRA = 3
_CHUNK = 32


class _HandCollisionChecker:
    """Vectorised test of the open hand for a batch of grasp orientations about
    the ellipsoid centre.

    The hand is the union of two boxes in G: the finger column (both fingers
    and the space between them, ``opening/2 + finger_thickness`` either side
    of the closing centre, ``pad_width`` wide, ``finger_length`` deep, ending
    at the fingertips) and the housing behind it.  Counting the space between
    the fingers behind the pads is conservative.

    Depth: the hand starts with G at the ellipsoid centre and backs off along
    -z_G until (a) the fingertips stop ``collision_clearance`` short of the
    environment ahead of them (ignoring the nearest 2 % or
    ``collision_outliers`` points, whichever is more, as sensor noise) and
    (b) the housing stops short of the target itself.  It is then rejected if
    environment points remain in the fingers or the housing, if the target
    reaches into a finger (the opening is too narrow), or if less than
    ``min_pad_overlap`` of the target points in the closing column lie between
    the pads (the fingers would close on air).

    The environment is tested on at most ``max_fine_points`` points near the
    object (fingers) and ``max_housing_points`` in the hand's reach (housing),
    the target on ``max_target_points``; even strides keep the cost flat in
    the cloud size.  The Drake validator repeats the test on the full cloud.
    """

    max_fine_points = 1200
    max_housing_points = 800
    max_target_points = 600

    def __init__(self, near: np.ndarray, d2: np.ndarray, target: np.ndarray, ell: Ellipsoid,
                 g: GripperSpec, p: GraspEstimatorParams, opening: float, env_noise: float = 0.0):
        """``near``: environment points relative to the ellipsoid centre within the
        hand's reach, ``d2`` their squared distances; ``target`` in W; ``env_noise``
        the depth noise sigma of the environment (from its support plane)."""
        self.g, self.p, self.ell = g, p, ell
        # noisy surfaces stick out towards the hand by ~2 sigma: the hand may go that far into them
        self.allowance = 2.0 * min(env_noise, p.max_support_noise)
        e_max = float(ell.radii[0])
        r_fine = np.hypot(0.5 * opening + g.finger_thickness, 0.5 * g.pad_width) + g.finger_length + e_max
        r_all = g.bounding_radius + e_max + g.tip_offset
        if near.shape[0]:
            in_all = d2 <= r_all * r_all
            near, d2n = np.compress(in_all, near, axis=0), np.compress(in_all, d2)
            fine = np.compress(d2n <= r_fine * r_fine, near, axis=0)
            self.fine = fine[:: max(1, -(-fine.shape[0] // self.max_fine_points))]
            self.coarse = near[:: max(1, -(-near.shape[0] // self.max_housing_points))]
            self.n_near = int(near.shape[0])
        else:
            self.fine = self.coarse = np.zeros((0, 3))
            self.n_near = 0
        self.target = target[:: max(1, -(-target.shape[0] // self.max_target_points))] - ell.center

    @staticmethod
    def _in_frames(points: np.ndarray, R: np.ndarray) -> np.ndarray:
        """(m, 3) points (relative to the centre) in each of n frames R (n, 3, 3): (n, 3, m),
        so that each coordinate is a contiguous row."""
        n = R.shape[0]
        big = R.transpose(0, 2, 1).reshape(3 * n, 3)  # rows: x, y, z of each frame; one GEMM
        return (big @ points.T).reshape(n, 3, points.shape[0])

    def _housing_shift(self, T: np.ndarray) -> np.ndarray:
        """(b) How far back (<= 0, along z_G) the hand must stay for its housing to clear the target."""
        g, clear = self.g, self.p.collision_clearance
        hx, hy, _ = g.housing
        under_housing = (np.abs(T[:, 0]) <= 0.5 * hx) & (np.abs(T[:, 1]) <= 0.5 * hy)
        z_front = np.where(under_housing, T[:, 2], np.inf).min(axis=1)
        return np.minimum(0.0, np.where(np.isfinite(z_front), z_front - clear - g.tip_offset + g.finger_length, 0.0))

    def _across(self, T: np.ndarray, shifts: np.ndarray, openings: np.ndarray) -> np.ndarray:
        """Where along y_G to move each hand so its pads sit across what they will
        grip: the middle (2nd-98th percentile) of the target between the fingers
        in the pads' depth band, within two pad widths either side; limited to a
        pad width, and 0 for moves under a tenth of it."""
        g = self.g
        n = T.shape[0]
        rows = np.arange(n)
        tz, ty = T[:, 2], T[:, 1]
        band = ((tz >= (shifts - g.tip_offset)[:, None]) & (tz <= (shifts + g.tip_offset)[:, None])
                & (np.abs(T[:, 0]) < 0.5 * openings[:, None]) & (np.abs(ty) <= 2.5 * g.pad_width))
        nb = band.sum(axis=1)
        yb = np.sort(np.where(band, ty, np.inf), axis=1)
        j_lo = (0.02 * np.maximum(nb - 1, 0)).astype(int)
        j_hi = np.minimum(np.maximum(nb - 1 - j_lo, 0), yb.shape[1] - 1)
        across = np.where(nb >= 5, 0.5 * (yb[rows, j_lo] + yb[rows, j_hi]), 0.0)
        across = np.clip(across, -g.pad_width, g.pad_width)
        return np.where(np.abs(across) > 0.1 * g.pad_width, across, 0.0)

    def test(self, R: np.ndarray, openings: np.ndarray, recentre: bool = False):
        """For rotations R (n, 3, 3) and pad openings (n,): (ok (n,), shift (n,),
        reasons (n,), lateral (n,)).  The hand lies on the approach line through
        the centre, ``shift`` along z_G; with ``recentre``, first moved
        ``lateral`` along y_G over the part its pads reach (:meth:`_across`, at
        the depth the target allows), and tested there."""
        g, p = self.g, self.p
        n = R.shape[0]
        rows = np.arange(n)
        tip, clear, k_out = g.tip_offset, p.collision_clearance, p.collision_outliers
        hx, hy, hz = g.housing
        half_x = (0.5 * openings + g.finger_thickness)[:, None]
        half_y = 0.5 * g.pad_width

        # (b) the housing must stay behind the target
        T = self._in_frames(self.target, R)
        shifts = self._housing_shift(T)
        lateral = np.zeros(n)
        if recentre:
            lateral = self._across(T, shifts, openings)
            if lateral.any():
                T[:, 1] -= lateral[:, None]
                shifts = self._housing_shift(T)
        dy = lateral[:, None] if lateral.any() else None

        # (a) the fingertips stop short of the environment ahead of them
        if self.fine.shape[0]:
            F = self._in_frames(self.fine, R)
            if dy is not None:
                F[:, 1] -= dy
            column = (np.abs(F[:, 0]) <= half_x + clear) & (np.abs(F[:, 1]) <= half_y + clear)
            z = F[:, 2] + self.allowance
            z_ahead = np.sort(np.where(column & (z > -tip), z, np.inf), axis=1)
            count = np.isfinite(z_ahead).sum(axis=1)
            k = np.maximum(k_out, (0.02 * count).astype(int))
            z_block = z_ahead[rows, np.minimum(k, z_ahead.shape[1] - 1)]
            shifts = np.minimum(shifts, np.where(np.isfinite(z_block), z_block - clear - tip, 0.0))
            tip_s = (shifts + tip)[:, None]
            # half the clearance: the blocking point itself sits a full clearance ahead
            in_col = column & (z <= tip_s + 0.5 * clear) & (z >= tip_s - g.finger_length - clear)
            hit_column = in_col.sum(axis=1) > np.maximum(k_out, k)
        else:
            hit_column = np.zeros(n, dtype=bool)
        if self.coarse.shape[0]:
            H = self._in_frames(self.coarse, R)
            if dy is not None:
                H[:, 1] -= dy
            back = (shifts + tip - g.finger_length)[:, None]
            in_h = ((np.abs(H[:, 0]) <= 0.5 * hx + clear) & (np.abs(H[:, 1]) <= 0.5 * hy + clear)
                    & (H[:, 2] + self.allowance <= back + 0.5 * clear) & (H[:, 2] >= back - hz - clear))
            hit_housing = in_h.sum(axis=1) > k_out
        else:
            hit_housing = np.zeros(n, dtype=bool)

        # the target against the fingers, and the pads against the target
        tz = T[:, 2]
        lo, hi = (shifts - tip)[:, None], (shifts + tip)[:, None]
        in_pad_band = (np.abs(T[:, 1]) <= half_y) & (tz >= lo) & (tz <= hi)
        ax = np.abs(T[:, 0])
        in_finger = in_pad_band & (ax >= 0.5 * openings[:, None]) & (ax <= half_x)
        too_narrow = in_finger.sum(axis=1) > 0.03 * T.shape[2] + k_out
        # the target's robust (2nd-98th percentile) depth range in the closing column
        column_t = (np.abs(T[:, 1]) <= half_y) & (ax < 0.5 * openings[:, None])
        zc = np.sort(np.where(column_t, tz, np.inf), axis=1)
        cnt = column_t.sum(axis=1)
        i_lo = (0.02 * np.maximum(cnt - 1, 0)).astype(int)
        i_hi = np.maximum(cnt - 1 - i_lo, 0)
        z_min, z_max = zc[rows, i_lo], zc[rows, np.minimum(i_hi, zc.shape[1] - 1)]
        overlap = np.minimum(hi[:, 0], z_max) - np.maximum(lo[:, 0], z_min)
        reach_ok = (cnt >= 5) & (overlap >= p.min_pad_overlap * np.minimum(g.pad_length, z_max - z_min))

        ok = reach_ok & ~hit_column & ~hit_housing & ~too_narrow
        reasons = np.full(n, "", dtype=object)
        reasons[too_narrow] = "object reaches into the fingers"
        reasons[hit_housing] = "environment in the housing"
        reasons[hit_column] = "environment in the fingers"
        reasons[~reach_ok] = "pads would miss the object (support or housing too close)"
        return ok, shifts, reasons, lateral
