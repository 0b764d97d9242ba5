"""A single view's hidden back (estimation/completion.py): a standing round body's front arcs
are mirrored behind their common axis, nothing else is; the estimator then holds a standing
bottle across its axis (with the hand moved back over the centre, ``hold_over_centre``), and
the grasp LeafSystem hands the camera's pose on to a method that takes it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from egrasp_drake.estimation.completion import mirror_hidden_back
from egrasp_drake.estimation.frames import make_transform
from egrasp_drake.estimation.truth import _box, _cyl, sample_union, visible_from
from tests.estimation.scenes import upright_bottle

UP = np.array([0.0, 0.0, 1.0])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def single_view(solids, camera, sigma=0.005, seed=0):
    """What ``camera`` sees of the union of ``solids`` standing on z = 0, with noise."""
    rng = np.random.default_rng(seed)
    pts = sample_union(solids, rng, density=2.5e5)
    pts = pts[pts[:, 2] > 1e-3]  # (the base stands on the table)
    pts = pts[visible_from(pts, camera, solids)]
    return pts + rng.normal(scale=sigma, size=pts.shape)


CAMERA = np.array([0.35, -0.25, 0.45])  # 0.5 m to the side of the objects, 0.45 m up
AT = np.array([0.7, 0.0])


def view_axes(camera=CAMERA):
    v = AT - camera[:2]
    v /= np.linalg.norm(v)
    return v, np.array([-v[1], v[0]])


@pytest.mark.parametrize("sigma", [0.0, 0.005])
@pytest.mark.parametrize(
    "solid, camera",
    [
        (_cyl(0.0325, 0.165, (0.7, 0.0, 0.0825)), CAMERA),
        (_cyl(0.045, 0.12, (0.7, 0.0, 0.06)), CAMERA),
        (_cyl(0.03, 0.10, (0.7, 0.0, 0.05)), np.array([0.2, 0.3, 0.3])),
    ],
    ids=["bottle-body", "jar", "can-seen-from-elsewhere"],
)
def test_a_round_bodys_back_is_put_behind_its_axis(solid, camera, sigma):
    seen = single_view([solid], camera, sigma)
    v, _ = view_axes(camera)
    back = mirror_hidden_back(seen, camera, UP, seen[:, 2], noise=sigma)
    assert back.shape == seen.shape  # the whole body, mirrored
    # the seen front lies towards the camera; with its mirror image the cloud is centred on
    # the axis (to 2 mm), along the view and across it
    assert (seen[:, :2] - AT).mean(axis=0) @ v < -0.010
    both = np.concatenate((seen, back))
    np.testing.assert_allclose((both[:, :2] - AT).mean(axis=0) @ v, 0.0, atol=0.002)
    # the mirror is square to the view: each point moves along it (to a degree), level
    # (those seen beyond the centre, forwards)
    move = (back - seen)[:, :2]
    far = np.linalg.norm(move, axis=1) > 1e-3
    assert np.all(
        np.abs(move[far] @ v) >= np.cos(np.radians(1.0)) * np.linalg.norm(move[far], axis=1)
    )
    np.testing.assert_allclose(back[:, 2], seen[:, 2])


@pytest.mark.parametrize(
    "solid",
    [
        _box((0.12, 0.08, 0.05), (0.7, 0.0, 0.025), rot_z(math.atan2(0.25, 0.35))),  # face-on
        _box((0.158, 0.062, 0.038), (0.7, 0.0, 0.019), rot_z(0.5)),  # a glasses case, turned
        _box((0.09, 0.05, 0.18), (0.7, 0.0, 0.09), rot_z(0.3)),  # a standing box
    ],
    ids=["box-face-on", "flat-box-turned", "tall-box-turned"],
)
@pytest.mark.parametrize("sigma", [0.0, 0.005, 0.015])
def test_a_box_is_not_mirrored(solid, sigma):
    # (at 15 mm of noise the points below the table, the noise's, form arc-like slabs: they
    # are not judged; Table 1 seed 19's glasses case was mirrored by them)
    seen = single_view([solid], CAMERA, sigma)
    assert mirror_hidden_back(seen, CAMERA, UP, seen[:, 2], noise=sigma).shape == (0, 3)


def test_nothing_is_mirrored_seen_from_straight_above_or_without_enough_points():
    can = _cyl(0.033, 0.12, (0.7, 0.0, 0.06))
    above = np.array([0.7, 0.0, 0.6])
    seen = single_view([can], above, 0.003)
    assert mirror_hidden_back(seen, above, UP, seen[:, 2], noise=0.003).shape == (0, 3)
    few = single_view([can], CAMERA, 0.003)[:25]
    assert mirror_hidden_back(few, CAMERA, UP, few[:, 2], noise=0.003).shape == (0, 3)


def test_slabs_below_the_support_are_not_judged():
    # the points below the support are its noise (at 15 mm they can look like arcs: Table 1
    # seed 19's glasses case was mirrored by two such slabs); the same can, its heights taken
    # from a plane above it, is left alone
    can = single_view([_cyl(0.033, 0.12, (0.7, 0.0, 0.06))], CAMERA, 0.003)
    assert mirror_hidden_back(can, CAMERA, UP, can[:, 2], noise=0.003).shape == can.shape
    below = can[:, 2] - 0.125
    assert mirror_hidden_back(can, CAMERA, UP, below, noise=0.003).shape == (0, 3)
    # nor do arcs count that hold too few of the points (a few round slabs under a box)
    box = single_view([_box((0.08, 0.08, 0.10), (0.7, 0.0, 0.17))], CAMERA, 0.003)
    both = np.concatenate((can[can[:, 2] < 0.045], box))
    assert mirror_hidden_back(both, CAMERA, UP, both[:, 2], noise=0.003).shape == (0, 3)


def test_two_bodies_side_by_side_are_not_one_round_body():
    # a can and a box beside it, one "target" (a bad mask): the slabs disagree on an axis
    pair = [_cyl(0.033, 0.12, (0.7, -0.03, 0.06)), _box((0.05, 0.09, 0.06), (0.72, 0.07, 0.03))]
    seen = single_view(pair, CAMERA, 0.003)
    assert mirror_hidden_back(seen, CAMERA, UP, seen[:, 2], noise=0.003).shape == (0, 3)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_standing_bottle_is_held_across_its_axis_when_the_camera_is_known(seed):
    from egrasp_drake.estimation.grasp import GraspEstimator
    from egrasp_drake.estimation.gripper import AG95

    scene = upright_bottle(seed=seed)
    axis = scene.X_WO[:2, 3]
    est = GraspEstimator(AG95)
    X_WC = make_transform(np.eye(3), scene.camera)
    with_view = est.estimate(scene.target, scene.environment, X_WB=np.eye(4), X_WC=X_WC)
    blind = est.estimate(scene.target, scene.environment, X_WB=np.eye(4))
    off = with_view.T_WG[:2, 3] - axis
    assert np.linalg.norm(off) < 0.004, off
    # without the camera the seen front pulls the hand towards it, as before
    v = axis - scene.camera[:2]
    v /= np.linalg.norm(v)
    assert (blind.T_WG[:2, 3] - axis) @ v < (with_view.T_WG[:2, 3] - axis) @ v
    # the grasp closes across the axis: the body's full width between the pads
    assert with_view.width >= 0.065


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_hand_over_a_tall_objects_top_is_placed_over_its_centre(seed):
    # without the camera: the hand 10 cm above the bottle's centre, on an approach tilted
    # about 9 degrees, is placed again over the centre (within the seen front's 5 mm)
    from egrasp_drake.estimation.grasp import GraspEstimator
    from egrasp_drake.estimation.gripper import AG95

    scene = upright_bottle(seed=seed)
    axis = scene.X_WO[:2, 3]
    over = GraspEstimator(AG95).estimate(scene.target, scene.environment, X_WB=np.eye(4))
    off = GraspEstimator(AG95, hold_over_centre=False).estimate(
        scene.target, scene.environment, X_WB=np.eye(4)
    )
    assert over.T_WG[2, 3] - over.ellipsoid.center[2] > AG95.pad_length
    assert np.linalg.norm(over.T_WG[:2, 3] - axis) < 0.005
    assert np.linalg.norm(off.T_WG[:2, 3] - axis) > 0.007
    # the same approach and opening: only the hand's place along the table moved
    assert over.T_WG[:3, 2] @ off.T_WG[:3, 2] > np.cos(np.radians(1.0))


def test_the_grasp_system_gives_the_camera_pose_only_to_a_method_that_takes_it():
    from pydrake.common.value import AbstractValue
    from pydrake.math import RigidTransform

    from egrasp_drake.estimation.errors import GraspEstimationError
    from egrasp_drake.systems.drake_values import to_point_cloud
    from egrasp_drake.systems.grasp_systems import GraspEstimationSystem

    seen = {}

    class WithView:
        def estimate(self, target, environment=None, X_WB=None, X_WC=None):
            seen["with"] = X_WC
            raise GraspEstimationError("no grasp")

    class Blind:
        def estimate(self, target, environment=None, X_WB=None):
            seen["blind"] = True
            raise GraspEstimationError("no grasp")

    cloud = to_point_cloud(np.random.default_rng(0).uniform(-0.05, 0.05, (50, 3)))
    X_WC = RigidTransform([0.1, 0.2, 0.5])
    for method in (WithView(), Blind()):
        system = GraspEstimationSystem(method)
        ctx = system.CreateDefaultContext()
        system.GetInputPort("target_cloud").FixValue(ctx, AbstractValue.Make(cloud))
        system.GetInputPort("X_WC").FixValue(ctx, AbstractValue.Make(X_WC))
        assert not system.GetOutputPort("grasp").Eval(ctx)
    np.testing.assert_allclose(seen["with"][:3, 3], [0.1, 0.2, 0.5])
    assert seen["blind"] is True
