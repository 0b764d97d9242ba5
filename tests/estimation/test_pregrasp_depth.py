"""The adaptive hand's depth leaves its pregrasp clear of the target
(``GraspEstimatorParams.pregrasp_distance``): the VGN protocol fails an attempt on any contact 5 cm
back from the grasp, and a hand whose fingertips end 5 cm past a can's rim stands on the rim
there."""

from __future__ import annotations

import numpy as np
import pytest

from egrasp_drake import ROBOTIQ_2F85, GraspEstimationError, GraspEstimator, GraspEstimatorParams
from egrasp_drake.estimation.frames import rot_z
from egrasp_drake.estimation.synthetic import resting_on_table
from tests.estimation.scenes import OBJECTS, tabletop

XY = (0.6, 0.0)


def truth(name: str, seed: int) -> np.ndarray:
    """The whole noise-free surface of :func:`tabletop`'s object (the same draws)."""
    rng = np.random.default_rng(seed)
    make, R_rest, _, _ = OBJECTS[name]
    yaw = rng.uniform(0, 2 * np.pi)
    surface, _ = resting_on_table(make(rng), rot_z(yaw) @ R_rest, XY)
    return surface.points


def tip_depth(grasp, points: np.ndarray, back: float = 0.0) -> float:
    """How far past the object's nearest point between the pads (along the approach) the
    fingertips reach, with the hand ``back`` from the grasp (negative: short of it)."""
    T = grasp.T_WG
    P = (points - T[:3, 3]) @ T[:3, :3]
    between = (np.abs(P[:, 0]) < 0.5 * grasp.width) & (
        np.abs(P[:, 1]) < 0.5 * grasp.gripper.pad_width
    )
    return float(grasp.gripper.tip_offset - back - P[between, 2].min())


@pytest.mark.parametrize("name", ["can", "box", "apple"])
def test_the_fingertips_at_a_5_cm_pregrasp_stand_clear_of_the_object(name):
    reach = {}
    for pregrasp in (0.0, 0.05):
        params = GraspEstimatorParams(gripper=ROBOTIQ_2F85, pregrasp_distance=pregrasp)
        reach[pregrasp] = []
        for seed in range(4):
            scene = tabletop(name, seed=seed, sigma=0.002, xy=XY)
            g = GraspEstimator(params).estimate(scene.target, scene.environment, X_WB=np.eye(4))
            true = truth(name, seed)
            reach[pregrasp].append(tip_depth(g, true, back=pregrasp or 0.05))
            # the pads still close over at least half their length of the object
            assert tip_depth(g, true) >= 0.5 * ROBOTIQ_2F85.pad_length, (name, seed, pregrasp)
    # 5 cm back, the fingertips stand at least half the 1 cm clearance short of the object
    assert max(reach[0.05]) <= -0.005, reach
    # without the limit they reach as deep as the housing lets them: at the object, or in it
    assert max(reach[0.0]) > -0.005, reach


def test_pregrasp_distance_is_checked():
    with pytest.raises(GraspEstimationError, match="pregrasp_distance = 0.005 must exceed"):
        GraspEstimatorParams(pregrasp_distance=0.005).validate()
    with pytest.raises(GraspEstimationError, match="pregrasp_clearance"):
        GraspEstimatorParams(pregrasp_clearance=-0.01).validate()
    GraspEstimatorParams(pregrasp_distance=0.0).validate()  # 0: no limit
