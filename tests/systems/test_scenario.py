"""Scenario files: schema errors name the file and key, values are checked,
every sim/ file loads, random placements rest on their support."""

from __future__ import annotations

import math

import numpy as np
import pytest

from egrasp_drake.systems import models
from egrasp_drake.systems.scenario import (
    ScenarioError,
    load_scenario,
    sample_placements,
    support_surface_pose,
)
from tests.systems.conftest import SIM

SIM_FILES = sorted(SIM.glob("*.yaml"))


@pytest.mark.parametrize("path", SIM_FILES, ids=[p.stem for p in SIM_FILES])
def test_every_sim_yaml_loads(path):
    s = load_scenario(path)
    assert s.source == str(path)
    assert s.plant_config.discrete_contact_approximation == "sap"
    assert s.plant_config.contact_model == "hydroelastic_with_fallback"
    poses = sample_placements(s, seed=1)
    assert set(poses) == {o.name for o in s.objects}


def test_default_tabletop_is_the_long_reach_arm_with_a_wrist_d455():
    s = load_scenario("tabletop")  # bare names are looked up in sim/
    assert s.arm.model == "ur10_class" and s.gripper.model in ("robotiq_2f85", "ag95")
    (cam,) = s.cameras
    assert cam.mode == "wrist" and (cam.config.width, cam.config.height) == (848, 480)
    assert (cam.config.focal.x, cam.config.focal.y) == (87, 58)
    assert type(cam.config.renderer_class).__name__ == "RenderEngineVtkParams"
    (o,) = s.objects
    assert (o.placement.min_distance, o.placement.max_distance) == (0.8, 1.0)


def _write(tmp_path, text, name="scene.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "old,new,key,expected",
    [
        (
            "min_distance: 0.8",
            "min_distanse: 0.8",
            "objects[0].placement.min_distanse",
            "unknown key 'min_distanse'",
        ),
        ("time_step: 0.005", "time_stepp: 0.005", "plant_config.time_stepp", "expected one of"),
        ("width: 848", "widht: 848", "cameras[0].config.widht", "unknown key"),
        (
            "  grip_force: 60",
            "  grip_forse: 60",
            "gripper.grip_forse",
            "expected one of ['grip_force'",
        ),
        (
            "min_distance: 0.8",
            "min_distance: far",
            "objects[0].placement.min_distance",
            "expected a number, got 'far'",
        ),
        ("!FovDegrees", "!FovDegree", "cameras[0].config.focal", "unknown tag !FovDegree"),
    ],
)
def test_schema_error_names_file_line_and_key(tmp_path, old, new, key, expected):
    text = (SIM / "tabletop.yaml").read_text()
    assert old in text
    p = _write(tmp_path, text.replace(old, new, 1))
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    msg = str(e.value)
    assert msg.startswith(f"{p}:"), msg
    assert f"key '{key}'" in msg and expected in msg, msg
    line = int(msg.split(":")[1])
    assert new.strip().split(":")[0].lstrip("!") in p.read_text().splitlines()[line - 1]


@pytest.mark.parametrize(
    "old,new,key,expected",
    [
        ("model: ur10_class", "model: ur5", "arm.model", "unknown name 'ur5'"),
        (
            "model: robotiq_2f85",
            "model: robotiq_3f",
            "gripper.model",
            "expected one of ['ag95', 'robotiq_2f85']",
        ),
        ("model: can", "model: teapot", "objects[0].model", "unknown name 'teapot'"),
        (
            "min_distance: 0.8",
            "min_distance: -0.8",
            "objects[0].placement.min_distance",
            "must be >= 0",
        ),
        (
            "max_distance: 1.0",
            "max_distance: -1.0",
            "objects[0].placement.max_distance",
            "must be >= 0",
        ),
        (
            "min_distance: 0.8",
            "min_distance: 1.2",
            "objects[0].placement.min_distance",
            "1.2 > max_distance 1.0",
        ),
        (
            "bearing_deg: [-25, 25]",
            "bearing_deg: [25, -25]",
            "objects[0].placement.bearing_deg",
            "low <= high",
        ),
        (
            "grip_force: 60",
            "grip_force: 500",
            "gripper.grip_force",
            "outside the robotiq_2f85's range",
        ),
        (
            "discrete_contact_approximation: sap",
            "discrete_contact_approximation: tamsi",
            "plant_config.discrete_contact_approximation",
            "must be 'sap'",
        ),
        (
            "contact_model: hydroelastic_with_fallback",
            "contact_model: hydro",
            "plant_config.contact_model",
            "unknown name 'hydro'",
        ),
        ("mode: wrist", "mode: shoulder", "cameras[0].mode", "expected 'wrist' or 'fixed'"),
        (
            "support: table",
            "support: shelf",
            "objects[0].placement.support",
            "no support named 'shelf'",
        ),
        (
            "initial_positions: [-0.2873",
            "initial_positions: [-0.2873, 0",
            "arm.initial_positions",
            "expected 6 values",
        ),
    ],
)
def test_bad_values_name_file_and_key(tmp_path, old, new, key, expected):
    text = (SIM / "tabletop.yaml").read_text()
    assert old in text
    p = _write(tmp_path, text.replace(old, new, 1))
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    msg = str(e.value)
    assert msg.startswith(f"{p}:") and f"key '{key}'" in msg and expected in msg, msg


