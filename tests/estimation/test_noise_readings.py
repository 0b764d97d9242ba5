"""The estimator under the benchmark's heavy point noise, and the paper mode's reading of its
initial frame: the sensor's noise measured apart from the shape's misfit, grasps held about the
object's middle at 15 mm of noise, level closings on lying objects."""

from __future__ import annotations

import numpy as np
import pytest

from egrasp_drake import ROBOTIQ_2F85, GraspEstimator, GraspEstimatorParams
from egrasp_drake.estimation.ellipsoid import fit_ellipsoid
from egrasp_drake.estimation.hand import Surroundings
from egrasp_drake.estimation.shape import local_coordinates, surface_noise
from tests.estimation.scenes import tabletop


@pytest.mark.parametrize("name", ["can", "apple", "box"])
@pytest.mark.parametrize("sigma", [0.005, 0.01, 0.015])
def test_height_noise_measures_the_sensor_noise(name, sigma):
    scene = tabletop(name, seed=1, sigma=sigma)
    surr = Surroundings.from_cloud(scene.environment, support="fit")
    noise = surr.height_noise(scene.target)
    assert 0.7 * sigma <= noise <= 1.3 * sigma, (name, sigma, noise)


def test_height_noise_is_not_the_ellipsoids_misfit():
    # a can is no ellipsoid: the points' spread about the fitted one is half again the noise,
    # their heights' spread over the lid is the noise
    scene = tabletop("can", seed=1, sigma=0.005)
    ell = fit_ellipsoid(scene.target, "auto")
    misfit = surface_noise(local_coordinates(scene.target, ell), ell)
    noise = Surroundings.from_cloud(scene.environment, support="fit").height_noise(scene.target)
    assert misfit > 1.4 * noise
    assert noise <= 1.3 * 0.005


def test_height_noise_without_a_plane_or_points_is_zero():
    scene = tabletop("apple", seed=0, sigma=0.01)
    assert Surroundings.from_cloud(scene.environment, support=None).height_noise(scene.target) == 0
    surr = Surroundings.from_cloud(scene.environment, support="fit")
    assert surr.height_noise(scene.target[:10]) == 0.0


def _estimate(scene, **kw):
    return GraspEstimator(GraspEstimatorParams(gripper=ROBOTIQ_2F85, **kw)).estimate(
        scene.target, scene.environment, X_WB=np.eye(4)
    )


def test_a_low_object_is_held_level_and_down_to_its_support():
    # a 39 mm gamepad-like slab is lower than 1.5 pad lengths: closed level, its pads reaching
    # down to the fingertips' clearance above the table, not stopped at its ellipsoid's centre
    # (which its top's many points pull up); the points' top at 10 mm of noise lies 2 noise
    # widths above the slab's, which the low test allows for
    from egrasp_drake.estimation.synthetic import box_surface

    rng = np.random.default_rng(3)
    size = np.array([0.15, 0.068, 0.039])
    from egrasp_drake.estimation.frames import rot_z
    from egrasp_drake.estimation.synthetic import (
        drop_hidden_by_support,
        plane_patch,
        resting_on_table,
    )
    from tests.estimation.scenes import CAMERA

    surf, X_WO = resting_on_table(box_surface(size, 4000, rng), rot_z(0.4), (0.8, 0.1))
    seen = drop_hidden_by_support(surf).visible_from(CAMERA).points
    target = seen + rng.normal(scale=0.01, size=seen.shape)
    env = plane_patch((0.8, 0.1, 0.0), (0, 0, 1), 0.6, 15000, rng)
    env = env[np.linalg.norm(env[:, :2] - [0.8, 0.1], axis=1) > 0.09]
    g = GraspEstimator(GraspEstimatorParams(gripper=ROBOTIQ_2F85)).estimate(target, env)
    assert abs(g.closing[2]) <= np.sin(np.radians(3.0)) + 1e-9
    tips = g.position + ROBOTIQ_2F85.tip_offset * g.approach
    assert tips[2] < 0.5 * size[2], "the pads stop above the slab's middle"


@pytest.mark.parametrize("seed", range(6))
def test_paper_mode_closes_level_across_a_lying_pen(seed):
    # a lying pen's two short axes differ by less than the noise: where the paper's short axis
    # is the vertical one, its steps close the fingers steeply (one under the pen) or find no
    # free pose; the reading of docs/algorithm.md takes the frame across the middle axis then
    scene = tabletop("pen", seed=seed, sigma=0.005)
    g = _estimate(scene, mode="paper")
    assert abs(g.closing @ scene.support_normal) <= np.sin(np.radians(45.0)) + 1e-9
    assert g.approach @ scene.support_normal < 0


@pytest.mark.parametrize("seed", [1, 4])
def test_the_papers_literal_frame_finds_no_pose_on_some_lying_pens(seed):
    scene = tabletop("pen", seed=seed, sigma=0.005)
    with pytest.raises(Exception, match="not collision-free"):
        _estimate(scene, mode="paper", paper_level_closing=False)
