"""The region segmenter's parts of one object and its confidence (issue 11).

On the bundled clutter frame (``egrasp_drake/data/clutter_frame.npz``, with its
label image): a prompt in a cup's mouth gets the whole cup and not the can
beside it, a tape roll's core shows the table and is not filled, and the
confidence ranks a good mask above one that took a neighbour; on synthetic
surfaces: what "open towards the camera" measures.  Layer 1 only.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from egrasp_drake.data import frame_info
from egrasp_drake.estimation.segmentation import (
    Prompt,
    RegionGrowingSegmenter,
    SegmentationConfidence,
    _open_share,
)
from tests.estimation import test_clutter_frames as frames

clutter, iou = frames.clutter, frames.iou  # the bundled frame's fixture, and mask IoU


def test_a_prompt_in_a_cup_s_mouth_gets_the_whole_cup(clutter):
    """The cup's centre pixel sees its inside through the mouth: the inside, the floor and
    the outer wall are one mask (IoU 0.58 before the parts were joined), the can touching
    the cup stays out."""
    frame, labels, objects = clutter
    cup, can = objects["cup_2"], objects["can_3"]
    seg = RegionGrowingSegmenter().segment(frame, Prompt(point=cup["centre_pixel"]))
    truth = labels == cup["label"]
    assert iou(seg.mask, truth) >= 0.8, f"IoU {iou(seg.mask, truth):.2f}"
    theirs = labels == can["label"]
    assert np.count_nonzero(seg.mask & theirs) <= 0.03 * np.count_nonzero(theirs)


def test_a_tape_roll_s_core_shows_the_table_and_is_not_filled(clutter):
    from scipy import ndimage

    frame, labels, objects = clutter
    tape = objects["tape_6"]
    truth = labels == tape["label"]
    mask = RegionGrowingSegmenter().segment(frame, Prompt(point=tape["centre_pixel"])).mask
    core = ndimage.binary_fill_holes(truth) & ~truth & (frame.depth > 0)
    assert np.count_nonzero(core) > 50, "the bundled frame was remade: the core is not in view"
    assert np.count_nonzero(mask & core) <= 0.1 * np.count_nonzero(core)
    assert iou(mask, truth) >= 0.8


def test_the_confidence_ranks_a_good_mask_above_a_merged_one(clutter):
    """Without the crease and colour cues, and with steeper surfaces allowed, the cup's mask
    takes the can touching it and more: its confidence (a less compact mask) is lower than
    that of the cup alone."""
    frame, labels, objects = clutter
    cup = objects["cup_2"]
    truth = labels == cup["label"]
    prompt = Prompt(point=cup["centre_pixel"])
    good = RegionGrowingSegmenter().segment(frame, prompt)
    merged = RegionGrowingSegmenter(
        concave_deg=180.0, colour_edge=0.0, wide_concave_deg=180.0, max_slope_deg=85.0
    ).segment(frame, prompt)
    assert iou(good.mask, truth) >= 0.8 > 0.5 > iou(merged.mask, truth)
    assert np.count_nonzero(merged.mask & (labels == objects["can_3"]["label"])) > 200
    for seg in (good, merged):
        c = seg.confidence
        assert isinstance(c, SegmentationConfidence)
        assert seg.score == c.score == pytest.approx(c.solidity * c.stability)
        assert all(0.0 <= x <= 1.0 for x in (c.boundary, c.solidity, c.stability))
    assert good.score > merged.score + 0.1


def test_open_share_sees_the_inside_of_a_bowl_not_a_dome():
    """Points of a hemisphere 0.6 m in front of the camera: its outside (a dome facing the
    camera) lies on its own hull; its inside (a bowl seen from its open side) behind it."""
    rng = np.random.default_rng(0)
    th, ph = rng.uniform(0, 2 * math.pi, 600), rng.uniform(0, 0.5 * math.pi, 600)
    unit = np.stack((np.cos(th) * np.sin(ph), np.sin(th) * np.sin(ph), np.cos(ph)), axis=1)
    centre, r = np.array([0.0, 0.0, 0.6]), 0.05
    dome = centre - r * unit  # the half nearer the camera (z smaller)
    bowl = centre + r * unit  # the far half, seen from inside
    sigma = lambda z: 0.001 * z**2  # noqa: E731
    share_dome, _ = _open_share(dome, sigma)
    share_bowl, hull = _open_share(bowl, sigma)
    assert share_dome < 0.05 < 0.3 < share_bowl
    assert hull.shape[1] == 4


def test_the_confidence_is_in_the_json_output(capsys):
    from egrasp_drake.apps.cli import main

    can = frame_info("clutter")["objects"]["can_3"]
    args = ["estimate", "--rgbd", "--example", "clutter", "--gripper", "robotiq_2f85"]
    assert main([*args, "--prompt", ",".join(map(str, can["centre_pixel"])), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    seg = out["segmentation"]
    assert 0.0 < seg["score"] <= 1.0 and seg["score"] == seg["confidence"]["score"]
    assert set(seg["confidence"]) == {"score", "boundary", "solidity", "stability"}
    assert seg["mask_pixels"] > 100
