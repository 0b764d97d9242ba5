"""GraspValidator: inverse kinematics and collision checks of grasp candidates
against the arm's kinematics and the observed environment cloud.

For each ranked candidate it solves Drake ``InverseKinematics`` for three
poses of the grasp frame G -- pregrasp (``pregrasp_distance`` back along the
approach), grasp, and lift (``lift_height`` up along world z) -- with the
joint limits and a minimum-distance constraint between the robot and the
environment, and then checks the joint-space path pregrasp -> grasp -> lift
with Drake signed-distance queries.  The environment cloud enters the collision
model as boxes, one per occupied voxel, registered in the scene graph's
context, so that both IK and the queries see it.  The first candidate that
passes wins; every rejected one gets a reason.

Each candidate is first tested with the project's one hand model
(:class:`~egrasp_drake.estimation.hand.HandModel`) on the whole environment
cloud given here: no point in the finger or housing boxes, the hand above the
support plane, never from the support's far side.  The fingers are then
excluded from the Drake environment collisions (voxel boxes, half a voxel
fatter than the surface they stand for, would reject every grasp whose
fingertips stop a few millimetres above a table), and so is the arm's base,
welded to the world on the support it stands on (a target near the base gets
the table under the base into the observed environment); the housing, the
camera and the moving arm links are checked by Drake along the whole path.

A parallel gripper is symmetric about its approach axis, so each candidate is
also tried turned by 180 degrees about z_G; the one closer to the seed wins.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import (
    Box,
    CollisionFilterDeclaration,
    GeometryInstance,
    GeometrySet,
    ProximityProperties,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.solvers import SnoptSolver, SolverOptions
from pydrake.systems.framework import DiagramBuilder

from egrasp_drake.estimation.cloud import fit_support_plane, voxel_downsample
from egrasp_drake.estimation.errors import PointCloudError
from egrasp_drake.estimation.grasp_types import Grasp
from egrasp_drake.estimation.hand import HandModel, Surroundings
from egrasp_drake.systems import models
from egrasp_drake.systems.robot_plant import RobotCamera, add_robot_models

#: How far (m) :meth:`GraspValidator.look_at` puts the wrist camera from what it looks at.
LOOK_DISTANCE = (0.45, 0.60)


@dataclass
class GraspValidatorParams:
    """Options of :class:`GraspValidator` (SI units).

    Attributes:
        pregrasp_distance: pregrasp pose, this far back along -z_G.
        lift_height: lift pose, this far up along +z_W from the grasp (``retreat``
            ``"vertical"``), or this far from it by the VGN rule (``"vgn"``: up along
            +z_W when the approach z_G is more than 60 degrees from straight down,
            else back along -z_G).
        position_tolerance: |p_WG - p_WG*| bound at the grasp (m), each axis.
        pregrasp_tolerance: the same bound at the pregrasp (m).  Loose by default (the
            approach path is checked, the pregrasp only has to be near); IK pulled towards
            the grasp's joints lands it at the bound's corner nearest the grasp, so a
            protocol that checks the pregrasp for contacts (VGN's) needs it tight.
        orientation_tolerance: angle bound between R_WG and R_WG* (rad).
        min_distance: robot-environment clearance required in IK and along the path.
        voxel_size: environment voxel (box) size.
        max_environment_boxes: more voxels than this are strided (keeps the model small).
        support_thickness: thickness of the box standing for the dominant plane (under it).
        environment_radius: only environment within this of the grasp and the arm base
            enters the model (m).
        path_samples: joint-space samples checked on each of the two path segments.
        max_candidates: candidates tried at most.
        snopt_major_iterations: cap, since infeasible targets can take > 100 ms.
        hand_clearance: the hand model's clearance; 0 (no penetration), since the
            estimator keeps its own clearance above a support plane it fits to
            the same cloud with its target, which may differ from the one found here
            by a fraction of a millimetre.
    """

    pregrasp_distance: float = 0.10
    lift_height: float = 0.20
    retreat: str = "vertical"
    position_tolerance: float = 0.002
    pregrasp_tolerance: float = 0.01
    orientation_tolerance: float = np.radians(2.0)
    min_distance: float = 0.005
    voxel_size: float = 0.015
    max_environment_boxes: int = 400
    support_thickness: float = 0.04
    environment_radius: float = 0.6
    path_samples: int = 6
    max_candidates: int = 10
    snopt_major_iterations: int = 150
    hand_clearance: float = 0.0


#: ``GraspValidatorParams.retreat`` values.
RETREATS = ("vertical", "vgn")


def retreat_pose(X_WG: RigidTransform, distance: float, rule: str = "vertical") -> RigidTransform:
    """Where the grasp frame ends after the lift/retreat of ``distance`` (m): up along +z_W
    (``"vertical"``), or by the VGN rule (``"vgn"``, ethz-asl/vgn ``clutter_removal``'s
    ``execute_grasp``): vertically when the approach direction z_G is more than 60 degrees
    from straight down (-z_W), else back along the approach (-z_G)."""
    if rule not in RETREATS:
        raise ValueError(f"retreat must be one of {', '.join(RETREATS)}, got {rule!r}")
    z_G = X_WG.rotation().col(2)
    if rule == "vertical" or float(np.dot(z_G, [0.0, 0.0, -1.0])) < np.cos(np.radians(60.0)):
        return RigidTransform([0.0, 0.0, distance]) @ X_WG
    return X_WG @ RigidTransform([0.0, 0.0, -distance])


def _nearest(pairs, keep):
    """The first of the signed-distance ``pairs`` with the smallest distance among those
    ``keep(pair)`` holds for (None when there is none)."""
    return min((p for p in pairs if keep(p)), key=lambda p: p.distance, default=None)


def _nearest_environment(pairs, env_ids: set):
    """(distance, the robot's geometry id) of the nearest of ``pairs`` between the robot and an
    environment box (``env_ids``), or None: robot-robot pairs are the model's own business."""
    env = _nearest(pairs, lambda p: (p.id_A in env_ids) != (p.id_B in env_ids))
    if env is None:
        return None
    return env.distance, env.id_B if env.id_A in env_ids else env.id_A


@dataclass
class CandidateReport:
    index: int
    ok: bool
    reason: str = ""
    ik_time: float = 0.0


@dataclass
class ValidationResult:
    """What :meth:`GraspValidator.validate` found.

    ``grasp`` is the chosen candidate (G possibly turned 180 degrees about
    z_G, see the module docstring), with ``q_pregrasp``, ``q_grasp`` and
    ``q_lift`` the arm's joint positions; ``reports`` holds one entry per
    candidate tried, with the reason for each rejection.
    """

    grasp: Grasp | None
    index: int
    q_pregrasp: np.ndarray | None
    q_grasp: np.ndarray | None
    q_lift: np.ndarray | None
    reports: list[CandidateReport] = field(default_factory=list)
    timings: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.grasp is not None

    def summary(self) -> str:
        if self.ok:
            return f"candidate {self.index} passed ({len(self.reports)} tried)"
        why = "; ".join(f"#{r.index}: {r.reason}" for r in self.reports) or "no candidates"
        return f"no valid candidate: {why}"


class GraspValidator:
    """Collision model of one arm + gripper (+ wrist camera) at a base pose.

    Args:
        arm: an arm name from ``models.ARMS`` ("ur10_class", "elfin5", "floating_hand").
        gripper: a gripper name from ``models.GRIPPERS``.
        X_WB: the arm base pose in W (RigidTransform or 4x4).
        wrist_camera: also model the D455 on the wrist (pose ``X_FC_mount`` of its
            mount frame in the arm's flange frame; None: no camera).
        params: :class:`GraspValidatorParams`.
    """

    def __init__(
        self,
        arm: str = "ur10_class",
        gripper: str = "robotiq_2f85",
        X_WB=None,
        wrist_camera: RigidTransform | None = None,
        params: GraspValidatorParams | None = None,
    ):
        self.params = params or GraspValidatorParams()
        X_WB = (
            X_WB
            if isinstance(X_WB, RigidTransform)
            else RigidTransform(np.eye(4) if X_WB is None else np.asarray(X_WB))
        )
        self.X_WB = X_WB

        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
        robot = add_robot_models(
            plant,
            arm,
            gripper,
            X_WB,
            [] if wrist_camera is None else [RobotCamera("d455", wrist_camera)],
        )
        self.arm, self.hand = robot.arm, robot.gripper
        self.camera = robot.cameras.get("d455")
        self.arm_model, self.gripper_model = models.ARMS[arm], models.GRIPPERS[gripper]
        plant.Finalize()
        self.plant, self.scene_graph = plant, scene_graph
        self.diagram = builder.Build()
        self.source_id = scene_graph.RegisterSource("environment_cloud")
        # RegisterSource changes the model: contexts must be made after it
        self.G = plant.GetFrameByName(self.gripper_model.grasp_frame, self.hand)
        self.arm_joints = [plant.GetJointByName(j, self.arm) for j in self.arm_model.joint_names]
        self.arm_q_index = np.array([j.position_start() for j in self.arm_joints])
        self.finger_q_index = np.array(
            [
                plant.GetJointByName(j, self.hand).position_start()
                for j in self.gripper_model.finger_joints
            ]
        )
        self.finger_geometries = [
            g
            for body in ("left_finger", "right_finger")
            for g in plant.GetCollisionGeometriesForBody(plant.GetBodyByName(body, self.hand))
        ]
        # the arm's bodies welded to the world (its base) never move and stand on the support:
        # their contact with the observed table is no collision of any path
        self.fixed_geometries = [
            g
            for b in plant.GetBodiesWeldedTo(plant.world_body())
            if b.model_instance() == self.arm
            for g in plant.GetCollisionGeometriesForBody(b)
        ]
        self._robot_geometries = {
            g
            for i in [self.arm, self.hand] + ([self.camera] if self.camera else [])
            for b in plant.GetBodyIndices(i)
            for g in plant.GetCollisionGeometriesForBody(plant.get_body(b))
        }

    @property
    def home(self) -> np.ndarray:
        return np.asarray(self.arm_model.home, dtype=float)

    # -- the environment in the model ------------------------------------------------
    def _environment_boxes(self, environment: np.ndarray | None, near: list[np.ndarray]):
        """Boxes (centre X_WBox, size) standing for the environment cloud.

        The dominant plane (the table, RANSAC) becomes one thin box whose top
        is the plane; the points off it become voxel boxes.  A table seen by a
        depth camera is most of the cloud, and one box for it instead of a
        thousand voxels makes IK and the distance queries tens of times faster.
        """
        p = self.params
        boxes: list[tuple[RigidTransform, np.ndarray]] = []
        if environment is None or len(environment) == 0:
            return boxes
        env = np.asarray(environment, dtype=float)
        keep = np.zeros(env.shape[0], dtype=bool)
        for c in near:
            keep |= np.sum((env - c) ** 2, axis=1) <= p.environment_radius**2
        env = env[keep]
        if env.shape[0] < 3:
            return boxes
        rest = env
        try:
            plane = fit_support_plane(
                env, distance_threshold=0.5 * p.voxel_size, seed=0, max_score_points=4000
            )
        except PointCloudError:
            plane = None
        if plane is not None and plane.inlier_mask.mean() >= 0.3:
            inl = env[plane.inlier_mask]
            n = plane.normal
            helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
            u = np.cross(n, helper)
            u /= np.linalg.norm(u)
            v = np.cross(n, u)
            R = np.column_stack((u, v, n))
            local = (inl - inl.mean(axis=0)) @ R
            lo, hi = local.min(axis=0), local.max(axis=0)
            thickness = p.support_thickness
            centre_local = np.array([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), 0.0])
            centre = inl.mean(axis=0) + R @ centre_local
            centre = centre - (centre @ n + plane.offset) * n - 0.5 * thickness * n
            size = np.array([hi[0] - lo[0] + p.voxel_size, hi[1] - lo[1] + p.voxel_size, thickness])
            boxes.append((RigidTransform(RotationMatrix(R), centre), size))
            rest = env[~plane.inlier_mask]
        if rest.shape[0]:
            centres = voxel_downsample(rest, p.voxel_size)
            stride = max(1, -(-centres.shape[0] // p.max_environment_boxes))
            size = np.full(3, p.voxel_size)
            boxes.extend((RigidTransform(c), size) for c in centres[::stride])
        return boxes

    def _hand_test(self, candidates: list[Grasp], environment: np.ndarray | None):
        """The hand model's verdict (ok, reasons) on each candidate, on the environment within
        reach of it (every point; its support plane found here)."""
        n = len(candidates)
        if environment is None or len(environment) == 0:
            return np.ones(n, dtype=bool), np.full(n, "", dtype=object)
        spec = self.gripper_model.spec
        env = np.asarray(environment, dtype=float)
        centre = np.mean([c.position for c in candidates], axis=0)
        reach = (
            spec.bounding_radius
            + max(np.linalg.norm(c.position - centre) for c in candidates)
            + 0.05
        )
        near = env[np.sum((env - centre) ** 2, axis=1) <= reach**2]
        surroundings = Surroundings.from_cloud(
            near, up=self.X_WB.rotation().col(2), clearance=self.params.hand_clearance
        )
        R = np.stack([c.T_WG[:3, :3] for c in candidates])
        origins = np.stack([c.position for c in candidates])
        openings = np.array([min(spec.max_opening, c.width) for c in candidates])
        return HandModel(spec, self.params.hand_clearance).test(R, origins, openings, surroundings)

    def _context_with_environment(self, boxes):
        """A fresh diagram context whose scene graph holds the environment boxes."""
        context = self.diagram.CreateDefaultContext()
        sg_context = self.scene_graph.GetMyMutableContextFromRoot(context)
        world = self.scene_graph.world_frame_id()
        ids = []
        for k, (X, size) in enumerate(boxes):
            inst = GeometryInstance(X, Box(*size), f"environment_{k}")
            inst.set_proximity_properties(ProximityProperties())
            ids.append(self.scene_graph.RegisterGeometry(sg_context, self.source_id, world, inst))
        if ids:
            cfm = self.scene_graph.collision_filter_manager(sg_context)
            cfm.Apply(
                CollisionFilterDeclaration().ExcludeBetween(
                    GeometrySet(self.finger_geometries + self.fixed_geometries), GeometrySet(ids)
                )
            )
        return context, set(ids)

    # -- IK ------------------------------------------------------------------------------
    def _solve_ik(
        self,
        context,
        X_WG: RigidTransform,
        q_seed: np.ndarray,
        finger_q: np.ndarray,
        position_tolerance: float,
        with_collision: bool,
    ):
        p = self.params
        plant = self.plant
        plant_context = plant.GetMyMutableContextFromRoot(context)
        ik = InverseKinematics(plant, plant_context, with_joint_limits=True)
        q = ik.q()
        tol = np.full(3, position_tolerance)
        ik.AddPositionConstraint(
            self.G,
            np.zeros(3),
            plant.world_frame(),
            X_WG.translation() - tol,
            X_WG.translation() + tol,
        )
        ik.AddOrientationConstraint(
            plant.world_frame(), X_WG.rotation(), self.G, RotationMatrix(), p.orientation_tolerance
        )
        if with_collision:
            ik.AddMinimumDistanceLowerBoundConstraint(p.min_distance, 0.02)
        prog = ik.prog()
        full_seed = np.zeros(plant.num_positions())
        full_seed[self.arm_q_index] = q_seed
        full_seed[self.finger_q_index] = finger_q
        prog.AddBoundingBoxConstraint(finger_q, finger_q, q[self.finger_q_index])
        prog.AddQuadraticErrorCost(np.eye(len(self.arm_q_index)), q_seed, q[self.arm_q_index])
        opts = SolverOptions()
        solver = SnoptSolver()
        opts.SetOption(solver.solver_id(), "Major iterations limit", p.snopt_major_iterations)
        result = solver.Solve(prog, full_seed, opts)
        if not result.is_success():
            return None
        return result.GetSolution(q)[self.arm_q_index]

    def _why_no_ik(self, context, name, X, seed, finger_q, tol, env_ids) -> str:
        """Tell a pose out of reach from one reachable only in collision."""
        q_free = self._solve_ik(context, X, seed, finger_q, tol, False)
        if q_free is None:
            return f"no IK solution for the {name} pose (out of reach or joint limits)"
        pairs, body = self._distance_pairs(context, q_free, finger_q)
        env = _nearest_environment(pairs, env_ids)
        if env is not None:
            return (
                f"the {name} pose is reachable only in collision: {body(env[1])} "
                f"{1e3 * env[0]:.1f} mm from the environment"
            )
        # the pairs without an environment box: the robot's own, and the robot against the
        # model's fixed geometry
        own = _nearest(pairs, lambda p: p.id_A not in env_ids and p.id_B not in env_ids)
        if own is not None and own.distance < self.params.min_distance:
            return (
                f"the {name} pose is reachable only in collision within the model: "
                f"{body(own.id_A)} and {body(own.id_B)} {1e3 * own.distance:.1f} mm apart"
            )
        # (the minimum-distance constraint also makes the problem harder for SNOPT's local
        # search, from the same seed)
        return (
            f"the {name} pose is reachable, but the IK with the collision constraint found no "
            "solution from its seed (no environment within 5 cm of the robot, nor its own "
            "links, at the collision-free solution)"
        )

    def _distance_pairs(self, context, q_arm: np.ndarray, finger_q: np.ndarray):
        """The unfiltered signed-distance pairs within 5 cm with the robot at q, and the name of
        a geometry's body (a function of its id)."""
        plant = self.plant
        plant_context = plant.GetMyMutableContextFromRoot(context)
        qf = plant.GetPositions(plant_context)
        qf[self.arm_q_index] = q_arm
        qf[self.finger_q_index] = finger_q
        plant.SetPositions(plant_context, qf)
        query = plant.get_geometry_query_input_port().Eval(plant_context)
        inspector = query.inspector()

        def body(geometry_id) -> str:
            return plant.GetBodyFromFrameId(inspector.GetFrameId(geometry_id)).name()

        return query.ComputeSignedDistancePairwiseClosestPoints(0.05), body

    def _clearance(self, context, q_arm: np.ndarray, finger_q: np.ndarray, env_ids: set):
        """(smallest robot-environment signed distance, the robot body) at q (inf when none within 5
        cm; robot-robot pairs are the model's own business)."""
        pairs, body = self._distance_pairs(context, q_arm, finger_q)
        env = _nearest_environment(pairs, env_ids)
        return (np.inf, "") if env is None else (env[0], body(env[1]))

    def camera_pose(self, q: np.ndarray) -> RigidTransform | None:
        """X_WC of the wrist camera's depth frame at arm joints ``q`` (None without one)."""
        if self.camera is None:
            return None
        plant = self.plant
        context = plant.CreateDefaultContext()
        full = plant.GetPositions(context)
        full[self.arm_q_index] = np.asarray(q, dtype=float)
        plant.SetPositions(context, full)
        return plant.GetFrameByName(models.D455.depth_frame, self.camera).CalcPoseInWorld(context)

    def look_at(
        self,
        p_WT: np.ndarray,
        distance: tuple[float, float] = LOOK_DISTANCE,
        q_seed: np.ndarray | None = None,
        clearance: float = 0.15,
        offset: tuple[float, float] = (0.0, 0.0),
    ) -> np.ndarray | None:
        """Arm joint positions that point the wrist camera's optical axis at the
        point ``p_WT`` from ``distance`` (m) away, with the camera and the
        fingertips at least ``clearance`` above it, close to ``q_seed``; None
        when there is none (or no wrist camera).  Used to observe a region.

        ``offset`` (rad, image right and down): where ``p_WT`` is to appear
        off the image centre, e.g. clear of the fingers' part of the view."""
        if self.camera is None:
            return None
        plant = self.plant
        context = plant.CreateDefaultContext()
        ik = InverseKinematics(plant, context, with_joint_limits=True)
        q = ik.q()
        C = plant.GetFrameByName(models.D455.depth_frame, self.camera)
        p = np.asarray(p_WT, dtype=float)
        gaze_C = np.array([np.tan(offset[0]), np.tan(offset[1]), 1.0])
        ik.AddGazeTargetConstraint(
            C, np.zeros(3), gaze_C / np.linalg.norm(gaze_C), plant.world_frame(), p, np.radians(3.0)
        )
        ik.AddPointToPointDistanceConstraint(
            C, np.zeros(3), plant.world_frame(), p, distance[0], distance[1]
        )
        up = np.array([np.inf, np.inf, np.inf])
        for frame in (C, self.G):
            ik.AddPositionConstraint(
                frame,
                np.zeros(3),
                plant.world_frame(),
                np.array([-np.inf, -np.inf, p[2] + clearance]),
                up,
            )
        q_seed = self.home if q_seed is None else np.asarray(q_seed, dtype=float)
        prog = ik.prog()
        full_seed = np.zeros(plant.num_positions())
        full_seed[self.arm_q_index] = q_seed
        open_q = np.full(2, 0.5 * self.gripper_model.max_opening)
        full_seed[self.finger_q_index] = open_q
        prog.AddBoundingBoxConstraint(open_q, open_q, q[self.finger_q_index])
        prog.AddQuadraticErrorCost(np.eye(len(self.arm_q_index)), q_seed, q[self.arm_q_index])
        opts = SolverOptions()
        solver = SnoptSolver()
        opts.SetOption(
            solver.solver_id(), "Major iterations limit", self.params.snopt_major_iterations
        )
        result = solver.Solve(prog, full_seed, opts)
        return result.GetSolution(q)[self.arm_q_index] if result.is_success() else None

    def validate(
        self, grasp: Grasp, environment: np.ndarray | None = None, q_seed: np.ndarray | None = None
    ) -> ValidationResult:
        """Try ``grasp.candidates`` (or the grasp itself) in order; see the module docstring."""
        p = self.params
        t0 = time.perf_counter()
        candidates = list(grasp.candidates) or [grasp]
        candidates = candidates[: p.max_candidates]
        q_seed = self.home if q_seed is None else np.asarray(q_seed, dtype=float)
        near = [grasp.position, self.X_WB.translation()]
        boxes = self._environment_boxes(environment, near)
        context, env_ids = self._context_with_environment(boxes)
        hand_ok, hand_why = self._hand_test(candidates, environment)
        t1 = time.perf_counter()
        reports: list[CandidateReport] = []
        flip = RigidTransform(RotationMatrix.MakeZRotation(np.pi))
        for i, cand in enumerate(candidates):
            ti = time.perf_counter()
            if not hand_ok[i]:
                reports.append(
                    CandidateReport(
                        i, False, f"hand model: {hand_why[i]}", time.perf_counter() - ti
                    )
                )
                continue
            opening = min(self.gripper_model.max_opening, cand.width)
            finger_q = np.full(2, 0.5 * opening)
            best = None
            why = "no IK solution for the grasp pose (unreachable or joint limits)"
            for X_WG in (cand.X_WG, cand.X_WG @ flip):
                X_pre = X_WG @ RigidTransform([0.0, 0.0, -p.pregrasp_distance])
                X_lift = retreat_pose(X_WG, p.lift_height, p.retreat)
                q = {}
                for name, X, seed, tol in (
                    ("grasp", X_WG, q_seed, p.position_tolerance),
                    ("pregrasp", X_pre, None, p.pregrasp_tolerance),
                    ("lift", X_lift, None, p.position_tolerance),
                ):
                    seed = q.get("grasp", q_seed) if seed is None else seed
                    q[name] = self._solve_ik(context, X, seed, finger_q, tol, True)
                    if q[name] is None:
                        why = self._why_no_ik(context, name, X, seed, finger_q, tol, env_ids)
                        break
                if any(v is None for v in q.values()) or len(q) < 3:
                    continue
                q_pre, q_g, q_lift = q["pregrasp"], q["grasp"], q["lift"]
                # the joint-space path between them
                bad = ""
                for qa, qb, name in ((q_pre, q_g, "approach"), (q_g, q_lift, "lift")):
                    for s in np.linspace(0.0, 1.0, p.path_samples):
                        d, body = self._clearance(context, (1 - s) * qa + s * qb, finger_q, env_ids)
                        if d < p.min_distance - 1e-3:
                            bad = f"{body} {1e3 * d:.1f} mm from the environment on the {name} path"
                            break
                    if bad:
                        break
                if bad:
                    why = bad
                    continue
                cost = np.linalg.norm(q_pre - q_seed)
                if best is None or cost < best[0]:
                    best = (cost, X_WG, q_pre, q_g, q_lift)
            reports.append(
                CandidateReport(i, best is not None, "" if best else why, time.perf_counter() - ti)
            )
            if best is not None:
                _, X_WG, q_pre, q_g, q_lift = best
                chosen = Grasp(**{**cand.__dict__, "T_WG": X_WG.GetAsMatrix4(), "candidates": []})
                return ValidationResult(
                    chosen,
                    i,
                    q_pre,
                    q_g,
                    q_lift,
                    reports,
                    {"model": t1 - t0, "ik": time.perf_counter() - t1},
                )
        return ValidationResult(
            None, -1, None, None, None, reports, {"model": t1 - t0, "ik": time.perf_counter() - t1}
        )
