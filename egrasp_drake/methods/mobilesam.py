"""MobileSAM segmentation backend (torch, the ``learning`` extra).

The network is MobileSAM (Zhang et al. 2023, github.com/ChaoningZhang/MobileSAM,
Apache-2.0): a TinyViT-5M image encoder distilled from SAM's ViT-H, with SAM's
prompt encoder and mask decoder (Kirillov et al. 2023).  It is written out
here with the same module names and tensor shapes as MobileSAM's
``mobile_sam/modeling`` (``tiny_vit_sam.py``, ``prompt_encoder.py``,
``mask_decoder.py``, ``transformer.py``), so the released checkpoint
``mobile_sam.pt`` -- a plain state dict with ``image_encoder.*``,
``prompt_encoder.*`` and ``mask_decoder.*`` keys -- loads with
``strict=True``; neither ``mobile_sam`` nor ``timm`` is needed.  Inference only:
no drop-path, no gradient checkpointing, no training code.

Weights are never downloaded: pass the path of a local ``mobile_sam.pt``
(``docs/real_frames.md`` says where to get it).  Pre- and post-processing
follow ``SamPredictor``: the longest image side resized to 1024 (bilinear),
ImageNet mean/std normalisation, zero padding to 1024 x 1024, prompts scaled
the same way, the low-resolution mask logits upsampled back and thresholded
at 0; with one point prompt the best of the three multimask outputs (by
predicted IoU) is taken.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from egrasp_drake.estimation.segmentation import (
    Prompt,
    Segmentation,
    SegmentationError,
    Segmenter,
    as_prompt,
)

__all__ = [
    "MobileSAMConfig",
    "MobileSAM",
    "build_mobile_sam",
    "load_mobile_sam",
    "MobileSAMSegmenter",
]


@dataclass(frozen=True)
class MobileSAMConfig:
    """Architecture hyper-parameters; the defaults are MobileSAM's (``vit_t``)."""

    img_size: int = 1024
    embed_dims: tuple = (64, 128, 160, 320)
    depths: tuple = (2, 2, 6, 2)
    num_heads: tuple = (2, 4, 5, 10)
    window_sizes: tuple = (7, 7, 14, 7)
    mlp_ratio: float = 4.0
    mbconv_expand_ratio: float = 4.0
    num_classes: int = 1000  # TinyViT's classifier head: unused, but in the checkpoint
    prompt_embed_dim: int = 256
    decoder_depth: int = 2
    decoder_mlp_dim: int = 2048
    decoder_heads: int = 8
    num_multimask_outputs: int = 3
    iou_head_hidden_dim: int = 256
    iou_head_depth: int = 3
    mask_in_chans: int = 16

    @property
    def embedding_size(self) -> int:
        return self.img_size // 16


# -- TinyViT (mobile_sam/modeling/tiny_vit_sam.py) -------------------------------------------
class Conv2d_BN(nn.Sequential):
    def __init__(self, a, b, ks=1, stride=1, pad=0, dilation=1, groups=1, bn_weight_init=1.0):
        super().__init__()
        self.add_module("c", nn.Conv2d(a, b, ks, stride, pad, dilation, groups, bias=False))
        bn = nn.BatchNorm2d(b)
        nn.init.constant_(bn.weight, bn_weight_init)
        nn.init.constant_(bn.bias, 0)
        self.add_module("bn", bn)


