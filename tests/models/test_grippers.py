"""Grippers: opening range in simulation, the grasp frame, holding a can."""

from __future__ import annotations

import numpy as np
import pytest
from drake_model_helpers import fresh_parser, gripper_opening, lift_with_floating_gripper
from pydrake.multibody.plant import MultibodyPlant

from egrasp_drake.systems import models

GRIPPERS = list(models.GRIPPERS.values())
IDS = list(models.GRIPPERS)


@pytest.mark.parametrize("g", GRIPPERS, ids=IDS)
@pytest.mark.parametrize("which", ["closed", "open"])
def test_opening_range_in_simulation(g, which):
    target = 0.0 if which == "closed" else g.max_opening
    opening, *_ = gripper_opening(g, target)
    assert opening == pytest.approx(target, abs=0.002)


@pytest.mark.parametrize("g", GRIPPERS, ids=IDS)
@pytest.mark.parametrize("target", [0.0, 0.5, 1.0])
def test_grasp_frame_is_midway_between_pads_z_out_x_closing(g, target):
    opening, mid_G, X_WG, X_WM, centres = gripper_opening(g, target * g.max_opening)
    assert np.allclose(mid_G, 0.0, atol=1e-6)
    R = X_WG.rotation().matrix()
    # +x_G from the left pad to the right pad (the closing axis), +z_G out of the gripper
    sep = centres["right"] - centres["left"]
    if np.linalg.norm(sep) > 1e-4:
        assert np.allclose(sep / np.linalg.norm(sep), R[:, 0], atol=1e-6)
    out = X_WG.translation() - X_WM.translation()
    assert np.allclose(out / np.linalg.norm(out), R[:, 2], atol=1e-9)
    assert np.linalg.norm(out) == pytest.approx(g.grasp_depth)
    assert np.allclose(np.cross(R[:, 2], R[:, 0]), R[:, 1])


@pytest.mark.parametrize("g", GRIPPERS, ids=IDS)
def test_model_matches_table(g):
    plant = MultibodyPlant(0.005)
    (inst,) = fresh_parser(plant).AddModelsFromUrl(g.url)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(g.mount_frame, inst))
    plant.Finalize()
    assert plant.num_positions(inst) == 2 and plant.num_actuators(inst) == 2
    assert np.allclose(plant.GetPositionUpperLimits(), [g.max_opening / 2] * 2)
    assert np.allclose(plant.GetPositionLowerLimits(), [0, 0])
    for name in g.finger_joints:
        act = plant.GetJointActuatorByName(name, inst)
        assert act.effort_limit() == g.default_force
        assert g.force_range[0] <= g.default_force <= g.force_range[1]
        assert act.has_controller()
    mass = sum(
        plant.GetBodyByName(b, inst).default_mass() for b in ("base", "left_finger", "right_finger")
    )
    assert mass == pytest.approx(g.mass)
    G = plant.GetFrameByName(g.grasp_frame, inst)
    X = G.GetFixedPoseInBodyFrame()
    assert np.allclose(X.translation(), [0, 0, g.grasp_depth]) and np.allclose(
        X.rotation().matrix(), np.eye(3)
    )
    assert g.tip_depth - g.grasp_depth == pytest.approx(0.5 * g.pad_length)


@pytest.mark.parametrize("g", GRIPPERS, ids=IDS)
def test_geometry_is_the_estimators_gripper_spec(g):
    # one source of truth: the model wraps the estimator's preset, and the
    # force limit of the spec is the top of the model's force range
    from egrasp_drake.estimation.gripper import gripper_by_name

    assert g.spec is gripper_by_name(g.name)
    assert g.spec.max_force == pytest.approx(g.force_range[1])


@pytest.mark.parametrize("time_step", [models.CONTACT["time_step"], 0.01])
@pytest.mark.parametrize("g", GRIPPERS, ids=IDS)
def test_holds_a_can_through_a_20cm_lift_at_4_m_s2(g, time_step):
    r = lift_with_floating_gripper(g, models.OBJECTS["can"], time_step=time_step)
    assert r["width"] < models.OBJECTS["can"].size[0]  # squeezing
    assert r["slip_max"] < 0.5e-3  # measured ~0.01 mm
    assert r["lifted"] == pytest.approx(0.2, abs=1e-3)
