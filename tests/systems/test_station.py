"""The simulated station: exactly the DESIGN ports with their sizes, the arm
reaches commanded positions, the gripper reports its opening, X_WC."""

from __future__ import annotations

import time

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from egrasp_drake.systems import models
from egrasp_drake.systems.scenario import load_scenario
from egrasp_drake.systems.station import make_station, set_object_poses, station_port_sizes
from tests.systems.conftest import SIM


def expected_ports(s, sim=True):
    a, g = s.arm.name, s.gripper.name
    ports = {
        f"{a}.position": ("in", 6),
        f"{g}.position": ("in", 1),
        f"{a}.position_measured": ("out", 6),
        f"{a}.state_estimated": ("out", 12),
        f"{g}.state_measured": ("out", 2),
    }
    for c in s.cameras:
        for p in ("rgb_image", "depth_image", "X_WC") + (("label_image",) if sim else ()):
            ports[f"{c.name}.{p}"] = ("out", "abstract")
    if sim:
        ports.update(body_poses=("out", "abstract"), query_object=("out", "abstract"))
    return ports


@pytest.fixture(scope="module")
def tabletop():
    s = load_scenario(SIM / "tabletop.yaml")
    t0 = time.perf_counter()
    station = make_station(s)
    print(f"\nbuild tabletop station: {time.perf_counter() - t0:.3f} s")
    return s, station


@pytest.mark.parametrize("name", ["tabletop", "elfin5_tabletop", "incline", "clutter"])
def test_station_exports_exactly_the_design_ports(name, tabletop):
    s = load_scenario(SIM / f"{name}.yaml")
    station = tabletop[1] if name == "tabletop" else make_station(s)
    assert station_port_sizes(station) == expected_ports(s)
    plant = station.GetSubsystemByName("plant")
    cfg = s.plant_config
    assert plant.time_step() == cfg.time_step == models.CONTACT["time_step"] == 0.005
    assert (
        cfg.sap_near_rigid_threshold == models.CONTACT["sap_near_rigid_threshold"] == 0.1
    )  # docs/simulation.md
    assert plant.get_discrete_contact_approximation().name == "kSap"
    assert plant.get_contact_model().name == "kHydroelasticWithFallback"


def _run(station, s, q_cmd, opening, seconds):
    ctx = station.CreateDefaultContext()
    station.GetInputPort(f"{s.arm.name}.position").FixValue(ctx, q_cmd)
    station.GetInputPort(f"{s.gripper.name}.position").FixValue(ctx, [opening])
    sim = Simulator(station, ctx)
    sim.AdvanceTo(seconds)
    return ctx


@pytest.mark.parametrize("name", ["tabletop", "elfin5_tabletop"])
def test_commanded_arm_position_is_reached(name, tabletop):
    s = load_scenario(SIM / f"{name}.yaml")
    station = tabletop[1] if name == "tabletop" else make_station(s)
    q0 = s.arm.q0()
    q_cmd = q0 + np.array([0.25, -0.15, 0.2, 0.3, -0.25, 0.4])
    ctx = _run(station, s, q_cmd, 0.05, 1.5)
    q = station.GetOutputPort(f"{s.arm.name}.position_measured").Eval(ctx)
    x = station.GetOutputPort(f"{s.arm.name}.state_estimated").Eval(ctx)
    assert np.abs(q - q_cmd).max() < 1e-3  # measured: < 1e-5 rad after 1.5 s
    assert np.allclose(x[:6], q) and np.abs(x[6:]).max() < 1e-2


def test_arm_holds_its_initial_pose_under_gravity(tabletop):
    s, station = tabletop
    ctx = _run(station, s, s.arm.q0(), s.gripper.spec.max_opening, 1.0)
    q = station.GetOutputPort("arm.position_measured").Eval(ctx)
    assert np.abs(q - s.arm.q0()).max() < 1e-4


