"""The MobileSAM backend: the real architecture's state dict round-trips
through a checkpoint file, bad checkpoints are named, and prompts reach the
prompt encoder in the model's resized coordinates.  Weights are made here
(the real mobile_sam.pt cannot be downloaded in the test environment)."""

from __future__ import annotations

import numpy as np
import pytest

# Skip the module without torch before importing the modules that need it.
torch = pytest.importorskip("torch")

from egrasp_drake.estimation.errors import PointCloudError  # noqa: E402
from egrasp_drake.estimation.rgbd import estimate_from_frame, load_rgbd  # noqa: E402
from egrasp_drake.estimation.segmentation import (  # noqa: E402
    PlaneClusterSegmenter,
    Prompt,
    make_segmenter,
)
from egrasp_drake.methods.mobilesam import (  # noqa: E402
    MobileSAMConfig,
    MobileSAMSegmenter,
    build_mobile_sam,
    load_mobile_sam,
)
from tests.real.conftest import frame_path  # noqa: E402

TINY = MobileSAMConfig(
    img_size=256,
    embed_dims=(16, 32, 40, 320),
    depths=(1, 1, 1, 1),
    num_heads=(1, 2, 2, 4),
    window_sizes=(7, 7, 7, 7),
    num_classes=0,
    prompt_embed_dim=32,
    decoder_mlp_dim=64,
    decoder_heads=2,
    iou_head_hidden_dim=32,
    mask_in_chans=4,
)


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("sam") / "tiny_mobile_sam.pt"
    torch.save(build_mobile_sam(TINY).state_dict(), path)
    return path


def test_real_architecture_state_dict_round_trip(tmp_path):
    model = build_mobile_sam()
    state = model.state_dict()

    def numel(prefix):
        """The number of entries of the state whose names start with ``prefix``."""
        return sum(v.numel() for k, v in state.items() if k.startswith(prefix))

    # MobileSAM: TinyViT-5M encoder (5.78 M without its 1000-class head), SAM's prompt
    # encoder (6,220 parameters + the 2x128 Gaussian PE buffer) and mask decoder (4.06 M)
    head = numel("image_encoder.head.")
    assert 5.7e6 < numel("image_encoder.") - head < 5.8e6
    assert numel("prompt_encoder.") == 6220 + 256
    assert numel("mask_decoder.") == 4_058_340
    assert "image_encoder.layers.1.blocks.0.attn.attention_biases" in state
    assert (
        "image_encoder.neck.3.bias" in state and "prompt_encoder.mask_downscaling.6.weight" in state
    )
    path = tmp_path / "mobile_sam.pt"
    torch.save(state, path)
    loaded = load_mobile_sam(path)
    for k, v in loaded.state_dict().items():
        assert torch.equal(v, state[k]), k
    # a checkpoint of another model is named with what does not fit
    bad = {k: v for k, v in state.items() if not k.startswith("mask_decoder.iou")}
    bad["extra.weight"] = torch.zeros(1)
    torch.save(bad, tmp_path / "bad.pt")
    with pytest.raises(
        PointCloudError, match=r"does not fit the architecture: \d+ missing keys .*iou"
    ):
        load_mobile_sam(tmp_path / "bad.pt")
    with pytest.raises(PointCloudError, match="not found; download mobile_sam.pt"):
        load_mobile_sam(tmp_path / "absent.pt")


def test_prompts_reach_the_prompt_encoder_in_model_coordinates(tiny_checkpoint, monkeypatch):
    seg = make_segmenter("mobilesam", checkpoint=tiny_checkpoint, cfg=TINY)
    assert isinstance(seg, MobileSAMSegmenter)
    seen = {}
    original = seg.model.prompt_encoder.forward

    def spy(points=None, boxes=None):
        seen["points"] = None if points is None else points[0].numpy().copy()
        seen["boxes"] = None if boxes is None else boxes.numpy().copy()
        return original(points=points, boxes=boxes)

    monkeypatch.setattr(seg.model.prompt_encoder, "forward", spy)
    rgb = np.zeros((480, 640, 3), np.uint8)
    logits, iou = seg.model.predict(rgb, point=(540, 360))
    assert logits.shape == (3, 480, 640) and iou.shape == (3,)  # multimask for one click
    np.testing.assert_allclose(seen["points"], [[[540 * 0.4, 360 * 0.4]]], atol=1e-4)  # 640 -> 256
    logits, iou = seg.model.predict(rgb, box=(490, 310, 590, 410))
    assert logits.shape == (1, 480, 640)
    np.testing.assert_allclose(seen["boxes"], [[196, 124, 236, 164]], atol=1e-4)


def test_mobilesam_segmenter_in_the_frame_pipeline(tiny_checkpoint, monkeypatch):
    frame = load_rgbd(frame_path(0))
    seg = MobileSAMSegmenter(tiny_checkpoint, cfg=TINY)
    # untrained weights give no useful mask: stand in logits from the plane segmenter's mask
    ref = PlaneClusterSegmenter().segment(frame, Prompt(point=(540, 360))).mask
    real_predict = seg.model.predict
    monkeypatch.setattr(
        seg.model,
        "predict",
        lambda rgb, point=None, box=None: (
            real_predict(rgb, point=point, box=box)[0][:1] * 0 + np.where(ref, 1.0, -1.0)[None],
            np.array([0.9]),
        ),
    )
    fg = estimate_from_frame(frame, (540, 360), segmenter=seg)
    assert fg.segmentation.backend == "mobilesam" and fg.segmentation.score == pytest.approx(0.9)
    assert 0 < fg.grasp.width <= 0.095
    monkeypatch.setattr(
        seg.model,
        "predict",
        lambda rgb, point=None, box=None: (-np.ones((1,) + frame.shape), np.array([0.1])),
    )
    with pytest.raises(
        PointCloudError, match=r"MobileSAM found no target at the pixel \(540, 360\)"
    ):
        seg.segment(frame, Prompt(point=(540, 360)))
