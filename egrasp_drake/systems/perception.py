"""Target extraction: depth image (+ labels, or a prompt pixel) -> target and
environment clouds in W (paper Section 2.2, steps 2-5 of docs/paper_notes.md)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.perception import PointCloud
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer
from pydrake.systems.sensors import ImageDepth32F, ImageLabel16I, ImageRgba8U
from scipy import ndimage

from egrasp_drake.estimation.camera import CameraIntrinsics, backproject_depth
from egrasp_drake.estimation.cloud import (
    euclidean_clusters,
    select_target_cluster,
    voxel_downsample,
)
from egrasp_drake.estimation.depth_tare import DepthTare, measure_depth_scale, tare_depth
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
        prompt_input: the target is named on the ``target_prompt`` input port (a
            :class:`TargetPrompt`, set per trial), not here: the pick's controller
            diagram, the same over a simulated or a hardware station.
        segmenter: a :class:`Segmenter` for the prompt modes (a MobileSAM one
            reads the ``rgb_image`` input port).
        ignore_labels: labels dropped from both clouds (e.g. the robot's own bodies).
        cluster_eps: Euclidean clustering distance threshold epsilon (m).
        min_cluster_points: clusters smaller than this are noise.
        depth_range: valid depths (m).
        gaussian_sigma: the paper's zero-mean Gaussian on target points (m; 0: off);
            the default of the ``noise`` parameter (:class:`PointNoise`).
        stereo_noise: optional stereo depth model applied to the whole image first.
        tare_plane: ``(point, normal)`` of a plane the camera sees whose pose in the
            world is known (the table's top): the depth image's scale is measured on it
            and divided out (:mod:`~egrasp_drake.estimation.depth_tare`), after the
            stereo noise, before anything else; None: the depth as it comes.
        environment_stride: keep every n-th pixel, each way, of the environment
            (a 848x480 view is 400k points; every 3rd is 45k, ~4 mm apart at 0.6 m);
            in the prompt modes only beyond the hand's reach of the target, within
            it every pixel (``ExtractionParams.environment_reach``).
        environment_voxel: voxel size for down-sampling the environment cloud (m; 0: off).
        seed: seed of the noise draws (the same inputs give the same clouds); the
            default of the ``noise`` parameter.
    """

    intrinsics: CameraIntrinsics
    target_label: int | None = None
    prompt_pixel: tuple[int, int] | None = None
    prompt_box: tuple[int, int, int, int] | None = None
    prompt_input: bool = False
    segmenter: Segmenter | None = None
    ignore_labels: tuple[int, ...] = ()
    cluster_eps: float = 0.01
    min_cluster_points: int = 20
    depth_range: tuple[float, float] = (0.1, 3.0)
    gaussian_sigma: float = 0.0
    stereo_noise: StereoDepthNoise | None = None
    tare_plane: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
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


@dataclass(frozen=True)
class NearOcclusion:
    """How far the target is hidden by something too near the camera for depth
    (in a wrist camera's view: the gripper's own fingers).

    ``share``: of the target mask's outline pixels, the share within
    ``NEAR_RING`` pixels of the robot's own pixels (too near for depth, or
    labelled as the robot); a target cut by a finger has a long edge along
    them.  ``away``: the unit image direction (u right, v down) from those
    pixels' centroid to the target's (zeros when there are none)."""

    share: float = 0.0
    away: tuple[float, float] = (0.0, 0.0)


#: Pixels between a target outline pixel and a too-near pixel for the outline to count as cut.
NEAR_RING = 3


def near_occlusion(own: np.ndarray, target: np.ndarray) -> NearOcclusion:
    """:class:`NearOcclusion` of the ``target`` mask (H x W bool) by the
    ``own`` mask (H x W bool: the robot's own body in the view, e.g. the
    pixels too near for depth, which Drake and RealSense report as 0)."""
    near = np.asarray(own, dtype=bool)
    target = np.asarray(target, dtype=bool)
    if near.shape != target.shape:
        raise ValueError(f"occluder mask {near.shape} and target mask {target.shape} differ")
    if not target.any() or not near.any():
        return NearOcclusion()
    vs, us = np.nonzero(target)
    # the outline and the pixels near the robot, in the target's box (with room for the ring)
    pad = NEAR_RING + 1
    v0, v1 = max(0, vs.min() - pad), vs.max() + pad + 1
    u0, u1 = max(0, us.min() - pad), us.max() + pad + 1
    box = target[v0:v1, u0:u1]
    cross = ndimage.generate_binary_structure(2, 1)  # the 4 neighbours
    # (border_value=1: the image's edge does not make an outline)
    outline = box & ~ndimage.binary_erosion(box, structure=cross, border_value=1)
    ring = ndimage.binary_dilation(
        near[v0:v1, u0:u1], structure=np.ones((3, 3), bool), iterations=NEAR_RING
    )
    cut = outline & ring
    vn, un = np.nonzero(near)
    d = np.array([us.mean() - un.mean(), vs.mean() - vn.mean()])
    n = float(np.linalg.norm(d))
    away = (float(d[0] / n), float(d[1] / n)) if n > 0 else (0.0, 0.0)
    return NearOcclusion(float(cut.sum()) / max(1, int(outline.sum())), away)


