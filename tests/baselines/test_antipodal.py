"""The GPD-style antipodal sampler: behaviour on clouds with known geometry."""

import subprocess
import sys

import numpy as np
import pytest

from egrasp_drake import GraspEstimationError
from egrasp_drake.estimation.gripper import AG95, ROBOTIQ_2F85
from egrasp_drake.estimation.synthetic import box_surface, plane_patch
from egrasp_drake.methods.antipodal import AntipodalSampler, estimate_normals
from egrasp_drake.methods.registry import make_method
from tests.baselines.helpers import complete_scene, contact_normals, hand_hits
from tests.estimation.scenes import tabletop

COS_FRICTION = np.cos(np.radians(20.0))


@pytest.mark.parametrize("shape", ["box", "can"])
@pytest.mark.parametrize("yaw", [0.3, 1.9])
def test_best_grasp_closes_across_opposite_faces(shape, yaw):
    target, normals, env = complete_scene(shape, yaw=yaw)
    grasp = AntipodalSampler(ROBOTIQ_2F85).estimate(target, env)
    contacts = contact_normals(grasp, target, normals)
    assert contacts is not None, "nothing between the pads"
    n_left, n_right = contacts
    # the surface under each pad faces that pad: outward normals -x_G and +x_G, within the friction
    # cone
    assert -n_left[0] >= COS_FRICTION, n_left
    assert n_right[0] >= COS_FRICTION, n_right
    assert n_left @ n_right <= -np.cos(
        np.radians(40.0)
    )  # opposed: both within the cone of one line
    # the opening spans the object without exceeding the stroke
    assert grasp.width <= ROBOTIQ_2F85.max_opening + 1e-12
    if shape == "can":  # across the diameter, not the height
        assert abs(grasp.closing[2]) < 0.2


@pytest.mark.parametrize("shape", ["box", "can"])
def test_candidates_are_ranked_and_the_hands_miss_the_table(shape):
    target, _, env = complete_scene(shape)
    m = AntipodalSampler(ROBOTIQ_2F85)
    grasp = m.estimate(target, env)
    assert len(grasp.candidates) == m.params.num_selected  # a clean scene has plenty
    costs = [c.cost for c in grasp.candidates]
    assert costs == sorted(costs)
    assert grasp.candidates[0].cost == grasp.cost
    for c in grasp.candidates:
        hits = hand_hits(c, env)
        assert hits["finger_left"] == hits["finger_right"] == hits["housing"] == 0, hits
        # a proper frame, approach into the object (from above the table)
        R = c.T_WG[:3, :3]
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.isclose(np.linalg.det(R), 1.0)
        assert np.allclose(R[:, 1], np.cross(R[:, 2], R[:, 0]), atol=1e-9)


def test_hands_avoid_a_wall_beside_the_object():
    scene = tabletop("can", seed=3, sigma=0.002, wall=True)
    grasp = AntipodalSampler(ROBOTIQ_2F85).estimate(scene.target, scene.environment)
    for c in grasp.candidates:
        hits = hand_hits(c, scene.environment)
        assert hits["finger_left"] + hits["finger_right"] + hits["housing"] <= 2, hits


def test_noisy_single_views_still_give_grasps_with_clear_hands():
    for name in ("can", "box", "apple", "pen"):
        scene = tabletop(name, seed=1, sigma=0.005)
        grasp = AntipodalSampler(ROBOTIQ_2F85).estimate(scene.target, scene.environment)
        assert grasp.mode == "antipodal" and grasp.ellipsoid is not None
        hits = hand_hits(grasp, scene.environment)
        assert hits["finger_left"] + hits["finger_right"] + hits["housing"] <= 2, (name, hits)


def test_deterministic_for_a_seed():
    scene = tabletop("apple", seed=2)
    a = AntipodalSampler(AG95, seed=5).estimate(scene.target, scene.environment)
    b = AntipodalSampler(AG95, seed=5).estimate(scene.target, scene.environment)
    assert np.array_equal(a.T_WG, b.T_WG) and a.width == b.width


def test_normals_point_outwards_on_a_box():
    surf = box_surface([0.1, 0.08, 0.06], 3000, seed=0)
    n = estimate_normals(surf.points, 20, center=np.zeros(3))
    # away from the edges the PCA normal is the face normal
    interior = np.sum(np.abs(surf.points) < np.array([0.04, 0.03, 0.02]), axis=1) >= 2
    assert np.median(np.einsum("ij,ij->i", n[interior], surf.normals[interior])) > 0.99


@pytest.mark.parametrize(
    "bad, match",
    [
        (None, "target cloud is None"),
        (np.zeros((5, 3)), "target cloud"),
        (np.zeros((20, 2)), "target cloud"),
        (np.full((50, 3), np.nan), "target cloud"),
        ("not a cloud", "target cloud"),
    ],
)
def test_bad_input_is_a_grasp_estimation_error(bad, match):
    with pytest.raises(GraspEstimationError, match=match):
        AntipodalSampler(AG95).estimate(bad)


def test_bad_parameters_are_named():
    with pytest.raises(GraspEstimationError, match="unknown parameter"):
        AntipodalSampler(AG95, num_sample=3)
    with pytest.raises(GraspEstimationError, match="num_samples"):
        AntipodalSampler(AG95, num_samples=0)
    with pytest.raises(GraspEstimationError, match="friction_deg"):
        AntipodalSampler(AG95, friction_deg=95)
    with pytest.raises(GraspEstimationError, match="gripper"):
        AntipodalSampler(params=None, gripper="ag95")


def test_no_feasible_hand_is_explained():
    # a sheet of paper flat on the table: every hand would put its fingers into the table
    sheet = plane_patch((0.8, 0.0, 0.001), (0, 0, 1), 0.2, 3000, 1)
    table = plane_patch((0.8, 0.0, 0.0), (0, 0, 1), 0.8, 20000, 0)
    with pytest.raises(
        GraspEstimationError, match="no collision-free hand.*environment in the fingers"
    ):
        AntipodalSampler(ROBOTIQ_2F85).estimate(sheet, table)


def test_registered_by_name_and_layer_1_only():
    scene = tabletop("can", seed=0)
    m = make_method("antipodal", ROBOTIQ_2F85, num_samples=10)
    assert m.name == "antipodal" and m.params.num_samples == 10
    assert m.estimate(scene.target, scene.environment).gripper is ROBOTIQ_2F85
    code = (
        "import sys\nimport egrasp_drake.methods.antipodal\n"
        "assert 'pydrake' not in sys.modules and 'torch' not in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
