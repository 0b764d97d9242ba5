"""GraspGroup: the ranked grasps of every method as arrays (graspnetAPI's model)."""

import numpy as np
import pytest

from egrasp_drake import ROBOTIQ_2F85, GraspEstimator
from egrasp_drake.estimation.frames import make_transform, rot_z
from egrasp_drake.estimation.grasp_types import Grasp, GraspGroup
from tests.estimation.scenes import tabletop


@pytest.fixture(scope="module")
def grasp():
    scene = tabletop("apple", seed=0)
    return GraspEstimator(ROBOTIQ_2F85, num_candidates=5).estimate(scene.target, scene.environment)


def test_candidates_are_a_group_whose_rows_are_the_grasps(grasp):
    cands = grasp.candidates
    assert isinstance(cands, GraspGroup) and len(cands) >= 2
    first = cands[0]
    assert isinstance(first, Grasp)
    np.testing.assert_array_equal(first.T_WG, grasp.T_WG)
    assert (first.width, first.cost, first.mode) == (grasp.width, grasp.cost, grasp.mode)
    # iteration, negative indices and slices agree with the arrays
    assert [c.cost for c in cands] == cands.cost.tolist()
    np.testing.assert_array_equal(cands[-1].T_WG, cands.T_WG[-1])
    tail = cands[1:]
    assert isinstance(tail, GraspGroup) and len(tail) == len(cands) - 1
    np.testing.assert_array_equal(tail.width, cands.width[1:])
    with pytest.raises(IndexError, match="out of range"):
        cands[len(cands)]


def test_graspnet_rows_follow_graspnet_conventions(grasp):
    rows = grasp.candidates.to_graspnet_array(object_id=7)
    assert rows.shape == (len(grasp.candidates), 17)
    T = grasp.candidates.T_WG[2]
    row = rows[2]
    # graspnet's x is our approach (z_G), its y our closing (x_G)
    R = row[4:13].reshape(3, 3)
    np.testing.assert_allclose(R[:, 0], T[:3, 2])
    np.testing.assert_allclose(R[:, 1], T[:3, 0])
    np.testing.assert_allclose(R[:, 2], T[:3, 1])
    np.testing.assert_allclose(row[13:16], T[:3, 3])
    assert row[0] == pytest.approx(1.0 / (1.0 + grasp.candidates.cost[2]))
    assert row[1] == grasp.candidates.width[2]
    assert (row[2], row[3], row[16]) == (
        ROBOTIQ_2F85.pad_width,
        ROBOTIQ_2F85.tip_offset,
        7.0,
    )
    # a single grasp's row is the group's
    np.testing.assert_array_equal(grasp.to_graspnet_array(7), rows[0])


def _group(poses, costs):
    return GraspGroup(
        T_WG=np.array(poses),
        width=np.full(len(poses), 0.05),
        cost=np.array(costs, dtype=float),
        pitch=np.zeros(len(poses)),
        yaw=np.zeros(len(poses)),
        closing_axis=np.zeros(len(poses), dtype=int),
        depth_shift=np.zeros(len(poses)),
    )


def test_sort_and_nms_keep_the_best_of_each_distinct_hand():
    base = make_transform(np.eye(3), [0.5, 0.0, 0.1])
    # 3 mm and 3 degrees away: the same hand; the half turn about the approach: the same hand
    near = make_transform(rot_z(np.radians(3.0)), [0.503, 0.0, 0.1])
    flipped = make_transform(rot_z(np.pi), [0.5, 0.0, 0.1])
    # 20 mm away: another hand
    other = make_transform(np.eye(3), [0.52, 0.0, 0.1])
    g = _group([near, other, flipped, base], [0.3, 0.2, 0.4, 0.1])
    ranked = g.sort_by_score()
    assert ranked.cost.tolist() == [0.1, 0.2, 0.3, 0.4]
    assert g.sort_by_score(reverse=True).cost.tolist() == [0.4, 0.3, 0.2, 0.1]
    kept = ranked.nms()
    assert kept.cost.tolist() == [0.1, 0.2]
    np.testing.assert_array_equal(kept.T_WG[0], base)
    np.testing.assert_array_equal(kept.T_WG[1], other)
    # a mask takes the rows it selects
    assert g.take(g.cost < 0.25).cost.tolist() == [0.2, 0.1]


def test_a_group_refuses_rows_that_do_not_match():
    with pytest.raises(ValueError, match=r"T_WG must be \(K, 4, 4\)"):
        GraspGroup(T_WG=np.zeros((2, 3, 3)))
    with pytest.raises(ValueError, match="width must have one row per grasp"):
        GraspGroup(T_WG=np.zeros((2, 4, 4)), width=np.zeros(3))
