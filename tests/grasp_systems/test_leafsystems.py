"""TargetExtractionSystem and EllipsoidGraspSystem through their contexts."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource

from egrasp_drake import ROBOTIQ_2F85, GraspEstimator, GraspEstimatorParams
from egrasp_drake.estimation.camera import CameraIntrinsics, backproject_depth
from egrasp_drake.estimation.frames import transform_points
from egrasp_drake.estimation.synthetic import ellipsoid_surface
from egrasp_drake.systems.drake_values import (
    depth_image,
    from_point_cloud,
    label_image,
    to_point_cloud,
)
from egrasp_drake.systems.grasp_systems import EllipsoidGraspSystem, GraspOutcome
from egrasp_drake.systems.perception import (
    NEAR_RING,
    LabelPrompt,
    PointNoise,
    TargetExtractionParams,
    TargetExtractionSystem,
)
from tests.estimation.scenes import tabletop

K = CameraIntrinsics.from_fov(160, 120, 87.0, 58.0)
# camera 0.6 m above the table, looking straight down
R_WC = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
X_WC = RigidTransform(RotationMatrix(R_WC), [0.8, 0.0, 0.6])
BOX_LABEL, TABLE_LABEL = 5, 1
BOX_HALF = 0.03  # a 6 x 6 x 5 cm box centred under the camera


def box_on_table_images():
    """Analytic depth and label images of a box top (0.05 m high) on the table."""
    u, v = np.meshgrid(np.arange(K.width), np.arange(K.height))
    x = (u - K.cx) / K.fx
    y = (v - K.cy) / K.fy
    depth = np.full((K.height, K.width), 0.6, dtype=np.float32)
    labels = np.full((K.height, K.width), TABLE_LABEL, dtype=np.int16)
    top = (np.abs(x * 0.55) <= BOX_HALF) & (np.abs(y * 0.55) <= BOX_HALF)
    # the box's sides are hidden from straight above; its top is at depth 0.55
    depth[top] = 0.55
    labels[top] = BOX_LABEL
    return depth, labels, top


def extraction_context(system, depth, labels=None):
    ctx = system.CreateDefaultContext()
    system.GetInputPort("depth_image").FixValue(ctx, depth_image(depth))
    if labels is not None:
        system.GetInputPort("label_image").FixValue(ctx, label_image(labels))
    system.GetInputPort("X_WC").FixValue(ctx, X_WC)
    return ctx


def test_label_extraction_matches_layer_one_and_geometry():
    depth, labels, top = box_on_table_images()
    system = TargetExtractionSystem(
        TargetExtractionParams(
            K, target_label=BOX_LABEL, environment_voxel=0.0, environment_stride=1
        )
    )
    ctx = extraction_context(system, depth, labels)
    target = from_point_cloud(system.GetOutputPort("target_cloud").Eval(ctx))
    env = from_point_cloud(system.GetOutputPort("environment_cloud").Eval(ctx))
    assert system.GetOutputPort("status").Eval(ctx) == ""
    # the same points as back-projecting the mask with layer 1 and moving them to W
    expect = transform_points(X_WC.GetAsMatrix4(), backproject_depth(depth, K, mask=top))
    assert target.shape == expect.shape
    np.testing.assert_allclose(np.sort(target, axis=0), np.sort(expect, axis=0), atol=1e-6)
    # geometry: the box top at z = 0.05 inside the footprint, the table at z = 0
    np.testing.assert_allclose(target[:, 2], 0.05, atol=1e-6)
    assert np.all(np.abs(target[:, :2] - [0.8, 0.0]) <= BOX_HALF + 1e-6)
    np.testing.assert_allclose(env[:, 2], 0.0, atol=1e-6)
    assert env.shape[0] == depth.size - top.sum()


def test_prompt_pixel_extraction_and_its_errors():
    depth, _, top = box_on_table_images()
    v, u = np.argwhere(top)[len(np.argwhere(top)) // 2]
    system = TargetExtractionSystem(
        TargetExtractionParams(
            K, prompt_pixel=(int(u), int(v)), environment_voxel=0.0, environment_stride=1
        )
    )
    ctx = extraction_context(system, depth)
    target = from_point_cloud(system.GetOutputPort("target_cloud").Eval(ctx))
    assert target.shape[0] == top.sum()
    np.testing.assert_allclose(target[:, 2], 0.05, atol=1e-6)
    on_table = TargetExtractionSystem(TargetExtractionParams(K, prompt_pixel=(2, 2)))
    ctx = extraction_context(on_table, depth)
    assert "support plane" in on_table.GetOutputPort("status").Eval(ctx)
    assert from_point_cloud(on_table.GetOutputPort("target_cloud").Eval(ctx)).shape[0] == 0
    outside = TargetExtractionSystem(TargetExtractionParams(K, prompt_pixel=(500, 2)))
    assert "outside the 160x120 image" in outside.GetOutputPort("status").Eval(
        extraction_context(outside, depth)
    )


def test_empty_view_and_missing_label_are_reported():
    system = TargetExtractionSystem(TargetExtractionParams(K, target_label=BOX_LABEL))
    ctx = extraction_context(
        system, np.zeros((K.height, K.width), np.float32), np.zeros((K.height, K.width))
    )
    assert system.GetOutputPort("status").Eval(ctx).startswith("empty view")
    depth, _, _ = box_on_table_images()
    ctx = extraction_context(system, depth)  # no label image connected
    assert "no label image" in system.GetOutputPort("status").Eval(ctx)
    with pytest.raises(ValueError, match="target_label .* or prompt_pixel"):
        TargetExtractionSystem(TargetExtractionParams(K))


def test_gaussian_noise_on_target_points_is_seeded():
    depth, labels, _ = box_on_table_images()
    params = dict(target_label=BOX_LABEL, gaussian_sigma=0.01, environment_voxel=0.0)
    a = TargetExtractionSystem(TargetExtractionParams(K, seed=3, **params))
    b = TargetExtractionSystem(TargetExtractionParams(K, seed=3, **params))
    ta = from_point_cloud(
        a.GetOutputPort("target_cloud").Eval(extraction_context(a, depth, labels))
    )
    tb = from_point_cloud(
        b.GetOutputPort("target_cloud").Eval(extraction_context(b, depth, labels))
    )
    np.testing.assert_array_equal(ta, tb)
    # sigma within 15 % (about 1000 points per axis)
    assert 0.0085 < np.std(ta[:, 2]) < 0.0115


def test_a_target_prompt_port_names_the_target_and_the_noise_is_a_context_parameter():
    # the pick diagram's extraction: the target on the target_prompt input (here the label
    # image's mask, as the simulation app makes it), the noise a parameter of each context
    depth, labels, top = box_on_table_images()
    by_label = TargetExtractionSystem(
        TargetExtractionParams(K, target_label=BOX_LABEL, gaussian_sigma=0.01, seed=3)
    )
    by_prompt = TargetExtractionSystem(TargetExtractionParams(K, prompt_input=True))
    assert by_prompt.num_numeric_parameter_groups() == 0  # (the noise is an abstract one)
    ctx = extraction_context(by_prompt, depth)
    prompt = LabelPrompt(BOX_LABEL).get_output_port()
    prompt_ctx = prompt.get_system().CreateDefaultContext()
    prompt.get_system().get_input_port().FixValue(prompt_ctx, label_image(labels))
    by_prompt.GetInputPort("target_prompt").FixValue(ctx, prompt.Eval(prompt_ctx))
    clean = from_point_cloud(by_prompt.GetOutputPort("target_cloud").Eval(ctx))
    assert clean.shape[0] == top.sum()
    np.testing.assert_allclose(clean[:, 2], 0.05, atol=1e-6)  # no noise by default
    by_prompt.set_noise(ctx, PointNoise(0.01, 3))
    noisy = from_point_cloud(by_prompt.GetOutputPort("target_cloud").Eval(ctx))
    expect = from_point_cloud(
        by_label.GetOutputPort("target_cloud").Eval(extraction_context(by_label, depth, labels))
    )
    np.testing.assert_array_equal(noisy, expect)  # the same draw as the parameters' noise
    # a fresh context of the same system is untouched by the first one's trial
    fresh = extraction_context(by_prompt, depth)
    by_prompt.GetInputPort("target_prompt").FixValue(fresh, prompt.Eval(prompt_ctx))
    np.testing.assert_array_equal(
        from_point_cloud(by_prompt.GetOutputPort("target_cloud").Eval(fresh)), clean
    )
    # without a prompt on the port, it says the target is not named
    unnamed = extraction_context(by_prompt, depth)
    assert "no target named" in by_prompt.GetOutputPort("status").Eval(unnamed)


def f32(x):
    return np.asarray(x, dtype=np.float32).astype(np.float64)


def grasp_context(system, target, env, X_WB=None):
    ctx = system.CreateDefaultContext()
    system.GetInputPort("target_cloud").FixValue(ctx, to_point_cloud(target))
    system.GetInputPort("environment_cloud").FixValue(ctx, to_point_cloud(env))
    if X_WB is not None:
        system.GetInputPort("X_WB").FixValue(ctx, X_WB)
    return ctx


def test_grasp_system_matches_the_estimator():
    scene = tabletop("box", seed=0)
    params = GraspEstimatorParams(gripper=ROBOTIQ_2F85)
    system = EllipsoidGraspSystem(params)
    X_WB = RigidTransform([0.05, -0.1, 0.0])
    ctx = grasp_context(system, scene.target, scene.environment, X_WB)
    outcome = system.GetOutputPort("grasp").Eval(ctx)
    assert isinstance(outcome, GraspOutcome) and outcome.error == ""
    expect = GraspEstimator(params).estimate(
        f32(scene.target), f32(scene.environment), X_WB=X_WB.GetAsMatrix4()
    )
    np.testing.assert_allclose(outcome.grasp.T_WG, expect.T_WG, atol=1e-12)
    X_WG = system.GetOutputPort("X_WG").Eval(ctx)
    np.testing.assert_allclose(X_WG.GetAsMatrix4(), expect.T_WG, atol=1e-12)
    # the grasp sits on the box (centre within 3 cm) and its width fits
    assert np.linalg.norm(X_WG.translation()[:2] - scene.X_WO[:2, 3]) < 0.03
    assert outcome.grasp.width <= ROBOTIQ_2F85.max_opening


def test_grasp_system_reports_failure_without_raising():
    system = EllipsoidGraspSystem(GraspEstimatorParams(gripper=ROBOTIQ_2F85))
    big = ellipsoid_surface([0.07, 0.07, 0.07], 1500, 0).points + [0.8, 0, 0.07]
    ctx = grasp_context(system, big, np.zeros((0, 3)))
    outcome = system.GetOutputPort("grasp").Eval(ctx)
    assert outcome.grasp is None and "too wide" in outcome.error and not outcome
    assert system.GetOutputPort("X_WG").Eval(ctx).IsExactlyIdentity()


def test_diagram_from_images_to_grasp():
    depth, labels, _ = box_on_table_images()
    builder = DiagramBuilder()
    d = builder.AddSystem(ConstantValueSource(AbstractValue.Make(depth_image(depth))))
    lab = builder.AddSystem(ConstantValueSource(AbstractValue.Make(label_image(labels))))
    pose = builder.AddSystem(ConstantValueSource(AbstractValue.Make(X_WC)))
    ext = builder.AddSystem(
        TargetExtractionSystem(TargetExtractionParams(K, target_label=BOX_LABEL))
    )
    est = builder.AddSystem(EllipsoidGraspSystem(GraspEstimatorParams(gripper=ROBOTIQ_2F85)))
    builder.Connect(d.get_output_port(), ext.GetInputPort("depth_image"))
    builder.Connect(lab.get_output_port(), ext.GetInputPort("label_image"))
    builder.Connect(pose.get_output_port(), ext.GetInputPort("X_WC"))
    builder.Connect(ext.GetOutputPort("target_cloud"), est.GetInputPort("target_cloud"))
    builder.Connect(ext.GetOutputPort("environment_cloud"), est.GetInputPort("environment_cloud"))
    builder.ExportOutput(est.GetOutputPort("grasp"), "grasp")
    diagram = builder.Build()
    outcome = diagram.GetOutputPort("grasp").Eval(diagram.CreateDefaultContext())
    # only the 6 x 6 cm top face is seen: the estimator must close across it from above
    assert outcome.grasp is not None, outcome.error
    g = outcome.grasp
    assert np.degrees(np.arccos(-g.approach[2])) < 25
    assert abs(g.closing[2]) < 0.4
    assert np.linalg.norm(g.position[:2] - [0.8, 0.0]) < 0.02


def test_target_occlusion_reports_a_target_cut_by_a_finger_too_near_for_depth():
    depth, labels, top = box_on_table_images()
    system = TargetExtractionSystem(TargetExtractionParams(K, target_label=BOX_LABEL))
    clear = system.GetOutputPort("target_occlusion").Eval(extraction_context(system, depth, labels))
    assert clear.share == 0.0
    rows = np.nonzero(top.any(axis=1))[0]
    cut = depth.copy()
    cut[rows[len(rows) // 2] :, :] = 0.0  # a finger over the lower half of the view
    occ = system.GetOutputPort("target_occlusion").Eval(extraction_context(system, cut, labels))
    # the outline of the visible half: its bottom row (next to the finger) and the sides up to
    # NEAR_RING pixels from the finger, i.e. NEAR_RING - 1 rows above the bottom one
    half = top.copy()
    half[rows[len(rows) // 2] :, :] = False
    h, w = np.ptp(np.nonzero(half)[0]) + 1, np.ptp(np.nonzero(half)[1]) + 1
    outline = 2 * w + 2 * (h - 2)
    assert occ.share == pytest.approx((w + 2 * (NEAR_RING - 1)) / outline)
    assert occ.away[1] < -0.9  # the target lies above the finger in the image
    target = from_point_cloud(
        system.GetOutputPort("target_cloud").Eval(extraction_context(system, cut, labels))
    )
    assert 0 < target.shape[0] < top.sum()  # the hidden half is missing from the cloud
