"""The ellipsoid grasp estimator: ``GraspEstimator(params).estimate(target, environment, X_WB)
-> Grasp``, a short coordinator of the modules that hold each step.

Both modes start from :func:`~egrasp_drake.estimation.ellipsoid.fit_ellipsoid` of the target
cloud and the neighbourhood cloud P_r (environment points within ``neighbourhood_radius`` of the
target; approximated here by the target's ellipsoid grown by r, which is exact for an
ellipsoidal target and costs one vectorised pass instead of a k-d tree).  Both test hands with
the project's one hand model (:mod:`~egrasp_drake.estimation.hand`): no environment point in the
hand's boxes, the hand above the support plane, never from its far side.

* ``mode="paper"``: the paper's three steps, one function each, in
  :mod:`~egrasp_drake.estimation.paper`;
* ``mode="adaptive"`` (default): :mod:`~egrasp_drake.estimation.adaptive` (candidates and their
  costs) and :mod:`~egrasp_drake.estimation.placement` (the hand placed on each);
* what is returned and asked: :mod:`~egrasp_drake.estimation.grasp_types` (``Grasp``,
  ``ApproachCone``); the parameters: :mod:`~egrasp_drake.estimation.params`; what is measured of
  the target: :mod:`~egrasp_drake.estimation.shape`.

``docs/algorithm.md`` maps the paper's sections to these functions.
"""

from __future__ import annotations

import inspect
import time
from dataclasses import replace

import numpy as np

from egrasp_drake.estimation import kernels
from egrasp_drake.estimation.adaptive import AdaptivePlanner
from egrasp_drake.estimation.completion import mirror_hidden_back
from egrasp_drake.estimation.ellipsoid import Ellipsoid, fit_ellipsoid
from egrasp_drake.estimation.errors import GraspEstimationError
from egrasp_drake.estimation.frames import as_rigid_transform
from egrasp_drake.estimation.grasp_types import ApproachCone, Grasp
from egrasp_drake.estimation.gripper import GripperSpec
from egrasp_drake.estimation.hand import HandModel, SupportFit, Surroundings, fit_support
from egrasp_drake.estimation.paper import paper_grasp
from egrasp_drake.estimation.params import MODES, GraspEstimatorParams
from egrasp_drake.estimation.validation import grasp_inputs

# (the public names of the estimator, whose pieces live in the modules above)
__all__ = [
    "MODES",
    "ApproachCone",
    "Grasp",
    "GraspEstimator",
    "GraspEstimatorParams",
    "view_argument",
]