@dataclass
class ExtractedClouds:
    """What one extraction produced (numpy, W); ``error`` is "" on success;
    ``occlusion`` how far the target is hidden by things too near the camera; ``tare`` the
    depth scale measured on the known plane (``TargetExtractionParams.tare_plane``)."""

    target: np.ndarray
    environment: np.ndarray
    error: str = ""
    occlusion: NearOcclusion = NearOcclusion()
    tare: DepthTare | None = None


@dataclass(frozen=True)
class PointNoise:
    """The per-trial noise draw of :class:`TargetExtractionSystem` (its ``noise``
    context parameter): the paper's Gaussian ``sigma`` (m) on the target points,
    and the ``seed`` of every noise draw of an extraction."""

    sigma: float = 0.0
    seed: int = 0


@dataclass(frozen=True)
class TargetPrompt:
    """Which pixels are the target, on the ``target_prompt`` input port.

    Either a ``mask`` (bool, the depth image's shape: the target's pixels, e.g.
    a simulated perfect segmenter's, made from the label image by the
    simulation app) or a ``prompt`` (:class:`Prompt`: a pixel or a box) for the
    segmenter.  ``ignore`` (bool mask, optional): pixels dropped from both
    clouds (the robot's own bodies).  ``what`` names the mask in messages.
    """

    mask: np.ndarray | None = None
    prompt: Prompt | None = None
    ignore: np.ndarray | None = None
    what: str = "the target mask"

    def __post_init__(self):
        if (self.mask is None) == (self.prompt is None):
            raise ValueError("a TargetPrompt needs a mask or a prompt (one of them)")

    @classmethod
    def from_labels(
        cls, labels: np.ndarray, target_label: int, ignore_labels: tuple[int, ...] = ()
    ) -> TargetPrompt:
        """The ``target_label`` pixels of a label image, the ``ignore_labels`` ignored."""
        ignore = np.isin(labels, ignore_labels) if ignore_labels else None
        return cls(mask=labels == target_label, ignore=ignore, what=f"target label {target_label}")


