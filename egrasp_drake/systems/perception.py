"""Target extraction: depth image (+ labels, or a prompt pixel) -> target and
environment clouds in W (paper Section 2.2, steps 2-5 of docs/paper_notes.md)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.perception import PointCloud
from pydrake.systems.framework import LeafSystem, ValueProducer
from pydrake.systems.sensors import ImageDepth32F, ImageLabel16I, ImageRgba8U

from egrasp_drake.estimation.camera import CameraIntrinsics, backproject_depth
from egrasp_drake.estimation.cloud import (
    euclidean_clusters,
    select_target_cluster,
    voxel_downsample,
)
from egrasp_drake.estimation.errors import PointCloudError
from egrasp_drake.estimation.frames import transform_points
from egrasp_drake.estimation.noise import StereoDepthNoise, add_gaussian_noise
from egrasp_drake.estimation.pipeline import extract_clouds
from egrasp_drake.estimation.rgbd import ExtractionParams, RGBDFrame
from egrasp_drake.estimation.segmentation import Prompt, RegionGrowingSegmenter, Segmenter
from egrasp_drake.systems.drake_values import (
    depth_array,
    label_array,
    rgb_array,
    to_matrix,
    to_point_cloud,
)


@dataclass
class TargetExtractionParams:
    """How :class:`TargetExtractionSystem` finds the target.

    Attributes:
        intrinsics: the depth camera's pinhole model.
        target_label: render label of the target (simulation, with a label image).
        prompt_pixel: (u, v) on the target (real frames): ``segmenter`` (default
            :class:`RegionGrowingSegmenter`: the support's noise band removed,
            region growing on the organised cloud from the pixel) gives the mask, and
            :func:`~egrasp_drake.estimation.pipeline.extract_clouds` the clouds --
            the same code as ``egrasp estimate --rgbd``.
        prompt_box: (u0, v0, u1, v1) around the target, instead of prompt_pixel.
        segmenter: a :class:`Segmenter` for the prompt modes (a MobileSAM one
            reads the ``rgb_image`` input port).
        ignore_labels: labels dropped from both clouds (e.g. the robot's own bodies).
        cluster_eps: Euclidean clustering distance threshold epsilon (m).
        min_cluster_points: clusters smaller than this are noise.
        depth_range: valid depths (m).
        gaussian_sigma: the paper's zero-mean Gaussian on target points (m; 0: off).
        stereo_noise: optional stereo depth model applied to the whole image first.
        environment_stride: keep every n-th pixel, each way, of the environment
            (a 848x480 view is 400k points; every 3rd is 45k, ~4 mm apart at 0.6 m);
            in the prompt modes only beyond the hand's reach of the target, within
            it every pixel (``ExtractionParams.environment_reach``).
        environment_voxel: voxel size for down-sampling the environment cloud (m; 0: off).
        seed: seed of the noise draws (the same inputs give the same clouds).
    """

    intrinsics: CameraIntrinsics
    target_label: int | None = None
    prompt_pixel: tuple[int, int] | None = None
    prompt_box: tuple[int, int, int, int] | None = None
    segmenter: Segmenter | None = None
    ignore_labels: tuple[int, ...] = ()
    cluster_eps: float = 0.01
    min_cluster_points: int = 20
    depth_range: tuple[float, float] = (0.1, 3.0)
    gaussian_sigma: float = 0.0
    stereo_noise: StereoDepthNoise | None = None
    environment_stride: int = 3
    environment_voxel: float = 0.0
    seed: int = 0

    def extraction_params(self) -> ExtractionParams:
        """The layer-1 mask-to-clouds parameters of the prompt modes."""
        return ExtractionParams(
            depth_range=tuple(self.depth_range),
            cluster_eps=self.cluster_eps,
            min_cluster_points=self.min_cluster_points,
            min_target_points=min(30, self.min_cluster_points),
            environment_stride=max(1, int(self.environment_stride)),
        )

    def make_segmenter(self) -> Segmenter:
        if self.segmenter is not None:
            return self.segmenter
        return RegionGrowingSegmenter.from_params(self.extraction_params(), seed=self.seed)


@dataclass
class ExtractedClouds:
    """What one extraction produced (numpy, W); ``error`` is "" on success."""

    target: np.ndarray
    environment: np.ndarray
    error: str = ""


class TargetExtractionSystem(LeafSystem):
    """Depth image and camera pose in; target and environment clouds (W) out.

    Input ports:
        depth_image (ImageDepth32F, metres), label_image (ImageLabel16I, optional;
        required when ``target_label`` is set), X_WC (RigidTransform), rgb_image
        (ImageRgba8U, optional; for segmenters that look at colour).
    Output ports:
        target_cloud (PointCloud), environment_cloud (PointCloud), status (str:
        "" or why the target could not be extracted; the clouds are then empty).
    """

    def __init__(self, params: TargetExtractionParams):
        super().__init__()
        if (
            params.target_label is None
            and params.prompt_pixel is None
            and params.prompt_box is None
        ):
            raise ValueError(
                "TargetExtractionParams needs target_label (with a label image) or prompt_pixel "
                "(or prompt_box)"
            )
        self.params = params
        self.segmenter = params.make_segmenter() if params.target_label is None else None
        w, h = params.intrinsics.width, params.intrinsics.height
        self._depth = self.DeclareAbstractInputPort(
            "depth_image", AbstractValue.Make(ImageDepth32F(w, h))
        )
        self._label = self.DeclareAbstractInputPort(
            "label_image", AbstractValue.Make(ImageLabel16I(w, h))
        )
        self._X_WC = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        self._rgb = self.DeclareAbstractInputPort(
            "rgb_image", AbstractValue.Make(ImageRgba8U(w, h))
        )
        self._cache = self.DeclareCacheEntry(
            "extracted",
            ValueProducer(
                allocate=AbstractValue.Make(
                    ExtractedClouds(np.zeros((0, 3)), np.zeros((0, 3)))
                ).Clone,
                calc=self._extract,
            ),
            {self.all_input_ports_ticket()},
        )
        self.DeclareAbstractOutputPort(
            "target_cloud",
            lambda: AbstractValue.Make(PointCloud(0)),
            self._calc_target,
            {self._cache.ticket()},
        )
        self.DeclareAbstractOutputPort(
            "environment_cloud",
            lambda: AbstractValue.Make(PointCloud(0)),
            self._calc_environment,
            {self._cache.ticket()},
        )
        self.DeclareAbstractOutputPort(
            "status", lambda: AbstractValue.Make(""), self._calc_status, {self._cache.ticket()}
        )

    # -- computation --------------------------------------------------------------
    def extract(
        self, depth: np.ndarray, labels: np.ndarray | None, X_WC, rgb: np.ndarray | None = None
    ) -> ExtractedClouds:
        """The system's computation on plain arrays (also handy outside a diagram)."""
        p = self.params
        rng = np.random.default_rng(p.seed)
        depth = np.asarray(depth, dtype=np.float32)
        if depth.shape != p.intrinsics.shape:
            raise PointCloudError(
                f"depth image is {depth.shape[1]}x{depth.shape[0]}; the camera is "
                f"{p.intrinsics.width}x{p.intrinsics.height}"
            )
        if p.stereo_noise is not None:
            depth = p.stereo_noise.apply(depth, p.intrinsics.fx, seed=rng)
        valid = np.isfinite(depth) & (depth > 0)
        if labels is not None and p.ignore_labels:
            valid &= ~np.isin(labels, p.ignore_labels)
        T_WC = to_matrix(X_WC)
        if not valid.any():
            return ExtractedClouds(
                np.zeros((0, 3)), np.zeros((0, 3)), "empty view: no valid depth pixels"
            )
        if p.target_label is not None:
            if labels is None:
                raise PointCloudError("target_label is set but no label image is connected")
            in_mask = valid & (labels == p.target_label)
            target_C = (
                backproject_depth(depth, p.intrinsics, mask=in_mask, depth_range=p.depth_range)
                if in_mask.any()
                else np.zeros((0, 3))
            )
            env_mask = valid & ~in_mask & self._stride_mask(depth.shape)
            env_C = (
                backproject_depth(depth, p.intrinsics, mask=env_mask, depth_range=p.depth_range)
                if env_mask.any()
                else np.zeros((0, 3))
            )
            target_W = transform_points(T_WC, target_C)
            env_W = transform_points(T_WC, env_C)
            if target_W.shape[0] < p.min_cluster_points:
                return ExtractedClouds(
                    np.zeros((0, 3)),
                    env_W,
                    f"target label {p.target_label} covers {target_W.shape[0]} valid pixels; "
                    f"at least {p.min_cluster_points} are needed",
                )
            # drop mask spill-over onto the background (the paper's reason for clustering)
            labels_c = euclidean_clusters(target_W, p.cluster_eps, min_points=p.min_cluster_points)
            if (labels_c >= 0).any():
                keep = select_target_cluster(target_W, labels_c)
                env_W = np.concatenate((env_W, target_W[~keep]))
                target_W = target_W[keep]
        else:
            # real frames: the layer-1 segmenter and mask -> clouds pipeline (as `egrasp estimate --rgbd`)
            frame = RGBDFrame(rgb, np.where(valid, depth, 0.0), p.intrinsics, source="depth_image")
            prompt = (
                Prompt(point=p.prompt_pixel)
                if p.prompt_pixel is not None
                else Prompt(box=p.prompt_box)
            )
            seg = self.segmenter.segment(frame, prompt)
            ep = p.extraction_params()
            plane = (
                seg.plane
                if seg.plane is not None
                else frame.support_plane(ep.plane_threshold, ep.depth_range)
            )
            clouds = extract_clouds(
                frame,
                seg.mask,
                T_WC,
                seg.prompt_point,
                ep,
                plane,
                support=seg.support,
                claimed=seg.claimed,
            )
            target_W, env_W = clouds.target, clouds.environment
        if p.gaussian_sigma > 0 and target_W.shape[0]:
            target_W = add_gaussian_noise(target_W, p.gaussian_sigma, seed=rng)
        if p.environment_voxel > 0 and env_W.shape[0]:
            env_W = voxel_downsample(env_W, p.environment_voxel)
        return ExtractedClouds(target_W, env_W)

    def _stride_mask(self, shape) -> np.ndarray:
        k = max(1, int(self.params.environment_stride))
        mask = np.zeros(shape, dtype=bool)
        mask[::k, ::k] = True
        return mask

    def _extract(self, context, value):
        depth = depth_array(self._depth.Eval(context))
        labels = label_array(self._label.Eval(context)) if self._label.HasValue(context) else None
        X_WC = self._X_WC.Eval(context) if self._X_WC.HasValue(context) else RigidTransform()
        # the label path needs no colour: skipping it saves a render of the frame
        wants_rgb = self.params.target_label is None and self._rgb.HasValue(context)
        rgb = rgb_array(self._rgb.Eval(context))[:, :, :3] if wants_rgb else None
        try:
            result = self.extract(depth, labels, X_WC, rgb)
        except PointCloudError as exc:
            result = ExtractedClouds(np.zeros((0, 3)), np.zeros((0, 3)), str(exc))
        value.set_value(result)

    def _extracted(self, context) -> ExtractedClouds:
        return self._cache.Eval(context)

    def _calc_target(self, context, output):
        output.set_value(to_point_cloud(self._extracted(context).target))

    def _calc_environment(self, context, output):
        output.set_value(to_point_cloud(self._extracted(context).environment))

    def _calc_status(self, context, output):
        output.set_value(self._extracted(context).error)
