"""The estimator's contract (issue: grasps collision-free by construction, on every part a
gripper can hold): the true support is never entered, cones hold their axis, candidates are
distinct, flat objects and handles are held, and bad input is refused.  Judged on the exact
geometry the scenes were made from."""

from __future__ import annotations

import numpy as np
import pytest

from egrasp_drake import (
    AG95,
    ROBOTIQ_2F85,
    ApproachCone,
    GraspEstimationError,
    GraspEstimator,
    GraspEstimatorParams,
)
from egrasp_drake.estimation.grasp_types import same_grasp
from egrasp_drake.estimation.synthetic import (
    box_surface,
    drop_hidden_by_support,
    ellipsoid_surface,
    plane_patch,
)
from egrasp_drake.estimation.truth import make_scene
from tests.estimation.scenes import CAMERA, OBJECTS, hand_clearance_above, tabletop

CLEARANCE = GraspEstimatorParams().collision_clearance


def estimate(target, environment, gripper=ROBOTIQ_2F85, **kw):
    return GraspEstimator(GraspEstimatorParams(gripper=gripper, **kw)).estimate(
        target, environment, np.eye(4)
    )


def finger_volume_points(grasp, step=0.001):
    """Points filling the two finger boxes of a grasp at its opening, in W."""
    out = []
    for box in grasp.gripper.collision_boxes(grasp.width)[:2]:
        axes = [np.arange(-h, h + 1e-12, step) for h in box.half_extents]
        g = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3) + box.center
        out.append(g @ grasp.T_WG[:3, :3].T + grasp.T_WG[:3, 3])
    return np.concatenate(out)


@pytest.mark.parametrize("name", sorted(OBJECTS))
@pytest.mark.parametrize("sigma", [0.0, 0.005])
@pytest.mark.parametrize("incline", [0.0, 25.0])
def test_no_grasp_enters_the_true_support(name, sigma, incline):
    for seed in range(2):
        scene = tabletop(name, seed=seed, sigma=sigma, incline_deg=incline)
        # tabletop() turns the table z = 0 about (0.8, 0.1, 0): the true support plane
        n = scene.support_normal
        offset = float(n @ np.array([0.8, 0.1, 0.0]))
        g = estimate(scene.target, scene.environment)
        for c in g.candidates:
            low = hand_clearance_above(c, n, offset)
            assert low >= CLEARANCE - 1e-4, (name, seed, sigma, incline, low)


@pytest.mark.parametrize("gripper", [ROBOTIQ_2F85, AG95])
def test_a_cone_always_holds_its_axis(gripper):
    # an upright can, a cone of 1 degree about -z: the axis itself is a candidate
    scene = tabletop("can", seed=0)
    g = estimate(
        scene.target, scene.environment, gripper=gripper, approach_cone=ApproachCone.from_above(1.0)
    )
    for c in g.candidates:
        assert np.degrees(np.arccos(np.clip(-c.approach[2], -1, 1))) <= 1.0 + 1e-9
    # and a tilted cone's axis too
    axis = np.array([0.3, 0.0, -1.0])
    g = estimate(
        scene.target,
        scene.environment,
        gripper=gripper,
        approach_cone=ApproachCone(axis, np.radians(1.0)),
    )
    assert (
        np.degrees(np.arccos(np.clip(g.approach @ (axis / np.linalg.norm(axis)), -1, 1)))
        <= 1.0 + 1e-9
    )


@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_ranked_candidates_are_distinct(name):
    for seed in range(3):
        scene = tabletop(name, seed=seed)
        g = estimate(scene.target, scene.environment, num_candidates=8)
        cands = g.candidates
        for i in range(len(cands)):
            for j in range(i + 1, len(cands)):
                a, b = cands[i].T_WG, cands[j].T_WG
                far = np.linalg.norm(a[:3, 3] - b[:3, 3]) >= 0.005
                Rr = a[:3, :3].T @ b[:3, :3]
                angle = np.degrees(np.arccos(np.clip(0.5 * (np.trace(Rr) - 1), -1, 1)))
                flip = np.degrees(
                    np.arccos(np.clip(0.5 * (-Rr[0, 0] - Rr[1, 1] + Rr[2, 2] - 1), -1, 1))
                )
                assert far or min(angle, flip) >= 5.0, (name, seed, i, j)
                assert not same_grasp(a, b)


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("view", ["single", "full"])
def test_a_flat_plate_is_held_with_the_fingertips_just_above_the_table(seed, view):
    # 180 x 50 x 8 mm lying on a table: from above, the fingertips at the clearance above the
    # table and the pads across the plate's thickness
    rng = np.random.default_rng(seed)
    yaw = rng.uniform(0, np.pi)
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    surf = box_surface([0.18, 0.05, 0.008], 4000, rng).transformed(
        np.block([[R, np.array([[0.8], [0.1], [0.004]])], [np.zeros((1, 3)), np.ones((1, 1))]])
    )
    surf = drop_hidden_by_support(surf)
    if view == "single":
        surf = surf.visible_from(CAMERA)
    table = plane_patch((0.8, 0.1, 0.0), (0, 0, 1), 0.6, 15000, rng)
    table = table[~((np.abs((table[:, :2] - [0.8, 0.1]) @ R[:2, :2]) <= [0.09, 0.025]).all(axis=1))]
    g = estimate(surf.points, table)
    low = hand_clearance_above(g, [0, 0, 1.0])
    assert CLEARANCE - 1e-6 <= low <= CLEARANCE + 0.003, low  # the fingertips just above the table
    tips = g.position + g.gripper.tip_offset * g.approach
    assert tips[2] < 0.008  # the pads reach across its thickness
    assert abs(g.closing @ (R @ [0, 1.0, 0])) > np.cos(np.radians(20))  # closing across its 50 mm
    assert g.width <= ROBOTIQ_2F85.max_opening


