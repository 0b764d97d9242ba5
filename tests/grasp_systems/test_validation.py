"""GraspValidator: IK and collision checks of grasp candidates."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform

from egrasp_drake import (
    AG95,
    ROBOTIQ_2F85,
    Ellipsoid,
    Grasp,
    GraspEstimator,
    GraspEstimatorParams,
)
from egrasp_drake.estimation.synthetic import plane_patch
from egrasp_drake.systems.validation import GraspValidator
from tests.estimation.scenes import tabletop


@pytest.fixture(scope="module")
def validator():
    return GraspValidator("ur10_class", "robotiq_2f85")


def estimate(scene):
    return GraspEstimator(GraspEstimatorParams(gripper=ROBOTIQ_2F85)).estimate(
        scene.target, scene.environment
    )


def grasp_frame_pose(v: GraspValidator, q_arm) -> RigidTransform:
    ctx = v.plant.CreateDefaultContext()
    q = v.plant.GetPositions(ctx)
    q[v.arm_q_index] = q_arm
    v.plant.SetPositions(ctx, q)
    return v.G.CalcPoseInWorld(ctx)


def angle(Ra, Rb) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(Ra.T @ Rb) - 1) / 2, -1, 1))))


@pytest.mark.parametrize("name", ["can", "box", "pen"])
def test_reachable_grasp_passes_and_the_joint_solutions_realise_it(validator, name):
    scene = tabletop(name, seed=1, xy=(0.85, 0.1))
    result = validator.validate(estimate(scene), scene.environment)
    assert result.ok, result.summary()
    X = result.grasp.X_WG
    p = validator.params
    # forward kinematics of the three solutions: grasp, 10 cm back along the approach, 20 cm up
    Xg = grasp_frame_pose(validator, result.q_grasp)
    assert (
        np.linalg.norm(Xg.translation() - X.translation())
        <= p.position_tolerance * np.sqrt(3) + 1e-6
    )
    assert (
        angle(Xg.rotation().matrix(), X.rotation().matrix())
        <= np.degrees(p.orientation_tolerance) + 1e-3
    )
    Xp = grasp_frame_pose(validator, result.q_pregrasp)
    expect_pre = X.translation() - p.pregrasp_distance * X.rotation().matrix()[:, 2]
    # the pregrasp is held to pregrasp_tolerance and the lift to 5x the grasp's, per axis
    assert np.all(np.abs(Xp.translation() - expect_pre) <= p.pregrasp_tolerance + 1e-6)
    Xl = grasp_frame_pose(validator, result.q_lift)
    assert np.all(
        np.abs(Xl.translation() - (X.translation() + [0, 0, p.lift_height]))
        <= 5 * p.position_tolerance + 1e-6
    )
    # the chosen pose is the candidate's, or the candidate turned half a turn about its approach
    cand = result.grasp
    np.testing.assert_allclose(
        cand.approach, estimate(scene).candidates[result.index].approach, atol=1e-9
    )
    lo = validator.plant.GetPositionLowerLimits()[validator.arm_q_index]
    hi = validator.plant.GetPositionUpperLimits()[validator.arm_q_index]
    for q in (result.q_pregrasp, result.q_grasp, result.q_lift):
        assert np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9)


def test_a_tight_pregrasp_tolerance_puts_the_pregrasp_where_planned(validator):
    # IK pulled towards the grasp's joints lands the pregrasp at its tolerance box's corner: by
    # default a centimetre nearer the object on each axis; the VGN grids, whose protocol fails
    # a contact there, hold it to the grasp's 2 mm
    from egrasp_drake.systems.validation import GraspValidatorParams

    tight = GraspValidator(
        "ur10_class", "robotiq_2f85", params=GraspValidatorParams(pregrasp_tolerance=0.002)
    )
    scene = tabletop("can", seed=1, xy=(0.85, 0.1))
    off = {}
    for v in (validator, tight):
        result = v.validate(estimate(scene), scene.environment)
        assert result.ok, result.summary()
        X = result.grasp.X_WG
        expect = X.translation() - v.params.pregrasp_distance * X.rotation().matrix()[:, 2]
        off[v.params.pregrasp_tolerance] = np.abs(
            grasp_frame_pose(v, result.q_pregrasp).translation() - expect
        )
    assert np.all(off[0.002] <= 0.002 + 1e-6), off
    assert off[0.01].max() > 0.005, off


def test_unreachable_target_is_rejected_with_a_reason(validator):
    scene = tabletop("can", seed=0, xy=(2.0, 0.0))
    result = validator.validate(estimate(scene), scene.environment)
    assert not result.ok and result.grasp is None
    assert result.reports and all("out of reach" in r.reason for r in result.reports), (
        result.summary()
    )


def test_a_low_ceiling_over_the_target_blocks_the_lift(validator):
    scene = tabletop("can", seed=0, xy=(0.85, 0.1))
    ceiling = plane_patch((0.85, 0.1, 0.24), (0, 0, 1), 0.5, 4000, np.random.default_rng(0))
    env = np.concatenate((scene.environment, ceiling))
    grasp = estimate(scene)
    free = validator.validate(grasp, scene.environment)
    blocked = validator.validate(grasp, env)
    assert free.ok
    assert not blocked.ok, blocked.summary()
    assert all(
        "only in collision" in r.reason or "from the environment" in r.reason
        for r in blocked.reports
    ), blocked.summary()


def test_the_table_becomes_one_box_with_its_top_on_the_plane(validator):
    scene = tabletop("box", seed=0)
    boxes = validator._environment_boxes(scene.environment, [scene.X_WO[:3, 3]])
    X, size = boxes[0]
    top = X.translation() + X.rotation().matrix()[:, 2] * size[2] / 2
    assert abs(top[2]) < 2e-3 and abs(X.rotation().matrix()[2, 2]) > 0.999
    assert len(boxes) == 1  # a bare table: nothing off the plane


def test_validator_system_matches_the_validator(validator):
    from egrasp_drake.systems.drake_values import from_point_cloud, to_point_cloud
    from egrasp_drake.systems.grasp_systems import GraspOutcome, GraspValidatorSystem

    scene = tabletop("box", seed=2, xy=(0.85, 0.0))
    grasp = estimate(scene)
    system = GraspValidatorSystem(validator)
    ctx = system.CreateDefaultContext()
    system.GetInputPort("grasp").FixValue(ctx, GraspOutcome(grasp))
    system.GetInputPort("environment_cloud").FixValue(ctx, to_point_cloud(scene.environment))
    system.GetInputPort("arm.position_measured").FixValue(ctx, validator.home)
    out = system.GetOutputPort("validation").Eval(ctx)
    env32 = from_point_cloud(to_point_cloud(scene.environment))
    expect = validator.validate(grasp, env32, q_seed=validator.home)
    assert out.ok and expect.ok and out.index == expect.index
    for a, b in (
        (out.q_pregrasp, expect.q_pregrasp),
        (out.q_grasp, expect.q_grasp),
        (out.q_lift, expect.q_lift),
    ):
        np.testing.assert_allclose(a, b, atol=1e-6)
    system.GetInputPort("grasp").FixValue(ctx, GraspOutcome(None, "nothing"))
    assert system.GetOutputPort("validation").Eval(ctx) is None


def test_a_target_near_the_base_is_not_refused_for_the_table_under_the_base(validator):
    """The observed table reaches under the arm's base (a target 0.5 m away, the
    camera looking down near the base): the base, welded to the world on that
    table, touches it at 0 mm, which is no collision (the moving links still are:
    the other tests)."""
    scene = tabletop("apple", seed=2, xy=(0.5, 0.05))
    rng = np.random.default_rng(0)
    under_base = plane_patch((0.15, 0.0, 0.0), (0, 0, 1), 0.5, 8000, rng)  # x -0.1 .. 0.4
    env = np.concatenate([scene.environment, under_base])
    assert np.any(np.linalg.norm(env[:, :2], axis=1) < 0.05)  # table points at the base's foot
    result = validator.validate(estimate(scene), env)
    assert result.ok, result.summary()
    assert all("base" not in r.reason for r in result.reports)


def test_a_pose_the_arm_reaches_only_folded_into_itself_says_which_links():
    # Table 2, seed 5, the scissors' 17th placement (0.40 m from the Elfin5's base, at its
    # reach's near edge): a grasp from above 2 cm over the table; the arm reaches it only with
    # its upper arm (link2) through its forearm (link4).  Nothing of the environment is near,
    # so "reachable only in collision ... inf mm from the environment" said nothing.
    v = GraspValidator("elfin5", "ag95")
    T = np.array(
        [
            [-0.07125, 0.99746, -0.0003, 0.35184],
            [0.99746, 0.07125, -2e-05, 0.11444],
            [0.0, -0.0003, -1.0, 0.02121],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )
    T[:3, :3] = np.linalg.svd(T[:3, :3])[0] @ np.linalg.svd(T[:3, :3])[2]  # (re-orthonormalised)
    # (the scissors' ellipsoid, roughly: the validator does not read it)
    ell = Ellipsoid(T[:3, 3] - [0, 0, 0.017], np.array([0.1, 0.04, 0.004]), np.eye(3), "pca")
    grasp = Grasp(T, 0.095, ell, 0.0, 0.0, 0.0, gripper=AG95)
    table = plane_patch((0.7, 0.0, 0.0), (0, 0, 1), 0.5, 3000, np.random.default_rng(0))
    result = v.validate(grasp, table)
    assert not result.ok
    (report,) = result.reports
    assert "reachable only in collision within the model: link2 and link4" in report.reason, (
        report.reason
    )
    assert "inf mm" not in report.reason


def test_a_pen_near_the_elfin5s_base_is_reached_by_a_candidate_after_the_fifth():
    # 0.40 m from the Elfin5's base (its reach's near edge) every grasp of the pen straight down
    # folds the upper arm into the forearm, and the estimator's best five are all straight down;
    # the pick offers the validator as many candidates as it tries, and the seventh is reached
    from egrasp_drake.apps.pick import PickOptions, method_params
    from egrasp_drake.systems.validation import GraspValidatorParams

    scene = tabletop("pen", seed=3, xy=(0.40, 0.0))
    offered = method_params(PickOptions(method="adaptive"))["num_candidates"]
    assert offered == GraspValidatorParams().max_candidates == 10
    five, ten = (
        GraspEstimator(GraspEstimatorParams(gripper=AG95, num_candidates=k)).estimate(
            scene.target, scene.environment
        )
        for k in (5, offered)
    )
    assert len(five.candidates) == 5 and len(ten.candidates) > 5
    # the same first five, bit for bit: a pick one of them served is unchanged
    for a, b in zip(five.candidates, ten.candidates[:5], strict=True):
        assert np.array_equal(a.T_WG, b.T_WG) and a.width == b.width
    v = GraspValidator("elfin5", "ag95")
    assert not v.validate(five, scene.environment).ok
    result = v.validate(ten, scene.environment)
    assert result.ok, result.summary()
    assert result.index >= 5
    # the reached grasp holds the pen: seen from above, its centre within 5 mm of the pen's
    # axis and inside its 14 cm length; closing across it
    axis_W = scene.X_WO[:3, :3] @ np.array([0.0, 0.0, 1.0])  # (level: the pen lies flat)
    d = result.grasp.position - scene.X_WO[:3, 3]
    d[2] = 0.0
    assert abs(d @ axis_W) < 0.07
    assert np.linalg.norm(d - (d @ axis_W) * axis_W) < 0.005
    assert abs(result.grasp.closing @ axis_W) < 0.5
