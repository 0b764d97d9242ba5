"""Frames in clutter (issue 11): the prompted object, whole, and nothing else.

On the bundled clutter frame (the simulated D455's view of nine objects, four
pairs touching, with its label image: ``egrasp_drake/data/clutter_frame.npz``)
and on small synthetic frames: touching objects apart, the support's band
measured (a 7 mm part kept, a prompt on the table refused with its height),
every part of a mask joined through it kept and spill-over dropped, and the
environment at full resolution within the hand's reach.  Layer 1 only.
"""

from __future__ import annotations

import numpy as np
import pytest

from egrasp_drake.data import frame_info, frame_path
from egrasp_drake.estimation.errors import PointCloudError
from egrasp_drake.estimation.gripper import GRIPPERS
from egrasp_drake.estimation.pipeline import extract_clouds
from egrasp_drake.estimation.rgbd import ExtractionParams, RGBDFrame, load_rgbd
from egrasp_drake.estimation.segmentation import (
    MaskSegmenter,
    Prompt,
    RegionGrowingSegmenter,
    SegmentationError,
    make_segmenter,
)

FOCAL = 600.0


@pytest.fixture(scope="module")
def clutter():
    path = frame_path("clutter")
    with np.load(path) as f:
        labels = f["labels"]
    return load_rgbd(path), labels, frame_info("clutter")["objects"]


def iou(a, b):
    return np.count_nonzero(a & b) / np.count_nonzero(a | b)


@pytest.mark.parametrize("name", ["banana_0", "mobile_phone_1", "can_3", "glue_4", "can_5"])
def test_touching_objects_come_apart(clutter, name):
    """A centre prompt on an object that touches another gives that object and not the other:
    the banana beside the phone (a step in depth), the can against the cup (a concave crease),
    the yellow glue stick against the yellow banana (same colour: geometry alone)."""
    frame, labels, objects = clutter
    o = objects[name]
    assert o["touching"], "the bundled frame was remade: pick touching objects again"
    mask = make_segmenter().segment(frame, Prompt(point=o["centre_pixel"])).mask
    truth = labels == o["label"]
    assert iou(mask, truth) >= 0.85, f"{name}: IoU {iou(mask, truth):.2f}"
    for other in o["touching"]:
        theirs = labels == objects[other]["label"]
        assert np.count_nonzero(mask & theirs) <= 0.03 * np.count_nonzero(theirs), (
            f"{name} took {other}"
        )


def test_a_box_prompt_takes_the_object_in_the_box(clutter):
    frame, labels, objects = clutter
    o = objects["cup_2"]  # the cup's centre pixel is inside its mouth: the box gives the whole cup
    mask = make_segmenter().segment(frame, Prompt(box=o["box"])).mask
    assert iou(mask, labels == o["label"]) >= 0.85
    assert np.count_nonzero(mask & (labels == objects["can_3"]["label"])) <= 30


# -- synthetic frames -----------------------------------------------------------------------------
def table_frame(heights, size=(240, 320), z_table=0.6, sigma=0.0005, seed=0, rgb=None):
    """A camera looking straight down at a table ``z_table`` away; ``heights`` (H, W) metres
    above the table (objects), Gaussian depth noise ``sigma``."""
    h, w = size
    depth = z_table - heights + np.random.default_rng(seed).normal(0.0, sigma, size)
    K = np.array([[FOCAL, 0, (w - 1) / 2], [0, FOCAL, (h - 1) / 2], [0, 0, 1]])
    if rgb is None:
        rgb = np.full(size + (3,), 128, np.uint8)
    return RGBDFrame(rgb, depth.astype(np.float32), K, source="synthetic")


def test_a_low_part_is_kept_and_a_prompt_on_the_table_refused_with_its_height():
    heights = np.zeros((240, 320))
    heights[100:140, 60:260] = (
        0.007  # a 7 mm bar (a mallet's handle), 1 cm of it was dropped before
    )
    frame = table_frame(heights)
    seg = RegionGrowingSegmenter().segment(frame, Prompt(point=(160, 120)))
    assert (
        seg.support is not None and seg.support.band < 0.004
    )  # 3 sigma of 0.5 mm noise, not 10 mm
    assert 0.0003 < seg.support.noise < 0.0008
    truth = heights > 0
    assert iou(seg.mask, truth) >= 0.9
    clouds = extract_clouds(
        frame, seg.mask, prompt_point_C=seg.prompt_point, plane=seg.plane, support=seg.support
    )
    assert (
        iou(clouds.target_mask, truth) >= 0.9
    )  # the extraction keeps it too (its band is the same)
    with pytest.raises(
        SegmentationError,
        match=r"prompt pixel \(20, 20\) lies on the support plane "
        r"\([+-]\d+\.\d mm from it; its points scatter by 0\.\d mm, so "
        r"heights within \d\.\d mm are the support's\)",
    ):
        RegionGrowingSegmenter().segment(frame, Prompt(point=(20, 20)))
    # a mask on the table only is refused with the heights measured
    table = np.zeros((240, 320), bool)
    table[180:230, 20:120] = True
    with pytest.raises(
        PointCloudError,
        match=r"points higher than \d\.\d mm above the support plane .* 95 % "
        r"of them below [+-]\d\.\d mm; the support's points scatter by",
    ):
        extract_clouds(frame, table, plane=seg.plane, support=seg.support)


