"""The d455 camera body and its optical frame."""

from __future__ import annotations

import numpy as np
import pytest
from drake_model_helpers import body_bbox, fresh_parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from egrasp_drake.systems import models


def test_d455_body_and_frames():
    c = models.D455
    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(builder, 0.005)
    (inst,) = fresh_parser(plant).AddModelsFromUrl(c.url)
    plant.Finalize()
    body = plant.GetBodyByName(c.body_frame, inst)
    lo, hi = body_bbox(plant, sg, None, body)
    assert np.allclose(hi - lo, c.size)
    assert sorted(c.size) == pytest.approx(sorted((0.124, 0.029, 0.026)))
    X_BD = plant.GetFrameByName(c.depth_frame, inst).GetFixedPoseInBodyFrame()
    assert np.allclose(
        X_BD.rotation().matrix(), np.eye(3)
    )  # optical axes = body axes: z forward, y down
    assert np.allclose(X_BD.translation(), c.depth_origin)
    assert 0 < X_BD.translation()[2] < c.size[2] / 2  # just behind the front face
    X_BM = plant.GetFrameByName(c.mount_frame, inst).GetFixedPoseInBodyFrame()
    assert np.allclose(X_BM.translation(), [0, 0, -c.size[2] / 2])
    fx, fy = c.focal_lengths
    assert (c.width, c.height) == (848, 480)
    assert fx == pytest.approx(424 / np.tan(np.radians(43.5)))
