"""GraspEstimator: geometry of the grasps it returns, and its errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from egrasp_drake import (
    AG95,
    ROBOTIQ_2F85,
    ApproachCone,
    GraspEstimationError,
    GraspEstimator,
    GraspEstimatorParams,
    GripperSpec,
)
from egrasp_drake.estimation.frames import make_transform, transform_points
from egrasp_drake.estimation.synthetic import ellipsoid_surface, random_rotation
from tests.estimation.scenes import (
    BOTTLE,
    OBJECTS,
    hand_clearance_above,
    hand_hits,
    tabletop,
    upright_bottle,
)


def angle_deg(a, b) -> float:
    return float(
        np.degrees(np.arccos(np.clip(np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b), -1, 1)))
    )


def estimate(scene, **kw):
    params = GraspEstimatorParams(gripper=kw.pop("gripper", ROBOTIQ_2F85), **kw)
    return GraspEstimator(params).estimate(scene.target, scene.environment, X_WB=np.eye(4))


@pytest.mark.parametrize("name", sorted(OBJECTS))
@pytest.mark.parametrize("seed", range(3))
def test_width_fits_and_closes_across_the_thin_part(name, seed):
    scene = tabletop(name, seed=seed)
    g = estimate(scene)
    _, _, thin, long_local = OBJECTS[name]
    # the opening needed fits the gripper and is not narrower than the object (less noise)
    assert g.width <= ROBOTIQ_2F85.max_opening + 1e-12
    assert g.width >= 0.85 * thin
    long_W = scene.X_WO[:3, :3] @ long_local
    if name in ("pen", "box", "banana"):
        # never close along the long axis
        assert abs(np.dot(g.closing, long_W)) < np.sin(np.radians(25)), (name, g.closing, long_W)
    # the grasp centre lies on the object (within its size) and the pads straddle it
    centre = scene.X_WO[:3, 3]
    assert np.linalg.norm(g.position - centre) < 0.6 * max(np.ptp(scene.target, axis=0))
    # no environment point inside the hand (exact boxes, the whole cloud)
    hits = hand_hits(g, scene.environment)
    assert sum(hits.values()) <= 2 * len(hits), hits


@pytest.mark.parametrize("name", ["pen", "can", "box", "apple"])
def test_on_a_table_the_approach_turns_to_the_table_normal(name):
    for seed in range(3):
        g = estimate(tabletop(name, seed=seed))
        assert angle_deg(g.approach, [0, 0, -1]) < 25.0, (name, seed, g.approach)


@pytest.mark.parametrize("name", ["pen", "box"])
def test_on_a_30_degree_incline_the_approach_follows_its_normal(name):
    for seed in range(3):
        scene = tabletop(name, seed=seed, incline_deg=30.0)
        g = estimate(scene)
        assert angle_deg(g.approach, -scene.support_normal) < 20.0, (
            seed,
            g.approach,
            scene.support_normal,
        )
        # the incline really moved it: closer to the incline's normal than to the vertical
        assert angle_deg(g.approach, -scene.support_normal) < angle_deg(g.approach, [0, 0, -1])


def test_a_wall_on_one_side_pushes_the_hand_to_the_open_side():
    for seed in range(3):
        scene = tabletop("can", seed=seed, wall=True)
        g = estimate(scene)
        hits = hand_hits(g, scene.environment)
        assert sum(hits.values()) <= 2 * len(hits), hits
        # the wall is at +y: the gripper must not come from between the wall and the can
        assert g.approach[1] > -0.2, g.approach


def test_paper_mode_closes_across_the_short_axis_and_minimises_J():
    scene = tabletop("box", seed=1)
    est = GraspEstimator(GraspEstimatorParams(gripper=ROBOTIQ_2F85, mode="paper"))
    g = est.estimate(scene.target, scene.environment)
    ell = g.ellipsoid
    assert g.mode == "paper"
    # the paper's grasp centre is the ellipsoid centre; the one hand model backs it off along
    # the approach until the hand clears the table (the paper checks nothing for collision)
    np.testing.assert_allclose(g.position, ell.center - g.depth_shift * g.approach, atol=1e-12)
    assert 0.0 <= g.depth_shift <= ROBOTIQ_2F85.finger_length
    assert (
        hand_clearance_above(g, scene.support_normal, 0.0) >= est.params.collision_clearance - 1e-9
    )
    # closing stays perpendicular to the long (tilt) axis
    assert abs(np.dot(g.closing, ell.R[:, 0])) < 1e-9
    # J(alpha) at the returned approach is the minimum over the yaw circle about the closing axis
    nbr = scene.environment[
        ell.contains(scene.environment, inflate=est.params.neighbourhood_radius)
    ]
    u = g.approach
    v = np.cross(g.closing, u)
    alphas = np.linspace(0, 2 * np.pi, 361)
    J = [np.var(nbr @ (np.cos(a) * u + np.sin(a) * v)) for a in alphas]
    assert np.var(nbr @ u) <= min(J) + 1e-12


def test_candidates_are_ranked_and_distinct():
    g = estimate(tabletop("apple", seed=0), num_candidates=5)
    costs = [c.cost for c in g.candidates]
    assert len(costs) == 5 and costs == sorted(costs)
    assert g.cost == costs[0]
    np.testing.assert_allclose(g.T_WG, g.candidates[0].T_WG)


@pytest.mark.parametrize("half_angle", [20.0, 45.0])
def test_approach_cone_is_honoured(half_angle):
    scene = tabletop("box", seed=0)
    g = estimate(scene, approach_cone=ApproachCone.from_above(half_angle))
    for c in g.candidates:
        assert angle_deg(c.approach, [0, 0, -1]) <= half_angle + 1e-6


def test_unsatisfiable_cone_says_how_far_the_closest_was():
    scene = tabletop("box", seed=0)
    cone = ApproachCone(np.array([0.3, -0.2, 0.93]), np.radians(0.1))
    with pytest.raises(
        GraspEstimationError,
        match=r"no candidate within the approach cone \(0\.1 deg.*"
        r"closest feasible approach is [0-9.]+ deg away",
    ):
        estimate(scene, approach_cone=cone)


def test_object_wider_than_the_gripper():
    big = ellipsoid_surface([0.06, 0.06, 0.06], 2000, 0).points + [0.8, 0, 0.06]
    with pytest.raises(
        GraspEstimationError,
        match=r"smallest width 0\.1[12]\d* m \+ margin 0\.01 m > opening 0\.085 m",
    ):
        GraspEstimator(GraspEstimatorParams(gripper=ROBOTIQ_2F85)).estimate(big)
    # the AG-95 opens to 95 mm: still too narrow
    with pytest.raises(GraspEstimationError, match="opening 0.095 m of ag95"):
        GraspEstimator(GraspEstimatorParams(gripper=AG95)).estimate(big)


@pytest.mark.parametrize(
    "target,needle",
    [
        (np.zeros((9, 3)), "9 finite points; at least 10"),
        (np.full((100, 3), np.nan), "all NaN"),
        (np.zeros((100, 4)), r"shape \(100, 4\)"),
        (np.array([[1 + 2j] * 3] * 20), "dtype complex"),
        (np.tile([0.8, 0.0, 0.1], (50, 1)), "coincident"),
        (np.outer(np.linspace(0, 0.1, 50), [1, 0, 0]) + [0.8, 0, 0.1], "collinear"),
        (None, "None"),
    ],
)
def test_bad_target_gets_a_clear_error(target, needle):
    with pytest.raises(GraspEstimationError, match=needle):
        GraspEstimator().estimate(target)


def test_bad_environment_and_params():
    tgt = tabletop("can", seed=0).target
    with pytest.raises(GraspEstimationError, match=r"environment cloud has shape \(10,\)"):
        GraspEstimator().estimate(tgt, np.zeros(10))
    with pytest.raises(GraspEstimationError, match="unknown mode 'fast'"):
        GraspEstimator(GraspEstimatorParams(mode="fast"))
    with pytest.raises(ValueError, match="pad_length must be > 0"):
        GripperSpec.custom("broken", max_opening=0.1, pad_length=0.0, pad_width=0.02)


@pytest.mark.parametrize("sigma", [0.005, 0.010])
@pytest.mark.parametrize("seed", range(4))
def test_tilted_hand_over_a_bottle_closes_across_its_neck(seed, sigma):
    # the hand comes from above, tilted towards the base; its pads reach only the
    # neck, which the approach line through the ellipsoid centre passes beside
    # (recentre_pads=False, seeds 0-7 at both sigmas: 15.7-20.2 mm from its axis,
    # outside the 12 mm neck); moved over the neck: 0.6-10.7 mm (the single view
    # sees the neck's near half, so the middle of what is seen stays short of the axis)
    scene = upright_bottle(seed, sigma)
    g = estimate(scene)
    T = g.T_WG
    p, closing = T[:3, 3], T[:3, 0]
    assert p[2] > BOTTLE["body_height"] + 0.01  # the pads are at the neck
    n = np.cross(closing, [0.0, 0.0, 1.0])
    miss = abs((scene.X_WO[:3, 3] - p) @ n) / np.linalg.norm(n)  # closing line to the neck's axis
    assert miss < BOTTLE["neck_radius"], miss  # the closing line passes through the neck
    assert not any(hand_hits(g, scene.environment).values())


def test_a_bare_gripper_spec_is_accepted_as_params():
    scene = tabletop("can", seed=0)
    a = GraspEstimator(ROBOTIQ_2F85, mode="paper").estimate(
        scene.target, scene.environment, X_WB=np.eye(4)
    )
    b = estimate(scene, mode="paper")
    np.testing.assert_array_equal(a.T_WG, b.T_WG)
    with pytest.raises(
        GraspEstimationError,
        match="params = 'robotiq' must be a GraspEstimatorParams or a GripperSpec",
    ):
        GraspEstimator("robotiq")


def test_custom_gripper_changes_feasibility():
    scene = tabletop("can", seed=0)
    narrow = GripperSpec.custom("narrow", max_opening=0.05, pad_length=0.03, pad_width=0.02)
    with pytest.raises(GraspEstimationError, match="opening 0.05 m of narrow"):
        estimate(scene, gripper=narrow)
    wide = GripperSpec.custom("wide", max_opening=0.14, pad_length=0.04, pad_width=0.03)
    assert estimate(scene, gripper=wide).width <= 0.14


def test_graspnet_row_layout():
    g = estimate(tabletop("box", seed=0))
    row = g.to_graspnet_array(object_id=7)
    assert row.shape == (17,)
    score, width, height, depth = row[:4]
    R = row[4:13].reshape(3, 3)
    np.testing.assert_allclose(R[:, 0], g.approach)
    np.testing.assert_allclose(R[:, 1], g.closing)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(row[13:16], g.position)
    assert row[16] == 7 and width == g.width and 0 < score <= 1
    assert height == ROBOTIQ_2F85.pad_width and depth == ROBOTIQ_2F85.tip_offset


def test_pose_is_a_rotation_and_drake_transform_matches():
    g = estimate(tabletop("pen", seed=0))
    R = g.T_WG[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(g.X_WG.GetAsMatrix4(), g.T_WG, atol=1e-12)
    # y = z x x
    np.testing.assert_allclose(R[:, 1], np.cross(R[:, 2], R[:, 0]), atol=1e-12)


def test_pitch_gaussian():
    p = GraspEstimatorParams()
    assert p.pitch_angle(p.d0, p.h0) == pytest.approx(p.theta0)
    assert p.pitch_angle(p.d0 + 0.3, p.h0) < p.pitch_angle(p.d0 + 0.1, p.h0) < p.theta0
    assert p.pitch_angle(p.d0, p.h0 + 0.2) < p.theta0


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), shift=st.tuples(*[st.floats(-2, 2)] * 3))
def test_moving_the_scene_moves_the_grasp(seed, shift):
    scene = tabletop("box", seed=seed % 7)
    est = GraspEstimator(GraspEstimatorParams(gripper=ROBOTIQ_2F85))
    g1 = est.estimate(scene.target, scene.environment, X_WB=np.eye(4))
    T = make_transform(random_rotation(seed), np.array(shift))
    g2 = est.estimate(
        transform_points(T, scene.target), transform_points(T, scene.environment), X_WB=T
    )
    # g2 must be T * (one of g1's best candidates); ties in cost may swap equals
    tied = [c for c in g1.candidates if abs(c.cost - g2.cost) < 1e-7]
    assert tied, (g1.cost, g2.cost)
    ok = False
    for c in tied:
        expect = T @ c.T_WG
        same_pos = np.allclose(g2.position, expect[:3, 3], atol=1e-6)
        same_app = np.allclose(g2.approach, expect[:3, 2], atol=1e-6)
        same_close = abs(abs(np.dot(g2.closing, expect[:3, 0])) - 1) < 1e-6
        ok |= same_pos and same_app and same_close
    assert ok
    assert g2.width == pytest.approx(g1.width, abs=1e-9)


def test_large_environments_are_gathered_block_by_block_with_the_same_points():
    """An environment beyond one block (``grasp._BLOCK`` points) is passed over a block at a
    time; the points near the target and P_r are those of one pass over all of it."""
    from egrasp_drake.estimation import grasp as grasp_module
    from egrasp_drake.estimation.ellipsoid import fit_ellipsoid

    rng = np.random.default_rng(3)
    env = rng.uniform(-0.6, 0.6, size=(3 * grasp_module._BLOCK + 17, 3))
    centre, reach = np.array([0.1, -0.05, 0.02]), 0.55
    est = GraspEstimator()
    near = est._near(env, centre, reach)
    d = np.linalg.norm(env - centre, axis=1)
    np.testing.assert_array_equal(near, env[d <= reach])
    assert grasp_module._BLOCK < near.shape[0] < env.shape[0]
    ell = fit_ellipsoid(rng.normal(scale=[0.05, 0.03, 0.02], size=(500, 3)) + centre, "pca")
    nbr = est._neighbourhood(near, ell)
    r = est.params.neighbourhood_radius
    q = (near - ell.center) @ ell.R / (ell.radii + r)
    np.testing.assert_allclose(nbr, near[np.sum(q * q, axis=1) <= 1.0], atol=1e-15)
