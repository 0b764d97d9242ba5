"""The ellipsoid grasp estimator (paper Sections 2.3.1-2.3.3) and its adaptive mode.

``GraspEstimator(params).estimate(target, environment, X_WB) -> Grasp``.

Both modes start from :func:`fit_ellipsoid` of the target cloud and the
neighbourhood cloud P_r (environment points within ``neighbourhood_radius``
of the target; approximated here by the target's ellipsoid grown by r, which
is exact for an ellipsoidal target and costs one vectorised pass instead of
a k-d tree).  Both test hands with the project's one hand model
(:mod:`~egrasp_drake.estimation.hand`): no environment point in the hand's
boxes, the hand above the support plane, never from its far side.

``mode="paper"`` does what the paper says, read as ``docs/paper_notes.md`` says:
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
  The grasp centre is the ellipsoid centre, backed off along the approach
  until the hand model passes (the paper checks nothing for collision).

``mode="adaptive"`` (default), see ``docs/algorithm.md``:
  * closing directions: the ellipsoid's axes the gripper can span
    (width + margin <= opening), sweeps in the planes of two axes, and sweeps
    normal to the preferred approaches (the support's normal, a cone's axis);
  * about each, approach directions over 360 degrees and the preferred ones,
    scored by ``J(alpha)`` (normalised), the pitch prior (the Gaussian
    theta(d, h) read as the preferred elevation of the approach below B's
    horizontal), a penalty for approaching towards the arm base, and the
    closing width; an optional approach cone is a hard constraint;
  * candidates are placed in cost order by :class:`_HandPlacer`: the deepest
    depth along the approach at which the hand model passes, the housing
    behind the target, the pads over what they will grip;
  * the best distinct candidates are returned, ranked; where the whole
    object gives none, grasps of parts of it (narrow places of its footprint
    on the support, slabs of its cloud) are looked for the same way.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from egrasp_drake.estimation.cloud import upper_median
from egrasp_drake.estimation.ellipsoid import FIT_METHODS, Ellipsoid, fit_ellipsoid
from egrasp_drake.estimation.errors import GraspEstimationError
from egrasp_drake.estimation.frames import as_rigid_transform, make_transform, to_rigid_transform
from egrasp_drake.estimation.gripper import AG95, GripperSpec
from egrasp_drake.estimation.hand import (
    HandModel,
    SupportFit,
    Surroundings,
    _plane_frame,
    fit_support,
    segment_box_shifts,
)
from egrasp_drake.estimation.validation import grasp_inputs

_ROBUST_SAMPLE = 2048
#: the single view's completed cloud is refitted on an even sample of at least this many points
_REFIT_POINTS = 2048
#: how far (m) the single-view completion may move the ellipsoid centre without a second
#: pass over the environment
_COMPLETION_MARGIN = 0.04

MODES = ("adaptive", "paper")


@dataclass(frozen=True)
class ApproachCone:
    """Approach directions (+z_G, in W) within ``half_angle`` of ``direction``."""

    direction: np.ndarray
    half_angle: float

    def __post_init__(self):
        d = np.asarray(self.direction, dtype=float)
        if d.shape != (3,) or not np.isfinite(d).all() or np.linalg.norm(d) < 1e-9:
            raise ValueError(
                f"ApproachCone direction must be a non-zero 3-vector, got {self.direction!r}"
            )
        if not 0 < self.half_angle <= np.pi:
            raise ValueError(
                f"ApproachCone half_angle must be in (0, pi] rad, got {self.half_angle!r}"
            )
        object.__setattr__(self, "direction", d / np.linalg.norm(d))

    @classmethod
    def from_above(cls, half_angle_deg: float = 60.0) -> ApproachCone:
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
    # a support plane noisier than this is not used to complete a single view
    max_support_noise: float = 0.012
    # adaptive cost weights: J in units of neighbourhood_radius^2, |pitch error|
    # in units of pitch_tolerance, approach towards the base (0-1), width / opening.
    weight_variance: float = 1.0
    weight_pitch: float = 0.1
    pitch_tolerance: float = np.radians(45.0)
    weight_base: float = 0.5
    weight_width: float = 0.1
    # the hand test (hand.HandModel): clearance around the hand's boxes and above the support
    collision_clearance: float = 0.0015
    # a support's normal lies within this of the base's up axis
    max_support_tilt: float = np.radians(60.0)
    min_pad_overlap: float = 0.5
    # adaptive: move the hand along y_G (up to a pad width) to the middle of the
    # target in the pads' depth band before the collision test
    recentre_pads: bool = True
    # adaptive: a grasp of a part, or of an object lower than a pad is long, comes within
    # this of the support's normal
    part_max_tilt: float = np.radians(30.0)
    # near the support, the pads reach at least this far up the object above the fingertips
    min_contact_height: float = 0.003

    def validate(self) -> None:
        """Raise :class:`GraspEstimationError` naming the first parameter out of range."""
        if self.mode not in MODES:
            raise GraspEstimationError(f"unknown mode {self.mode!r}; choose one of {MODES}")
        if not isinstance(self.gripper, GripperSpec):
            raise GraspEstimationError(
                f"gripper must be a GripperSpec, got {type(self.gripper).__name__}"
            )
        if self.approach_cone is not None and not isinstance(self.approach_cone, ApproachCone):
            raise GraspEstimationError(
                f"approach_cone must be an ApproachCone or None, got {self.approach_cone!r}"
            )
        # (name, low, high, low included): every real parameter is finite and in its range
        ranges = {
            "theta0": (-np.pi / 2, np.pi / 2, True),
            "d0": (-10.0, 10.0, True),
            "h0": (-10.0, 10.0, True),
            "sigma_d": (0.0, 10.0, False),
            "sigma_h": (0.0, 10.0, False),
            "neighbourhood_radius": (0.0, 1.0, True),
            "closing_step": (np.radians(1.0), np.pi / 2, True),
            "support_gap": (-0.5, 0.5, True),
            "max_support_gap": (0.0, 2.0, True),
            "max_support_noise": (0.0, 0.1, True),
            "weight_variance": (0.0, 1e3, True),
            "weight_pitch": (0.0, 1e3, True),
            "pitch_tolerance": (0.0, np.pi, False),
            "weight_base": (0.0, 1e3, True),
            "weight_width": (0.0, 1e3, True),
            "collision_clearance": (0.0, 0.05, True),
            "max_support_tilt": (0.0, np.pi / 2, False),
            "min_pad_overlap": (0.0, 1.0, True),
            "part_max_tilt": (0.0, np.pi, True),
            "min_contact_height": (0.0, 0.05, True),
        }
        for key, (lo, hi, closed) in ranges.items():
            v = getattr(self, key)
            ok = (
                isinstance(v, (int, float, np.floating, np.integer))
                and not isinstance(v, bool)
                and np.isfinite(v)
            )
            if not ok or not ((lo <= v if closed else lo < v) and v <= hi):
                raise GraspEstimationError(
                    f"{key} = {v!r} is out of range: expected a finite number in "
                    f"{'[' if closed else '('}{lo:.4g}, {hi:.4g}]"
                )
        for key, lo, hi in (("yaw_samples", 4, 720), ("num_candidates", 1, 100)):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
                raise GraspEstimationError(f"{key} = {v!r} must be an integer in [{lo}, {hi}]")
        if self.fit_method not in FIT_METHODS:
            raise GraspEstimationError(
                f"unknown fit_method {self.fit_method!r}; choose one of {FIT_METHODS}"
            )

    def pitch_angle(self, d: float, h: float) -> float:
        """theta(h, d) of the paper's 2-D Gaussian, radians."""
        return float(
            self.theta0
            * np.exp(
                -((d - self.d0) ** 2) / (2 * self.sigma_d**2)
                - ((h - self.h0) ** 2) / (2 * self.sigma_h**2)
            )
        )


