"""Arm kinematics: reach, limits, frames, no self-collision at rest poses."""

from __future__ import annotations

import numpy as np
import pytest
from drake_model_helpers import fresh_parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from egrasp_drake.systems import models


def _arm(arm):
    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(builder, 0.0)
    (inst,) = fresh_parser(plant).AddModelsFromUrl(arm.url)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(arm.base_frame, inst))
    plant.Finalize()
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    return plant, sg, inst, ctx, plant.GetMyContextFromRoot(ctx)


def _flange(plant, inst, pc, q):
    plant.SetPositions(pc, inst, q)
    return plant.GetFrameByName("flange", inst).CalcPoseInWorld(pc)


def test_elfin5_stretched_reach_is_straight_up():
    plant, _, inst, _, pc = _arm(models.ELFIN5)
    X = _flange(plant, inst, pc, np.zeros(6))
    assert np.allclose(X.translation(), [0, 0, 0.22 + 0.38 + 0.42 + 0.1565], atol=1e-6)
    assert np.allclose(X.rotation().col(2), [0, 0, 1], atol=1e-6)
    assert models.ELFIN5.reach == pytest.approx(1.1765)


def test_elfin5_joint_origins_match_vendor_kinematics():
    plant, _, inst, _, pc = _arm(models.ELFIN5)
    expected = {  # joint i's frame in link i-1's frame
        "joint1": ([0, 0, 0.22], [0, 0, 0]),
        "joint2": ([0, 0, 0], [np.pi / 2, 0, 0]),
        "joint3": ([0, 0.38, 0], [np.pi, 0, np.pi / 2]),
        "joint4": ([0, 0, 0], [np.pi / 2, 0, np.pi / 2]),
        "joint5": ([0, 0, 0.42], [-np.pi / 2, 0, 0]),
        "joint6": ([0, 0, 0], [np.pi / 2, 0, 0]),
    }
    from pydrake.math import RigidTransform, RollPitchYaw

    for name, (xyz, rpy) in expected.items():
        joint = plant.GetJointByName(name, inst)
        X = joint.frame_on_parent().GetFixedPoseInBodyFrame()
        assert np.allclose(
            X.GetAsMatrix4(), RigidTransform(RollPitchYaw(rpy), xyz).GetAsMatrix4(), atol=1e-8
        ), name
        assert np.allclose(joint.revolute_axis(), [0, 0, 1])
    assert np.allclose(
        plant.GetFrameByName("flange", inst).GetFixedPoseInBodyFrame().translation(), [0, 0, 0.1565]
    )


@pytest.mark.parametrize("arm", list(models.ARMS.values()), ids=list(models.ARMS))
def test_limits_and_masses(arm):
    plant, _, inst, _, pc = _arm(arm)
    assert plant.num_positions(inst) == 6 and plant.num_actuators(inst) == 6
    assert np.allclose(plant.GetPositionLowerLimits(), arm.joint_lower)
    assert np.allclose(plant.GetPositionUpperLimits(), arm.joint_upper)
    assert np.allclose(plant.GetVelocityUpperLimits(), arm.velocity_limit)
    masses = [plant.GetBodyByName(f"link{i}", inst).default_mass() for i in range(1, 7)]
    assert np.allclose(masses, arm.link_masses)
    if arm is models.ELFIN5:
        assert max(masses) == 3.25 and min(masses) == 0.28


def test_long_reach_arm_reaches_about_1_3_m():
    arm = models.UR10_CLASS
    plant, _, inst, _, pc = _arm(arm)
    # Zero pose: stretched along +x of base (DH: a2 + a3 forward, d4 + d6 sideways, d1 - d5 up).
    X = _flange(plant, inst, pc, np.zeros(6))
    dh = models.UR10_DH
    assert np.allclose(
        X.translation(),
        [-(dh["a2"] + dh["a3"]), dh["d4"] + dh["d6"], dh["d1"] - dh["d5"]],
        atol=1e-6,
    )
    # Wrist folded in line with the arm: shoulder-to-wrist-3 distance is the UR10's 1.3 m reach.
    shoulder = plant.GetJointByName("joint2", inst).frame_on_parent()
    wrist3 = plant.GetJointByName("joint6", inst).frame_on_parent()
    plant.SetPositions(pc, inst, [0, 0, 0, -np.pi / 2, 0, 0])
    d = np.linalg.norm(
        wrist3.CalcPoseInWorld(pc).translation() - shoulder.CalcPoseInWorld(pc).translation()
    )
    lateral = dh["d4"]
    reach = np.sqrt(d**2 - lateral**2)
    assert reach == pytest.approx(arm.reach, abs=0.005)
    assert reach == pytest.approx(1.3, abs=0.01)  # the UR10's public reach
    # Targets of the paper's distance grid (up to 1.2 m horizontally, on a table) are reachable.
    flange_max = 0.0
    rng = np.random.default_rng(0)
    for q in rng.uniform(-np.pi, np.pi, (400, 6)):
        flange_max = max(
            flange_max,
            np.linalg.norm(
                _flange(plant, inst, pc, q).translation()
                - shoulder.CalcPoseInWorld(pc).translation()
            ),
        )
    assert flange_max > 1.2, flange_max  # the grid's farthest targets, 1.2 m out


@pytest.mark.parametrize("arm", list(models.ARMS.values()), ids=list(models.ARMS))
def test_no_self_collision_at_zero_and_home(arm):
    plant, sg, inst, ctx, pc = _arm(arm)
    for q in (np.zeros(6), np.array(arm.home)):
        plant.SetPositions(pc, inst, q)
        query = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(ctx))
        hits = query.ComputePointPairPenetration()
        names = [
            (query.inspector().GetName(h.id_A), query.inspector().GetName(h.id_B)) for h in hits
        ]
        assert not names, f"{arm.name} at {q}: {names}"
    # home: the flange pointing down, in front of an arm's base (above the floating hand's)
    X = _flange(plant, inst, pc, np.array(arm.home))
    assert X.rotation().col(2)[2] < -0.99
    if arm is models.FLOATING_HAND:
        assert np.allclose(X.translation(), [0, 0, 0.8], atol=1e-9)
    else:
        assert X.translation()[0] > 0.25


def test_the_floating_hand_moves_its_flange_along_then_about_the_base_axes():
    from pydrake.math import RollPitchYaw

    arm = models.FLOATING_HAND
    plant, _, inst, _, pc = _arm(arm)
    # no link of it can touch anything: only the gripper it carries meets the scene
    for i in range(1, 7):
        assert not plant.GetCollisionGeometriesForBody(plant.GetBodyByName(f"link{i}", inst))
    down = np.diag([1.0, -1.0, -1.0])  # the flange at zero: z down, x along the base's x
    X = _flange(plant, inst, pc, np.zeros(6))
    assert np.allclose(X.translation(), 0) and np.allclose(X.rotation().matrix(), down)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = np.concatenate([rng.uniform(-1, 1, 3), rng.uniform(-1.2, 1.2, 3)])
        X = _flange(plant, inst, pc, q)
        assert np.allclose(X.translation(), q[:3], atol=1e-12)
        # yaw about z, then pitch about the turned y, then roll about the turned x
        R = RollPitchYaw(q[5], q[4], q[3]).ToRotationMatrix().matrix()
        assert np.allclose(X.rotation().matrix(), R @ down, atol=1e-12)
    kinds = [type(plant.GetJointByName(j, inst)).__name__ for j in arm.joint_names]
    assert kinds == ["PrismaticJoint"] * 3 + ["RevoluteJoint"] * 3
