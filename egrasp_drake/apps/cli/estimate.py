"""``egrasp estimate``: a grasp for a target cloud (a file, a bundled example,
or the target found in an RGB-D frame), printed as a summary or as JSON.

Usage::

    egrasp estimate --target T.{npy,ply,pcd,xyz,pts,csv,txt} [--environment E]
                    [--gripper ag95|robotiq_2f85|robotiq_2f140 | --gripper-spec G.yaml]
                    [--method adaptive|paper|antipodal|pointnet]
                    [--from-above DEG] [--base-pose X,Y,Z[,YAW_DEG]]
                    [--fit-method auto|algebraic|constrained|pca]
                    [--num-candidates N] [--json]
    egrasp estimate --example can --environment-example

The options become an :class:`EstimateOptions` once, at the edge; the run
gives an :class:`EstimateResult`, printed by its :meth:`~EstimateResult.summary`
or, with ``--json``, as its :meth:`~EstimateResult.to_dict`.  This command loads
layer 1 only (numpy/scipy; open3d only for .ply and .pcd files; never pydrake).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from egrasp_drake.apps.cli.common import (
    InputError,
    cone_angle,
    gripper_arg,
    parse_base_pose,
    pixel_list,
    positive_int,
    print_json,
    transform_file,
)
from egrasp_drake.apps.cli.inputs import (
    CLOUD_SUFFIXES,
    load_checked_cloud,
    load_cloud,
    load_gripper_spec,
)
from egrasp_drake.estimation.errors import PointCloudError

__all__ = ["GRASPNET_COLUMNS", "EstimateOptions", "EstimateResult", "add_parser", "run"]

GRASPNET_COLUMNS = (
    ["score", "width", "height", "depth"]
    + [f"R{i}{j}" for i in range(3) for j in range(3)]
    + ["tx", "ty", "tz", "object_id"]
)
AXIS_NAMES = ("long", "middle", "short")
#: --rgbd without a file: the bundled frame named by --example
BUNDLED_FRAME = Path("<bundled>")
#: methods that honour --from-above (an approach cone)
CONE_METHODS = ("adaptive",)


@dataclass(frozen=True)
class EstimateOptions:
    """``egrasp estimate``'s options: one field per flag (``egrasp estimate --help``; its
    parser holds the defaults)."""

    target: Path | None
    example: str | None
    rgbd: Path | None
    prompt: tuple[int, int] | None
    box: tuple[int, int, int, int] | None
    mask: Path | None
    segmenter: str
    checkpoint: Path | None
    overlay: Path | None
    camera_pose: np.ndarray | None
    flange_pose: np.ndarray | None
    hand_eye: np.ndarray | None
    environment: Path | None
    environment_example: bool
    gripper: object | None  # a GripperSpec preset
    gripper_spec: Path | None
    method: str | None
    mode: str | None
    fit_method: str
    from_above: float | None
    base_pose: np.ndarray
    num_candidates: int
    json: bool


@dataclass
class EstimateInputs:
    """The clouds a grasp was estimated from, and how they are named in the output."""

    target: np.ndarray
    target_label: str
    environment: np.ndarray | None
    environment_label: str


@dataclass
class EstimateResult:
    """One ``egrasp estimate`` run: the grasp, the gripper, the inputs and (with
    ``--rgbd``) the frame pipeline's result."""

    options: EstimateOptions  # resolved: the method named, a bundled frame's path
    grasp: object  # a Grasp
    gripper: object  # the GripperSpec used
    inputs: EstimateInputs
    frame_grasp: object | None = None  # a FrameGrasp, with --rgbd

    def to_dict(self) -> dict:
        """The ``--json`` output: ``Grasp.to_dict()`` plus the gripper, the
        17-column graspnet rows and the inputs (and the frame's pose, cloud
        extraction and timings with ``--rgbd``)."""
        o, grasp, inp, fg = self.options, self.grasp, self.inputs, self.frame_grasp
        out = grasp.to_dict()
        out["gripper"] = self.gripper.name
        out["graspnet"] = grasp.to_graspnet_array().tolist()
        out["graspnet_columns"] = GRASPNET_COLUMNS
        out["graspnet_candidates"] = grasp.candidates.to_graspnet_array().tolist()
        out["inputs"] = {
            "target": inp.target_label,
            "target_points": int(inp.target.shape[0]),
            "environment": inp.environment_label,
            "environment_points": 0 if inp.environment is None else int(inp.environment.shape[0]),
            "X_WB": np.asarray(o.base_pose).tolist(),
            "from_above_deg": o.from_above,
        }
        if fg is not None:
            out["inputs"].update(
                {
                    "rgbd": str(o.rgbd),
                    "prompt": list(o.prompt or o.box or []) or None,
                    "mask": None if o.mask is None else str(o.mask),
                    "segmenter": fg.segmentation.backend,
                    "camera_pose": fg.pose_source,
                    "overlay": None if o.overlay is None else str(o.overlay),
                }
            )
            out["T_WC"] = fg.T_WC.tolist()
            out["segmentation"] = _segmentation_json(fg.segmentation)
            out["extraction"] = dict(fg.clouds.stats)
            out["frame_timings"] = {k: float(v) for k, v in fg.timings.items()}
        return out

    def summary(self) -> str:
        """The human summary: one ``name  value`` line per item."""
        o, grasp, inp, fg = self.options, self.grasp, self.inputs, self.frame_grasp
        g, ell = self.gripper, grasp.ellipsoid
        env = inp.environment
        n_env = 0 if env is None else env.shape[0]
        rows = [
            ("target", f"{inp.target_label}, {inp.target.shape[0]} points"),
            (
                "environment",
                f"{inp.environment_label}, {n_env} points" if env is not None else "none",
            ),
            (
                "gripper",
                f"{g.name} (opening up to {1e3 * g.max_opening:.0f} mm"
                + (f", from {o.gripper_spec})" if o.gripper_spec is not None else ")"),
            ),
            (
                "method",
                o.method
                + (
                    f", approach within {o.from_above:g} deg of -z"
                    if o.from_above is not None
                    else ""
                ),
            ),
            (
                "ellipsoid",
                f"{ell.method} fit, centre {_vec(ell.center)} m, radii "
                f"{_vec(1e3 * ell.radii, '{:.1f}')} mm",
            ),
            (
                "position",
                f"{_vec(grasp.position)} m (G origin, backed off "
                f"{1e3 * grasp.depth_shift + 0.0:.1f} mm "
                "from the ellipsoid centre)",
            ),
            ("approach", f"{_vec(grasp.approach)} (+z_G in W)"),
            (
                "closing",
                f"{_vec(grasp.closing)} (+x_G in W, across the {AXIS_NAMES[grasp.closing_axis]} "
                "axis)",
            ),
            ("width", f"{1e3 * grasp.width:.1f} mm"),
            (
                "pitch, yaw",
                f"{math.degrees(grasp.pitch):.1f} deg, {math.degrees(grasp.yaw):.1f} deg",
            ),
            ("score", f"{grasp.score:.3f} (cost {grasp.cost:.3f})"),
            ("candidates", str(len(grasp.candidates))),
            ("timings", ", ".join(f"{k} {1e3 * v:.2f} ms" for k, v in grasp.timings.items())),
        ]
        if fg is not None:
            cam = fg.T_WC[:3, 3]
            rows[1:1] = [("camera pose", f"{fg.pose_source}, camera at {_vec(cam)} m in W")]
            rows.append(
                ("frame", ", ".join(f"{k} {1e3 * v:.1f} ms" for k, v in fg.timings.items()))
            )
            if o.overlay is not None:
                rows.append(("overlay", str(o.overlay)))
        width = max(len(k) for k, _ in rows)
        return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def _segmentation_json(seg) -> dict:
    """The segmentation's confidence for ``--json``: ``score`` (the backend's, 1.0 when it
    has none) and, for the region segmenter, the parts of its
    :class:`~egrasp_drake.estimation.segmentation.SegmentationConfidence`."""
    conf = getattr(seg, "confidence", None)
    return {
        "score": float(seg.score),
        "confidence": None if conf is None else conf.to_dict(),
        "mask_pixels": int(seg.mask.sum()),
    }


