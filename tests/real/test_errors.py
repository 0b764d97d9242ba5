"""Clear errors for bad real-frame input: holes in the mask, prompts on the
table or on empty space, a mask of another size, a frame without K."""

from __future__ import annotations

import numpy as np
import pytest

from egrasp_drake.estimation.errors import PointCloudError
from egrasp_drake.estimation.pipeline import estimate_from_frame
from egrasp_drake.estimation.rgbd import FrameError, load_rgbd
from egrasp_drake.estimation.segmentation import MaskSegmenter, Prompt
from tests.real.conftest import frame_path


@pytest.fixture(scope="module")
def frame():
    return load_rgbd(frame_path(0))


def test_mask_over_holes(frame):
    holes = frame.depth == 0
    mask = np.zeros(frame.shape, bool)
    mask[200:300, 150:260] = True  # the dark mug and the table around it
    mask &= holes
    mask[250, 200] = True
    with pytest.raises(PointCloudError, match=r"only \d+ \(\d+\.\d %\) have valid depth"):
        estimate_from_frame(frame, segmenter=MaskSegmenter(mask))


def test_prompt_on_the_table(frame):
    with pytest.raises(
        PointCloudError, match=r"prompt pixel \(100, 450\) lies on the support plane"
    ):
        estimate_from_frame(frame, (100, 450))


def test_prompt_on_empty_space(frame):
    far = np.argwhere(frame.depth > 2.5)[0]  # the floor beyond the table, past the working range
    with pytest.raises(PointCloudError, match=r"no valid depth .* outside \[0.1, 2\] m"):
        estimate_from_frame(frame, (int(far[1]), int(far[0])))
    v, u = np.argwhere(frame.depth == 0)[len(np.argwhere(frame.depth == 0)) // 2]
    window = frame.depth[max(0, v - 6) : v + 7, max(0, u - 6) : u + 7]
    if (window == 0).all():
        with pytest.raises(PointCloudError, match="no return"):
            estimate_from_frame(frame, (int(u), int(v)))
    with pytest.raises(
        PointCloudError, match=r"prompt pixel \(700, 10\) is outside the 640x480 image"
    ):
        estimate_from_frame(frame, (700, 10))
    with pytest.raises(
        PointCloudError, match=r"prompt box \(0, 440, 200, 479\) holds \d+ valid depth pixels"
    ):
        estimate_from_frame(frame, Prompt(box=(0, 440, 200, 479)))


def test_mask_of_another_size(frame, tmp_path):
    from PIL import Image

    path = tmp_path / "small.png"
    Image.fromarray(np.full((240, 320), 255, np.uint8)).save(path)
    with pytest.raises(PointCloudError, match=r"is 320x240 but the frame is 640x480"):
        estimate_from_frame(frame, segmenter=MaskSegmenter(path))


def test_frame_without_K(tmp_path):
    with np.load(frame_path(0)) as f:
        np.savez(tmp_path / "noK.npz", depth=f["depth"], rgb=f["rgb"])
        np.savez(tmp_path / "badK.npz", depth=f["depth"], rgb=f["rgb"], K=np.eye(2))
    with pytest.raises(FrameError, match=r"noK.npz: no intrinsics 'K'"):
        load_rgbd(tmp_path / "noK.npz")
    with pytest.raises(FrameError, match=r"badK.npz: 'K': K has shape \(2, 2\)"):
        load_rgbd(tmp_path / "badK.npz")


def test_mask_png_from_the_caller_gives_the_same_grasp_as_the_prompt(frame, tmp_path):
    from PIL import Image

    ref = estimate_from_frame(frame, (540, 360))
    path = tmp_path / "can.png"
    Image.fromarray(ref.clouds.target_mask.astype(np.uint8) * 255).save(path)
    fg = estimate_from_frame(frame, segmenter=MaskSegmenter(path))
    assert fg.segmentation.backend == "mask"
    assert abs(fg.grasp.width - ref.grasp.width) < 0.005
    assert np.linalg.norm(fg.grasp.position - ref.grasp.position) < 0.01
