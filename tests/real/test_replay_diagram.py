"""A recorded frame played by the hardware station's replay camera source
through the same perception and estimation systems as simulation gives the
grasp of the direct layer-1 pipeline."""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder

from egrasp_drake import GraspEstimator
from egrasp_drake.estimation.pipeline import estimate_from_frame
from egrasp_drake.estimation.rgbd import load_rgbd, table_frame_pose
from egrasp_drake.estimation.segmentation import Prompt
from egrasp_drake.systems.camera_sources import ReplayCameraSource
from egrasp_drake.systems.drake_values import from_point_cloud
from egrasp_drake.systems.grasp_systems import EllipsoidGraspSystem
from egrasp_drake.systems.perception import TargetExtractionParams, TargetExtractionSystem
from tests.real.conftest import frame_path

PROMPT = (540, 360)  # the soup can of frame 00


def test_replay_source_through_the_perception_and_grasp_systems():
    path = frame_path(0)
    frame = load_rgbd(path)
    T_WC = table_frame_pose(frame.support_plane())
    source = ReplayCameraSource([path], X_WC=RigidTransform(T_WC))
    params = TargetExtractionParams(source.intrinsics, prompt_pixel=PROMPT)
    builder = DiagramBuilder()
    cam = builder.AddSystem(source)
    ext = builder.AddSystem(TargetExtractionSystem(params))
    est = builder.AddSystem(EllipsoidGraspSystem())
    builder.Connect(cam.GetOutputPort("depth_image"), ext.GetInputPort("depth_image"))
    builder.Connect(cam.GetOutputPort("rgb_image"), ext.GetInputPort("rgb_image"))
    builder.Connect(cam.GetOutputPort("X_WC"), ext.GetInputPort("X_WC"))
    builder.Connect(ext.GetOutputPort("target_cloud"), est.GetInputPort("target_cloud"))
    builder.Connect(ext.GetOutputPort("environment_cloud"), est.GetInputPort("environment_cloud"))
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    assert ext.GetOutputPort("status").Eval(ext.GetMyContextFromRoot(ctx)) == ""
    outcome = est.GetOutputPort("grasp").Eval(est.GetMyContextFromRoot(ctx))
    assert outcome.grasp is not None, outcome.error
    # the direct pipeline with the same segmenter, parameters and camera pose
    direct = estimate_from_frame(
        frame,
        Prompt(point=PROMPT),
        segmenter=params.make_segmenter(),
        method=GraspEstimator(),
        T_WC=T_WC,
        params=params.extraction_params(),
    )
    target = from_point_cloud(ext.GetOutputPort("target_cloud").Eval(ext.GetMyContextFromRoot(ctx)))
    assert target.shape == direct.target.shape
    np.testing.assert_allclose(target, direct.target, atol=1e-5)  # the PointCloud port is float32
    np.testing.assert_allclose(outcome.grasp.T_WG, direct.grasp.T_WG, atol=1e-4)
    assert abs(outcome.grasp.width - direct.grasp.width) < 1e-4


def test_prompt_on_the_table_is_reported_on_the_status_port():
    path = frame_path(0)
    source = ReplayCameraSource([path])
    ext = TargetExtractionSystem(TargetExtractionParams(source.intrinsics, prompt_pixel=(100, 450)))
    builder = DiagramBuilder()
    cam = builder.AddSystem(source)
    builder.AddSystem(ext)
    builder.Connect(cam.GetOutputPort("depth_image"), ext.GetInputPort("depth_image"))
    builder.Connect(cam.GetOutputPort("X_WC"), ext.GetInputPort("X_WC"))
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    assert "support plane" in ext.GetOutputPort("status").Eval(ext.GetMyContextFromRoot(ctx))
