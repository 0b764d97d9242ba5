"""Rendered images of the simulated station (RenderEngineVtk, headless):
depth of a known box, label separation, depth noise."""

from __future__ import annotations

import numpy as np
import pytest

from egrasp_drake.estimation.camera import backproject_depth
from egrasp_drake.systems import models
from egrasp_drake.systems.station import camera_intrinsics, make_station
from tests.systems.conftest import fixed_camera_scenario

BOX = models.OBJECTS["box"]


@pytest.fixture(scope="module")
def box_scene():
    s = fixed_camera_scenario("""
  - name: known_box
    model: box
    pose: {base_frame: table, translation: [0.3, 0.0, 0.025]}
""")
    station = make_station(s)
    ctx = station.CreateDefaultContext()
    depth = station.GetOutputPort("top.depth_image").Eval(ctx).data[:, :, 0].copy()
    X_WC = station.GetOutputPort("top.X_WC").Eval(ctx)
    return s, station, ctx, depth, X_WC


def test_box_resting_pose_from_the_support_frame(box_scene):
    s, station, ctx, *_ = box_scene
    plant = station.GetSubsystemByName("plant")
    body = plant.GetBodyByName("box", plant.GetModelInstanceByName("known_box"))
    X = station.GetOutputPort("body_poses").Eval(ctx)[int(body.index())]
    assert np.allclose(X.translation(), [1.0, 0.0, BOX.rest_height])


def test_rendered_depth_of_a_known_box_matches_its_geometry_within_1mm(box_scene):
    s, station, ctx, depth, X_WC = box_scene
    K = camera_intrinsics(s, "top")
    assert depth.shape == K.shape == (480, 848)
    assert np.allclose(X_WC.rotation().col(2), [0, 0, -1])  # looking straight down
    z_cam = X_WC.translation()[2]
    assert z_cam == pytest.approx(0.6 - (models.D455.depth_origin[2] + 0.5 * models.D455.size[2]))
    # every pixel is the box top (z_cam - 0.05) or the table (z_cam), to 1 mm
    top = np.abs(depth - (z_cam - BOX.size[2])) < 1e-3
    table = np.abs(depth - z_cam) < 1e-3
    assert (top | table).mean() > 0.995  # the rest: edge pixels
    # the top face, back-projected to the world, has the box's footprint
    pts_C = backproject_depth(np.where(top, depth, 0.0), K)
    pts_W = pts_C @ X_WC.rotation().matrix().T + X_WC.translation()
    assert np.allclose(pts_W[:, 2], BOX.size[2], atol=1e-3)
    # Pixel-centre extents fall short of the size by up to a pixel pitch
    # (~1.2 mm at 0.51 m); VTK's rows also sit half a pixel above CameraInfo's
    # cy (measured: rows 207-271 for a top face spanning v = 206.5-272.5), so
    # allow two pitches on the extent and one on the centre.
    pitch = (z_cam - BOX.size[2]) / min(K.fx, K.fy)
    lo, hi = pts_W[:, :2].min(axis=0), pts_W[:, :2].max(axis=0)
    assert np.all(hi - lo <= np.array(BOX.size[:2]) + 1e-3)
    assert np.allclose(hi - lo, BOX.size[:2], atol=2 * pitch)
    assert np.allclose(0.5 * (hi + lo), [1.0, 0.0], atol=pitch)