def _vec(v, fmt="{:+.3f}") -> str:
    return "(" + ", ".join(fmt.format(float(x)) for x in v) + ")"


# -- the run ----------------------------------------------------------------------------------
def run(options: EstimateOptions) -> int:
    """Estimate the grasp and print it (a summary, or JSON with ``--json``); 0."""
    from egrasp_drake.estimation.grasp import GraspEstimator
    from egrasp_drake.estimation.grasp_types import ApproachCone
    from egrasp_drake.estimation.gripper import AG95
    from egrasp_drake.estimation.params import MODES, GraspEstimatorParams

    o = _resolve(options)
    gripper = (
        load_gripper_spec(o.gripper_spec) if o.gripper_spec is not None else (o.gripper or AG95)
    )
    params = GraspEstimatorParams(
        gripper=gripper,
        mode=o.method if o.method in MODES else "adaptive",
        fit_method=o.fit_method,
        num_candidates=o.num_candidates,
        approach_cone=ApproachCone.from_above(o.from_above) if o.from_above is not None else None,
    )
    if o.method in MODES:
        method = GraspEstimator(params)
    else:
        from egrasp_drake.methods.registry import make_method

        method = make_method(o.method, gripper)
    frame_grasp = None
    if o.rgbd is not None:
        frame, frame_grasp = _frame_grasp(o, method)
        grasp = frame_grasp.grasp
        inputs = _frame_inputs(o, frame_grasp)
        if o.overlay is not None:
            from egrasp_drake.apps.visualize import save_frame_overlay

            o.overlay.parent.mkdir(parents=True, exist_ok=True)
            save_frame_overlay(o.overlay, frame_grasp, frame)
    else:
        inputs = _cloud_inputs(o)
        grasp = method.estimate(inputs.target, inputs.environment, X_WB=o.base_pose)
    result = EstimateResult(o, grasp, params.gripper, inputs, frame_grasp)
    if o.json:
        print_json(result)
    else:
        print(result.summary())
    return 0