def test_every_part_joined_through_the_mask_is_kept_and_spill_over_dropped():
    """A mallet: a head and a handle lying 15 mm apart in depth where they meet (more than the
    clustering's 1 cm, within the mask's 2 cm join), and a mask spilling onto a box 10 cm behind."""
    heights = np.zeros((240, 320))
    heights[80:160, 60:110] = 0.08  # the head
    heights[110:130, 110:260] = 0.065  # the handle, 15 mm lower where it meets the head
    heights[20:60, 200:300] = 0.18  # a taller box elsewhere...
    frame = table_frame(heights)
    mask = heights > 0.06
    mask[20:60, 200:300] = False
    mask[60:80, 60:110] = True  # ...and spill-over onto the table next to the head
    spill = np.zeros_like(mask)
    spill[40:60, 240:260] = True  # and onto the box (10 cm above the handle)
    seg = MaskSegmenter(mask | spill).segment(frame, Prompt(point=(80, 120)))
    plane = frame.support_plane()
    clouds = extract_clouds(frame, seg.mask, prompt_point_C=seg.prompt_point, plane=plane)
    t = clouds.target_mask
    assert clouds.stats["target_parts"] >= 2
    assert np.count_nonzero(t[110:130, 120:250]) > 0.9 * 20 * 130  # the handle is there
    assert np.count_nonzero(t[80:160, 60:110]) > 0.9 * 80 * 50  # and the head
    assert not t[spill].any() and not t[60:80, 60:110].any()  # the box and the table are not


def test_the_environment_is_every_pixel_within_the_hand_s_reach():
    heights = np.zeros((240, 320))
    heights[100:140, 140:180] = 0.05
    heights[100:140, 182:200] = 0.05  # a neighbour 2 px away
    frame = table_frame(heights)
    seg = RegionGrowingSegmenter().segment(frame, Prompt(point=(160, 120)))
    p = ExtractionParams()
    clouds = extract_clouds(
        frame,
        seg.mask,
        prompt_point_C=seg.prompt_point,
        plane=seg.plane,
        support=seg.support,
        params=p,
    )
    # every valid non-target pixel within the reach sphere is in the environment (here: all of them)
    target_C = clouds.target
    c = 0.5 * (target_C.min(axis=0) + target_C.max(axis=0))
    radius = np.max(np.linalg.norm(target_C - c, axis=1)) + p.environment_reach
    vv, uu = np.nonzero(frame.valid() & ~clouds.target_mask)
    pts = frame.backproject(uu, vv)
    within = np.linalg.norm(pts - c, axis=1) <= radius
    assert within.all()  # the whole synthetic view lies within reach
    assert clouds.environment.shape[0] == np.count_nonzero(within)
    # the neighbour's every pixel is an obstacle point, none of it is target
    assert not clouds.target_mask[100:140, 183:200].any()
    # the reach covers every preset gripper's hand about a grasp frame inside the target, and 2 cm
    for g in GRIPPERS.values():
        assert g.bounding_radius + g.tip_offset + 0.02 <= p.environment_reach


def test_bundled_frame_through_the_cli(tmp_path, capsys):
    from egrasp_drake.apps.cli import main

    out = tmp_path / "can.png"
    can = frame_info("clutter")["objects"]["can_3"]
    assert (
        main(
            [
                "estimate",
                "--rgbd",
                "--example",
                "clutter",
                "--prompt",
                ",".join(map(str, can["centre_pixel"])),
                "--gripper",
                "robotiq_2f85",
                "--overlay",
                str(out),
            ]
        )
        == 0
    )
    assert "region segmenter" in capsys.readouterr().out and out.is_file()
    assert main(["estimate", "--rgbd", "--prompt", "1,2"]) == 2
    assert "--rgbd --example NAME" in capsys.readouterr().err
    assert main(["estimate", "--rgbd", "--example", "kitchen", "--prompt", "1,2"]) == 2
    assert "unknown example frame 'kitchen'; bundled frames: clutter" in capsys.readouterr().err