@pytest.mark.parametrize("seed", range(4))
def test_a_pan_too_wide_for_the_stroke_is_held_by_its_handle(seed):
    scene = make_scene("pan", "full", 0.0, "table", seed)
    g = estimate(scene.target_cloud, scene.environment)
    body, handle = scene.target
    # the fingers stay out of the whole object, and the pads close across the handle
    fingers = finger_volume_points(g)
    assert not any(s.contains(fingers, inflate=-0.0005).any() for s in scene.target)
    x = np.arange(-0.5 * g.width, 0.5 * g.width, 5e-4)
    z = np.arange(-g.gripper.tip_offset, g.gripper.tip_offset, 1e-3)
    X, Z = np.meshgrid(x, z)
    closing = (
        np.column_stack((X.ravel(), np.zeros(X.size), Z.ravel())) @ g.T_WG[:3, :3].T + g.T_WG[:3, 3]
    )
    assert handle.contains(closing).any() and not body.contains(closing).any()


def test_a_body_too_wide_with_no_part_to_hold_says_so():
    rng = np.random.default_rng(0)
    ball = ellipsoid_surface([0.06, 0.06, 0.06], 6000, rng).points + [0.8, 0.1, 0.06]
    ball = ball[ball[:, 2] > 1e-3]
    table = plane_patch((0.8, 0.1, 0.0), (0, 0, 1), 0.6, 15000, rng)
    table = table[np.linalg.norm(table[:, :2] - [0.8, 0.1], axis=1) > 0.01]
    with pytest.raises(
        GraspEstimationError,
        match=r"too wide for the gripper.*no collision-free grasp of any of its \d+ parts",
    ):
        estimate(ball, table)


@pytest.mark.parametrize(
    "X_WB, needle",
    [
        (np.full((4, 4), np.nan), "non-finite"),
        (np.zeros((4, 4)), "last row"),
        (np.diag([2.0, 2.0, 2.0, 1.0]), "not a rotation"),
        (np.array([[1, 0.3, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]]), "not a rotation"),
        (np.diag([1.0, 1.0, -1.0, 1.0]), "reflection"),
        (
            np.block(
                [[np.eye(3), np.array([[1e308], [0], [0]])], [np.zeros((1, 3)), np.ones((1, 1))]]
            ),
            "translation",
        ),
    ],
)
def test_a_base_pose_that_is_not_a_rigid_transform_is_refused(X_WB, needle):
    scene = tabletop("can", seed=0)
    with pytest.raises(GraspEstimationError, match=needle):
        GraspEstimator(ROBOTIQ_2F85).estimate(scene.target, scene.environment, X_WB=X_WB)


@pytest.mark.parametrize(
    "changes, needle",
    [
        (dict(housing=(np.nan, 0.07, 0.1)), "housing"),
        (dict(housing=(0.09, 0.07)), "housing"),
        (dict(min_opening=-0.001), "min_opening"),
        (dict(min_opening=0.2), "min_opening"),
        (dict(pad_width=np.nan), "pad_width"),
    ],
)
def test_a_gripper_spec_with_impossible_sizes_is_refused(changes, needle):
    with pytest.raises(ValueError, match=needle):
        ROBOTIQ_2F85.with_(**changes)


@pytest.mark.parametrize(
    "changes, needle",
    [
        (dict(closing_step=0.0), "closing_step"),
        (dict(closing_step=1e-6), "closing_step"),
        (dict(num_candidates=2.5), "num_candidates"),
        (dict(num_candidates=True), "num_candidates"),
        (dict(theta0=np.nan), "theta0"),
        (dict(sigma_d=-1.0), "sigma_d"),
        (dict(yaw_samples=10_000), "yaw_samples"),
        (dict(collision_clearance=np.inf), "collision_clearance"),
        (dict(fit_method="magic"), "fit_method"),
        (dict(flat_wide_end="yes"), "flat_wide_end = 'yes' must be True or False"),
        (dict(low_tilted_last=1), "low_tilted_last = 1 must be True or False"),
    ],
)
def test_estimator_parameters_out_of_range_are_refused(changes, needle):
    with pytest.raises(GraspEstimationError, match=needle):
        GraspEstimator(ROBOTIQ_2F85, **changes)


def test_paper_mode_checks_its_pose_with_the_hand_model():
    for name in ("box", "pen", "can"):
        scene = tabletop(name, seed=0)
        try:
            g = estimate(scene.target, scene.environment, mode="paper")
        except GraspEstimationError as exc:
            assert "not collision-free" in str(exc) or "too wide" in str(exc)
            continue
        assert hand_clearance_above(g, [0, 0, 1.0]) >= CLEARANCE - 1e-9