#: the single view's completed cloud is refitted on an even sample of at least this many points
_REFIT_POINTS = 2048
#: how far (m) the single-view completion may move the ellipsoid centre without a second
#: pass over the environment
_COMPLETION_MARGIN = 0.04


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
        self._planner = AdaptivePlanner(params, self.hand)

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
        kern = kernels.compiled()
        if kern is not None:
            return kern.within_ball(env, c, reach * reach)

        def within(block):
            # |p - c|^2 = |p|^2 - 2 p.c + |c|^2 through BLAS
            d2 = np.square(block) @ np.ones(3) - 2.0 * (block @ c) + c @ c
            return block[d2 <= reach * reach]

        return _blockwise(within, env)

    def _neighbourhood(self, near_W: np.ndarray, ell: Ellipsoid) -> np.ndarray:
        """P_r in W: the environment points inside the ellipsoid grown by r."""
        r = self.params.neighbourhood_radius
        if near_W.shape[0] == 0 or r == 0:
            return near_W[:0]
        kern = kernels.compiled()
        if kern is not None:
            return kern.within_ellipsoid(
                near_W, ell.center, (ell.radii[0] + r) ** 2, ell.R / (ell.radii + r)
            )

        def inside(block):
            rel = block - ell.center
            d2 = np.square(rel) @ np.ones(3)
            cand = np.compress(d2 <= (ell.radii[0] + r) ** 2, rel, axis=0)
            q = cand @ (ell.R / (ell.radii + r))
            return np.compress(np.square(q) @ np.ones(3) <= 1.0, cand, axis=0) + ell.center

        return _blockwise(inside, near_W)

    def estimate(self, target, environment=None, X_WB=None, X_WC=None) -> Grasp:
        """Grasp for ``target`` ((N, 3) in W) among ``environment`` ((M, 3) in W or None).

        ``X_WB`` is the arm base pose (4x4 or RigidTransform; identity if None);
        ``X_WC`` the pose of the camera that saw both clouds (None: unknown; the adaptive
        mode then completes the hidden back of round objects, ``complete_hidden_back``).
        A matrix that is not a rigid transform is refused.  Raises
        :class:`GraspEstimationError` on bad input or when no feasible grasp
        exists (the message says why).
        """
        p = self.params
        t0 = time.perf_counter()
        tgt, env = grasp_inputs(target, environment)
        T_WB = as_rigid_transform(X_WB, "X_WB (the arm base pose)", error=GraspEstimationError)
        p_WC = None
        if X_WC is not None:
            p_WC = as_rigid_transform(X_WC, "X_WC (the camera's pose)", error=GraspEstimationError)[
                :3, 3
            ]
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
            grasp = paper_grasp(p, self.hand, tgt, ell, nbr, T_WB, surroundings)
        else:
            # the environment near the target's bounding sphere serves the support fit, and the
            # ellipsoid (fitted once, after the completion) unless it reaches beyond it
            sample = tgt[:: max(1, tgt.shape[0] // _REFIT_POINTS)]
            lo, hi = sample.min(axis=0), sample.max(axis=0)
            centre, radius = 0.5 * (lo + hi), 0.5 * float(np.sqrt((hi - lo) @ (hi - lo)))
            region = self._reach(radius) + _COMPLETION_MARGIN
            near = self._near(env, centre, region)
            support = fit_support(near, T_WB[:3, 2], tgt, max_tilt=p.max_support_tilt)
            seen, sensor_noise = tgt, None
            if p_WC is not None and p.complete_hidden_back:
                tgt, sensor_noise = self._complete_hidden_back(tgt, support, p_WC)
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
            grasp = self._planner.plan(
                tgt, ell, nbr, T_WB, surroundings, observed=seen, sensor_noise=sensor_noise
            )
        t4 = time.perf_counter()
        grasp.timings = {
            "input": t1 - t0,
            "fit": t2 - t1,
            "surroundings": t3 - t2,
            "pose": t4 - t3,
            "total": t4 - t0,
        }
        return grasp

    def _complete_hidden_back(
        self, tgt: np.ndarray, support: SupportFit | None, p_WC: np.ndarray
    ) -> tuple[np.ndarray, float | None]:
        """``tgt`` and its mirror image behind the axis of a standing round body
        (:func:`~egrasp_drake.estimation.completion.mirror_hidden_back`), when it rests on a
        support no noisier than ``max_support_noise`` (else ``tgt``); and the sensor's noise
        measured on the way (None when not measured), which the planner then reuses."""
        p = self.params
        if support is None or support.noise > p.max_support_noise:
            return tgt, None
        noise = 0.0
        if p.noise_aware:
            # (the planner's measure: the support plane's, on the same even sample of the view)
            plane = Surroundings(tgt[:0], np.zeros(0), normal=support.normal, offset=support.offset)
            noise = plane.height_noise(tgt[:: max(1, tgt.shape[0] // 2048)])
        back = mirror_hidden_back(tgt, p_WC, support.normal, support.height(tgt), noise)
        return (np.concatenate((tgt, back)) if back.shape[0] else tgt), noise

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


def view_argument(method, X_WC) -> dict:
    """``{"X_WC": X_WC}`` when ``method.estimate`` takes the camera's pose (the ellipsoid
    estimator's, for its hidden-back completion) and it is known, else ``{}``: the baselines
    and plugins written for ``estimate(target, environment, X_WB)`` are not given it."""
    if X_WC is None:
        return {}
    try:
        takes = "X_WC" in inspect.signature(method.estimate).parameters
    except (TypeError, ValueError):  # (a builtin or a mock without a signature)
        takes = False
    return {"X_WC": X_WC} if takes else {}


#: points a pass over a large environment takes at once: its (n, 3) temporaries stay in the
#: cache and the memory beyond the inputs stays bounded whatever the cloud's size
_BLOCK = 1 << 16


def _blockwise(select, points: np.ndarray) -> np.ndarray:
    """``select(points)`` (rows kept of an (N, 3) array, in order), a block of rows at a time."""
    if points.shape[0] <= _BLOCK:
        return select(points)
    return np.concatenate(
        [select(points[i : i + _BLOCK]) for i in range(0, points.shape[0], _BLOCK)]
    )