def _resolve(o: EstimateOptions) -> EstimateOptions:
    """``o`` checked for contradictions, with a bundled frame's path in place of
    ``--rgbd --example NAME`` and the grasp method named (:func:`_method_name`)."""
    rgbd = o.rgbd
    if rgbd is not None and (rgbd == BUNDLED_FRAME) != (o.example is not None):
        raise InputError(
            "give --rgbd FRAME.npz, or --rgbd --example NAME for a bundled frame "
            f"({_frame_names()}), with --target/--example left out"
        )
    if rgbd == BUNDLED_FRAME:
        from egrasp_drake import data

        try:
            rgbd = data.frame_path(o.example)
        except ValueError as exc:
            raise PointCloudError(str(exc)) from None
        o = dataclasses.replace(o, rgbd=rgbd, example=None)
    if rgbd is None and o.target is None and o.example is None:
        raise InputError(
            "say what to grasp: --target FILE, --example NAME or --rgbd FRAME.npz "
            "(or --rgbd --example NAME)"
        )
    if rgbd is not None and o.target is not None:
        raise InputError("--rgbd and --target are two sources of the target; give one")
    if rgbd is None and (o.prompt or o.box or o.mask or o.overlay):
        raise PointCloudError(
            "--prompt, --box, --mask and --overlay need an RGB-D frame (--rgbd FRAME.npz)"
        )
    if rgbd is not None and not (o.prompt or o.box or o.mask):
        raise PointCloudError(
            f"--rgbd {rgbd}: say where the target is with --prompt U,V, --box U0,V0,U1,V1 "
            f"or --mask M.png"
        )
    if o.segmenter == "mobilesam" and not o.checkpoint:
        raise PointCloudError(
            "--segmenter mobilesam needs --checkpoint PATH/mobile_sam.pt (see docs/real_frames.md)"
        )
    return dataclasses.replace(o, method=_method_name(o))


def _method_name(o: EstimateOptions) -> str:
    """The grasp method of ``--method`` / ``--mode`` (default adaptive); refuses the
    two when they disagree, and ``--from-above`` for a method that has no
    approach cone (it would be ignored)."""
    if o.method is not None and o.mode is not None and o.method != o.mode:
        raise InputError(
            f"--mode {o.mode} and --method {o.method} disagree; give one "
            "(--method adaptive|paper|antipodal|pointnet; --mode adaptive|paper is its older name)"
        )
    name = o.method or o.mode or "adaptive"
    if o.from_above is not None and name not in CONE_METHODS:
        why = (
            " (its approach follows from the ellipsoid's axes and the pitch formula)"
            if name == "paper"
            else ""
        )
        raise InputError(
            f"--from-above {o.from_above:g}: method {name!r} has no approach cone and would ignore "
            f"it{why}; use --method {' or '.join(CONE_METHODS)} for a cone, or leave --from-above "
            "out"
        )
    return name


def _cloud_inputs(o: EstimateOptions) -> EstimateInputs:
    """The target and environment clouds of ``--target``/``--example`` and
    ``--environment``/``--environment-example``."""
    from egrasp_drake import data

    if o.example is not None:
        try:
            path = data.example_path(o.example)
        except ValueError as exc:
            raise PointCloudError(str(exc)) from None
        target = load_cloud(path, f"example {o.example!r} target cloud")
        target_label = f"example {o.example!r} ({path.name})"
    else:
        target = load_checked_cloud(o.target, "target cloud")
        target_label = str(o.target)
    if o.environment_example:
        path = data.environment_path()
        env = load_cloud(path, "bundled environment cloud", min_points=0)
        env_label = f"bundled table environment ({path.name})"
    elif o.environment is not None:
        env = load_checked_cloud(o.environment, "environment cloud", "environment", min_points=0)
        env_label = str(o.environment)
    else:
        env, env_label = None, "none"
    return EstimateInputs(target, target_label, env, env_label)


