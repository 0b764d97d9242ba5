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
    # adaptive cost weights: J in units of neighbourhood_radius^2, pitch error
    # in units of pitch_tolerance, approach towards the base (0-1), width / opening.
    weight_variance: float = 1.0
    weight_pitch: float = 0.1
    pitch_tolerance: float = np.radians(45.0)
    weight_base: float = 0.5
    weight_width: float = 0.3
    # collision test
    collision_clearance: float = 0.003
    collision_outliers: int = 2
    min_pad_overlap: float = 0.5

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


_ROBUST_SAMPLE = 2048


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
    >>> grasp = est.estimate(target_W, environment_W, X_WB=np.eye(4))
    """

    def __init__(self, params: GraspEstimatorParams | None = None, **overrides):
        params = params or GraspEstimatorParams()
        if overrides:
            params = replace(params, **overrides)
        params.validate()
        self.params = params

    # -- inputs ---------------------------------------------------------------
    def _near_target(self, env: np.ndarray, ell: Ellipsoid):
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
        keep = d2 <= reach * reach
        return np.compress(keep, env, axis=0) - c, np.compress(keep, d2), reach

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
        near, d2, _ = self._near_target(env, ell)
        nbr = self._neighbourhood(near, d2, ell) + ell.center
        t3 = time.perf_counter()
        if p.mode == "paper":
            grasp = self._paper(tgt, ell, nbr, T_WB)
        else:
            grasp = self._adaptive(tgt, near, d2, ell, nbr, T_WB)
        t4 = time.perf_counter()
        grasp.timings = {
            "input": t1 - t0, "fit": t2 - t1, "neighbourhood": t3 - t2,
            "pose": t4 - t3, "total": t4 - t0,
        }
        return grasp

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

    def _axis_widths(self, tgt: np.ndarray, ell: Ellipsoid) -> np.ndarray:
        """Width of the object along the ellipsoid's long, middle and short axes.

        Two estimates, both corrected for sensor noise: the ellipsoid's width
        (a least-squares quadric grows by about sigma^2 / r under noise) and
        the cloud's own 1st-99th percentile extent (which grows by about
        4.7 sigma); the smaller wins, since the algebraic ellipsoid of a box or
        a cylinder overshoots its faces.  sigma is the robust spread of the
        points' radial distances from the fitted surface.
        """
        # order statistics of ~2k points are as good as of all of them, and much cheaper
        stride = max(1, tgt.shape[0] // _ROBUST_SAMPLE)
        local = _local_coordinates(tgt[::stride], ell)
        sigma = _surface_noise(local, ell)
        half = ell.radii
        w_ell = 2.0 * np.sqrt(np.maximum(half**2 - sigma**2, (0.5 * half) ** 2))
        n = local.shape[1]
        k = max(int(0.01 * (n - 1)), 0)
        part = np.partition(local, (k, n - 1 - k), axis=1)
        w_pts = part[:, n - 1 - k] - part[:, k] - 2.0 * sigma
        return np.minimum(w_ell, np.maximum(w_pts, 0.5 * w_ell))

    # -- paper mode -------------------------------------------------------------
    def _paper(self, tgt, ell: Ellipsoid, nbr: np.ndarray, T_WB) -> Grasp:
        p, g = self.params, self.params.gripper
        Rt = ell.R
        x_t, y_t, z_t = Rt[:, 0], Rt[:, 1], Rt[:, 2]
        widths = self._axis_widths(tgt, ell)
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
        grasp = Grasp(make_transform(R, ell.center), float(min(g.max_opening, widths[2] + g.width_margin)),
                      ell, elevation, yaw, J, closing_axis=2, mode="paper", gripper=g)
        grasp.candidates = [replace(grasp)]
        return grasp

    # -- adaptive mode -----------------------------------------------------------
    def _closing_directions(self, tgt, ell: Ellipsoid):
        """Closing directions the gripper can span, with the width along each.

        The ellipsoid's axes, plus directions every ``closing_step`` in each
        plane of two axes: for a can or an apple two semi-axes are nearly equal,
        their eigenvectors are arbitrary, and the useful closing direction
        (horizontal, say) lies between them.  Widths are the support function
        of the ellipsoid whose semi-axes are the cloud-corrected axis widths.
        """
        g = self.params.gripper
        axis_widths = self._axis_widths(tgt, ell)
        steps = max(int(round(np.pi / self.params.closing_step)), 1)
        phi = np.arange(1, steps) * (np.pi / steps)
        dirs_local = [np.eye(3)]
        for i, j in ((0, 1), (0, 2), (1, 2)):
            d = np.zeros((phi.size, 3))
            d[:, i], d[:, j] = np.cos(phi), np.sin(phi)
            dirs_local.append(d)
        dl = np.concatenate(dirs_local)
        widths = 2.0 * np.sqrt(np.sum((dl * (0.5 * axis_widths)) ** 2, axis=1))
        fits = widths + g.width_margin <= g.max_opening
        if not fits.any():
            raise GraspEstimationError(
                f"object too wide for the gripper: smallest width {widths.min():.3g} m "
                f"+ margin {g.width_margin:.3g} m > opening {g.max_opening:.3g} m of {g.name}"
            )
        dl = dl[fits]
        # nearest ellipsoid axis, to report which axis the fingers close across
        nearest = np.argmax(np.abs(dl), axis=1)
        # the approach basis u starts from the ellipsoid axis most nearly normal
        # to the closing direction, so that the sampled approaches turn with the
        # cloud (a world-fixed helper axis would break rotation equivariance)
        k = np.argmin(np.abs(dl) + 1e-9 * np.arange(3), axis=1)
        u = np.eye(3)[k]
        u = _unit(u - np.sum(u * dl, axis=1, keepdims=True) * dl)
        return dl @ ell.R.T, widths[fits], nearest, u @ ell.R.T

    def _adaptive(self, tgt, near, d2, ell: Ellipsoid, nbr: np.ndarray, T_WB) -> Grasp:
        p, g = self.params, self.params.gripper
        closings, widths, nearest_axis, u = self._closing_directions(tgt, ell)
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
        pitch_cost = ((elevation - theta) / p.pitch_tolerance) ** 2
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

        checker = _HandCollisionChecker(near, d2, ell, g, p, opening=float(min(g.max_opening, W.max() + g.width_margin)))
        found: list[Grasp] = []
        reasons: dict[str, int] = {}
        bounds = [0, p.num_candidates + _FIRST_CHUNK_EXTRA]
        while bounds[-1] < len(order):
            bounds.append(bounds[-1] + _CHUNK)
        for start, stop in zip(bounds[:-1], bounds[1:]):
            idx = order[start:stop]
            Ai, Xi = A[idx], X[idx]
            R = np.stack((Xi, _cross_rows(Ai, Xi), Ai), axis=2)  # (n, 3, 3), columns x, y, z
            openings = np.minimum(g.max_opening, W[idx] + g.width_margin)
            ok, shifts, why = checker.test(R, openings)
            for k, j in enumerate(idx):
                if not ok[k]:
                    reasons[why[k]] = reasons.get(why[k], 0) + 1
                    continue
                T = make_transform(R[k], ell.center + shifts[k] * A[j])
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
    """Vectorised test of the open hand against environment points, for a batch
    of grasp orientations about the ellipsoid centre.

    The hand is the union of two boxes in G: the finger column (both fingers
    and the space between them, ``opening/2 + finger_thickness`` either side
    of the closing centre, ``pad_width`` wide, ``finger_length`` deep, ending
    at the fingertips) and the housing behind it.  Counting the space between
    the fingers behind the pads is conservative.  The column is tested against
    at most ``max_fine_points`` environment points near the object and the
    housing against at most ``max_housing_points`` in its reach (even strides
    through them), which keeps the cost flat in the cloud size; the Drake
    validator repeats the test on the full cloud.
    """

    max_fine_points = 1200
    max_housing_points = 800

    def __init__(self, near: np.ndarray, d2: np.ndarray, ell: Ellipsoid, g: GripperSpec,
                 p: GraspEstimatorParams, opening: float):
        """``near``: environment points relative to the ellipsoid centre within the
        hand's reach, ``d2`` their squared distances."""
        self.g, self.p, self.ell = g, p, ell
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

    @staticmethod
    def _in_frames(points: np.ndarray, R: np.ndarray) -> np.ndarray:
        """(m, 3) points (relative to the centre) in each of n frames R (n, 3, 3): (n, 3, m),
        so that each coordinate is a contiguous row."""
        n = R.shape[0]
        big = R.transpose(0, 2, 1).reshape(3 * n, 3)  # rows: x, y, z of each frame; one GEMM
        return (big @ points.T).reshape(n, 3, points.shape[0])

    def test(self, R: np.ndarray, openings: np.ndarray):
        """For rotations R (n, 3, 3) and pad openings (n,): (ok (n,), shift (n,), reasons (n,))."""
        g, p, ell = self.g, self.p, self.ell
        n = R.shape[0]
        tip, clear, k_out = g.tip_offset, p.collision_clearance, p.collision_outliers
        shifts = np.zeros(n)
        hit_column = np.zeros(n, dtype=bool)
        hit_housing = np.zeros(n, dtype=bool)
        half_x = 0.5 * openings + g.finger_thickness + clear
        if self.fine.shape[0]:
            F = self._in_frames(self.fine, R)
            column = (np.abs(F[:, 0]) <= half_x[:, None]) & (np.abs(F[:, 1]) <= 0.5 * g.pad_width + clear)
            z = F[:, 2]
            # what lies ahead of the pads' back edge can be cleared by backing off
            z_ahead = np.where(column & (z > -tip), z, np.inf)
            if z_ahead.shape[1] > k_out:
                z_block = np.partition(z_ahead, k_out, axis=1)[:, k_out]
                shifts = np.minimum(0.0, np.where(np.isfinite(z_block), z_block - clear - tip, 0.0))
            tip_s = (shifts + tip)[:, None]
            in_col = column & (z <= tip_s + clear) & (z >= tip_s - g.finger_length - clear)
            hit_column = in_col.sum(axis=1) > k_out
        if self.coarse.shape[0]:
            H = self._in_frames(self.coarse, R)
            hx, hy, hz = g.housing
            back = (shifts + tip - g.finger_length)[:, None]
            in_h = ((np.abs(H[:, 0]) <= 0.5 * hx + clear) & (np.abs(H[:, 1]) <= 0.5 * hy + clear)
                    & (H[:, 2] <= back + clear) & (H[:, 2] >= back - hz - clear))
            hit_housing = in_h.sum(axis=1) > k_out
        # the pads must still hold the object after backing off
        e_z = ell.half_extent_along(R[:, :, 2])
        overlap = np.minimum(shifts + tip, e_z) - np.maximum(shifts - tip, -e_z)
        reach_ok = overlap >= p.min_pad_overlap * np.minimum(g.pad_length, 2 * e_z)
        ok = reach_ok & ~hit_column & ~hit_housing
        reasons = np.full(n, "", dtype=object)
        reasons[hit_housing] = "environment in the housing"
        reasons[hit_column] = "environment in the fingers"
        reasons[~reach_ok] = "support too close for the pads to reach the object"
        return ok, shifts, reasons