@pytest.mark.parametrize(
    "names",
    [
        ["box", "can", "apple", "glasses_case", "mobile_phone", "bottle"],
        list(models.YCB_OBJECTS),  # the scans: glTF visuals, posed by models/generate_sdf.py
    ],
    ids=["primitives", "ycb"],
)
def test_label_image_separates_every_object(names):
    assert len(names) == 6
    xy = [(0.15, 0.15), (0.15, -0.15), (0.35, 0.0), (0.45, 0.2), (0.45, -0.2), (0.2, 0.0)]
    text = "".join(
        f"  - {{name: obj_{n}, model: {n}, pose: {{base_frame: table, translation: [{x}, {y}, "
        f"{models.OBJECTS[n].rest_height}]}}}}\n"
        for n, (x, y) in zip(names, xy, strict=True)
    )
    s = fixed_camera_scenario(text)
    station = make_station(s)
    ctx = station.CreateDefaultContext()
    label = station.GetOutputPort("top.label_image").Eval(ctx).data[:, :, 0]
    depth = station.GetOutputPort("top.depth_image").Eval(ctx).data[:, :, 0]
    X_WC = station.GetOutputPort("top.X_WC").Eval(ctx)
    K = camera_intrinsics(s, "top")
    plant = station.GetSubsystemByName("plant")
    seen = set()
    for n in names:
        body = plant.GetBodyByName(n, plant.GetModelInstanceByName(f"obj_{n}"))
        mask = label == int(body.index())  # MultibodyPlant labels each body by its index
        assert mask.sum() > 200, n
        # its pixels back-project onto the object (within its bounding box)
        pts_C = backproject_depth(np.where(mask, depth, 0.0), K)
        pts_W = pts_C @ X_WC.rotation().matrix().T + X_WC.translation()
        X_WO = station.GetOutputPort("body_poses").Eval(ctx)[int(body.index())]
        p_O = (pts_W - X_WO.translation()) @ X_WO.rotation().matrix()
        assert np.all(np.abs(p_O) <= 0.5 * np.array(models.OBJECTS[n].size) + 2e-3), n
        seen.add(int(body.index()))
    assert len(seen) == len(names)
    table = plant.GetBodyByName("table")
    assert (label == int(table.index())).mean() > 0.5


def test_depth_noise_is_seeded_and_noise_off_is_exact():
    base = """
  - name: known_box
    model: box
    pose: {base_frame: table, translation: [0.3, 0.0, 0.025]}
"""
    clean = fixed_camera_scenario(base)
    noisy_text = base
    s = fixed_camera_scenario(noisy_text)
    s.cameras[0].depth_noise = True
    s.cameras[0].noise_seed = 3
    a, b = make_station(clean), make_station(s)
    ca, cb = a.CreateDefaultContext(), b.CreateDefaultContext()
    da = a.GetOutputPort("top.depth_image").Eval(ca).data[:, :, 0]
    db = b.GetOutputPort("top.depth_image").Eval(cb).data[:, :, 0].copy()
    assert db.dtype == np.float32
    valid = db > 0
    assert 0.9 < valid.mean() < 0.995  # the model's dropout
    err = (db - da)[valid]
    assert 0.0002 < err.std() < 0.005 and abs(err.mean()) < 0.0005
    again = b.GetOutputPort("top.depth_image").Eval(b.CreateDefaultContext()).data[:, :, 0]
    assert np.array_equal(again, db)


def test_the_depth_tare_on_the_table_takes_a_scale_error_out_of_the_clouds(box_scene):
    # the box's top seen through a 4 % depth scale error (the VGN noise's Gamma draw, pinned),
    # with and without the tare on the table's known top
    from egrasp_drake.systems.depth_noise import DexNetDepthNoise
    from egrasp_drake.systems.perception import TargetExtractionParams, TargetExtractionSystem
    from egrasp_drake.systems.scenario import support_plane

    s, station, ctx, depth, X_WC = box_scene
    plant = station.GetSubsystemByName("plant")
    box = plant.GetBodyByName("box", plant.GetModelInstanceByName("known_box"))
    labels = station.GetOutputPort("top.label_image").Eval(ctx).data[:, :, 0].copy()
    scale_04 = DexNetDepthNoise(gamma_shape=1e8, gamma_scale=1.04e-8, gp_probability=0.0)
    heights = {}
    for tare in (False, True):
        params = TargetExtractionParams(
            camera_intrinsics(s, "top"),
            target_label=int(box.index()),
            stereo_noise=scale_04,
            tare_plane=support_plane(s) if tare else None,
        )
        out = TargetExtractionSystem(params).extract(depth, labels, X_WC)
        assert not out.error
        heights[tare] = float(np.median(out.target[:, 2]))
        assert (out.tare is not None) == tare
    # 4 % of the 0.55 m to the box's top: 2.2 cm too low; tared, within a millimetre
    assert heights[False] == pytest.approx(BOX.size[2] - 0.04 * 0.55, abs=0.002)
    assert heights[True] == pytest.approx(BOX.size[2], abs=0.001)
