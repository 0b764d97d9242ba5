"""The YCB scans (models/meshes/ycb/, CC BY 4.0): the copies are the YCB set's geometry with
the textures dropped, the scan is levelled, turned and centred as the registry says, and the
SDF's collision hull and visual agree with it.  (Size, mass, contact properties and resting
on the table: tests/models/test_objects.py, for every object.)"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from egrasp_drake.systems import models

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "models"))
import generate_meshes as gm  # noqa: E402
import import_ycb  # noqa: E402

YCB = REPO / "models" / "meshes" / "ycb"
SHARED = REPO.parent / "shared" / "data" / "ycb" / ("drake" + "_models") / "ycb" / "meshes"


def test_every_scan_is_registered_with_its_attribution():
    assert sorted(models.OBJECTS[n].ycb for n in models.YCB_OBJECTS) == sorted(import_ycb.COLOURS)
    readme = (YCB / "README.md").read_text()
    assert "Creative Commons Attribution 4.0" in readme and "Calli" in readme
    assert "Attribution 4.0 International" in (YCB / "LICENSE.txt").read_text()
    for n in models.YCB_OBJECTS:
        assert f"`{n}`" in readme
        assert n not in models.PAPER_SIM_OBJECTS  # not one of the paper's Table 1 objects


@pytest.mark.parametrize("ycb_id", sorted(import_ycb.COLOURS))
def test_the_copy_keeps_the_geometry_and_drops_the_textures(ycb_id):
    g = json.loads((YCB / f"{ycb_id}.gltf").read_text())
    assert not {"images", "textures", "samplers", "extensionsUsed"} & set(g)
    (prim,) = g["meshes"][0]["primitives"]
    assert set(prim["attributes"]) == {"POSITION", "NORMAL"}
    assert g["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] == list(
        import_ycb.COLOURS[ycb_id]
    )
    if not SHARED.is_dir():
        pytest.skip(f"no YCB originals at {SHARED} (../shared/data/ycb/ is not in a user's clone)")
    assert (YCB / f"{ycb_id}.bin").read_bytes() == (SHARED / f"{ycb_id}_textured.bin").read_bytes()
    # and the glTF is the original's, stripped by models/import_ycb.py (run again: the same text)
    source = json.loads((SHARED / f"{ycb_id}_textured.gltf").read_text())
    again = import_ycb.stripped_gltf(source, f"{ycb_id}.bin", import_ycb.COLOURS[ycb_id])
    assert json.dumps(again, indent=1) + "\n" == (YCB / f"{ycb_id}.gltf").read_text()


def test_level_scan_undoes_a_tilt_a_turn_and_an_offset():
    # a 90 x 40 x 120 mm box's surface points, tilted 3 deg, turned 35 deg, moved away
    rng = np.random.default_rng(0)
    half = np.array([0.045, 0.020, 0.060])
    p = rng.uniform(-1, 1, (6000, 3))
    face = rng.integers(0, 3, 6000)
    p[np.arange(6000), face] = np.sign(p[np.arange(6000), face])
    box = p * half
    a, t = math.radians(3.0), math.radians(35.0)
    tilt = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    turn = np.array([[math.cos(t), -math.sin(t), 0], [math.sin(t), math.cos(t), 0], [0, 0, 1]])
    scan = box @ (turn @ tilt).T + [0.3, -0.2, 0.5]
    R, off = gm.level_scan(scan)
    w = scan @ R.T + off
    np.testing.assert_allclose(w.max(axis=0) - w.min(axis=0), 2 * half, atol=1e-3)
    np.testing.assert_allclose(0.5 * (w.max(axis=0) + w.min(axis=0)), 0, atol=1e-9)
    # the box's bottom face is level again (to 0.01 degree: 16 um across its 90 mm), and its
    # long side along x
    up = R @ (turn @ tilt) @ [0, 0, 1]
    assert math.degrees(math.acos(min(1.0, up[2]))) < 0.01
    bottom = w[np.isclose(box[:, 2], -half[2])]
    assert np.ptp(bottom[:, 2]) < 2 * half[0] * math.radians(0.01)
    assert abs((R @ (turn @ tilt) @ [1, 0, 0])[0]) > math.cos(math.radians(0.5))


@pytest.mark.parametrize("name", models.YCB_OBJECTS)
def test_the_hull_and_the_visual_are_the_posed_scan(name):
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from egrasp_drake.systems.models import add_egrasp_models_package

    o = models.OBJECTS[name]
    v, _ = gm.read_gltf(YCB / f"{o.ycb}.gltf")
    R, off = gm.level_scan(v)
    w = v @ R.T + off
    np.testing.assert_allclose(w.max(axis=0) - w.min(axis=0), o.size, atol=5e-4)
    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(builder, 0.005)
    parser = Parser(plant)
    add_egrasp_models_package(parser)
    (inst,) = parser.AddModelsFromUrl(o.url)
    plant.Finalize()
    body = plant.GetBodyByName(name, inst)
    inspector = sg.model_inspector()
    (hull_id,) = plant.GetCollisionGeometriesForBody(body)
    X_BG = inspector.GetPoseInFrame(hull_id)
    hull = inspector.GetShape(hull_id).GetConvexHull()
    h = np.array([hull.vertex(i) for i in range(hull.num_vertices())])
    h_B = h @ X_BG.rotation().matrix().T + X_BG.translation()
    # the hull Drake builds from the posed scan spans the scan, centred on the body frame
    np.testing.assert_allclose(h_B.min(axis=0), w.min(axis=0), atol=1e-6)
    np.testing.assert_allclose(h_B.max(axis=0), w.max(axis=0), atol=1e-6)
    np.testing.assert_allclose(0.5 * (h_B.min(axis=0) + h_B.max(axis=0)), 0, atol=1e-6)
    # the centre of mass within the hull's inner half: the scan's, not the box's corner
    com = body.default_com()
    assert np.all(np.abs(com) < 0.25 * np.array(o.size)), com
