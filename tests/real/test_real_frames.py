"""The RGB-D pipeline on real RealSense frames: YCB objects chosen by hand,
prompts of our own, and the checks of issue 7.

Size bound (stated in docs/real_frames.md): in the table frame W (z up from
the fitted table), the target's height (highest point above the table)
matches the object's real height within max(12 mm, 10 %), and its largest
horizontal extent (2nd-98th percentile along the principal horizontal axis:
the camera sees one side, and depth edges carry a few flying pixels) within
max(25 mm, 20 %) of the object's largest horizontal dimension.
"""

from __future__ import annotations

import numpy as np
import pytest

from egrasp_drake import AG95
from egrasp_drake.estimation.frames import invert_transform, transform_points
from egrasp_drake.estimation.rgbd import estimate_from_frame, load_rgbd
from egrasp_drake.estimation.segmentation import Prompt
from tests.real.conftest import frame_path

# (name, frame, prompt, real height, real largest horizontal dimension), metres
OBJECTS = [
    ("soup can", 0, Prompt(point=(540, 360)), 0.101, 0.067),
    ("potted meat can", 0, Prompt(point=(70, 305)), 0.083, 0.100),
    ("mustard bottle", 0, Prompt(point=(285, 100)), 0.190, 0.095),
    ("cracker box", 0, Prompt(point=(500, 240)), 0.207, 0.158),
    ("cracker box, box prompt", 1, Prompt(box=(390, 225, 575, 410)), 0.207, 0.158),
]

_cache: dict = {}


def result(case):
    name, index, prompt, _, _ = case
    if name not in _cache:
        frame = load_rgbd(frame_path(index))
        _cache[name] = (frame, estimate_from_frame(frame, prompt))
    return _cache[name]


def measured_size(target_W):
    """(height above the table, robust largest horizontal extent) of a target in the table frame."""
    height = float(target_W[:, 2].max())
    xy = target_W[:, :2] - target_W[:, :2].mean(axis=0)
    _, _, vt = np.linalg.svd(xy, full_matrices=False)
    along = xy @ vt[0]
    return height, float(np.percentile(along, 98) - np.percentile(along, 2))


def segment_distances(points, a, b):
    ab = b - a
    t = np.clip((points - a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


@pytest.mark.parametrize("case", OBJECTS, ids=[c[0] for c in OBJECTS])
def test_grasp_on_real_object(case):
    name, _, _, real_h, real_l = case
    frame, fg = result(case)
    g, grip = fg.grasp, AG95
    assert fg.pose_source == "table frame"
    # the width fits the gripper
    assert 0.0 < g.width <= grip.max_opening
    # the closing line (fingertip to fingertip) passes through the target's points: the
    # camera sees one surface, which the line crosses where it enters the object
    tips = g.fingertip_positions()
    near_line = segment_distances(fg.target, tips[0], tips[1]) <= 0.010
    assert np.count_nonzero(near_line) >= 3, f"{name}: closing line misses the target"
    # ... and the target lies between the fingers along the closing axis
    along = (fg.target[near_line] - g.position) @ g.closing
    assert along.min() > -0.5 * g.width - 0.01 and along.max() < 0.5 * g.width + 0.01
    # no environment point inside the fingers or the palm (housing)
    env_G = transform_points(invert_transform(g.T_WG), fg.environment)
    for box in grip.collision_boxes(grip.pregrasp_opening(g.width))[:3]:
        inside = int(np.count_nonzero(box.contains(env_G)))
        assert inside == 0, f"{name}: {inside} environment points inside the {box.name}"
    # the approach comes from the camera's side
    ray = g.position - fg.camera_position
    assert g.approach @ ray / np.linalg.norm(ray) > 0.2
    # the target's size matches the real object's
    height, extent = measured_size(fg.target)
    assert abs(height - real_h) <= max(0.012, 0.10 * real_h), (
        f"{name}: height {height:.3f} m, real {real_h} m"
    )
    assert abs(extent - real_l) <= max(0.025, 0.20 * real_l), (
        f"{name}: extent {extent:.3f} m, real {real_l} m"
    )


def test_overlay_png_is_written(tmp_path):
    from egrasp_drake.apps.visualize import save_frame_overlay

    frame, fg = result(OBJECTS[0])
    out = tmp_path / "overlay.png"
    save_frame_overlay(out, fg, frame)
    from PIL import Image

    with Image.open(out) as im:
        assert im.size[0] == frame.size[0] and im.size[1] >= frame.size[1]
        rgb = np.asarray(im.convert("RGB")).astype(int)
    # the red closing line and the lime approach arrow are in the picture
    assert np.count_nonzero((rgb[:, :, 0] > 200) & (rgb[:, :, 1] < 50) & (rgb[:, :, 2] < 50)) > 20
    assert np.count_nonzero((rgb[:, :, 1] > 200) & (rgb[:, :, 0] < 80) & (rgb[:, :, 2] < 80)) > 20


def test_eye_in_hand_pose_gives_the_grasp_in_the_base_frame():
    frame, fg = result(OBJECTS[0])
    # a flange pose and a hand-eye calibration whose product is the table-frame camera pose
    c, s = np.cos(0.4), np.sin(0.4)
    T_BF = np.array([[c, -s, 0, 0.3], [s, c, 0, -0.1], [0, 0, 1, 0.5], [0, 0, 0, 1.0]])
    T_FC = invert_transform(T_BF) @ fg.T_WC
    eih = estimate_from_frame(frame, OBJECTS[0][2], T_BF=T_BF, T_FC=T_FC)
    assert eih.pose_source == "eye-in-hand"
    np.testing.assert_allclose(eih.T_WC, T_BF @ T_FC, atol=1e-12)
    np.testing.assert_allclose(eih.grasp.T_WG, fg.grasp.T_WG, atol=1e-6)
