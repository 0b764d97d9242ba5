"""Full simulated picks: the main job, judged on the simulated object.

The default run executes a few full picks; ``make test-slow`` runs the grid
of the issue (can, box, apple, pen at 0.8-1.0 m, sigma 5 mm, seeds 0-4, at
least 4 of 5 each).
"""

from __future__ import annotations

import base64
import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest

from egrasp_drake.apps.cli import main
from egrasp_drake.apps.pick import SUCCESS_HEIGHT, PickOptions, TrialSetup, run_pick
from egrasp_drake.systems.grasp_systems import CUT_OFFSET, CUT_SHARE
from egrasp_drake.systems.pick import PickParams
from egrasp_drake.systems.scenario import load_scenario
from egrasp_drake.systems.validation import LOOK_DISTANCE

REPO = Path(__file__).resolve().parents[2]


def assert_picked(r):
    assert r.outcome == "success", (r.outcome, r.reason)
    assert r.lifted_height >= SUCCESS_HEIGHT
    assert 0.8 - 0.01 <= r.distance <= 1.0 + 0.01
    # the planned grasp was on the object: G within the object's size of its start
    assert np.linalg.norm(r.X_WG[:3, 3] - r.X_WO_start[:3, 3]) < 0.08
    assert r.width <= 0.085 + 1e-9


@pytest.mark.parametrize("obj,seed", [("can", 0), ("box", 1)])
def test_full_pick_succeeds(obj, seed):
    assert_picked(run_pick("tabletop", obj, TrialSetup(0.005, seed)))


@pytest.mark.slow
@pytest.mark.parametrize("obj", ["can", "box", "apple", "pen"])
def test_four_of_five_seeds_succeed(obj):
    results = [run_pick("tabletop", obj, TrialSetup(0.005, s)) for s in range(5)]
    ok = [r.outcome == "success" for r in results]
    assert sum(ok) >= 4, [(r.seed, r.outcome, r.reason) for r in results]


def _far_table_scenario():
    text = (REPO / "sim" / "tabletop.yaml").read_text()
    text = text.replace("      support: table\n", "      support: far_table\n")
    text = text.replace(
        "      min_distance: 0.8\n      max_distance: 1.0\n      bearing_deg: [-25, 25]",
        "      min_distance: 1.95\n      max_distance: 2.05\n      bearing_deg: [-5, 5]",
    )
    text = text.replace(
        "supports:\n",
        """  - mode: fixed
    model: d455
    pose: {translation: [2.0, 0.0, 0.7], rotation: !Rpy {deg: [180, 0, -90]}}
    config: {name: overview, width: 424, height: 240, focal: !FovDegrees {x: 87, y: 58},
             z_near: 0.1, z_far: 3.0, rgb: true, depth: true, label: true, renderer_name: vtk,
             renderer_class: !RenderEngineVtkParams {}}
supports:
  - name: far_table
    model: table
    pose: {translation: [2.3, 0, 0]}
""",
        1,
    )
    return load_scenario(text, source="<far table>")


def test_unreachable_target_two_metres_away():
    r = run_pick(_far_table_scenario(), "can", TrialSetup(seed=0), PickOptions(camera="overview"))
    assert r.outcome == "no_valid_candidate", (r.outcome, r.reason)
    assert "out of reach" in r.reason and r.distance > 1.9
    assert r.lifted_height < 0.01


def test_target_wider_than_the_gripper_is_held_by_a_part():
    # a 100 mm roll of tape lying flat is too wide across for the 85 mm stroke; its
    # 12 mm wall is not: the estimator's part search closes the pads across the wall
    # (one finger in the hole) and the simulated pick lifts it
    r = run_pick("tabletop", "tape", TrialSetup(seed=0))
    assert r.outcome == "success", (r.outcome, r.reason)
    axis = r.X_WO_start[:2, 3]
    radial = np.linalg.norm(r.X_WG[:2, 3] - axis)
    assert 0.038 - 0.006 <= radial <= 0.050 + 0.006, radial  # over the wall (inner 38, outer 50 mm)