class TargetExtractionSystem(LeafSystem):
    """Depth image and camera pose in; target and environment clouds (W) out.

    Input ports:
        depth_image (ImageDepth32F, metres), label_image (ImageLabel16I, optional;
        required when ``target_label`` is set), X_WC (RigidTransform), rgb_image
        (ImageRgba8U, optional; for segmenters that look at colour),
        target_prompt (:class:`TargetPrompt`, optional: when connected it names
        the target instead of the parameters' label, pixel or box).
    Parameters:
        noise (:class:`PointNoise`; default ``params.gaussian_sigma``, ``params.seed``):
        a trial's noise, set on its context (a built diagram is reused unchanged).
    Output ports:
        target_cloud (PointCloud), environment_cloud (PointCloud), status (str:
        "" or why the target could not be extracted; the clouds are then empty),
        target_occlusion (:class:`NearOcclusion`: the target's outline on
        pixels too near for depth, e.g. behind the gripper's fingers).
    """

    def __init__(self, params: TargetExtractionParams):
        super().__init__()
        if (
            params.target_label is None
            and params.prompt_pixel is None
            and params.prompt_box is None
            and not params.prompt_input
        ):
            raise ValueError(
                "TargetExtractionParams needs target_label (with a label image) or prompt_pixel "
                "(or prompt_box, or prompt_input=True: the target_prompt input port)"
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
        self._prompt = self.DeclareAbstractInputPort(
            "target_prompt", AbstractValue.Make(TargetPrompt(prompt=Prompt()))
        )
        self._noise = self.DeclareAbstractParameter(
            AbstractValue.Make(PointNoise(params.gaussian_sigma, params.seed))
        )
        self._cache = self.DeclareCacheEntry(
            "extracted",
            ValueProducer(
                allocate=AbstractValue.Make(
                    ExtractedClouds(np.zeros((0, 3)), np.zeros((0, 3)))
                ).Clone,
                calc=self._extract,
            ),
            {self.all_input_ports_ticket(), self.all_parameters_ticket()},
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
        self.DeclareAbstractOutputPort(
            "target_occlusion",
            lambda: AbstractValue.Make(NearOcclusion()),
            self._calc_occlusion,
            {self._cache.ticket()},
        )

    # -- computation --------------------------------------------------------------
    def params_prompt(self, labels: np.ndarray | None) -> TargetPrompt:
        """The target named by the parameters: the ``target_label`` pixels of
        ``labels``, or the ``prompt_pixel``/``prompt_box``; with ``labels``,
        ``ignore_labels`` become the ignored pixels."""
        p = self.params
        if p.target_label is not None:
            if labels is None:
                raise PointCloudError("target_label is set but no label image is connected")
            return TargetPrompt.from_labels(labels, p.target_label, p.ignore_labels)
        ignore = (
            np.isin(labels, p.ignore_labels) if labels is not None and p.ignore_labels else None
        )
        if p.prompt_pixel is None and p.prompt_box is None:
            raise PointCloudError(
                "no target named: the target_prompt input is not connected and the "
                "parameters give no target_label, prompt_pixel or prompt_box"
            )
        point = Prompt(point=p.prompt_pixel) if p.prompt_pixel is not None else None
        return TargetPrompt(prompt=point or Prompt(box=p.prompt_box), ignore=ignore)

    def extract(
        self,
        depth: np.ndarray,
        labels: np.ndarray | None,
        X_WC,
        rgb: np.ndarray | None = None,
        *,
        prompt: TargetPrompt | None = None,
        noise: PointNoise | None = None,
    ) -> ExtractedClouds:
        """The system's computation on plain arrays (also handy outside a diagram).

        ``prompt`` names the target (default :meth:`params_prompt` of ``labels``);
        ``noise`` the draw (default the parameters')."""
        p = self.params
        noise = noise or PointNoise(p.gaussian_sigma, p.seed)
        rng = np.random.default_rng(noise.seed)
        depth = np.asarray(depth, dtype=np.float32)
        if depth.shape != p.intrinsics.shape:
            raise PointCloudError(
                f"depth image is {depth.shape[1]}x{depth.shape[0]}; the camera is "
                f"{p.intrinsics.width}x{p.intrinsics.height}"
            )
        rendered = depth  # before the stereo noise: its zeros are the too-near pixels
        if p.stereo_noise is not None:
            depth = p.stereo_noise.apply(depth, p.intrinsics.fx, seed=rng)
        T_WC = to_matrix(X_WC)
        tare = None
        if p.tare_plane is not None:
            tare = measure_depth_scale(depth, p.intrinsics, T_WC, *p.tare_plane)
            depth = tare_depth(depth, tare)
        valid = np.isfinite(depth) & (depth > 0)
        if prompt is None and labels is not None and p.ignore_labels:
            valid &= ~np.isin(labels, p.ignore_labels)
        if prompt is not None and prompt.ignore is not None:
            valid &= ~prompt.ignore
        if not valid.any():
            return ExtractedClouds(
                np.zeros((0, 3)), np.zeros((0, 3)), "empty view: no valid depth pixels", tare=tare
            )
        prompt = prompt or self.params_prompt(labels)
        if prompt.mask is not None:
            in_mask = valid & prompt.mask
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
            occlusion = near_occlusion(self._own_view(rendered, prompt), in_mask)
            if target_W.shape[0] < p.min_cluster_points:
                return ExtractedClouds(
                    np.zeros((0, 3)),
                    env_W,
                    f"{prompt.what} covers {target_W.shape[0]} valid pixels; "
                    f"at least {p.min_cluster_points} are needed",
                    tare=tare,
                )
            # drop mask spill-over onto the background (the paper's reason for clustering)
            labels_c = euclidean_clusters(target_W, p.cluster_eps, min_points=p.min_cluster_points)
            if (labels_c >= 0).any():
                keep = select_target_cluster(target_W, labels_c)
                env_W = np.concatenate((env_W, target_W[~keep]))
                target_W = target_W[keep]
        else:
            # real frames: the layer-1 segmenter and mask -> clouds pipeline (as `egrasp estimate
            # --rgbd`)
            frame = RGBDFrame(rgb, np.where(valid, depth, 0.0), p.intrinsics, source="depth_image")
            seg = self.segmenter.segment(frame, prompt.prompt)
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
            occlusion = near_occlusion(self._own_view(rendered, prompt), seg.mask)
        if noise.sigma > 0 and target_W.shape[0]:
            target_W = add_gaussian_noise(target_W, noise.sigma, seed=rng)
        if p.environment_voxel > 0 and env_W.shape[0]:
            env_W = voxel_downsample(env_W, p.environment_voxel)
        return ExtractedClouds(target_W, env_W, occlusion=occlusion, tare=tare)

    @staticmethod
    def _own_view(depth: np.ndarray, prompt: TargetPrompt) -> np.ndarray:
        """The pixels of the robot's own body: too near for depth (0), or the
        prompt's ignored pixels (the robot's labels in simulation)."""
        own = depth == 0
        return own | prompt.ignore if prompt.ignore is not None else own

    def set_noise(self, context, noise: PointNoise) -> None:
        """Sets a trial's noise draw in this system's ``context`` (its own, or
        found from a root context by the caller)."""
        context.get_mutable_abstract_parameter(self._noise).set_value(noise)

    def _stride_mask(self, shape) -> np.ndarray:
        k = max(1, int(self.params.environment_stride))
        mask = np.zeros(shape, dtype=bool)
        mask[::k, ::k] = True
        return mask

    def _extract(self, context, value):
        depth = depth_array(self._depth.Eval(context))
        labels = label_array(self._label.Eval(context)) if self._label.HasValue(context) else None
        X_WC = self._X_WC.Eval(context) if self._X_WC.HasValue(context) else RigidTransform()
        prompt = self._prompt.Eval(context) if self._prompt.HasValue(context) else None
        # a mask needs no colour: skipping it saves a render of the frame
        by_mask = (
            prompt.mask is not None if prompt is not None else self.params.target_label is not None
        )
        wants_rgb = not by_mask and self._rgb.HasValue(context)
        rgb = rgb_array(self._rgb.Eval(context))[:, :, :3] if wants_rgb else None
        noise = context.get_abstract_parameter(self._noise).get_value()
        try:
            result = self.extract(depth, labels, X_WC, rgb, prompt=prompt, noise=noise)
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

    def _calc_occlusion(self, context, output):
        output.set_value(self._extracted(context).occlusion)


class LabelPrompt(LeafSystem):
    """A simulated camera's perfect segmenter: ``label_image`` (ImageLabel16I)
    -> ``target_prompt`` (:class:`TargetPrompt`): the mask of ``target_label``
    (the target body's render label: ground truth, which only a simulation
    has), with the ``ignore_labels`` pixels (the robot's own bodies) ignored.
    ``target_label`` is the default of a parameter: :meth:`set_target` names
    another target in one context (the attempts of a clearing run, one
    diagram)."""

    def __init__(self, target_label: int, ignore_labels: tuple[int, ...] = ()):
        super().__init__()
        self.target_label = int(target_label)
        self.ignore_labels = tuple(int(i) for i in ignore_labels)
        self._target = self.DeclareNumericParameter(BasicVector([float(self.target_label)]))
        self.DeclareAbstractInputPort("label_image", AbstractValue.Make(ImageLabel16I()))
        self.DeclareAbstractOutputPort(
            "target_prompt", lambda: AbstractValue.Make(TargetPrompt(prompt=Prompt())), self._calc
        )

    def set_target(self, context, target_label: int) -> None:
        """Name the target by its render label in this system's ``context``."""
        if int(target_label) in self.ignore_labels:
            raise ValueError(f"target label {target_label} is one of the robot's own bodies")
        context.get_mutable_numeric_parameter(self._target).SetAtIndex(0, float(target_label))

    def target(self, context) -> int:
        """The target's render label in ``context``."""
        return int(context.get_numeric_parameter(self._target).GetAtIndex(0))

    def _calc(self, context, output):
        labels = label_array(self.get_input_port().Eval(context))
        output.set_value(TargetPrompt.from_labels(labels, self.target(context), self.ignore_labels))