class PatchEmbed(nn.Module):
    def __init__(self, in_chans, embed_dim, resolution):
        super().__init__()
        self.patches_resolution = (resolution // 4, resolution // 4)
        n = embed_dim
        self.seq = nn.Sequential(
            Conv2d_BN(in_chans, n // 2, 3, 2, 1), nn.GELU(), Conv2d_BN(n // 2, n, 3, 2, 1)
        )

    def forward(self, x):
        return self.seq(x)


class MBConv(nn.Module):
    def __init__(self, in_chans, out_chans, expand_ratio):
        super().__init__()
        hidden = int(in_chans * expand_ratio)
        self.conv1 = Conv2d_BN(in_chans, hidden, ks=1)
        self.act1 = nn.GELU()
        self.conv2 = Conv2d_BN(hidden, hidden, ks=3, stride=1, pad=1, groups=hidden)
        self.act2 = nn.GELU()
        self.conv3 = Conv2d_BN(hidden, out_chans, ks=1, bn_weight_init=0.0)
        self.act3 = nn.GELU()

    def forward(self, x):
        shortcut = x
        x = self.act2(self.conv2(self.act1(self.conv1(x))))
        x = self.conv3(x)
        return self.act3(x + shortcut)


class PatchMerging(nn.Module):
    def __init__(self, input_resolution, dim, out_dim):
        super().__init__()
        self.input_resolution = input_resolution
        self.act = nn.GELU()
        self.conv1 = Conv2d_BN(dim, out_dim, 1, 1, 0)
        stride_c = 1 if out_dim in (320, 448, 576) else 2
        self.conv2 = Conv2d_BN(out_dim, out_dim, 3, stride_c, 1, groups=out_dim)
        self.conv3 = Conv2d_BN(out_dim, out_dim, 1, 1, 0)

    def forward(self, x):
        if x.ndim == 3:
            H, W = self.input_resolution
            x = x.view(x.shape[0], H, W, -1).permute(0, 3, 1, 2)
        x = self.act(self.conv1(x))
        x = self.act(self.conv2(x))
        x = self.conv3(x)
        return x.flatten(2).transpose(1, 2)


class ConvLayer(nn.Module):
    def __init__(self, dim, input_resolution, depth, out_dim, conv_expand_ratio):
        super().__init__()
        self.blocks = nn.ModuleList([MBConv(dim, dim, conv_expand_ratio) for _ in range(depth)])
        self.downsample = PatchMerging(input_resolution, dim, out_dim)

    def forward(self, x):
        for blk in self.blocks:
            x = blk(x)
        return self.downsample(x)


class Mlp(nn.Module):
    def __init__(self, in_features, hidden_features):
        super().__init__()
        self.norm = nn.LayerNorm(in_features)
        self.fc1 = nn.Linear(in_features, hidden_features)
        self.fc2 = nn.Linear(hidden_features, in_features)
        self.act = nn.GELU()

    def forward(self, x):
        return self.fc2(self.act(self.fc1(self.norm(x))))


class TinyAttention(nn.Module):
    """TinyViT's windowed attention with learned relative-position biases."""

    def __init__(self, dim, key_dim, num_heads, attn_ratio=1, resolution=(14, 14)):
        super().__init__()
        self.num_heads = num_heads
        self.scale = key_dim**-0.5
        self.key_dim = key_dim
        self.d = int(attn_ratio * key_dim)
        self.dh = self.d * num_heads
        h = self.dh + key_dim * num_heads * 2
        self.norm = nn.LayerNorm(dim)
        self.qkv = nn.Linear(dim, h)
        self.proj = nn.Linear(self.dh, dim)
        points = list(itertools.product(range(resolution[0]), range(resolution[1])))
        offsets, idxs = {}, []
        for p1 in points:
            for p2 in points:
                off = (abs(p1[0] - p2[0]), abs(p1[1] - p2[1]))
                if off not in offsets:
                    offsets[off] = len(offsets)
                idxs.append(offsets[off])
        self.attention_biases = nn.Parameter(torch.zeros(num_heads, len(offsets)))
        self.register_buffer(
            "attention_bias_idxs",
            torch.LongTensor(idxs).view(len(points), len(points)),
            persistent=False,
        )

    def forward(self, x):
        B, N, _ = x.shape
        qkv = self.qkv(self.norm(x)).view(B, N, self.num_heads, -1)
        q, k, v = qkv.split([self.key_dim, self.key_dim, self.d], dim=3)
        q, k, v = q.permute(0, 2, 1, 3), k.permute(0, 2, 1, 3), v.permute(0, 2, 1, 3)
        attn = (q @ k.transpose(-2, -1)) * self.scale + self.attention_biases[
            :, self.attention_bias_idxs
        ]
        x = (attn.softmax(dim=-1) @ v).transpose(1, 2).reshape(B, N, self.dh)
        return self.proj(x)


class TinyViTBlock(nn.Module):
    def __init__(self, dim, input_resolution, num_heads, window_size, mlp_ratio, local_conv_size=3):
        super().__init__()
        self.input_resolution = input_resolution
        self.window_size = window_size
        self.attn = TinyAttention(
            dim, dim // num_heads, num_heads, attn_ratio=1, resolution=(window_size, window_size)
        )
        self.mlp = Mlp(dim, int(dim * mlp_ratio))
        self.local_conv = Conv2d_BN(
            dim, dim, ks=local_conv_size, stride=1, pad=local_conv_size // 2, groups=dim
        )

    def forward(self, x):
        H, W = self.input_resolution
        B, L, C = x.shape
        ws = self.window_size
        res_x = x
        if H == ws and W == ws:
            x = self.attn(x)
        else:
            x = x.view(B, H, W, C)
            pad_b, pad_r = (ws - H % ws) % ws, (ws - W % ws) % ws
            if pad_b or pad_r:
                x = F.pad(x, (0, 0, 0, pad_r, 0, pad_b))
            pH, pW = H + pad_b, W + pad_r
            nH, nW = pH // ws, pW // ws
            x = x.view(B, nH, ws, nW, ws, C).transpose(2, 3).reshape(B * nH * nW, ws * ws, C)
            x = self.attn(x)
            x = x.view(B, nH, nW, ws, ws, C).transpose(2, 3).reshape(B, pH, pW, C)
            x = x[:, :H, :W].contiguous().view(B, L, C)
        x = res_x + x
        x = x.transpose(1, 2).reshape(B, C, H, W)
        x = self.local_conv(x).view(B, C, L).transpose(1, 2)
        return x + self.mlp(x)


class BasicLayer(nn.Module):
    def __init__(
        self, dim, input_resolution, depth, num_heads, window_size, mlp_ratio, out_dim=None
    ):
        super().__init__()
        self.blocks = nn.ModuleList(
            [
                TinyViTBlock(dim, input_resolution, num_heads, window_size, mlp_ratio)
                for _ in range(depth)
            ]
        )
        self.downsample = (
            PatchMerging(input_resolution, dim, out_dim) if out_dim is not None else None
        )

    def forward(self, x):
        for blk in self.blocks:
            x = blk(x)
        return self.downsample(x) if self.downsample is not None else x


class LayerNorm2d(nn.Module):
    def __init__(self, num_channels, eps=1e-6):
        super().__init__()
        self.weight = nn.Parameter(torch.ones(num_channels))
        self.bias = nn.Parameter(torch.zeros(num_channels))
        self.eps = eps

    def forward(self, x):
        u = x.mean(1, keepdim=True)
        s = (x - u).pow(2).mean(1, keepdim=True)
        x = (x - u) / torch.sqrt(s + self.eps)
        return self.weight[:, None, None] * x + self.bias[:, None, None]


class TinyViT(nn.Module):
    def __init__(self, cfg: MobileSAMConfig):
        super().__init__()
        self.img_size = cfg.img_size
        dims = cfg.embed_dims
        self.patch_embed = PatchEmbed(3, dims[0], cfg.img_size)
        pr = self.patch_embed.patches_resolution
        self.layers = nn.ModuleList()
        for i in range(len(cfg.depths)):
            shrink = 2 ** (i - 1 if i == 3 else i)
            res = (pr[0] // shrink, pr[1] // shrink)
            out_dim = dims[min(i + 1, len(dims) - 1)] if i < len(cfg.depths) - 1 else None
            if i == 0:
                layer = ConvLayer(dims[0], res, cfg.depths[0], out_dim, cfg.mbconv_expand_ratio)
            else:
                layer = BasicLayer(
                    dims[i],
                    res,
                    cfg.depths[i],
                    cfg.num_heads[i],
                    cfg.window_sizes[i],
                    cfg.mlp_ratio,
                    out_dim,
                )
            self.layers.append(layer)
        self.norm_head = nn.LayerNorm(dims[-1])
        self.head = nn.Linear(dims[-1], cfg.num_classes) if cfg.num_classes > 0 else nn.Identity()
        e = cfg.prompt_embed_dim
        self.neck = nn.Sequential(
            nn.Conv2d(dims[-1], e, 1, bias=False),
            LayerNorm2d(e),
            nn.Conv2d(e, e, 3, padding=1, bias=False),
            LayerNorm2d(e),
        )
        self.out_size = cfg.embedding_size

    def forward(self, x):
        x = self.patch_embed(x)
        for layer in self.layers:
            x = layer(x)
        B, _, C = x.shape
        x = x.view(B, self.out_size, self.out_size, C).permute(0, 3, 1, 2)
        return self.neck(x)


# -- SAM prompt encoder, two-way transformer and mask decoder ------------------------------------
class PositionEmbeddingRandom(nn.Module):
    def __init__(self, num_pos_feats=64, scale=1.0):
        super().__init__()
        self.register_buffer(
            "positional_encoding_gaussian_matrix", scale * torch.randn((2, num_pos_feats))
        )

    def _pe_encoding(self, coords):
        coords = (2 * coords - 1) @ self.positional_encoding_gaussian_matrix
        coords = 2 * math.pi * coords
        return torch.cat([torch.sin(coords), torch.cos(coords)], dim=-1)

    def forward(self, size):
        h, w = size
        grid = torch.ones((h, w), device=self.positional_encoding_gaussian_matrix.device)
        y = (grid.cumsum(dim=0) - 0.5) / h
        x = (grid.cumsum(dim=1) - 0.5) / w
        return self._pe_encoding(torch.stack([x, y], dim=-1)).permute(2, 0, 1)

    def forward_with_coords(self, coords_input, image_size):
        coords = coords_input.clone()
        coords[:, :, 0] = coords[:, :, 0] / image_size[1]
        coords[:, :, 1] = coords[:, :, 1] / image_size[0]
        return self._pe_encoding(coords.to(torch.float))


class PromptEncoder(nn.Module):
    def __init__(self, embed_dim, image_embedding_size, input_image_size, mask_in_chans):
        super().__init__()
        self.embed_dim = embed_dim
        self.input_image_size = input_image_size
        self.image_embedding_size = image_embedding_size
        self.pe_layer = PositionEmbeddingRandom(embed_dim // 2)
        self.point_embeddings = nn.ModuleList([nn.Embedding(1, embed_dim) for _ in range(4)])
        self.not_a_point_embed = nn.Embedding(1, embed_dim)
        self.mask_input_size = (4 * image_embedding_size[0], 4 * image_embedding_size[1])
        self.mask_downscaling = nn.Sequential(
            nn.Conv2d(1, mask_in_chans // 4, kernel_size=2, stride=2),
            LayerNorm2d(mask_in_chans // 4),
            nn.GELU(),
            nn.Conv2d(mask_in_chans // 4, mask_in_chans, kernel_size=2, stride=2),
            LayerNorm2d(mask_in_chans),
            nn.GELU(),
            nn.Conv2d(mask_in_chans, embed_dim, kernel_size=1),
        )
        self.no_mask_embed = nn.Embedding(1, embed_dim)

    def get_dense_pe(self):
        return self.pe_layer(self.image_embedding_size).unsqueeze(0)

    def _embed_points(self, points, labels, pad):
        points = points + 0.5
        if pad:
            points = torch.cat([points, torch.zeros((points.shape[0], 1, 2))], dim=1)
            labels = torch.cat([labels, -torch.ones((labels.shape[0], 1))], dim=1)
        emb = self.pe_layer.forward_with_coords(points, self.input_image_size)
        emb[labels == -1] = 0.0
        emb[labels == -1] += self.not_a_point_embed.weight
        emb[labels == 0] += self.point_embeddings[0].weight
        emb[labels == 1] += self.point_embeddings[1].weight
        return emb

    def _embed_boxes(self, boxes):
        coords = (boxes + 0.5).reshape(-1, 2, 2)
        emb = self.pe_layer.forward_with_coords(coords, self.input_image_size)
        emb[:, 0, :] += self.point_embeddings[2].weight
        emb[:, 1, :] += self.point_embeddings[3].weight
        return emb

    def forward(self, points=None, boxes=None):
        sparse = torch.empty((1, 0, self.embed_dim))
        if points is not None:
            sparse = torch.cat(
                [sparse, self._embed_points(points[0], points[1], pad=boxes is None)], dim=1
            )
        if boxes is not None:
            sparse = torch.cat([sparse, self._embed_boxes(boxes)], dim=1)
        dense = self.no_mask_embed.weight.reshape(1, -1, 1, 1).expand(
            1, -1, *self.image_embedding_size
        )
        return sparse, dense


class SAMAttention(nn.Module):
    def __init__(self, embedding_dim, num_heads, downsample_rate=1):
        super().__init__()
        self.internal_dim = embedding_dim // downsample_rate
        self.num_heads = num_heads
        self.q_proj = nn.Linear(embedding_dim, self.internal_dim)
        self.k_proj = nn.Linear(embedding_dim, self.internal_dim)
        self.v_proj = nn.Linear(embedding_dim, self.internal_dim)
        self.out_proj = nn.Linear(self.internal_dim, embedding_dim)

    def _split(self, x):
        b, n, c = x.shape
        return x.reshape(b, n, self.num_heads, c // self.num_heads).transpose(1, 2)

    def forward(self, q, k, v):
        q, k, v = (
            self._split(self.q_proj(q)),
            self._split(self.k_proj(k)),
            self._split(self.v_proj(v)),
        )
        attn = torch.softmax(q @ k.permute(0, 1, 3, 2) / math.sqrt(q.shape[-1]), dim=-1)
        out = (attn @ v).transpose(1, 2)
        b, n, h, c = out.shape
        return self.out_proj(out.reshape(b, n, h * c))


class MLPBlock(nn.Module):
    def __init__(self, embedding_dim, mlp_dim):
        super().__init__()
        self.lin1 = nn.Linear(embedding_dim, mlp_dim)
        self.lin2 = nn.Linear(mlp_dim, embedding_dim)
        self.act = nn.ReLU()

    def forward(self, x):
        return self.lin2(self.act(self.lin1(x)))


class TwoWayAttentionBlock(nn.Module):
    def __init__(self, embedding_dim, num_heads, mlp_dim, skip_first_layer_pe):
        super().__init__()
        self.self_attn = SAMAttention(embedding_dim, num_heads)
        self.norm1 = nn.LayerNorm(embedding_dim)
        self.cross_attn_token_to_image = SAMAttention(embedding_dim, num_heads, downsample_rate=2)
        self.norm2 = nn.LayerNorm(embedding_dim)
        self.mlp = MLPBlock(embedding_dim, mlp_dim)
        self.norm3 = nn.LayerNorm(embedding_dim)
        self.norm4 = nn.LayerNorm(embedding_dim)
        self.cross_attn_image_to_token = SAMAttention(embedding_dim, num_heads, downsample_rate=2)
        self.skip_first_layer_pe = skip_first_layer_pe

    def forward(self, queries, keys, query_pe, key_pe):
        if self.skip_first_layer_pe:
            queries = self.self_attn(queries, queries, queries)
        else:
            q = queries + query_pe
            queries = queries + self.self_attn(q, q, queries)
        queries = self.norm1(queries)
        q, k = queries + query_pe, keys + key_pe
        queries = self.norm2(queries + self.cross_attn_token_to_image(q, k, keys))
        queries = self.norm3(queries + self.mlp(queries))
        q, k = queries + query_pe, keys + key_pe
        keys = self.norm4(keys + self.cross_attn_image_to_token(k, q, queries))
        return queries, keys


class TwoWayTransformer(nn.Module):
    def __init__(self, depth, embedding_dim, num_heads, mlp_dim):
        super().__init__()
        self.layers = nn.ModuleList(
            [TwoWayAttentionBlock(embedding_dim, num_heads, mlp_dim, i == 0) for i in range(depth)]
        )
        self.final_attn_token_to_image = SAMAttention(embedding_dim, num_heads, downsample_rate=2)
        self.norm_final_attn = nn.LayerNorm(embedding_dim)

    def forward(self, image_embedding, image_pe, point_embedding):
        image_embedding = image_embedding.flatten(2).permute(0, 2, 1)
        image_pe = image_pe.flatten(2).permute(0, 2, 1)
        queries, keys = point_embedding, image_embedding
        for layer in self.layers:
            queries, keys = layer(queries, keys, point_embedding, image_pe)
        q, k = queries + point_embedding, keys + image_pe
        queries = self.norm_final_attn(queries + self.final_attn_token_to_image(q, k, keys))
        return queries, keys


class MLP(nn.Module):
    def __init__(self, input_dim, hidden_dim, output_dim, num_layers):
        super().__init__()
        h = [hidden_dim] * (num_layers - 1)
        self.layers = nn.ModuleList(
            nn.Linear(n, k) for n, k in zip([input_dim] + h, h + [output_dim], strict=True)
        )

    def forward(self, x):
        for i, layer in enumerate(self.layers):
            x = F.relu(layer(x)) if i < len(self.layers) - 1 else layer(x)
        return x


class MaskDecoder(nn.Module):
    def __init__(self, cfg: MobileSAMConfig):
        super().__init__()
        d = cfg.prompt_embed_dim
        self.transformer = TwoWayTransformer(
            cfg.decoder_depth, d, cfg.decoder_heads, cfg.decoder_mlp_dim
        )
        self.num_mask_tokens = cfg.num_multimask_outputs + 1
        self.iou_token = nn.Embedding(1, d)
        self.mask_tokens = nn.Embedding(self.num_mask_tokens, d)
        self.output_upscaling = nn.Sequential(
            nn.ConvTranspose2d(d, d // 4, kernel_size=2, stride=2),
            LayerNorm2d(d // 4),
            nn.GELU(),
            nn.ConvTranspose2d(d // 4, d // 8, kernel_size=2, stride=2),
            nn.GELU(),
        )
        self.output_hypernetworks_mlps = nn.ModuleList(
            [MLP(d, d, d // 8, 3) for _ in range(self.num_mask_tokens)]
        )
        self.iou_prediction_head = MLP(
            d, cfg.iou_head_hidden_dim, self.num_mask_tokens, cfg.iou_head_depth
        )

    def forward(self, image_embeddings, image_pe, sparse, dense, multimask_output: bool):
        output_tokens = torch.cat([self.iou_token.weight, self.mask_tokens.weight], dim=0)
        tokens = torch.cat(
            (output_tokens.unsqueeze(0).expand(sparse.size(0), -1, -1), sparse), dim=1
        )
        src = torch.repeat_interleave(image_embeddings, tokens.shape[0], dim=0) + dense
        pos_src = torch.repeat_interleave(image_pe, tokens.shape[0], dim=0)
        b, c, h, w = src.shape
        hs, src = self.transformer(src, pos_src, tokens)
        iou_token_out = hs[:, 0, :]
        mask_tokens_out = hs[:, 1 : 1 + self.num_mask_tokens, :]
        upscaled = self.output_upscaling(src.transpose(1, 2).view(b, c, h, w))
        hyper_in = torch.stack(
            [mlp(mask_tokens_out[:, i, :]) for i, mlp in enumerate(self.output_hypernetworks_mlps)],
            dim=1,
        )
        b, c, h, w = upscaled.shape
        masks = (hyper_in @ upscaled.view(b, c, h * w)).view(b, -1, h, w)
        iou_pred = self.iou_prediction_head(iou_token_out)
        sl = slice(1, None) if multimask_output else slice(0, 1)
        return masks[:, sl], iou_pred[:, sl]


class MobileSAM(nn.Module):
    """``image_encoder`` (TinyViT) + ``prompt_encoder`` + ``mask_decoder``, as in
    ``mobile_sam.Sam``."""

    pixel_mean = (123.675, 116.28, 103.53)
    pixel_std = (58.395, 57.12, 57.375)

    def __init__(self, cfg: MobileSAMConfig | None = None):
        super().__init__()
        cfg = MobileSAMConfig() if cfg is None else cfg
        self.cfg = cfg
        e = cfg.embedding_size
        self.image_encoder = TinyViT(cfg)
        self.prompt_encoder = PromptEncoder(
            cfg.prompt_embed_dim, (e, e), (cfg.img_size, cfg.img_size), cfg.mask_in_chans
        )
        self.mask_decoder = MaskDecoder(cfg)
        self.register_buffer(
            "_mean", torch.tensor(self.pixel_mean).view(-1, 1, 1), persistent=False
        )
        self.register_buffer("_std", torch.tensor(self.pixel_std).view(-1, 1, 1), persistent=False)

    # -- SamPredictor's transforms --------------------------------------------------------------
    def resized_size(self, h: int, w: int) -> tuple[int, int]:
        scale = self.cfg.img_size / max(h, w)
        return int(h * scale + 0.5), int(w * scale + 0.5)

    def transform_coords(self, coords: np.ndarray, h: int, w: int) -> np.ndarray:
        """Pixel (u, v) coordinates of the original image -> the resized model input."""
        nh, nw = self.resized_size(h, w)
        out = np.array(coords, dtype=np.float64).copy()
        out[..., 0] *= nw / w
        out[..., 1] *= nh / h
        return out

    def preprocess(self, rgb: np.ndarray) -> torch.Tensor:
        h, w = rgb.shape[:2]
        nh, nw = self.resized_size(h, w)
        x = torch.as_tensor(np.ascontiguousarray(rgb), dtype=torch.float32).permute(2, 0, 1)[None]
        x = F.interpolate(x, (nh, nw), mode="bilinear", align_corners=False, antialias=True)
        x = (x - self._mean) / self._std
        s = self.cfg.img_size
        return F.pad(x, (0, s - nw, 0, s - nh))

    @torch.no_grad()
    def predict(self, rgb: np.ndarray, point=None, box=None, multimask: bool | None = None):
        """(mask logits (k, H, W) at the image's size, predicted IoUs (k,)) for one
        point (u, v) (a foreground click) and/or one box (u0, v0, u1, v1)."""
        h, w = rgb.shape[:2]
        emb = self.image_encoder(self.preprocess(rgb))
        pts = None
        if point is not None:
            c = torch.as_tensor(
                self.transform_coords(np.array([[point]], float), h, w), dtype=torch.float32
            )
            pts = (c, torch.ones((1, 1)))
        boxes = None
        if box is not None:
            b = self.transform_coords(np.array(box, float).reshape(2, 2), h, w).reshape(1, 4)
            boxes = torch.as_tensor(b, dtype=torch.float32)
        sparse, dense = self.prompt_encoder(points=pts, boxes=boxes)
        multimask = (box is None) if multimask is None else multimask
        low, iou = self.mask_decoder(
            emb, self.prompt_encoder.get_dense_pe(), sparse, dense, multimask
        )
        s = self.cfg.img_size
        nh, nw = self.resized_size(h, w)
        masks = F.interpolate(low, (s, s), mode="bilinear", align_corners=False)[..., :nh, :nw]
        masks = F.interpolate(masks, (h, w), mode="bilinear", align_corners=False)
        return masks[0].numpy(), iou[0].numpy()


def build_mobile_sam(cfg: MobileSAMConfig | None = None) -> MobileSAM:
    return MobileSAM(cfg or MobileSAMConfig()).eval()


def load_mobile_sam(checkpoint, cfg: MobileSAMConfig | None = None) -> MobileSAM:
    """MobileSAM with the weights of a local ``mobile_sam.pt`` (a state dict).

    Raises :class:`SegmentationError` naming the file for a missing or
    unreadable file and for a state dict that does not fit the architecture
    (with the first missing/unexpected/mis-shaped keys)."""
    path = Path(checkpoint)
    if not path.is_file():
        raise SegmentationError(
            f"MobileSAM checkpoint {str(path)!r} not found; download mobile_sam.pt "
            f"(see docs/real_frames.md) and pass its local path"
        )
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise SegmentationError(
            f"MobileSAM checkpoint {str(path)!r} cannot be read: {exc}"
        ) from None
    if isinstance(state, dict) and "model" in state and isinstance(state["model"], dict):
        state = state["model"]
    if not isinstance(state, dict):
        raise SegmentationError(
            f"MobileSAM checkpoint {str(path)!r} holds a {type(state).__name__}, not a state dict"
        )
    model = build_mobile_sam(cfg)
    own = model.state_dict()
    missing = [k for k in own if k not in state]
    unexpected = [k for k in state if k not in own]
    shapes = [
        f"{k} {tuple(state[k].shape)} != {tuple(v.shape)}"
        for k, v in own.items()
        if k in state and tuple(state[k].shape) != tuple(v.shape)
    ]
    if missing or unexpected or shapes:
        raise SegmentationError(
            f"MobileSAM checkpoint {str(path)!r} does not fit the architecture: {len(missing)} "
            f"missing keys {missing[:3]}, {len(unexpected)} unexpected {unexpected[:3]}, "
            f"{len(shapes)} mis-shaped {shapes[:3]}"
        )
    model.load_state_dict(state, strict=True)
    return model.eval()


class MobileSAMSegmenter(Segmenter):
    """A :class:`Segmenter` running MobileSAM on the frame's colour image.

    ``checkpoint``: path of a local ``mobile_sam.pt``; ``threads``: torch CPU
    threads (None: torch's default).  A point prompt is a foreground click
    (the best of the three masks by predicted IoU); a box prompt gives one mask.
    """

    name = "mobilesam"

    def __init__(self, checkpoint, cfg: MobileSAMConfig | None = None, threads: int | None = None):
        if threads is not None:
            torch.set_num_threads(int(threads))
        self.model = load_mobile_sam(checkpoint, cfg)
        self.checkpoint = str(checkpoint)

    def segment(self, frame, prompt: Prompt) -> Segmentation:
        prompt = as_prompt(prompt)
        if prompt.kind == "none":
            raise SegmentationError("MobileSAM needs a prompt pixel or box on the target")
        prompt.check(frame)
        logits, iou = self.model.predict(frame.rgb, point=prompt.point, box=prompt.box)
        best = int(np.argmax(iou))
        mask = logits[best] > 0.0
        if not mask.any():
            raise SegmentationError(
                f"MobileSAM found no target at the {prompt} (empty mask, predicted IoU "
                f"{float(iou[best]):.2f})"
            )
        point = None
        if prompt.point is not None:
            u, v = prompt.point
            if frame.depth[v, u] > 0:
                point = frame.backproject(np.array([u]), np.array([v]))[0]
        return Segmentation(mask, prompt_point=point, score=float(iou[best]), backend=self.name)
