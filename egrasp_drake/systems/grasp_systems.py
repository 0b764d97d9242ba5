"""LeafSystems around the layer-1 grasp estimator."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.perception import PointCloud
from pydrake.systems.framework import LeafSystem, ValueProducer

from egrasp_drake.estimation.errors import GraspEstimationError
from egrasp_drake.estimation.grasp import GraspEstimator, view_argument
from egrasp_drake.estimation.grasp_types import Grasp
from egrasp_drake.estimation.params import GraspEstimatorParams
from egrasp_drake.systems.drake_values import from_point_cloud, to_matrix
from egrasp_drake.systems.perception import NearOcclusion
from egrasp_drake.systems.validation import LOOK_DISTANCE

#: A target with this share of its outline on too-near pixels is looked at again
#: (:class:`LookAtPlanner`).
CUT_SHARE = 0.1
#: How far off the image centre (rad) the second look places a target the fingers cut.
CUT_OFFSET = float(np.radians(12.0))


class GraspOutcome:
    """The value on ``EllipsoidGraspSystem``'s ``grasp`` port: a :class:`Grasp`
    or ``None``, and the reason when there is none."""

    __slots__ = ("grasp", "error")

    def __init__(self, grasp: Grasp | None = None, error: str = ""):
        self.grasp = grasp
        self.error = error

    def __bool__(self) -> bool:
        return self.grasp is not None

    def __repr__(self) -> str:
        return f"GraspOutcome(grasp={'<Grasp>' if self.grasp else None}, error={self.error!r})"


class GraspEstimationSystem(LeafSystem):
    """Wraps a grasp method (see ``methods.registry``: ``estimate(target,
    environment, X_WB) -> Grasp``).

    Input ports:
        target_cloud (PointCloud, W), environment_cloud (PointCloud, W; optional),
        X_WB (RigidTransform of the arm base; optional, identity when unconnected),
        X_WC (RigidTransform of the camera that saw the clouds; optional: given to a method
        whose ``estimate`` takes ``X_WC``, the ellipsoid estimator's, which completes a round
        object's hidden back from it).
    Output ports:
        grasp (:class:`GraspOutcome`: the Grasp, or None and why), X_WG
        (RigidTransform; the identity when there is no grasp -- check ``grasp``).
    The estimate is computed once per input change (a cache entry).
    """

    def __init__(self, method):
        super().__init__()
        self.estimator = method
        self._target = self.DeclareAbstractInputPort(
            "target_cloud", AbstractValue.Make(PointCloud(0))
        )
        self._env = self.DeclareAbstractInputPort(
            "environment_cloud", AbstractValue.Make(PointCloud(0))
        )
        self._X_WB = self.DeclareAbstractInputPort("X_WB", AbstractValue.Make(RigidTransform()))
        self._X_WC = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        self._cache = self.DeclareCacheEntry(
            "grasp_outcome",
            ValueProducer(allocate=AbstractValue.Make(GraspOutcome()).Clone, calc=self._estimate),
            {self.all_input_ports_ticket()},
        )
        self.DeclareAbstractOutputPort(
            "grasp",
            lambda: AbstractValue.Make(GraspOutcome()),
            self._calc_grasp,
            {self._cache.ticket()},
        )
        self.DeclareAbstractOutputPort(
            "X_WG",
            lambda: AbstractValue.Make(RigidTransform()),
            self._calc_X_WG,
            {self._cache.ticket()},
        )

    def _estimate(self, context, value):
        target = from_point_cloud(self._target.Eval(context))
        env = from_point_cloud(self._env.Eval(context)) if self._env.HasValue(context) else None
        X_WB = to_matrix(self._X_WB.Eval(context)) if self._X_WB.HasValue(context) else np.eye(4)
        X_WC = to_matrix(self._X_WC.Eval(context)) if self._X_WC.HasValue(context) else None
        view = view_argument(self.estimator, X_WC)
        try:
            outcome = GraspOutcome(self.estimator.estimate(target, env, X_WB=X_WB, **view))
        except GraspEstimationError as exc:
            outcome = GraspOutcome(None, str(exc))
        value.set_value(outcome)

    def _calc_grasp(self, context, output):
        output.set_value(self._cache.Eval(context))

    def _calc_X_WG(self, context, output):
        outcome = self._cache.Eval(context)
        output.set_value(outcome.grasp.X_WG if outcome.grasp is not None else RigidTransform())


class EllipsoidGraspSystem(GraspEstimationSystem):
    """:class:`GraspEstimationSystem` around the ellipsoid :class:`GraspEstimator`
    (``params.mode``: "adaptive" or "paper"); same ports."""

    def __init__(self, params: GraspEstimatorParams | None = None):
        super().__init__(GraspEstimator(params))


class GraspValidatorSystem(LeafSystem):
    """Wraps :class:`~egrasp_drake.systems.validation.GraspValidator`.

    Input ports:
        grasp (:class:`GraspOutcome`), environment_cloud (PointCloud, W),
        arm.position_measured (n: the IK seed).
    Output ports:
        validation (:class:`ValidationResult`, or None when there is no grasp to
        validate), computed once per input change.
    """

    def __init__(self, validator):
        super().__init__()
        self.validator = validator
        n = len(validator.arm_q_index)
        self._grasp = self.DeclareAbstractInputPort("grasp", AbstractValue.Make(GraspOutcome()))
        self._env = self.DeclareAbstractInputPort(
            "environment_cloud", AbstractValue.Make(PointCloud(0))
        )
        self._q = self.DeclareVectorInputPort("arm.position_measured", n)
        self._cache = self.DeclareCacheEntry(
            "validation",
            ValueProducer(allocate=AbstractValue.Make(object()).Clone, calc=self._validate),
            {self.all_input_ports_ticket()},
        )
        self.DeclareAbstractOutputPort(
            "validation", lambda: AbstractValue.Make(object()), self._calc, {self._cache.ticket()}
        )

    def _validate(self, context, value):
        outcome = self._grasp.Eval(context)
        if outcome.grasp is None:
            value.set_value(None)
            return
        env = from_point_cloud(self._env.Eval(context))
        value.set_value(
            self.validator.validate(outcome.grasp, env, q_seed=np.array(self._q.Eval(context)))
        )

    def _calc(self, context, output):
        output.set_value(self._cache.Eval(context))


class LookAtPlanner(LeafSystem):
    """Arm joints for a closer look: the wrist camera's optical axis on the
    target cloud's centroid, from ``distance`` (m) away
    (:meth:`GraspValidator.look_at`).

    Only when it is closer: a camera already within ``distance[1]`` of the
    centroid gets None (measured on the paper's grid: a second look from
    0.45-0.6 m helped first views from 0.55 m and beyond, and lost grasps
    seen first from 0.33-0.44 m) -- unless the gripper's own fingers hide
    part of the target (``target_occlusion``: at least ``cut_share`` of its
    outline on pixels too near for depth, the single view's centre then off
    by as much as the hidden part).  Such a target is looked at again from
    ``distance``, placed ``cut_offset`` (rad) off the image centre away from
    the too-near pixels.

    Input ports:
        target_cloud (PointCloud, W), arm.position_measured (n: the IK seed),
        target_occlusion (:class:`~egrasp_drake.systems.perception.NearOcclusion`,
        optional).
    Output ports:
        look_positions (n-vector as an ndarray, or None: no cloud, close
        enough already, or no such pose is reachable), computed once per
        input change.
    """

    def __init__(
        self,
        validator,
        distance: tuple[float, float] = LOOK_DISTANCE,
        cut_share: float = CUT_SHARE,
        cut_offset: float = CUT_OFFSET,
    ):
        super().__init__()
        if not 0.0 < cut_share <= 1.0:
            raise ValueError(f"LookAtPlanner: cut_share {cut_share!r} is not in (0, 1]")
        if not 0.0 <= cut_offset < np.radians(25.0):
            raise ValueError(
                f"LookAtPlanner: cut_offset {cut_offset!r} rad is not in [0, 25 deg) "
                "(the target would leave the D455's view)"
            )
        self.validator = validator
        self.distance = (float(distance[0]), float(distance[1]))
        self.cut_share = float(cut_share)
        self.cut_offset = float(cut_offset)
        n = len(validator.arm_q_index)
        self._target = self.DeclareAbstractInputPort(
            "target_cloud", AbstractValue.Make(PointCloud(0))
        )
        self._q = self.DeclareVectorInputPort("arm.position_measured", n)
        self._occlusion = self.DeclareAbstractInputPort(
            "target_occlusion", AbstractValue.Make(NearOcclusion())
        )
        self._cache = self.DeclareCacheEntry(
            "look_positions",
            ValueProducer(allocate=AbstractValue.Make(object()).Clone, calc=self._plan),
            {self.all_input_ports_ticket()},
        )
        self.DeclareAbstractOutputPort(
            "look_positions",
            lambda: AbstractValue.Make(object()),
            self._calc,
            {self._cache.ticket()},
        )

    def _plan(self, context, value):
        target = from_point_cloud(self._target.Eval(context))
        if target.shape[0] == 0:
            value.set_value(None)
            return
        q = np.array(self._q.Eval(context))
        centroid = target.mean(axis=0)
        X_WC = self.validator.camera_pose(q)
        occlusion = (
            self._occlusion.Eval(context) if self._occlusion.HasValue(context) else NearOcclusion()
        )
        if X_WC is not None and occlusion.share >= self.cut_share:
            offset = (self.cut_offset * occlusion.away[0], self.cut_offset * occlusion.away[1])
            value.set_value(
                self.validator.look_at(centroid, self.distance, q_seed=q, offset=offset)
            )
            return
        if X_WC is None or np.linalg.norm(centroid - X_WC.translation()) <= self.distance[1]:
            value.set_value(None)
            return
        value.set_value(self.validator.look_at(centroid, self.distance, q_seed=q))

    def _calc(self, context, output):
        output.set_value(self._cache.Eval(context))
