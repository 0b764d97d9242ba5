"""The second look: LookAtPlanner and the controller's look stage, through their contexts."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.perception import PointCloud

from egrasp_drake.systems.drake_values import to_point_cloud
from egrasp_drake.systems.grasp_systems import CUT_OFFSET, GraspOutcome, LookAtPlanner
from egrasp_drake.systems.perception import NearOcclusion, near_occlusion
from egrasp_drake.systems.pick import PickController, PickParams
from egrasp_drake.systems.scenario import load_scenario
from egrasp_drake.systems.validation import LOOK_DISTANCE, GraspValidator
from tests.grasp_systems.conftest import HOME
from tests.grasp_systems.test_pick_controller import Runner, make


@pytest.fixture(scope="module")
def planner():
    wrist = load_scenario("tabletop").cameras[0].pose.GetDeterministicValue()
    return LookAtPlanner(GraspValidator("ur10_class", "robotiq_2f85", wrist_camera=wrist))


def look(planner, points, q=HOME, occlusion=None):
    ctx = planner.CreateDefaultContext()
    planner.GetInputPort("target_cloud").FixValue(
        ctx, to_point_cloud(points) if len(points) else PointCloud(0)
    )
    planner.GetInputPort("arm.position_measured").FixValue(ctx, q)
    if occlusion is not None:
        planner.GetInputPort("target_occlusion").FixValue(ctx, occlusion)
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


def test_near_occlusion_measures_the_outline_along_the_robots_pixels():
    h, w = 120, 160
    own = np.zeros((h, w), bool)
    own[80:, 80:] = True  # a finger in the lower right quarter
    target = np.zeros((h, w), bool)
    target[40:80, 60:100] = True  # a square sitting on the finger's top edge: 1 side of 4 cut
    occ = near_occlusion(own, target)
    # outline: 4 x 40 - 4 corners = 156 pixels; within 3 px of the finger: the bottom row and
    # the last 3 rows of the two sides where they overlap the finger's columns
    assert 0.1 < occ.share < 0.3
    u, v = occ.away
    assert u < 0 and v < 0 and abs(np.hypot(u, v) - 1) < 1e-9  # up and left of the finger
    apart = np.zeros((h, w), bool)
    apart[5:30, 5:30] = True
    assert near_occlusion(own, apart).share == 0.0
    assert near_occlusion(np.zeros((h, w), bool), target) == NearOcclusion()
    with pytest.raises(ValueError, match=r"\(120, 160\).*\(10, 10\)"):
        near_occlusion(own, np.zeros((10, 10), bool))


def test_a_close_target_cut_by_the_fingers_is_looked_at_again_away_from_them(planner):
    v = planner.validator
    X_WC = v.camera_pose(HOME)
    in_view = X_WC.translation() + 0.9 * LOOK_DISTANCE[1] * X_WC.rotation().matrix()[:, 2]
    pts = blob(in_view, seed=1)
    assert look(planner, pts, occlusion=NearOcclusion(0.05, (0.0, -1.0))) is None  # a little
    q = look(planner, pts, occlusion=NearOcclusion(0.4, (0.0, -1.0)))  # fingers below it
    assert q is not None
    X = v.camera_pose(q)
    d_C = X.rotation().inverse().multiply(pts.mean(axis=0) - X.translation())
    up = np.degrees(np.arctan2(d_C[1], d_C[2]))  # image down is +y
    assert abs(up - np.degrees(-CUT_OFFSET)) < 3.5  # above the image centre, by the offset
    assert abs(np.degrees(np.arctan2(d_C[0], d_C[2]))) < 3.5
    assert LOOK_DISTANCE[0] - 1e-3 <= np.linalg.norm(d_C) <= LOOK_DISTANCE[1] + 1e-3
    with pytest.raises(ValueError, match="cut_share 0"):
        LookAtPlanner(v, cut_share=0)
    with pytest.raises(ValueError, match="cut_offset 1.0"):
        LookAtPlanner(v, cut_offset=1.0)
