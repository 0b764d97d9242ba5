"""The second look: LookAtPlanner and the controller's look stage, through their contexts."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.perception import PointCloud

from egrasp_drake.systems.drake_values import to_point_cloud
from egrasp_drake.systems.grasp_systems import GraspOutcome, LookAtPlanner
from egrasp_drake.systems.pick import PickController, PickParams
from egrasp_drake.systems.scenario import load_scenario
from egrasp_drake.systems.validation import LOOK_DISTANCE, GraspValidator
from tests.grasp_systems.conftest import HOME
from tests.grasp_systems.test_pick_controller import Runner, make


@pytest.fixture(scope="module")
def planner():
    wrist = load_scenario("tabletop").cameras[0].pose.GetDeterministicValue()
    return LookAtPlanner(GraspValidator("ur10_class", "robotiq_2f85", wrist_camera=wrist))


def look(planner, points, q=HOME):
    ctx = planner.CreateDefaultContext()
    planner.GetInputPort("target_cloud").FixValue(
        ctx, to_point_cloud(points) if len(points) else PointCloud(0)
    )
    planner.GetInputPort("arm.position_measured").FixValue(ctx, q)
    return planner.GetOutputPort("look_positions").Eval(ctx)


def blob(centre, seed=0):
    return np.asarray(centre) + np.random.default_rng(seed).normal(scale=0.02, size=(300, 3))


def test_a_far_target_gets_a_look_that_centres_it_from_close_by(planner):
    v = planner.validator
    centre = np.array([1.1, 0.35, 0.05])
    assert np.linalg.norm(centre - v.camera_pose(HOME).translation()) > LOOK_DISTANCE[1]
    pts = blob(centre)
    q = look(planner, pts)
    assert q is not None and q.shape == HOME.shape
    X_WC = v.camera_pose(q)
    to_target = pts.mean(axis=0) - X_WC.translation()
    dist = np.linalg.norm(to_target)
    assert LOOK_DISTANCE[0] - 1e-3 <= dist <= LOOK_DISTANCE[1] + 1e-3
    angle = np.degrees(np.arccos(to_target @ X_WC.rotation().matrix()[:, 2] / dist))
    assert angle < 3.5  # the gaze constraint's tolerance is 3 deg
    q_lo, q_hi = (
        v.plant.GetPositionLowerLimits()[v.arm_q_index],
        v.plant.GetPositionUpperLimits()[v.arm_q_index],
    )
    assert np.all(q >= q_lo - 1e-6) and np.all(q <= q_hi + 1e-6)


def test_no_look_when_close_enough_already_or_nothing_seen(planner):
    X_WC = planner.validator.camera_pose(HOME)
    in_view = X_WC.translation() + 0.9 * LOOK_DISTANCE[1] * X_WC.rotation().matrix()[:, 2]
    assert look(planner, blob(in_view, seed=1)) is None
    assert look(planner, np.zeros((0, 3))) is None


def test_controller_looks_again_then_plans_from_the_second_view(scene_and_grasp):
    scene, grasp, validation = scene_and_grasp
    p = PickParams()
    c = PickController(6, p, max_opening=0.085)
    ctx = make(c, GraspOutcome(grasp), validation)
    q_look = HOME + np.array([0.3, -0.1, 0.1, 0.0, 0.05, -0.2])
    c.GetInputPort("look_positions").FixValue(ctx, q_look)
    run = Runner(c, ctx)
    s = run.to(p.settle_time + p.period)
    assert s.stage == "look" and s.looks == 1
    T = s.times
    t_end = T["relook"] - p.look_settle_time
    assert t_end - T["look"] >= p.min_look_time - 1e-9
    np.testing.assert_allclose(s.arm_trajectory.value(t_end)[:, 0], q_look, atol=1e-9)
    s = run.to(T["relook"] + p.period)
    assert s.stage == "approach" and s.looks == 2, s.reason
    assert s.times["observe"] >= T["relook"] - 1e-9
    # no second look when the planner has none, or without the input
    ctx2 = make(c, GraspOutcome(grasp), validation)
    c.GetInputPort("look_positions").FixValue(ctx2, None)
    s2 = Runner(c, ctx2).to(p.settle_time + p.period)
    assert s2.stage == "approach" and s2.looks == 1
    s3 = Runner(c, make(c, GraspOutcome(grasp), validation)).to(p.settle_time + p.period)
    assert s3.stage == "approach" and s3.looks == 1