def test_empty_view():
    s = load_scenario("tabletop")
    cam = s.cameras[0]
    config = dataclasses.replace(cam.config) if dataclasses.is_dataclass(cam.config) else cam.config
    config.z_far = 0.2  # nothing within 20 cm: every depth pixel is out of range
    config.clipping_far = 0.25
    s = dataclasses.replace(s, cameras=[dataclasses.replace(cam, config=config)])
    r = run_pick(s, "can", TrialSetup(seed=0))
    assert r.outcome == "perception", (r.outcome, r.reason)
    assert "target label" in r.reason or "empty view" in r.reason


def test_demo_command_writes_its_files(tmp_path, capsys):
    out = tmp_path / "demo"
    status = main(["demo", "--object", "can", "--seed", "0", "--out", str(out)])
    printed = capsys.readouterr().out
    assert status == 0, printed
    assert "outcome: success" in printed and "perception" in printed and "simulation" in printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "success" and summary["seeds"] == {"placement": 0, "noise": 0}
    assert len(summary["X_WG"]) == 4 and summary["ellipsoid"]["method"]
    for name in ("camera.png", "grasp.png"):
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    html = (out / "recording.html").read_text()
    assert "<html" in html.lower()
    # Meshcat embeds its scene as base64 msgpack: the perceived cloud, the ellipsoid
    # and the grasp frame must be in it
    blobs = b"".join(
        base64.b64decode(c) for c in re.findall(r"base64,([A-Za-z0-9+/=]{100,})", html)
    )
    for path in (b"perception/target_cloud", b"perception/ellipsoid", b"perception/grasp_frame"):
        assert path in blobs, path


def _axis_miss(X_WC, p_W) -> float:
    """Distance of p_W from the camera's optical axis."""
    T = X_WC.GetAsMatrix4()
    axis, origin = T[:3, 2], T[:3, 3]
    d = np.asarray(p_W) - origin
    return float(np.linalg.norm(d - np.dot(d, axis) * axis))


def test_look_at_observes_a_farther_bin_then_looks_again_at_the_target():
    # the tabletop scenario's fixed observation pose suits 0.8-1.0 m; at 1.0-1.2 m the
    # camera must be aimed at the bin first; from there the can is far and off-centre
    # (the table-1 grid's d3 cans failed so), and a second look centres it
    s = load_scenario("tabletop")
    o = s.objects[0]
    far = dataclasses.replace(
        s,
        objects=[
            dataclasses.replace(
                o, placement=dataclasses.replace(o.placement, min_distance=1.0, max_distance=1.2)
            )
        ],
    )
    first = run_pick(
        far,
        "can",
        TrialSetup(seed=1),
        PickOptions(look_at=True, pick_params=PickParams(second_look=False)),
        details=True,
    ).details.observation
    # the first look: the optical axis passes near the middle of the bin (1.1 m, bearing 0, table
    # top)
    assert _axis_miss(first.X_WC, [1.1, 0.0, 0.0]) < 0.06
    seen = {}

    def first_view(pick, root):  # the target's occlusion by the fingers in the first view
        if "cut" not in seen and pick.diagram.GetOutputPort("status").Eval(root).looks >= 1:
            ext = pick.extraction
            seen["cut"] = ext.GetOutputPort("target_occlusion").Eval(ext.GetMyContextFromRoot(root))

    r = run_pick(
        far, "can", TrialSetup(seed=1), PickOptions(look_at=True), details=True, monitor=first_view
    )
    assert r.outcome == "success", (r.outcome, r.reason)
    keep = r.details.observation
    assert r.details.status.looks == 2
    # the second look: the can's centre on the axis (within a few degrees), or CUT_OFFSET off it
    # when the fingers cut the can in the first view; and closer than the first
    p_WO = r.X_WO_start[:3, 3]
    d_C = keep.X_WC.rotation().inverse().multiply(p_WO - keep.X_WC.translation())
    off_axis = np.arctan2(np.hypot(d_C[0], d_C[1]), d_C[2])
    expect = CUT_OFFSET if seen["cut"].share >= CUT_SHARE else 0.0
    assert abs(np.degrees(off_axis - expect)) < 5.0, (np.degrees(off_axis), seen["cut"])
    d1 = np.linalg.norm(p_WO - first.X_WC.translation())
    d2 = np.linalg.norm(p_WO - keep.X_WC.translation())
    assert d1 > LOOK_DISTANCE[1]  # why it looked again: the first view was too far
    assert d2 < d1 and d2 <= LOOK_DISTANCE[1] + 0.05
