"""Objects: sizes and masses as registered, compliant hydroelastic collision,
resting stably on the table (and on the inclined board and in the bin)."""

from __future__ import annotations

import numpy as np
import pytest
from drake_model_helpers import body_bbox, fresh_parser, rest_on_support
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from egrasp_drake.systems import models

OBJECTS = list(models.OBJECTS.values())
IDS = list(models.OBJECTS)


def test_registry_covers_the_paper():
    for name in (
        "pen",
        "banana",
        "apple",
        "bottle",
        "can",
        "gamepad",
        "scissors",
        "glasses_case",
        "mobile_phone",
        "box",
        "tape",
        "glue",
        "cup",
        "mouse",
    ):
        assert name in models.OBJECTS
        assert models.OBJECTS[name].url == f"package://egrasp_models/objects/{name}.sdf"


@pytest.mark.parametrize("o", OBJECTS, ids=IDS)
def test_size_mass_and_contact_properties(o):
    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(builder, 0.005)
    (inst,) = fresh_parser(plant).AddModelsFromUrl(o.url)
    plant.Finalize()
    body = plant.GetBodyByName(o.name, inst)
    assert body.default_mass() == pytest.approx(o.mass)
    inertia = body.default_rotational_inertia().CopyToFullMatrix3()
    assert np.all(np.linalg.eigvalsh(inertia) > 0)
    # the body frame is at the bounding-box centre of the collision geometry
    lo, hi = body_bbox(plant, sg, None, body)
    assert np.allclose(hi - lo, o.size, atol=1.5e-3), (hi - lo, o.size)
    assert np.allclose(0.5 * (hi + lo), 0, atol=1.5e-3)
    lo_v, hi_v = body_bbox(plant, sg, None, body, role="illustration")
    assert np.allclose(hi_v - lo_v, o.size, atol=1.5e-3)
    inspector = sg.model_inspector()
    for gid in plant.GetCollisionGeometriesForBody(body):
        props = inspector.GetProximityProperties(gid)
        assert props.HasProperty("hydroelastic", "compliance_type")
        assert props.GetProperty("hydroelastic", "hydroelastic_modulus") == pytest.approx(1e7)
        assert props.GetProperty("hydroelastic", "resolution_hint") >= 0.002
        mu = props.GetProperty("material", "coulomb_friction")
        assert 0.5 <= mu.dynamic_friction() <= 1.0


# the scenarios step at 5 ms; 10 ms (twice as fast to simulate, README) must rest the same
@pytest.mark.parametrize("time_step", [models.CONTACT["time_step"], 0.01])
@pytest.mark.parametrize("o", OBJECTS, ids=IDS)
def test_rests_stably_on_the_table(o, time_step):
    X_WS, X_W0, X_W1, speed, _ = rest_on_support(o, time_step=time_step)
    drift = X_W1.translation() - (X_W0.translation() - [0, 0, 0.001])
    assert np.linalg.norm(drift[:2]) < 2e-3, drift
    # no sinking: the body sits within 1 mm of its resting height
    assert abs(X_W1.translation()[2] - o.rest_height) < 1e-3, X_W1.translation()[2] - o.rest_height
    R = X_W1.rotation().matrix()
    if o.name == "pen":  # round: rolling onto a facet of its tessellation (< 1 mm) is allowed
        angle = np.degrees(np.arccos(np.clip(R[0, 0], -1, 1)))
    else:
        angle = np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))
    assert angle < 2.0
    assert speed < 1e-3
    # (what a step costs with the object on the table is a benchmark's, not this test's: its
    # wall time on the shared machine ran from 2 to 8 s; `python benchmarks/bench_step.py
    # --object NAME`)


@pytest.mark.parametrize("name", ["box", "mobile_phone", "glasses_case", "tape"])
def test_rests_on_the_inclined_board(name):
    o = models.OBJECTS[name]
    X_WS, X_W0, X_W1, speed, _ = rest_on_support(o, support="inclined_board")
    assert np.linalg.norm(X_W1.translation() - X_W0.translation()) < 3e-3
    assert speed < 1e-3


def test_environment_frames():
    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(builder, 0.005)
    parser = fresh_parser(plant)
    insts = {e.name: parser.AddModelsFromUrl(e.url)[0] for e in models.ENVIRONMENT.values()}
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    top = plant.GetFrameByName("table_top", insts["table"]).CalcPoseInWorld(ctx)
    assert np.allclose(top.translation(), 0)
    s = plant.GetFrameByName("surface", insts["inclined_board"]).CalcPoseInWorld(ctx)
    assert np.degrees(np.arccos(s.rotation().col(2)[2])) == pytest.approx(30.0)
    assert s.rotation().col(0)[2] > 0  # x uphill
    floor = plant.GetFrameByName("floor", insts["bin"]).CalcPoseInWorld(ctx)
    assert floor.translation()[2] == pytest.approx(0.01)
    # the table is large enough for targets 0.6-1.2 m from a base at its edge
    assert models.TABLE.size[0] >= 1.5 and models.TABLE.size[1] >= 1.2
    inspector = sg.model_inspector()
    table = plant.GetBodyByName("table", insts["table"])
    top_ids = [
        g
        for g in plant.GetCollisionGeometriesForBody(table)
        if inspector.GetName(g).endswith("top")
    ]
    assert inspector.GetProximityProperties(top_ids[0]).HasProperty(
        "hydroelastic", "compliance_type"
    )