def test_gravity_compensation_is_the_weight_the_arm_carries(tabletop):
    # the feed-forward (C++: InverseDynamics on the whole state, the arm's rows) is -tau_g of
    # the arm, the gripper and the camera at the arm's joints, whatever the object does
    s, station = tabletop
    plant = station.GetSubsystemByName("plant")
    ff = station.GetSubsystemByName(f"{s.arm.name}.gravity_compensation")
    ctx = station.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    arm = plant.GetModelInstanceByName(s.arm.name)
    q = s.arm.q0() + np.array([0.3, -0.2, 0.4, 0.1, -0.5, 0.7])
    plant.SetPositions(pc, arm, q)
    tau = ff.get_output_port().Eval(ff.GetMyContextFromRoot(ctx))
    rows = [plant.GetJointByName(j, arm).velocity_start() for j in s.arm.spec.joint_names]
    expected = -plant.CalcGravityGeneralizedForces(pc)[rows]
    assert np.abs(expected).max() > 10  # (the shoulder carries the arm: tens of N m)
    np.testing.assert_array_equal(tau, expected)
    (target,) = plant.GetBodyIndices(plant.GetModelInstanceByName(s.objects[0].name))
    plant.SetFreeBodyPose(pc, plant.get_body(target), RigidTransform([0.5, 0.3, 0.4]))
    np.testing.assert_array_equal(ff.get_output_port().Eval(ff.GetMyContextFromRoot(ctx)), tau)


@pytest.mark.parametrize("name", ["tabletop", "elfin5_tabletop"])
def test_gripper_state_reports_the_commanded_opening(name, tabletop):
    """The opening range of the finger models themselves is tested in
    tests/models/test_grippers.py; this checks the station's command and
    state_measured mapping (opening = sum of the finger joints)."""
    s = load_scenario(SIM / f"{name}.yaml")
    station = tabletop[1] if name == "tabletop" else make_station(s)
    g = s.gripper.spec
    # the full stroke at the gripper's speed (AG-95 0.7 s, 2F-85 0.57 s), then 0.3 s to settle
    seconds = 0.5 * g.max_opening / g.finger_speed + 0.3
    for target in (0.0, 0.5 * g.max_opening, g.max_opening, 2 * g.max_opening):
        ctx = _run(station, s, s.arm.q0(), target, seconds)
        o, v = station.GetOutputPort(f"{s.gripper.name}.state_measured").Eval(ctx)
        assert o == pytest.approx(min(target, g.max_opening), abs=0.002)
        assert abs(v) < 1e-3


def test_grip_force_sets_the_finger_effort_limit():
    text = (SIM / "elfin5_tabletop.yaml").read_text().replace("grip_force: 60", "grip_force: 120")
    s = load_scenario(text, source="force.yaml")
    plant = make_station(s).GetSubsystemByName("plant")
    g = plant.GetModelInstanceByName("gripper")
    assert [
        plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices(g)
    ] == [120, 120]


def test_X_WC_is_the_optical_frame_and_matches_the_sensor(tabletop):
    s, station = tabletop
    ctx = station.CreateDefaultContext()
    X_WC = station.GetOutputPort("camera.X_WC").Eval(ctx)
    sensor = station.GetSubsystemByName("rgbd_sensor_camera")
    X_sensor = sensor.body_pose_in_world_output_port().Eval(sensor.GetMyContextFromRoot(ctx))
    assert np.allclose(X_WC.GetAsMatrix4(), X_sensor.GetAsMatrix4(), atol=1e-12)
    plant = station.GetSubsystemByName("plant")
    pc = plant.GetMyContextFromRoot(ctx)
    X_WF = plant.GetFrameByName("flange", plant.GetModelInstanceByName("arm")).CalcPoseInWorld(pc)
    cam = s.cameras[0]
    X_FC = X_WF.inverse() @ X_WC
    expected = cam.pose.GetDeterministicValue() @ RigidTransform(
        [
            models.D455.depth_origin[0],
            models.D455.depth_origin[1],
            models.D455.depth_origin[2] + 0.5 * models.D455.size[2],
        ]
    )
    assert np.allclose(X_FC.GetAsMatrix4(), expected.GetAsMatrix4(), atol=1e-9)
    # eye-in-hand: looking along the approach direction, toed in 10 degrees
    assert np.degrees(np.arccos(X_WC.rotation().col(2) @ X_WF.rotation().col(2))) == pytest.approx(
        10, abs=1e-6
    )


def test_objects_start_at_the_scenario_placement_and_can_be_moved(tabletop):
    from egrasp_drake.systems.scenario import sample_placements

    s, station = tabletop
    plant = station.GetSubsystemByName("plant")
    body = plant.GetBodyByName("can", plant.GetModelInstanceByName("target"))
    ctx = station.CreateDefaultContext()
    X = station.GetOutputPort("body_poses").Eval(ctx)[int(body.index())]
    assert np.allclose(X.GetAsMatrix4(), sample_placements(s)["target"].GetAsMatrix4())
    other = sample_placements(s, seed=5)
    set_object_poses(station, ctx, other)
    X = station.GetOutputPort("body_poses").Eval(ctx)[int(body.index())]
    assert np.allclose(X.GetAsMatrix4(), other["target"].GetAsMatrix4())