def _frame_inputs(o: EstimateOptions, fg) -> EstimateInputs:
    """The clouds the frame pipeline of ``--rgbd`` extracted."""
    prompt = o.prompt or o.box
    how = f"prompt {_pixels(prompt)}" if prompt else f"mask {o.mask}"
    return EstimateInputs(
        fg.target,
        f"{o.rgbd} ({fg.segmentation.backend} segmenter, {how})",
        fg.environment,
        "the rest of the frame (strided valid pixels)",
    )


def _pixels(values) -> str:
    return "(" + ", ".join(str(int(v)) for v in values) + ")"


def _frame_grasp(o: EstimateOptions, method):
    """Run the RGB-D pipeline of ``--rgbd`` (frame -> mask -> clouds -> grasp)."""
    from egrasp_drake.estimation.pipeline import estimate_from_frame
    from egrasp_drake.estimation.rgbd import load_rgbd
    from egrasp_drake.estimation.segmentation import MaskSegmenter, make_segmenter

    frame = load_rgbd(o.rgbd)
    prompt = o.prompt or o.box
    if o.mask is not None:
        segmenter = MaskSegmenter(o.mask)
    elif o.segmenter == "mobilesam":
        segmenter = make_segmenter("mobilesam", checkpoint=o.checkpoint)
    else:
        segmenter = make_segmenter(o.segmenter)
    fg = estimate_from_frame(
        frame,
        prompt,
        segmenter=segmenter,
        method=method,
        T_WC=o.camera_pose,
        T_BF=o.flange_pose,
        T_FC=o.hand_eye,
        X_WB=o.base_pose,
    )
    return frame, fg


# -- the parser -------------------------------------------------------------------------------
def _frame_names() -> str:
    from egrasp_drake import data

    try:
        return ", ".join(data.frame_names())
    except (OSError, ValueError):
        return "see egrasp_drake/data/frames.json"


def _example_names() -> str:
    from egrasp_drake import data

    try:
        return ", ".join(data.example_names())
    except (OSError, ValueError):  # a broken data directory must not break --help
        return "see egrasp_drake/data/examples.json"


