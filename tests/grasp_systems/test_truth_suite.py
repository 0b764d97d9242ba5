"""The truth suite (benchmarks/bench_truth.py) on one held-out seed: grasps judged on the
exact geometry of synthetic scenes by Drake's signed distances.

The estimator was developed on seeds 0-1 of the suite; seed 102 was not looked at while
tuning.  Measured on it with the commit that added this test: see the README ("Grasps judged
on exact geometry").  The floor below is that rate less about two standard errors of a
192-scene sample, so a real regression fails it and sampling noise does not."""

from __future__ import annotations

import collections

import numpy as np
import pytest

from egrasp_drake import ROBOTIQ_2F85, GraspEstimator
from egrasp_drake.estimation.truth import make_scene, truth_suite
from egrasp_drake.systems.judge import GraspJudge, evaluate

SEED = 102
#: measured 0.71 (136/192) on seed 102; a floor ~ 2 standard errors (0.033) below it
FLOOR = 0.64


@pytest.fixture(scope="module")
def records():
    return evaluate(GraspEstimator(ROBOTIQ_2F85), truth_suite(seeds=(SEED,)), ROBOTIQ_2F85)


def test_the_suite_is_feasible_and_the_rate_holds(records):
    feasible = [r for r in records if r.feasible]
    assert len(records) == 192 and len(feasible) >= 180
    rate = np.mean([r.ok for r in feasible])
    by_kind = collections.Counter(r.kind for r in feasible if r.ok)
    assert rate >= FLOOR, (rate, dict(by_kind))


def test_no_grasp_enters_the_true_support(records):
    hits = [(r.key, r.reason) for r in records if r.support_hit]
    assert not hits, hits


def test_the_judge_tells_a_bad_grasp_from_a_good_one():
    # the judge's own witness passes, and the same hand pushed 2 cm into the table fails
    scene = make_scene("box", "full", 0.0, "table", SEED)
    judge = GraspJudge(scene, ROBOTIQ_2F85)
    T, opening = judge.witness()
    assert judge.judge(T, opening).ok
    T2 = T.copy()
    T2[:3, 3] += 0.02 * T[:3, 2]
    verdict = judge.judge(T2, opening)
    assert not verdict.ok and verdict.support_hit and "support" in verdict.reason
    # and a hand beside the object closes on nothing
    T3 = T.copy()
    T3[:3, 3] += 0.2 * T[:3, 0]
    assert judge.judge(T3, opening).misses


@pytest.mark.parametrize("mode", ["paper", "adaptive"])
def test_a_very_noisy_plate_is_not_grasped_through_its_table(mode):
    # 15 mm of noise on a plate 6-12 mm thick: only the table's lower tail passes fit_support's
    # filter (points no higher than the target's bottom + 2 cm), so RANSAC's plane lies a few mm
    # below the table; with two refits the plane stayed 2.4-2.9 mm low and the paper mode's
    # fingers went 1 mm into the true table (seed 101, found by bench_truth.py on seeds 100-102)
    scene = make_scene("plate", "full", 0.015, "table", 101)
    grasp = GraspEstimator(ROBOTIQ_2F85, mode=mode).estimate(
        scene.target_cloud, scene.environment, scene.X_WB
    )
    verdict = GraspJudge(scene, ROBOTIQ_2F85).judge(grasp.T_WG, grasp.width)
    assert not verdict.support_hit, verdict.reason
