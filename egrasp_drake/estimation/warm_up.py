"""Compile (or load from numba's cache) the estimator's kernels ahead of the first estimate:
``python -m egrasp_drake.estimation.warm_up`` (:mod:`egrasp_drake.estimation.kernels`)."""

from __future__ import annotations

import time

import numpy as np

from egrasp_drake.estimation import kernels
from egrasp_drake.estimation.errors import GraspEstimationError
from egrasp_drake.estimation.grasp import GraspEstimator
from egrasp_drake.estimation.gripper import ROBOTIQ_2F85
from egrasp_drake.estimation.synthetic import cylinder_surface, plane_patch, resting_on_table


def warm_up() -> float:
    """Compile (or load from numba's cache) every kernel by estimating grasps on a small
    synthetic scene in both modes (a noisy can on a table beside a wall); returns the seconds
    it took.  Raises ``RuntimeError`` without numba."""
    rng = np.random.default_rng(0)
    can, _ = resting_on_table(cylinder_surface(0.0335, 0.101, 1500, rng), np.eye(3), (0.8, 0.0))
    target = can.points + rng.normal(scale=0.003, size=can.points.shape)
    env = np.concatenate(
        (
            plane_patch((0.8, 0.0, 0.0), (0, 0, 1), 0.5, 6000, rng),
            plane_patch((0.8, 0.1, 0.08), (0, 1, 0), 0.16, 1500, rng),
        )
    )
    start = time.perf_counter()
    with kernels.use("numba"):
        for mode in ("adaptive", "paper"):
            try:
                GraspEstimator(ROBOTIQ_2F85, mode=mode).estimate(target, env)
            except GraspEstimationError:
                pass  # (the kernels ran all the same)
    return time.perf_counter() - start


if __name__ == "__main__":
    print(f"the estimator's numba kernels compiled or loaded from the cache in {warm_up():.1f} s")