@dataclass
class Grasp:
    """A grasp: the pose of G in W and what it took to find it.

    ``X_WG`` is a pydrake RigidTransform; ``T_WG`` the same pose as a 4x4 array.
    ``pitch`` is the elevation of the approach below the base's horizontal
    (rad, positive: downwards); ``yaw`` the rotation about the closing axis from
    the initial pose (rad); ``cost`` the estimator's score, lower is better.
    ``width`` is the pre-grasp opening (m): how far apart the pads are on the
    approach, which clears the object with the gripper's ``width_margin``
    where the stroke allows; the hand model tested the hand at it.
    ``depth_shift`` is how far the hand backed off along -z_G from the centre
    it was placed on (the ellipsoid's, or a part's) to pass the hand model.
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
    candidates: list[Grasp] = field(default_factory=list)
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
        return np.concatenate(
            (
                [self.score, self.width, g.pad_width, g.tip_offset],
                R.reshape(-1),
                self.T_WG[:3, 3],
                [float(object_id)],
            )
        )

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


def _surface_noise(local: np.ndarray, ell: Ellipsoid) -> float:
    """Robust (MAD) spread of the points' radial distances from the ellipsoid surface, metres.
    ``local`` is (3, N) from :func:`_local_coordinates`."""
    scaled = local / ell.radii[:, None]
    rho = np.sqrt(np.einsum("ij,ij->j", scaled, scaled))
    dist = np.sqrt(np.einsum("ij,ij->j", local, local)) * (1.0 - 1.0 / np.maximum(rho, 1e-9))
    return 1.4826 * upper_median(np.abs(dist - upper_median(dist)))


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
            raise GraspEstimationError(
                f"params = {params!r} must be a GraspEstimatorParams or a GripperSpec"
            )
        params = params or GraspEstimatorParams()
        if overrides:
            params = replace(params, **overrides)
        params.validate()
        self.params = params
        self.hand = HandModel(params.gripper, params.collision_clearance)

    # -- inputs ---------------------------------------------------------------
    def _reach(self, radius: float) -> float:
        """How far from the centre of a target of bounding ``radius`` the hand (or P_r) can
        reach: environment points farther away cannot matter."""
        g = self.params.gripper
        return max(
            g.bounding_radius + radius + g.tip_offset, radius + self.params.neighbourhood_radius
        )

    @staticmethod
    def _near(env: np.ndarray, centre: np.ndarray, reach: float) -> np.ndarray:
        """Every environment point within ``reach`` of ``centre`` (in W; none dropped: the hand
        test is exact)."""
        if env.shape[0] == 0:
            return env
        c = centre
        # |p - c|^2 = |p|^2 - 2 p.c + |c|^2 through BLAS: no (N, 3) temporaries
        d2 = np.square(env) @ np.ones(3) - 2.0 * (env @ c) + c @ c
        return env[d2 <= reach * reach]

    def _neighbourhood(self, near_W: np.ndarray, ell: Ellipsoid) -> np.ndarray:
        """P_r in W: the environment points inside the ellipsoid grown by r."""
        r = self.params.neighbourhood_radius
        if near_W.shape[0] == 0 or r == 0:
            return near_W[:0]
        rel = near_W - ell.center
        d2 = np.square(rel) @ np.ones(3)
        cand = np.compress(d2 <= (ell.radii[0] + r) ** 2, rel, axis=0)
        q = cand @ (ell.R / (ell.radii + r))
        return np.compress(np.square(q) @ np.ones(3) <= 1.0, cand, axis=0) + ell.center

    def estimate(self, target, environment=None, X_WB=None) -> Grasp:
        """Grasp for ``target`` ((N, 3) in W) among ``environment`` ((M, 3) in W or None).

        ``X_WB`` is the arm base pose (4x4 or RigidTransform; identity if None);
        a matrix that is not a rigid transform is refused.  Raises
        :class:`GraspEstimationError` on bad input or when no feasible grasp
        exists (the message says why).
        """
        p = self.params
        t0 = time.perf_counter()
        tgt, env = grasp_inputs(target, environment)
        T_WB = as_rigid_transform(X_WB, "X_WB (the arm base pose)", error=GraspEstimationError)
        t1 = time.perf_counter()
        if p.mode == "paper":
            ell = fit_ellipsoid(tgt, "auto")
            t2 = time.perf_counter()
            # (with the adaptive mode's margin, though no completion follows: both modes fit the
            # support to the same environment)
            near = self._near(env, ell.center, self._reach(ell.radii[0]) + _COMPLETION_MARGIN)
            support = fit_support(near, T_WB[:3, 2], tgt, max_tilt=p.max_support_tilt)
            surroundings = Surroundings.from_cloud(
                near, support=support, clearance=p.collision_clearance
            )
            nbr = self._neighbourhood(near, ell)
            t3 = time.perf_counter()
            grasp = self._paper(tgt, ell, nbr, T_WB, surroundings)
        else:
            # the environment near the target's bounding sphere serves the support fit, and the
            # ellipsoid (fitted once, after the completion) unless it reaches beyond it
            sample = tgt[:: max(1, tgt.shape[0] // _REFIT_POINTS)]
            lo, hi = sample.min(axis=0), sample.max(axis=0)
            centre, radius = 0.5 * (lo + hi), 0.5 * float(np.sqrt((hi - lo) @ (hi - lo)))
            region = self._reach(radius) + _COMPLETION_MARGIN
            near = self._near(env, centre, region)
            support = fit_support(near, T_WB[:3, 2], tgt, max_tilt=p.max_support_tilt)
            seen = tgt
            completed = self._complete_to_support(tgt, support) if p.complete_to_support else None
            if completed is not None:
                tgt = completed
                # (the completed cloud's ellipsoid on an even sample: 2-4k points fit as well as 6k)
                sample = tgt[:: max(1, tgt.shape[0] // _REFIT_POINTS)]
            ell = fit_ellipsoid(sample, p.fit_method)
            t2 = time.perf_counter()
            reach = self._reach(ell.radii[0])
            d_c = ell.center - centre
            if float(np.sqrt(d_c @ d_c)) + reach > region:
                near = self._near(env, ell.center, reach + _COMPLETION_MARGIN)
            surroundings = Surroundings.from_cloud(
                near, support=support, clearance=p.collision_clearance
            )
            nbr = self._neighbourhood(near, ell)
            t3 = time.perf_counter()
            grasp = self._adaptive(tgt, ell, nbr, T_WB, surroundings, observed=seen)
        t4 = time.perf_counter()
        grasp.timings = {
            "input": t1 - t0,
            "fit": t2 - t1,
            "surroundings": t3 - t2,
            "pose": t4 - t3,
            "total": t4 - t0,
        }
        return grasp

    def _complete_to_support(
        self, tgt: np.ndarray, support: SupportFit | None
    ) -> np.ndarray | None:
        """Add the visible points' shadows on the support plane under the target.

        One camera sees an object's top and front, never how far it reaches
        down: a box seen from above is a flat square to the estimator, which
        would then close across its (zero) height, and a box seen from one
        side hides the bottom edge of its far face, which decides how wide it
        is across a tilted closing direction.  Objects rest on something: when
        there is a support plane (:func:`~egrasp_drake.estimation.hand.fit_support`,
        no noisier than ``max_support_noise``) whose height under the target's
        lowest visible point is ``support_gap`` (slightly below, for noise) to
        ``max_support_gap``, the target is extruded to that plane by adding
        the orthogonal projections of (a sample of) its points.
        Returns None when no such support exists.
        """
        p = self.params
        if support is None or support.noise > p.max_support_noise:
            return None
        stride = max(1, tgt.shape[0] // 600)
        sample = tgt[::stride]
        h = support.height(sample)
        k = max(int(0.02 * (h.size - 1)), 0)
        h_low = float(np.partition(h, k)[k])
        if not (p.support_gap <= h_low <= p.max_support_gap):
            return None
        return np.concatenate((tgt, sample - np.outer(h, support.normal)))

    # -- shared pieces ----------------------------------------------------------
    def _base_geometry(self, centre: np.ndarray, T_WB: np.ndarray):
        """d, h of ``centre`` (W) in B, B's up axis and the horizontal base->centre direction, in W."""
        R_WB, p_WB = T_WB[:3, :3], T_WB[:3, 3]
        c_B = R_WB.T @ (centre - p_WB)
        d = float(np.hypot(c_B[0], c_B[1]))
        h = float(c_B[2])
        up_W = R_WB[:, 2]
        out_B = np.array([c_B[0], c_B[1], 0.0])
        out_W = R_WB @ (out_B / d) if d > 1e-9 else np.zeros(3)
        return d, h, up_W, out_W

    def _widths_along(self, tgt: np.ndarray, ell: Ellipsoid, dirs: np.ndarray):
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
        local = _local_coordinates(tgt[::stride], ell)
        sigma = _surface_noise(local, ell)
        # extents along many directions: a 512-point stride is plenty for a 1 % quantile
        proj = (dirs @ ell.R) @ local[:, :: max(1, local.shape[1] // 512)]  # (K, m)
        m = proj.shape[1]
        k = max(int(0.01 * (m - 1)), 0)
        part = np.sort(proj, axis=1)  # a two-kth np.partition is several times slower here
        extent = part[:, m - 1 - k] - part[:, k]
        # the pads open symmetrically about the centre: they must clear the farther side
        about_centre = 2.0 * np.maximum(np.abs(part[:, k]), np.abs(part[:, m - 1 - k]))
        half = ell.half_extent_along(dirs)
        w_ell = 2.0 * np.sqrt(np.maximum(half**2 - sigma**2, (0.5 * half) ** 2))
        width = np.minimum(w_ell, np.maximum(extent - 2.0 * sigma, 0.5 * w_ell))
        # a single view covers only the near side along the line of sight, where the
        # points' extent falls short of the object: the opening also clears the ellipsoid
        clear = np.maximum(np.maximum(about_centre - 2.0 * sigma, extent), 2.0 * half)
        return width, np.maximum(clear, width), sigma

    def _opening(self, width, extent):
        g = self.params.gripper
        return np.minimum(g.max_opening, np.maximum(width, extent) + g.width_margin)

    # -- paper mode -------------------------------------------------------------
    def _paper(
        self, tgt, ell: Ellipsoid, nbr: np.ndarray, T_WB, surroundings: Surroundings
    ) -> Grasp:
        p, g = self.params, self.params.gripper
        Rt = ell.R
        x_t, y_t, z_t = Rt[:, 0], Rt[:, 1], Rt[:, 2]
        widths, _, _ = self._widths_along(tgt, ell, Rt.T)
        if widths[2] + g.width_margin > g.max_opening:
            raise GraspEstimationError(
                f"object too wide for the gripper: short-axis width {widths[2]:.3g} m "
                f"+ margin {g.width_margin:.3g} m > opening {g.max_opening:.3g} m of {g.name} "
                "(paper mode closes across the short axis only)"
            )
        # initial pose: G = C_t turned a quarter about its x axis.
        closing, approach = z_t, -y_t
        d, h, up_W, _ = self._base_geometry(ell.center, T_WB)
        theta = p.pitch_angle(d, h)
        # pitch about the tilt axis (the long axis)
        tilt = x_t
        c, s = np.cos(theta), np.sin(theta)
        approach, closing = (
            c * approach + s * np.cross(tilt, approach),
            c * closing + s * np.cross(tilt, closing),
        )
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
        width, extent, _ = self._widths_along(tgt, ell, closing[None])
        if width[0] + g.width_margin > g.max_opening:
            raise GraspEstimationError(
                f"object too wide for the gripper: width {width[0]:.3g} m along the pitched closing axis "
                f"+ margin {g.width_margin:.3g} m > opening {g.max_opening:.3g} m of {g.name} "
                f"(paper mode: short axis {widths[2]:.3g} m, pitch {np.degrees(theta):.1f} deg)"
            )
        opening = float(self._opening(width, extent)[0])
        # the paper checks nothing for collision; we check its pose with the one hand model,
        # backing off along the approach (from the centre, up to the fingers' length) until free
        Rn, origin, o = R[None], ell.center[None], np.array([opening])
        shift = self.hand.free_shift(
            Rn, origin, o, surroundings, np.zeros(1), np.array([-g.finger_length])
        )[0]
        if not np.isfinite(shift):
            why = (
                "it comes from the support's far side"
                if surroundings.has_plane and approach @ surroundings.normal > 0
                else "the hand meets the support or the environment at every depth up to "
                f"{1e3 * g.finger_length:.0f} mm back from the ellipsoid centre"
            )
            raise GraspEstimationError(
                f"paper mode: the paper's pose is not collision-free ({why}); "
                f"approach {np.round(approach, 3).tolist()}, opening {1e3 * opening:.1f} mm"
            )
        grasp = Grasp(
            make_transform(R, ell.center + shift * approach),
            opening,
            ell,
            elevation,
            yaw,
            J,
            closing_axis=2,
            depth_shift=float(-shift),
            mode="paper",
            gripper=g,
        )
        grasp.candidates = [replace(grasp)]
        return grasp

    # -- adaptive mode -----------------------------------------------------------
    def _preferred_directions(self, T_WB, surroundings: Surroundings) -> list[np.ndarray]:
        """Approach directions (W) the candidates always include where a closing allows:
        straight onto the support (or down B's z without one), and the cone's axis."""
        down = -surroundings.normal if surroundings.has_plane else -T_WB[:3, 2]
        dirs = [down]
        if self.params.approach_cone is not None:
            dirs.append(self.params.approach_cone.direction)
        return dirs

    def _closing_directions(
        self, tgt, ell: Ellipsoid, preferred: list[np.ndarray], part: bool = False
    ):
        """Closing directions the gripper can span, with the width along each.

        The ellipsoid's axes, plus directions every ``closing_step`` in each
        plane of two axes (for a can or an apple two semi-axes are nearly equal,
        their eigenvectors are arbitrary, and the useful closing direction
        lies between them), plus the same sweep in the plane normal to each
        ``preferred`` approach (so that the approach itself is a candidate:
        straight down, or an approach cone's axis).  Returns the directions
        (W), the width and the pre-grasp opening along each (see
        :meth:`_widths_along`; for a ``part``, :meth:`_part_widths`), the
        nearest ellipsoid axis, an approach basis vector u for each, and the
        smallest width seen (all arrays empty when nothing fits).
        """
        g = self.params.gripper
        steps = max(int(round(np.pi / self.params.closing_step)), 1)
        phi = np.arange(1, steps) * (np.pi / steps)
        dirs_local = [np.eye(3)]
        for i, j in ((0, 1), (0, 2), (1, 2)):
            d = np.zeros((phi.size, 3))
            d[:, i], d[:, j] = np.cos(phi), np.sin(phi)
            dirs_local.append(d)
        full = np.concatenate(([0.0], phi))
        for a_W in preferred:
            a = ell.R.T @ a_W
            # start the sweep from the ellipsoid axis most normal to the approach
            e = np.eye(3)[int(np.argmin(np.abs(a)))]
            e1 = _unit(e - (e @ a) * a)
            e2 = _cross_rows(a, e1)
            dirs_local.append(np.outer(np.cos(full), e1) + np.outer(np.sin(full), e2))
        dl = np.concatenate(dirs_local)
        # the sweeps share directions (an axis, a preferred plane's start): keep one of each
        # (a direction and its opposite are the same closing)
        dup = np.triu(np.abs(dl @ dl.T) > np.cos(_SAME_ANGLE), 1).any(axis=0)
        dl = dl[~dup]
        if part:
            widths, extents = self._part_widths(tgt, dl @ ell.R.T)
            sigma = 0.0
            # a part's width is measured on its points: the fingers need the clearance, and
            # the opening keeps what it can of the margin
            fits = widths + 2.0 * self.params.collision_clearance <= g.max_opening
        else:
            widths, extents, sigma = self._widths_along(tgt, ell, dl @ ell.R.T)
            fits = widths + g.width_margin <= g.max_opening
        smallest = float(widths.min())
        dl, widths, extents = dl[fits], widths[fits], extents[fits]
        # nearest ellipsoid axis, to report which axis the fingers close across
        nearest = np.argmax(np.abs(dl), axis=1)
        # the approach basis u starts from the ellipsoid axis most nearly normal
        # to the closing direction, so that the sampled approaches turn with the
        # cloud (a world-fixed helper axis would break rotation equivariance)
        k = np.argmin(np.abs(dl) + 1e-9 * np.arange(3), axis=1)
        u = np.eye(3)[k]
        u = _unit(u - np.sum(u * dl, axis=1, keepdims=True) * dl)
        return (
            dl @ ell.R.T,
            widths,
            self._opening(widths, extents),
            nearest,
            u @ ell.R.T,
            smallest,
            sigma,
        )

    def _footprint_closings(
        self, pts: np.ndarray, centre: np.ndarray, closing: np.ndarray, surroundings: Surroundings
    ):
        """A footprint part's closing directions: every 15 degrees in the support's plane,
        starting across its narrow place; each one's width measured on the points of its strip
        (the pads' width about the closing line through ``centre``), and an approach basis u
        straight onto the support (so the sampled approaches start from it)."""
        g, c = self.params.gripper, self.params.collision_clearance
        n = surroundings.normal
        other = np.cross(n, closing)
        turns = np.radians(np.arange(0.0, 180.0, 15.0))
        dirs = np.outer(np.cos(turns), closing) + np.outer(np.sin(turns), other)
        rel = pts - centre
        along = rel @ dirs.T  # (m, k)
        across = rel @ np.cross(n, dirs).T
        strip = np.abs(across) <= 0.5 * g.pad_width + c
        # the width of what is joined to the centre along the strip: a gap a finger fits in
        # ends it (the hole of a ring, the loop of a handle)
        gap = g.finger_thickness + 2.0 * c
        widths = np.full(len(dirs), np.inf)
        for k in range(len(dirs)):
            a = np.sort(along[strip[:, k], k])
            if a.size < 3:
                continue
            i = int(np.clip(np.searchsorted(a, 0.0), 0, a.size - 1))
            breaks = np.flatnonzero(np.diff(a) > gap)  # a[b] | a[b + 1] is a gap
            left = breaks[breaks < i]
            right = breaks[breaks >= i]
            lo = a[left[-1] + 1] if left.size else a[0]
            hi = a[right[0]] if right.size else a[-1]
            widths[k] = hi - lo
        fits = widths + 2.0 * c <= g.max_opening
        dirs, widths = dirs[fits], widths[fits]
        u = np.broadcast_to(-n, dirs.shape)
        return dirs, widths, self._opening(widths, widths), np.zeros(len(dirs), dtype=int), u

    def _part_widths(self, pts: np.ndarray, dirs: np.ndarray):
        """(width, extent) of a part along ``dirs``: its points' 1st-99th percentile extent for
        both (a part's ellipsoid is a summary of a slab, not of a surface)."""
        sample = pts[:: max(1, pts.shape[0] // 512)]
        proj = np.sort(dirs @ sample.T, axis=1)
        m = proj.shape[1]
        k = max(int(0.01 * (m - 1)), 0)
        extent = proj[:, m - 1 - k] - proj[:, k]
        return extent, extent

    def _candidates(
        self,
        closings,
        widths,
        openings_c,
        nearest_axis,
        u,
        ell: Ellipsoid,
        centre: np.ndarray,
        nbr: np.ndarray,
        T_WB,
        surroundings: Surroundings,
        preferred: list[np.ndarray],
        max_tilt: float | None = None,
    ):
        """Every (closing, approach) candidate about ``centre`` and its cost, cheapest first.

        About each closing direction, ``yaw_samples`` approaches over 360
        degrees, plus each ``preferred`` direction made normal to it.  The
        cost: J (the variance of P_r along the approach, in units of r^2), the
        pitch prior, approaching towards the base, and the width.  Approaches
        from the support's far side and outside the cone are dropped.
        Returns a dict of per-candidate arrays in cost order.
        """
        p, g = self.params, self.params.gripper
        d, h, up_W, out_W = self._base_geometry(centre, T_WB)
        theta = p.pitch_angle(d, h)
        K = int(p.yaw_samples)
        alpha = np.arange(K) * (2 * np.pi / K)
        ca, sa = np.cos(alpha), np.sin(alpha)
        # an orthonormal (u, v) about each closing direction; approach(alpha) = cos u + sin v
        v = _cross_rows(closings, u)
        C = closings.shape[0]
        A = ca[None, :, None] * u[:, None, :] + sa[None, :, None] * v[:, None, :]  # (C, K, 3)
        extra = []
        for a_W in preferred:
            a = a_W[None, :] - (closings @ a_W)[:, None] * closings
            norm = np.linalg.norm(a, axis=1, keepdims=True)
            extra.append(np.where(norm > 1e-6, a / np.maximum(norm, 1e-12), u))
        A = np.concatenate([A] + [e[:, None, :] for e in extra], axis=1)
        Kx = A.shape[1]
        yaw = np.arctan2(np.einsum("ckj,cj->ck", A, v), np.einsum("ckj,cj->ck", A, u)).reshape(-1)
        A = A.reshape(C * Kx, 3)
        X = np.repeat(closings, Kx, axis=0)
        W = np.repeat(widths, Kx)
        O = np.repeat(openings_c, Kx)
        axis_idx = np.repeat(nearest_axis, Kx)

        # J(alpha): variance of P_r along each approach
        if nbr.shape[0] >= 3:
            mean = np.ones(nbr.shape[0]) @ nbr / nbr.shape[0]
            nbr_c = nbr - mean
            cov = nbr_c.T @ nbr_c / nbr_c.shape[0]
            # in units of r^2, so that J keeps its physical meaning (how deep the
            # surroundings reach along the approach) whatever their shape
            J = np.einsum("ij,jk,ik->i", A, cov, A) / max(p.neighbourhood_radius, 1e-3) ** 2
            if not surroundings.has_plane:
                # J does not tell an approach from its opposite; without a support to rule
                # out its far side, the gripper should come from the side P_r is not on
                J = J + ((A @ (mean - ell.center)) < 0)
        else:
            J = np.zeros(len(A))
        elevation = np.arcsin(np.clip(-(A @ up_W), -1.0, 1.0))
        # linear, not quadratic: a steady pull towards the preferred elevation that
        # J (a table's normal, clutter) can override, and small width differences cannot
        pitch_cost = np.abs(elevation - theta) / p.pitch_tolerance
        # approaching towards the base puts the wrist beyond the object
        base_cost = np.maximum(0.0, -(A @ out_W))
        cost = (
            p.weight_variance * J
            + p.weight_pitch * pitch_cost
            + p.weight_base * base_cost
            + p.weight_width * W / g.max_opening
        )
        admissible = np.ones(len(A), dtype=bool)
        if surroundings.has_plane:
            admissible &= A @ surroundings.normal <= 1e-9  # never from the support's far side
        if max_tilt is not None:
            admissible &= A @ preferred[0] >= np.cos(max_tilt) - 1e-12
        closest = np.inf
        if p.approach_cone is not None:
            if admissible.any():
                closest = float(
                    np.arccos(np.clip(A[admissible] @ p.approach_cone.direction, -1, 1)).min()
                )
            admissible &= p.approach_cone.admits(A)
        order = np.flatnonzero(admissible)[np.argsort(cost[admissible], kind="stable")]
        return {
            "A": A[order],
            "X": X[order],
            "W": W[order],
            "O": O[order],
            "axis": axis_idx[order],
            "yaw": yaw[order],
            "elevation": elevation[order],
            "cost": cost[order],
            "C": np.broadcast_to(centre, (order.size, 3)),
            "closest": closest,
        }

    def _place(
        self,
        cand: dict,
        tgt: np.ndarray,
        ell: Ellipsoid,
        surroundings: Surroundings,
        found: list,
        reasons: dict,
        max_chunks: int | None = None,
        part: bool = False,
        noise: float = 0.0,
        observed: np.ndarray | None = None,
    ) -> None:
        """Test ``cand`` in cost order with the hand model; append distinct free grasps to ``found``
        (up to ``num_candidates``) and count the reasons of the rejected ones."""
        p, g = self.params, self.params.gripper
        placer = _HandPlacer(
            self.hand, surroundings, tgt, p, part=part, noise=noise, observed=observed
        )
        n = len(cand["A"])
        bounds = [0, p.num_candidates + _FIRST_CHUNK_EXTRA]
        while bounds[-1] < n:
            bounds.append(bounds[-1] + _CHUNK)
        for k_chunk, (start, stop) in enumerate(zip(bounds[:-1], bounds[1:])):
            if (
                len(found) >= p.num_candidates
                or start >= n
                or (max_chunks and k_chunk >= max_chunks)
            ):
                break
            sl = slice(start, min(stop, n))
            Ai, Xi, Ci = cand["A"][sl], cand["X"][sl], cand["C"][sl]
            R = np.stack((Xi, _cross_rows(Ai, Xi), Ai), axis=2)  # (n, 3, 3), columns x, y, z
            # the approach line through the centre can pass beside the part the pads
            # reach (a tilted hand over a bottle's neck): recentre moves the hand over it
            ok, positions, why, openings = placer.place(
                R, cand["O"][sl], Ci, recentre=p.recentre_pads
            )
            for w in why[~ok]:
                reasons[w] = reasons.get(w, 0) + 1
            free = np.flatnonzero(ok)
            if free.size == 0:
                continue
            # each free hand against the better ones: those found before, and this chunk's
            T_found = np.array([f.T_WG for f in found]).reshape(-1, 4, 4)
            same_found = _same_grasps(
                positions[free], R[free], T_found[:, :3, 3], T_found[:, :3, :3]
            ).any(axis=1)
            same_here = _same_grasps(positions[free], R[free], positions[free], R[free])
            kept: list[int] = []
            for i, k in enumerate(free.tolist()):
                if same_found[i] or same_here[i, kept].any():
                    reasons["same as a better candidate"] = (
                        reasons.get("same as a better candidate", 0) + 1
                    )
                    continue
                kept.append(i)
                j = start + k
                T = make_transform(R[k], positions[k])
                found.append(
                    Grasp(
                        T,
                        float(openings[k]),
                        ell,
                        float(cand["elevation"][j]),
                        float(cand["yaw"][j]),
                        float(cand["cost"][j]),
                        closing_axis=int(cand["axis"][j]),
                        depth_shift=float(-(positions[k] - Ci[k]) @ Ai[k]),
                        mode="adaptive",
                        gripper=g,
                    )
                )
                if len(found) >= p.num_candidates:
                    break

    def _adaptive(
        self,
        tgt,
        ell: Ellipsoid,
        nbr: np.ndarray,
        T_WB,
        surroundings: Surroundings,
        observed: np.ndarray | None = None,
    ) -> Grasp:
        p, g = self.params, self.params.gripper
        preferred = self._preferred_directions(T_WB, surroundings)
        found: list[Grasp] = []
        reasons: dict[str, int] = {}
        closings, widths, openings_c, nearest_axis, u, smallest, sigma = self._closing_directions(
            tgt, ell, preferred
        )
        n_tried, closest = 0, np.inf
        whole = ""
        if closings.shape[0]:
            # a low object (lower than a pad is long: a pen, a phone, scissors) is held with the
            # pads across its height, closing parallel to its support: a tilted hand would pinch
            # it above its middle, where the fingertips cannot reach lower than the clearance
            # (both fingertips as low: the closing direction parallel to the support, within 3 deg)
            low = False
            if surroundings.has_plane:
                h = surroundings.height(tgt[:: max(1, tgt.shape[0] // 512)])
                low = (
                    float(np.partition(h, int(0.98 * (h.size - 1)))[int(0.98 * (h.size - 1))])
                    < g.pad_length
                )
            if low:
                level = np.abs(closings @ surroundings.normal) <= np.sin(np.radians(3.0))
                if level.any():
                    closings, widths, openings_c, nearest_axis, u = (
                        closings[level],
                        widths[level],
                        openings_c[level],
                        nearest_axis[level],
                        u[level],
                    )
            cand = self._candidates(
                closings,
                widths,
                openings_c,
                nearest_axis,
                u,
                ell,
                ell.center,
                nbr,
                T_WB,
                surroundings,
                preferred,
                max_tilt=p.part_max_tilt if low else None,
            )
            n_tried, closest = len(cand["A"]), cand["closest"]
            # the noise on the target: the larger of the support's sigma and the points' spread
            # about the ellipsoid (which also holds the ellipsoid's misfit: the whole-object check
            # in the placement is a veto of gross errors, not a fine one)
            noise = max(surroundings.noise, sigma)
            self._place(
                cand, tgt, ell, surroundings, found, reasons, noise=noise, observed=observed
            )
        else:
            whole = (
                f"object too wide for the gripper: smallest width {smallest:.3g} m + margin "
                f"{g.width_margin:.3g} m > opening {g.max_opening:.3g} m of {g.name}"
            )
        n_parts = 0
        spacing = _spacing(tgt) if not found else 0.0
        if not found and spacing > 0.5 * g.pad_width:
            whole += ("; " if whole else "") + (
                f"the target cloud is too sparse to look for a part to hold (points {1e3 * spacing:.0f} mm "
                f"apart; a part needs them closer than half a pad, {0.5e3 * g.pad_width:.0f} mm)"
            )
        elif not found and not surroundings.has_plane:
            whole += ("; " if whole else "") + (
                "no support plane was found under it, so no part of it is looked for (a part's "
                "grasp relies on the object being solid down to its support)"
            )
        elif not found:
            # no grasp of the whole: one of a part the gripper can hold (a handle, a rim, a grip,
            # a flat object's edge), approached within part_max_tilt of the support's normal (a
            # tilted hand on a part holds it by an edge); first where the object's footprint on
            # its support is narrow, then on slabs of the cloud
            sources = [
                list(_footprint_parts(tgt, surroundings, g, spacing, p.collision_clearance)),
                list(_parts(tgt, min_points=max(20, tgt.shape[0] // 40))),
            ]
            for parts in sources:
                cands = []
                for part_centre, part_ell, part_pts, closing in parts:
                    n_parts += 1
                    if closing is None:
                        pc, pw, po, pn, pu, _, _ = self._closing_directions(
                            part_pts, part_ell, preferred, part=True
                        )
                    else:
                        pc, pw, po, pn, pu = self._footprint_closings(
                            part_pts, part_centre, closing, surroundings
                        )
                    if pc.shape[0]:
                        cands.append(
                            self._candidates(
                                pc,
                                pw,
                                po,
                                pn,
                                pu,
                                ell,
                                part_centre,
                                nbr,
                                T_WB,
                                surroundings,
                                preferred,
                                max_tilt=p.part_max_tilt,
                            )
                        )
                if not cands:
                    continue
                cand = _merge_candidates(cands)
                n_tried += len(cand["A"])
                closest = min(closest, cand["closest"])
                self._place(
                    cand,
                    tgt,
                    ell,
                    surroundings,
                    found,
                    reasons,
                    max_chunks=8,
                    part=True,
                    noise=spacing,
                    observed=observed,
                )
                if found:
                    break
            found.sort(key=lambda gr: gr.cost)
        if not found:
            if p.approach_cone is not None and n_tried == 0 and np.isfinite(closest):
                raise GraspEstimationError(
                    (whole + "; " if whole else "")
                    + f"no candidate within the approach cone ({np.degrees(p.approach_cone.half_angle):.1f} deg "
                    f"about {np.round(p.approach_cone.direction, 3).tolist()}): the closest feasible approach "
                    f"is {np.degrees(closest):.1f} deg away"
                    + (
                        " (approaches from below the support are not feasible)"
                        if surroundings.has_plane
                        else ""
                    )
                )
            detail = ", ".join(
                f"{k}: {v}" for k, v in sorted(reasons.items(), key=lambda kv: -kv[1])
            )
            raise GraspEstimationError(
                (whole + "; and " if whole else "")
                + f"no collision-free grasp of {'the object or of any' if not whole else 'any'} of its "
                f"{n_parts} parts among {n_tried} candidates ({detail or 'none fits the stroke'}); "
                f"{surroundings.points.shape[0]} obstacle points near the target"
                + ("" if surroundings.has_plane else ", no support plane found")
            )
        best = replace(found[0])
        best.candidates = found
        return best


_FIRST_CHUNK_EXTRA = 3
_CHUNK = 32
#: two candidates closer than this in position (m) and in angle (rad) are the same grasp
_SAME_POSITION = 0.005
_SAME_ANGLE = np.radians(5.0)


def _same_grasp(T1: np.ndarray, T2: np.ndarray) -> bool:
    """True when two grasps are within 5 mm and 5 degrees (a parallel hand turned half a
    turn about its approach is the same hand)."""
    return bool(
        _same_grasps(T1[None, :3, 3], T1[None, :3, :3], T2[None, :3, 3], T2[None, :3, :3])[0, 0]
    )


def _same_grasps(p_a: np.ndarray, R_a: np.ndarray, p_b: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """(a, b): which hands (positions (a, 3), rotations (a, 3, 3)) are the same grasp
    (:func:`_same_grasp`) as which of (b, 3), (b, 3, 3)."""
    if p_a.shape[0] == 0 or p_b.shape[0] == 0:
        return np.zeros((p_a.shape[0], p_b.shape[0]), dtype=bool)
    d = p_a[:, None, :] - p_b[None, :, :]
    near = np.einsum("abi,abi->ab", d, d) < _SAME_POSITION**2
    # column by column: the trace of R_a^T R_b, and that of diag(-1, -1, 1) R_a^T R_b
    cols = np.einsum("aik,bik->abk", R_a, R_b)
    cos_direct = 0.5 * (cols.sum(axis=2) - 1.0)
    cos_flip = 0.5 * (cols[:, :, 2] - cols[:, :, 0] - cols[:, :, 1] - 1.0)
    return near & (np.maximum(cos_direct, cos_flip) > np.cos(_SAME_ANGLE))


def _spacing(points: np.ndarray, sample: int = 600) -> float:
    """The typical distance (m) between neighbouring points of a cloud: the median nearest-
    neighbour distance in an even sample, scaled back to the whole cloud."""
    from scipy.spatial import cKDTree

    stride = max(1, points.shape[0] // sample)
    sub = points[::stride]
    d, _ = cKDTree(sub).query(sub, k=2)
    return float(np.median(d[:, 1]) / np.sqrt(stride))


def _merge_candidates(cands: list[dict]) -> dict:
    """One candidate set from several, cheapest first."""
    keys = [k for k in cands[0] if k != "closest"]
    out = {k: np.concatenate([c[k] for c in cands]) for k in keys}
    order = np.argsort(out["cost"], kind="stable")
    out = {k: v[order] for k, v in out.items()}
    out["closest"] = min(c["closest"] for c in cands)
    return out


def _footprint_parts(
    points: np.ndarray,
    support,
    g: GripperSpec,
    spacing: float,
    clearance: float,
    cell: float = 0.002,
    max_parts: int = 32,
):
    """Narrow places of the target's footprint on its support: where a gripper can close
    across the object from above (a handle, a grip, a rim, the width of a flat object).

    The points above the support are rasterised on the plane (``cell`` m), gaps of the
    points' ``spacing`` closed, and the distance of each footprint cell to the outside
    computed (a Euclidean distance transform): along the footprint's ridges it is half the
    object's local width, and the nearest outside cell gives the direction across it.
    Ridge cells narrow enough for the stroke (with the margin) are spread over 1 cm blocks
    (at most ``max_parts``).  Yields (centre, None, local points, closing direction) for each:
    the centre at half the height of the object there.
    """
    from scipy import ndimage

    n, offset = support.normal, support.offset
    frame = _plane_frame(n)
    h = points @ n + offset
    above = h > -0.005
    uv = points[above] @ frame
    h = np.maximum(h[above], 0.0)
    if uv.shape[0] < 10:
        return
    border = 3
    ij = np.floor(uv / cell).astype(np.int64)
    lo = ij.min(axis=0) - border
    ij -= lo
    shape = tuple(ij.max(axis=0) + border + 1)
    if shape[0] * shape[1] > 250_000:  # > 1 m x 1 m at 2 mm: not an object to hold by a part
        return
    occ = np.zeros(shape, dtype=bool)
    occ[ij[:, 0], ij[:, 1]] = True
    top = np.zeros(shape)
    np.maximum.at(top, (ij[:, 0], ij[:, 1]), h)
    # gaps between the points (a random sample leaves holes of a few times its spacing)
    close = max(2, int(np.ceil(3.0 * spacing / cell)))
    occ = ndimage.binary_closing(
        occ, structure=np.ones((3, 3), bool), iterations=close, border_value=0
    )
    dist, (ni, nj) = ndimage.distance_transform_edt(occ, return_indices=True)
    half = dist * cell
    ridge = (
        (dist >= ndimage.maximum_filter(dist, size=3) - 1e-9)
        & (half >= 2 * cell)
        & (2 * half + 2 * clearance <= g.max_opening)
    )
    ci, cj = np.nonzero(ridge)
    if ci.size == 0:
        return
    # one ridge cell per 1 cm block, the narrowest there
    block = np.maximum(1, int(round(0.01 / cell)))
    key = (ci // block) * (shape[1] // block + 1) + (cj // block)
    order = np.lexsort((half[ci, cj], key))
    first = order[np.r_[True, key[order][1:] != key[order][:-1]]]
    if first.size > max_parts:
        first = first[np.linspace(0, first.size - 1, max_parts).astype(int)]
    tall = ndimage.maximum_filter(top, size=5)
    for k in first:
        i, j = ci[k], cj[k]
        across = np.array([ni[i, j] - i, nj[i, j] - j], dtype=float)
        if not across.any():
            continue
        across /= np.linalg.norm(across)
        uv_c = (np.array([i, j]) + lo + 0.5) * cell
        centre = frame @ uv_c + (0.5 * tall[i, j] - offset) * n
        closing = frame @ across
        near = np.sum((points - centre) ** 2, axis=1) <= (0.5 * g.max_opening + g.pad_width) ** 2
        if near.sum() < 5:
            continue
        yield centre, None, points[near], closing


def _parts(points: np.ndarray, depth: int = 3, min_points: int = 20):
    """Parts of a cloud for grasps where the whole gives none: a binary tree of halves, each
    split at its centroid across its longest principal axis, to ``depth`` levels (2 + 4 + 8
    parts).  Yields (ellipsoid, points) for each part, the covariance ("pca") ellipsoid
    centred on its points' robust bounding box, larger parts first."""
    level = [points]
    for _ in range(depth):
        nxt = []
        for pts in level:
            if pts.shape[0] < 2 * min_points:
                continue
            mean = pts.mean(axis=0)
            c = pts - mean
            _, vecs = np.linalg.eigh(c.T @ c)
            proj = c @ vecs[:, 2]
            for half in (pts[proj <= 0], pts[proj > 0]):
                if half.shape[0] >= min_points:
                    nxt.append(half)
        for pts in nxt:
            ell = fit_ellipsoid(pts, "pca")
            local = (pts - ell.center) @ ell.R
            lo, hi = np.percentile(local, [1, 99], axis=0)
            centre = ell.center + ell.R @ (0.5 * (lo + hi))
            yield centre, Ellipsoid(centre, ell.radii, ell.R, "part"), pts, None
        level = nxt


class _HandPlacer:
    """Places the open hand of :class:`HandModel` on approach lines through given centres.

    For each orientation and opening:

    1. with ``recentre``, the hand moves along y_G over the part its pads
       reach (:meth:`_across`); for a ``part``, also along x_G to the middle
       of what of the target lies in the fingers' sweep (the target's points
       and the solid below them, :meth:`HandModel.sweep_extent`), whose
       width, with the margin, the opening then clears;
    2. it takes the deepest depth along z_G at which it passes the hand
       model's contract (no obstacle in its boxes, clear of the support
       plane), no deeper than where its housing meets the target, and deep
       enough that the pads cover ``min_pad_overlap`` of the target's depth in
       the closing column;
    3. at that depth the opening is checked against the sweep again (widened
       and placed again where it must be): wider than the stroke, the
       fingers would be inside the object, and the hand is rejected.

    The target (not the environment: it is what the hand will touch) is
    tested on at most ``max_target_points`` points, through robust order
    statistics; the environment on every obstacle.
    """

    max_target_points = 600
    max_part_points = 2400

    def __init__(
        self,
        hand: HandModel,
        surroundings: Surroundings,
        target: np.ndarray,
        p: GraspEstimatorParams,
        part: bool = False,
        noise: float = 0.0,
        observed: np.ndarray | None = None,
    ):
        self.hand, self.g, self.p, self.surroundings = hand, hand.gripper, p, surroundings
        self.part = part
        # the points the camera saw (not the single view's completion): how high the object
        # really stands where the pads close, above its support
        self.observed = None
        if observed is not None and surroundings.has_plane:
            # (a median of a few dozen noisy points is not enough: a denser sample)
            self.observed = observed[:: max(1, -(-observed.shape[0] // self.max_part_points))]
            self.observed_height = surroundings.height(self.observed)
        # the whole object: its points scatter about its surface by ``noise`` (its extremes lie
        # beyond it); a part: ``noise`` is the points' spacing, and the rest of the object beside
        # the part must stay out of the fingers even between the points seen of it
        self.noise = -0.5 * float(noise) if part else float(noise)
        # a part is judged against the rest of the object: on a denser sample, whose spacing
        # (not the cloud's) the sweep is widened by
        cap = self.max_part_points if part else self.max_target_points
        stride = max(1, -(-target.shape[0] // cap))
        self.grow = 0.5 * float(noise) * np.sqrt(stride) if part else 0.0
        self.target = target[::stride]
        # the target rests on the support too: it is solid below what is seen of it
        self.target_columns = (
            np.maximum(surroundings.height(self.target), 0.0)
            if surroundings.has_plane
            else np.zeros(self.target.shape[0])
        )

    def _housing_shift(self, T: np.ndarray, D: np.ndarray, widen: float = 0.0) -> np.ndarray:
        """How far back (<= 0, along z_G) the hand must stay for its housing (``widen`` wider
        either side along y_G) to clear the target (its points T (n, 3, m), local, and the
        columns below them along D (n, 3))."""
        g = self.g
        hx, hy = 0.5 * g.housing[0], 0.5 * g.housing[1] + widen
        top = g.tip_offset - g.finger_length
        lo, _ = segment_box_shifts(
            T.transpose(1, 0, 2),
            D.T[:, :, None],
            self.target_columns,
            (-hx, hx),
            (-hy, hy),
            (top - g.housing[2], top),
            self.p.collision_clearance,
        )
        return np.minimum(0.0, lo.min(axis=1) - 1e-7)

    def _across(self, T: np.ndarray, shifts: np.ndarray, openings: np.ndarray) -> np.ndarray:
        """Where along y_G to move each hand so its pads sit across what they will
        grip: the middle (2nd-98th percentile) of the target between the fingers
        in the pads' depth band, within two pad widths either side; limited to a
        pad width, and 0 for moves under a tenth of it."""
        g = self.g
        n = T.shape[0]
        rows = np.arange(n)
        tz, ty = T[:, 2], T[:, 1]
        band = (
            (tz >= (shifts - g.tip_offset)[:, None])
            & (tz <= (shifts + g.tip_offset)[:, None])
            & (np.abs(T[:, 0]) < 0.5 * openings[:, None])
            & (np.abs(ty) <= 2.5 * g.pad_width)
        )
        nb = band.sum(axis=1)
        yb = np.sort(np.where(band, ty, np.inf), axis=1)
        j_lo = (0.02 * np.maximum(nb - 1, 0)).astype(int)
        j_hi = np.minimum(np.maximum(nb - 1 - j_lo, 0), yb.shape[1] - 1)
        across = np.where(nb >= 5, 0.5 * (yb[rows, j_lo] + yb[rows, j_hi]), 0.0)
        across = np.clip(across, -g.pad_width, g.pad_width)
        return np.where(np.abs(across) > 0.1 * g.pad_width, across, 0.0)

    def place(
        self, R: np.ndarray, openings: np.ndarray, centres: np.ndarray, recentre: bool = False
    ):
        """For rotations R (n, 3, 3), pad openings (n,) and centres (n, 3) the approach lines
        pass through: (ok (n,), origins (n, 3), reasons (n,), openings (n,)): where each
        hand's G sits, and the opening, widened where the target needs it."""
        g, p, hand, surr = self.g, self.p, self.hand, self.surroundings
        n = R.shape[0]
        rows = np.arange(n)
        tip = g.tip_offset
        half_y = 0.5 * g.pad_width
        openings = openings.copy()
        D = hand._down(R, surr)

        # 1. the hand over what it will grip, at the depth its housing allows (the housing
        # tested a pad width wider along y_G, so that the move along y_G below keeps it clear)
        T = hand.local(R, centres, self.target)
        widen = g.pad_width if recentre else 0.0
        s_hi = self._housing_shift(T, D, widen)
        offset = np.zeros((n, 3))
        if recentre:
            offset[:, 1] = self._across(T, s_hi, openings)
            T[:, 1] -= offset[:, 1:2]
        if self.part:
            # a part's centre is a summary of a slab of the cloud: centre the pads on the run of
            # the part they reach (not for the whole object, where a single view's missing far
            # side would pull the hand towards the camera)
            x_lo, x_hi = hand.sweep_run(T, D, self.target_columns, s_hi, grow=self.grow)
            mid = np.where(np.isfinite(x_lo), 0.5 * (x_lo + x_hi), 0.0)
            offset[:, 0] = np.where(np.abs(mid) > 1e-3, mid, 0.0)
            T[:, 0] -= offset[:, 0:1]
            openings = np.maximum(
                openings, np.where(np.isfinite(x_lo), x_hi - x_lo + g.width_margin, 0.0)
            )
            openings = np.minimum(openings, g.max_opening)
            s_hi = self._housing_shift(T, D, widen)
        origins = centres + (R @ offset[:, :, None])[:, :, 0]

        # the target's robust (2nd-98th percentile) depth range in the closing column
        tz = T[:, 2]
        column_t = (np.abs(T[:, 1]) <= half_y) & (np.abs(T[:, 0]) < 0.5 * openings[:, None])
        zc = np.sort(np.where(column_t, tz, np.inf), axis=1)
        cnt = column_t.sum(axis=1)
        i_lo = (0.02 * np.maximum(cnt - 1, 0)).astype(int)
        i_hi = np.maximum(cnt - 1 - i_lo, 0)
        seen = cnt >= 5
        z_min = np.where(seen, zc[rows, i_lo], 0.0)
        z_max = np.where(seen, zc[rows, np.minimum(i_hi, zc.shape[1] - 1)], 0.0)
        bite = p.min_pad_overlap * np.minimum(g.pad_length, z_max - z_min)
        # deep enough that the pads reach ``bite`` into the target's depth range
        s_lo = np.where(seen, z_min + bite - tip, np.inf)

        # 2. the deepest free depth: the support as a half-space, then every obstacle
        s_top = np.minimum(s_hi, hand.plane_limit(R, origins, openings, surr))
        shifts = hand.free_shift(R, origins, openings, surr, s_top, s_lo, plane=False)

        # 3. what of the target lies in the fingers' sweep at that depth.  A part: the fingers
        # must find room beside it (the far side of a ring or of a handle's loop, beyond a
        # finger, is not in the way); the whole object: the opening clears all of the sweep
        # (less the noise)
        def needed(idx):
            at = np.where(np.isfinite(shifts[idx]), shifts[idx], s_hi[idx])
            if self.part:
                return hand.finger_gap(
                    T[idx], D[idx], self.target_columns, at, openings[idx], grow=self.grow
                )
            x_lo, x_hi = hand.sweep_extent(T[idx], D[idx], self.target_columns, at)
            half = np.fmax(np.abs(x_lo), np.abs(x_hi)) - self.noise
            # the margin is what the opening should leave; the fingers need only the clearance
            need = np.where(np.isfinite(half), 2.0 * half + g.width_margin, 0.0)
            return np.where(
                need - g.width_margin + 2.0 * p.collision_clearance <= g.max_opening,
                np.minimum(need, g.max_opening),
                np.nan,
            )

        # the whole object: where its opening was clamped to the stroke (elsewhere the opening
        # already clears the points, see _widths_along)
        check = rows if self.part else np.flatnonzero(openings >= g.max_opening - 1e-9)
        need = np.zeros(n)
        need[check] = needed(check)
        redo = np.flatnonzero(np.isfinite(need) & (need > openings + 1e-9))
        if redo.size:
            openings[redo] = need[redo]
            s_top[redo] = np.minimum(
                s_hi[redo], hand.plane_limit(R[redo], origins[redo], openings[redo], surr)
            )
            shifts[redo] = hand.free_shift(
                R[redo], origins[redo], openings[redo], surr, s_top[redo], s_lo[redo], plane=False
            )
            need[redo] = needed(redo)
        too_narrow = ~np.isfinite(need) | (need > openings + 1e-9)
        placed = np.isfinite(shifts)
        shifts = np.where(placed, shifts, 0.0)
        lo, hi = shifts - tip, shifts + tip
        overlap = np.minimum(hi, z_max) - np.maximum(lo, z_min)
        reach_ok = (cnt >= 5) & (overlap >= bite - 1e-9)

        # near the support, the pads must reach up the object by min_contact_height (3 mm): a scissors'
        # 2.5 mm blade above fingertips 1.5 mm over the table gives them 1 mm to squeeze
        thin = np.zeros(n, dtype=bool)
        if self.observed is not None and p.min_contact_height > 0:
            tips = origins + (shifts + tip)[:, None] * R[:, :, 2]
            tip_h = surr.height(tips)
            near = placed & (tip_h < g.pad_length) & (R[:, :, 2] @ surr.normal < -0.5)
            if near.any():
                Q = hand.local(R[near], tips[near], self.observed)
                col = (np.abs(Q[:, 0]) < 0.5 * openings[near][:, None]) & (
                    np.abs(Q[:, 1]) <= half_y
                )
                cnt_o = col.sum(axis=1)
                # the median height of what is seen between the pads: its top, as noise is symmetric
                # (side walls seen pull it down: a low object is then judged thinner, not thicker)
                hs = np.sort(np.where(col, self.observed_height[None, :], np.inf), axis=1)
                med = hs[np.arange(hs.shape[0]), np.maximum(cnt_o - 1, 0) // 2]
                # (and too little seen between the pads to tell is too thin too)
                thin[near] = (cnt_o < 5) | (med - tip_h[near] < p.min_contact_height)
        ok = placed & reach_ok & ~too_narrow & ~thin
        reasons = np.full(n, "", dtype=object)
        reasons[thin] = (
            "too thin where the pads close (they would touch less than min_contact_height of it)"
        )
        reasons[too_narrow] = "object wider than the stroke in the fingers' sweep"
        reasons[~reach_ok] = "pads would miss the object"
        reasons[~placed & (s_top >= s_lo)] = (
            "environment in the hand at every depth the pads reach the object"
        )
        reasons[~placed & (s_top < s_lo)] = (
            "pads would miss the object (support or housing too close)"
        )
        reasons[cnt < 5] = "nothing between the pads"
        return ok, origins + shifts[:, None] * R[:, :, 2], reasons, openings
