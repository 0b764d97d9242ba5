"""Fixtures shared by the controller's tests (test_pick_controller.py, test_look.py)."""

from __future__ import annotations

import numpy as np
import pytest

from egrasp_drake import ROBOTIQ_2F85, GraspEstimator, GraspEstimatorParams
from egrasp_drake.systems.validation import GraspValidator
from tests.estimation.scenes import tabletop

HOME = np.array(
    [-0.2873, -1.7599, 1.8843, -2.1156, -1.4507, 2.879]
)  # sim/tabletop.yaml's observation pose


@pytest.fixture(scope="module")
def validator():
    return GraspValidator("ur10_class", "robotiq_2f85")


@pytest.fixture(scope="module")
def scene_and_grasp(validator):
    scene = tabletop("box", seed=3, xy=(0.85, 0.05))
    grasp = GraspEstimator(GraspEstimatorParams(gripper=ROBOTIQ_2F85)).estimate(
        scene.target, scene.environment
    )
    return scene, grasp, validator.validate(grasp, scene.environment, q_seed=HOME)