def add_parser(sub) -> argparse.ArgumentParser:
    from egrasp_drake.estimation.ellipsoid import FIT_METHODS
    from egrasp_drake.estimation.gripper import AG95, GRIPPERS
    from egrasp_drake.estimation.params import MODES
    from egrasp_drake.methods.registry import method_names

    p = sub.add_parser(
        "estimate",
        help="estimate a grasp for a target cloud",
        description="Estimate a parallel-jaw grasp for a target cloud (N x 3 points in W, "
        "metres),\n"
        "optionally among environment points (the scene without the target).",
        epilog="examples:\n"
        "  egrasp estimate --example can --environment-example\n"
        "  egrasp estimate --target mug.ply --environment scene.pcd --gripper robotiq_2f85 --json\n"
        "  egrasp estimate --example box --gripper-spec my_gripper.yaml\n"
        "  egrasp estimate --target t.npy --from-above 30 --base-pose=-0.1,0,0,90\n"
        "  egrasp estimate --rgbd frame.npz --prompt 540,360 --overlay grasp.png\n"
        "  egrasp estimate --rgbd --example clutter --prompt 322,194 --overlay can.png\n"
        "(start a negative --base-pose with '=' so it is not read as an option)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    src = p.add_mutually_exclusive_group()
    src.add_argument(
        "--target",
        type=Path,
        metavar="FILE",
        help=f"target cloud file ({', '.join(CLOUD_SUFFIXES)})",
    )
    src.add_argument(
        "--example",
        metavar="NAME",
        help=f"a bundled example's target cloud ({_example_names()}); with --rgbd and no "
        f"file, a bundled RGB-D frame ({_frame_names()})",
    )
    p.add_argument(
        "--rgbd",
        type=Path,
        metavar="FRAME.npz",
        nargs="?",
        const=BUNDLED_FRAME,
        default=None,
        help="an RGB-D frame (.npz: depth float32 metres, rgb uint8, K 3x3); the target is "
        "found with --prompt, --box or --mask and the environment is the rest of the frame; "
        "'--rgbd --example clutter' takes the bundled frame",
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--prompt",
        type=pixel_list(2, "prompt"),
        metavar="U,V",
        help="a pixel on the target (column, row) in the frame's colour image",
    )
    where.add_argument(
        "--box",
        type=pixel_list(4, "box"),
        metavar="U0,V0,U1,V1",
        help="a box around the target (pixels, inclusive corners)",
    )
    where.add_argument(
        "--mask",
        type=Path,
        metavar="M.png",
        help="the target mask (PNG of the frame's size, nonzero = target) from your own segmenter",
    )
    p.add_argument(
        "--segmenter",
        choices=("region", "plane", "mobilesam"),
        default="region",
        help="how --prompt/--box become a mask: region (default: region growing on the organised "
        "cloud, which separates touching objects), plane (support-plane removal + Euclidean "
        "clustering) or mobilesam (needs torch and --checkpoint)",
    )
    p.add_argument(
        "--checkpoint",
        type=Path,
        metavar="mobile_sam.pt",
        help="local MobileSAM checkpoint for --segmenter mobilesam (docs/real_frames.md)",
    )
    p.add_argument(
        "--overlay",
        type=Path,
        metavar="OUT.png",
        help="with --rgbd: write the colour image with the mask, ellipsoid, fingertips, "
        "closing line and approach drawn on it",
    )
    pose = p.add_argument_group(
        "camera pose (with --rgbd; default: the table frame of the support plane)"
    )
    pose.add_argument(
        "--camera-pose",
        type=transform_file,
        metavar="T_WC",
        default=None,
        help="the camera's pose in W: a .npy 4x4 or 16 numbers row-major",
    )
    pose.add_argument(
        "--flange-pose",
        type=transform_file,
        metavar="T_BF",
        default=None,
        help="eye-in-hand: the flange pose in the arm base (W = B); needs --hand-eye",
    )
    pose.add_argument(
        "--hand-eye",
        type=transform_file,
        metavar="T_FC",
        default=None,
        help="eye-in-hand: the camera in the flange frame (hand-eye calibration)",
    )
    env = p.add_mutually_exclusive_group()
    env.add_argument(
        "--environment",
        type=Path,
        metavar="FILE",
        help="environment cloud file (the scene without the target)",
    )
    env.add_argument(
        "--environment-example",
        action="store_true",
        help="the bundled table environment of the examples",
    )
    hand = p.add_mutually_exclusive_group()
    hand.add_argument(
        "--gripper",
        type=gripper_arg,
        default=None,
        metavar="NAME",
        help=f"gripper preset: {' | '.join(sorted(GRIPPERS))} (default {AG95.name}, the paper's "
        "DH AG-95; note the simulated egrasp demo's tabletop scenario uses robotiq_2f85)",
    )
    hand.add_argument(
        "--gripper-spec",
        type=Path,
        metavar="FILE.yaml",
        help="a custom gripper: a YAML mapping of GripperSpec.custom's arguments (name, "
        "max_opening, "
        "pad_length, pad_width; optional finger_thickness, finger_length, housing [x, y, z], "
        "max_force, width_margin), metres and newtons",
    )
    p.add_argument(
        "--method",
        choices=method_names(),
        default=None,
        help="grasp method (default adaptive): adaptive and paper are the ellipsoid estimator's "
        "modes "
        "(paper: the paper's method as printed), the others are baselines",
    )
    p.add_argument(
        "--mode",
        choices=MODES,
        default=None,
        help="the older name of --method adaptive|paper (default adaptive)",
    )
    p.add_argument(
        "--fit-method", choices=FIT_METHODS, default="auto", help="ellipsoid fit (default auto)"
    )
    p.add_argument(
        "--from-above",
        type=cone_angle,
        metavar="DEG",
        help="only approaches within DEG degrees of straight down (-z of W); adaptive method only "
        "(default: any approach)",
    )
    p.add_argument(
        "--base-pose",
        type=parse_base_pose,
        default=np.eye(4),
        metavar="X,Y,Z[,YAW]",
        help="arm base position in W (m) and yaw about z (deg); default the origin",
    )
    p.add_argument(
        "--num-candidates",
        type=positive_int,
        default=5,
        metavar="N",
        help="ranked alternatives to keep (default 5)",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print the grasp as JSON (Grasp.to_dict() plus the 17-column graspnet row)",
    )
    return p


#: the typed options of this command (``main`` makes them from the parsed flags)
Options = EstimateOptions