def test_object_needs_exactly_one_of_pose_or_placement():
    text = (SIM / "tabletop.yaml").read_text().replace(
        "random_seed: 0\n", ""
    ) + "  - {name: extra, model: apple}\n"
    with pytest.raises(ScenarioError, match=r"key 'objects\[1\]': give exactly one of 'pose'"):
        load_scenario(text, source="inline.yaml")


def test_text_errors_name_the_given_source_and_missing_files_are_clear(tmp_path):
    with pytest.raises(ScenarioError, match=r"^my_scene\.yaml:\d+: key 'arm\.modle'"):
        load_scenario("arm:\n  modle: elfin5\n", source="my_scene.yaml")
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "missing.yaml")


def test_random_placements_lie_in_the_annulus_resting_on_the_table_and_repeat_with_the_seed():
    s = load_scenario(SIM / "tabletop.yaml")
    p = s.objects[0].placement
    spec = models.OBJECTS[s.objects[0].model]
    r, bearings, yaws = [], [], []
    for seed in range(200):
        X = sample_placements(s, seed)["target"]
        xy = X.translation()[:2]
        r.append(np.linalg.norm(xy))
        bearings.append(math.degrees(math.atan2(xy[1], xy[0])))
        assert X.translation()[2] == pytest.approx(
            spec.rest_height, abs=1e-12
        )  # table top at z = 0
        assert np.allclose(X.rotation().col(2), [0, 0, 1])
        R = X.rotation().matrix()
        yaws.append(math.atan2(R[1, 0], R[0, 0]))
    assert p.min_distance <= min(r) and max(r) <= p.max_distance
    assert max(r) - min(r) > 0.15
    assert -25 <= min(bearings) and max(bearings) <= 25
    assert np.ptp(yaws) > 5.0
    a, b = sample_placements(s, 7)["target"], sample_placements(s, 7)["target"]
    assert np.allclose(a.GetAsMatrix4(), b.GetAsMatrix4())
    assert not np.allclose(a.GetAsMatrix4(), sample_placements(s, 8)["target"].GetAsMatrix4())


def test_incline_placement_rests_on_the_inclined_surface():
    s = load_scenario(SIM / "incline.yaml")
    X_WS = support_surface_pose(s, "board")
    assert np.degrees(np.arccos(X_WS.rotation().col(2)[2])) == pytest.approx(30.0, abs=1e-6)
    spec = models.OBJECTS[s.objects[0].model]
    for seed in range(20):
        X_SO = X_WS.inverse() @ sample_placements(s, seed)["target"]
        assert X_SO.translation()[2] == pytest.approx(spec.rest_height, abs=1e-9)
        assert np.allclose(X_SO.rotation().col(2), [0, 0, 1], atol=1e-9)
        assert np.all(np.abs(X_SO.translation()[:2]) < 0.25)


def test_clutter_objects_do_not_overlap_and_stay_inside_the_bin():
    from egrasp_drake.systems.scenario import footprint, footprints_overlap

    s = load_scenario(SIM / "clutter.yaml")
    assert len(s.objects) >= 4
    for seed in range(5):
        poses = sample_placements(s, seed)
        feet = []
        for o in s.objects:
            X = poses[o.name]
            R = X.rotation().matrix()
            foot = footprint(o.spec, X.translation()[:2], math.atan2(R[1, 0], R[0, 0]))
            assert np.all(np.abs(foot - [0.9, 0.0]) <= [0.19, 0.14])
            assert X.translation()[2] == pytest.approx(
                0.01 + o.spec.rest_height
            )  # bin floor 1 cm up
            feet.append(foot)
        for i in range(len(feet)):
            for j in range(i):
                assert not footprints_overlap(feet[i], feet[j], 0.0)


def test_impossible_placement_is_a_clear_error():
    text = (SIM / "tabletop.yaml").read_text().replace("max_distance: 1.0", "max_distance: 0.8")
    text = text.replace("min_distance: 0.8", "min_distance: 0.8").replace("[-25, 25]", "[80, 90]")
    s = load_scenario(text, source="crowded.yaml")
    with pytest.raises(
        ScenarioError, match=r"crowded\.yaml: key 'objects\[0\]\.placement': no place found"
    ):
        sample_placements(s, 0)
