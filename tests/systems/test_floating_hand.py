"""The free-floating hand (``models.FLOATING_HAND``, the clutter-removal benchmarks' hand):
the station drives it through the arm's ports, it reaches and holds a commanded pose under
gravity, its start pose is out of the fixed camera's view, and the validator's IK plans
for it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import Simulator

from egrasp_drake.apps.bench.grid import VgnSettings
from egrasp_drake.apps.vgn_clutter import hand_scenario
from egrasp_drake.systems import models
from egrasp_drake.systems.drake_values import label_array
from egrasp_drake.systems.scenario import load_scenario, support_surface_pose
from egrasp_drake.systems.station import make_station, station_port_sizes
from tests.systems.conftest import SIM
from tests.systems.test_station import expected_ports


@pytest.fixture(scope="module")
def floating():
    base = load_scenario(SIM / "vgn_clutter.yaml")
    s = hand_scenario(dataclasses.replace(base, objects=[]), VgnSettings(mode="packed"))
    assert s.arm.model == "ur10_class"  # (the default hand is the arm: unchanged)
    s = hand_scenario(
        dataclasses.replace(base, objects=[]), VgnSettings(mode="packed", hand="floating")
    )
    return s, make_station(s)


def _grasp_frame_pose(station, ctx, s):
    plant = station.GetSubsystemByName("plant")
    pc = plant.GetMyContextFromRoot(ctx)
    g = plant.GetModelInstanceByName(s.gripper.name)
    return plant.GetFrameByName(s.gripper.spec.grasp_frame, g).CalcPoseInWorld(pc)


def test_the_floating_hand_stands_over_the_workspace_with_an_arms_ports(floating):
    s, station = floating
    assert s.arm.model == models.FLOATING_HAND.name
    ws = VgnSettings(mode="packed")
    top = support_surface_pose(s).translation()[2]
    centre = np.array(ws.workspace_origin[:2]) + 0.5 * ws.workspace_size
    X_WB = s.arm.base_pose.GetDeterministicValue()
    assert np.allclose(X_WB.translation(), [*centre, top]) and np.allclose(
        X_WB.rotation().matrix(), np.eye(3)
    )
    # the same ports as a station with an arm: the pick drives either the same way
    assert station_port_sizes(station) == expected_ports(s)
    # at the start pose the hand is 0.8 m over the workspace, pointing down, out of the view
    ctx = station.CreateDefaultContext()
    X = _grasp_frame_pose(station, ctx, s)
    assert X.rotation().col(2)[2] < -0.999
    assert np.allclose(X.translation()[:2], centre, atol=1e-9) and X.translation()[2] > top + 0.5
    plant = station.GetSubsystemByName("plant")
    robot = {
        int(b)
        for name in (s.arm.name, s.gripper.name)
        for b in plant.GetBodyIndices(plant.GetModelInstanceByName(name))
    }
    labels = set(np.unique(label_array(station.GetOutputPort("camera.label_image").Eval(ctx))))
    assert labels and not labels & robot, labels & robot
    # ... and the view does see the workspace's table: the camera is not looking elsewhere
    (table,) = plant.GetBodyIndices(plant.GetModelInstanceByName("table"))
    assert int(table) in labels


def test_a_commanded_pose_is_reached_and_held_under_gravity(floating):
    s, station = floating
    home = s.arm.q0()
    # 45 cm down, turned 34 degrees, tilted 30 and 17 degrees: a grasp from the side above
    q_cmd = home + np.array([0.08, -0.05, -0.45, 0.6, 0.52, -0.3])
    ctx = station.CreateDefaultContext()
    station.GetInputPort(f"{s.arm.name}.position").FixValue(ctx, q_cmd)
    station.GetInputPort(f"{s.gripper.name}.position").FixValue(ctx, [0.05])
    Simulator(station, ctx).AdvanceTo(1.5)
    q = station.GetOutputPort(f"{s.arm.name}.position_measured").Eval(ctx)
    x = station.GetOutputPort(f"{s.arm.name}.state_estimated").Eval(ctx)
    assert np.abs(q - q_cmd).max() < 1e-4 and np.abs(x[6:]).max() < 1e-3
    # the flange is where the pose says: the base, the offsets, then yaw, pitch, roll, z down
    plant = station.GetSubsystemByName("plant")
    arm = plant.GetModelInstanceByName(s.arm.name)
    X = plant.GetFrameByName("flange", arm).CalcPoseInWorld(plant.GetMyContextFromRoot(ctx))
    R = RollPitchYaw(q_cmd[5], q_cmd[4], q_cmd[3]).ToRotationMatrix().matrix()
    want = s.arm.base_pose.GetDeterministicValue() @ RigidTransform(
        RotationMatrix(R @ np.diag([1.0, -1.0, -1.0])), q_cmd[:3]
    )
    assert np.linalg.norm(X.translation() - want.translation()) < 1e-4
    assert np.abs(X.rotation().matrix() - want.rotation().matrix()).max() < 1e-4


def test_the_validators_ik_plans_a_tilted_grasp_for_the_floating_hand(floating):
    from egrasp_drake.estimation.ellipsoid import Ellipsoid
    from egrasp_drake.estimation.grasp_types import Grasp
    from egrasp_drake.systems.validation import GraspValidator, GraspValidatorParams

    s, _ = floating
    X_WB = s.arm.base_pose.GetDeterministicValue()
    validator = GraspValidator(
        s.arm.model,
        s.gripper.model,
        X_WB,
        # the clutter-removal grids' pregrasp, held as tightly as the grasp (2 mm an axis)
        params=GraspValidatorParams(
            pregrasp_distance=0.05, position_tolerance=0.002, pregrasp_tolerance=0.002
        ),
    )
    # a grasp 5 cm over the table, 11 cm from the workspace's centre, its approach 50 degrees
    # from straight down (as the side camera's view gives)
    R = RollPitchYaw(np.radians(180 - 50), 0.0, np.radians(30)).ToRotationMatrix()
    T = RigidTransform(R, X_WB.translation() + [0.1, -0.05, 0.05]).GetAsMatrix4()
    ell = Ellipsoid(T[:3, 3], np.array([0.03, 0.03, 0.05]), np.eye(3), "pca")  # (not read)
    result = validator.validate(Grasp(T, 0.05, ell, 0.0, 0.0, 0.0))
    assert result.ok, result.summary()
    ctx = validator.plant.CreateDefaultContext()
    X_WG = result.grasp.X_WG
    for q, want in (
        (result.q_pregrasp, X_WG @ RigidTransform([0.0, 0.0, -0.05])),
        (result.q_grasp, X_WG),
    ):
        validator.plant.SetPositions(ctx, validator.arm, q)
        X = validator.G.CalcPoseInWorld(ctx)
        assert np.abs(X.translation() - want.translation()).max() < 0.002 + 1e-6
        # within the validator's tolerances (its IK stops at their edge nearest the seed)
        angle = (X.rotation().inverse() @ want.rotation()).ToAngleAxis().angle()
        assert angle < np.radians(2.0) + 1e-6
