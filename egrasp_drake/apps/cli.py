"""The ``egrasp`` command line.

Usage::

    egrasp estimate --target T.{npy,ply,pcd,xyz,pts,csv,txt} [--environment E]
                    [--gripper ag95|robotiq_2f85|robotiq_2f140 | --gripper-spec G.yaml]
                    [--method adaptive|paper|antipodal|pointnet]
                    [--from-above DEG] [--base-pose X,Y,Z[,YAW_DEG]]
                    [--fit-method auto|algebraic|constrained|pca]
                    [--num-candidates N] [--json]
    egrasp estimate --example can --environment-example

Clouds are (N, 3) points in the world frame W, metres.  Every problem with
the input (a missing or unreadable file, a cloud of the wrong shape, an empty
or all-NaN cloud, a cloud that looks like millimetres, a triangle mesh given
as a cloud, an unknown gripper or a bad gripper file) and every
:class:`~egrasp_drake.GraspEstimationError` ("no feasible grasp", with the
reason) prints ``error: <message>`` on stderr and exits with status 2.  When
the reader of stdout goes away (``egrasp estimate ... | head``) the command
stops quietly with status 141, as one killed by SIGPIPE would.

The default gripper of ``egrasp estimate`` is the AG-95 (the paper's); the
simulated ``egrasp demo`` uses its scenario's gripper (``tabletop``: the
Robotiq 2F-85).

Layout: :func:`build_parser` makes the top-level parser with one subparser
per command; each command is a ``cmd_<name>(args) -> int`` function set as
the subparser's ``func``.  Commands import what they need when they run, so
``egrasp estimate`` loads layer 1 only (numpy/scipy; open3d only for .ply and
.pcd files; never pydrake).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import os
import sys
from pathlib import Path

import numpy as np

from egrasp_drake.estimation.errors import EgraspError, PointCloudError
from egrasp_drake.estimation.validation import MAX_COORDINATE, as_points

__all__ = [
    "build_parser",
    "main",
    "load_cloud",
    "load_gripper_spec",
    "check_units",
    "refuse_mesh",
    "cmd_estimate",
    "parse_base_pose",
    "InputError",
]

NUMPY_SUFFIXES = (".npy",)
OPEN3D_SUFFIXES = (".ply", ".pcd", ".xyz", ".xyzn", ".xyzrgb", ".pts")
TEXT_SUFFIXES = (".csv", ".txt")
CLOUD_SUFFIXES = NUMPY_SUFFIXES + OPEN3D_SUFFIXES + TEXT_SUFFIXES

GRASPNET_COLUMNS = (
    ["score", "width", "height", "depth"]
    + [f"R{i}{j}" for i in range(3) for j in range(3)]
    + ["tx", "ty", "tz", "object_id"]
)
AXIS_NAMES = ("long", "middle", "short")

#: Largest plausible extent (m) of a cloud: a target wider than this cannot be
#: grasped by any parallel gripper, and a scene this wide is not what one RGB-D
#: view sees; beyond it the cloud is almost surely in millimetres.
MAX_EXTENT = {"target": 5.0, "environment": 50.0}
#: Exit status when stdout's reader has gone away (128 + SIGPIPE, what a shell reports).
STATUS_BROKEN_PIPE = 141


class UsageError(Exception):
    """A command-line usage problem (argparse's ``error``), reported by :func:`main`."""

    def __init__(self, parser: argparse.ArgumentParser, message: str):
        super().__init__(message)
        self.parser = parser


class InputError(EgraspError):
    """A command-line input (a file's content, or options that contradict each other)
    cannot be used; the message names it and says what to do."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser that raises instead of exiting, so ``main`` returns its status."""

    def error(self, message):  # noqa: D401 (argparse API)
        raise UsageError(self, message)


# -- input -----------------------------------------------------------------------------
def load_cloud(path, name: str = "cloud", min_points: int = 1) -> np.ndarray:
    """Read an (N, 3) cloud from ``path`` (.npy; .ply/.pcd/.xyz/.pts through open3d;
    .csv/.txt through ``numpy.loadtxt``) as float64, rows with NaN/inf dropped.

    Raises :class:`PointCloudError` (a ``ValueError``) naming the file and the
    problem: missing, unreadable, unsupported suffix, wrong shape, empty, all NaN.
    """
    p = Path(path)
    label = f"{name} {str(p)!r}"
    if not p.exists():
        raise PointCloudError(f"{label}: file not found")
    if p.is_dir():
        raise PointCloudError(f"{label} is a directory; expected a point-cloud file")
    suffix = p.suffix.lower()
    if suffix not in CLOUD_SUFFIXES:
        raise PointCloudError(
            f"{label}: unsupported file type {p.suffix or '(none)'!r}; use one of "
            f"{', '.join(CLOUD_SUFFIXES)}"
        )
    try:
        if suffix in NUMPY_SUFFIXES:
            arr = np.load(p, allow_pickle=False)
        elif suffix in TEXT_SUFFIXES:
            arr = np.loadtxt(p, delimiter="," if suffix == ".csv" else None, ndmin=2)
        else:
            arr = _read_open3d(p, label)
    except PointCloudError:
        raise
    except (OSError, ValueError, EOFError) as exc:
        raise PointCloudError(f"{label} cannot be read: {exc}") from None
    if not isinstance(arr, np.ndarray):
        raise PointCloudError(f"{label} holds a {type(arr).__name__}, not a single (N, 3) array")
    if arr.ndim == 2 and arr.shape[1] == 3 and arr.shape[0] == 0:
        raise PointCloudError(f"{label} is empty (shape {arr.shape}); expected (N, 3) points")
    return as_points(arr, label, min_points=min_points, error=PointCloudError)


def _read_open3d(p: Path, label: str) -> np.ndarray:
    import open3d as o3d  # only when a .ply/.pcd is read: it costs ~0.5 s to import

    from egrasp_drake.estimation.point_files import check_point_file

    declared = check_point_file(
        p, label
    )  # (open3d reads a short file as zeros, with a warning only)
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        pcd = o3d.io.read_point_cloud(str(p))
    pts = np.asarray(pcd.points, dtype=np.float64)
    if declared is not None and pts.shape[0] not in (0, declared):
        raise PointCloudError(
            f"{label} cannot be read whole: its header declares {declared} points, "
            f"open3d read {pts.shape[0]} (a truncated or corrupt file)"
        )
    if pts.shape[0] == 0:
        size = p.stat().st_size
        raise PointCloudError(
            f"{label} cannot be read as a point cloud: open3d found no points "
            f"({size} bytes; unreadable, corrupt or empty file)"
        )
    return pts


def check_units(points: np.ndarray, label: str, kind: str = "target") -> None:
    """Refuse a cloud whose extent is implausible in metres (:data:`MAX_EXTENT`
    for ``kind`` "target" or "environment"): it was almost surely saved in
    millimetres.  The extent is the largest side of the box holding the middle
    98 % of the points along each axis, so a few stray points do not count."""
    if len(points) < 2:
        return
    lo, hi = np.percentile(points, [1.0, 99.0], axis=0)
    extent = float(np.max(hi - lo))
    if extent > MAX_EXTENT[kind]:
        raise InputError(
            f"{label} spans {extent:.4g} m, more than a {kind} cloud plausibly can "
            f"({MAX_EXTENT[kind]:g} m): clouds are in metres, and this one looks like millimetres; "
            "divide its coordinates by 1000 (e.g. np.save(out, np.load(path) / 1000))"
        )


def refuse_mesh(path, label: str) -> None:
    """Refuse a .ply that holds a triangle mesh: its vertices (8 for a box) are not
    a cloud of the surface; say how to sample one."""
    p = Path(path)
    if p.suffix.lower() != ".ply":
        return
    import open3d as o3d

    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        mesh = o3d.io.read_triangle_mesh(str(p))
    if len(mesh.triangles):
        raise InputError(
            f"{label} is a triangle mesh ({len(mesh.vertices)} vertices, {len(mesh.triangles)} "
            "faces), not a point cloud: sample its surface first, e.g. in Python: mesh = "
            f"o3d.io.read_triangle_mesh({str(p)!r}); o3d.io.write_point_cloud('cloud.ply', "
            "mesh.sample_points_uniformly(5000))"
        )


def load_checked_cloud(path, name: str, kind: str = "target", min_points: int = 1) -> np.ndarray:
    """:func:`load_cloud`, then refuse a triangle mesh (:func:`refuse_mesh`) and a
    cloud in millimetres (:func:`check_units`)."""
    points = load_cloud(path, name, min_points=min_points)
    label = f"{name} {str(path)!r}"
    refuse_mesh(path, label)
    check_units(points, label, kind)
    return points


#: largest gripper file read (a gripper is a dozen numbers)
MAX_GRIPPER_FILE_BYTES = 64 * 1024


def load_gripper_spec(path):
    """A :class:`~egrasp_drake.GripperSpec` from a YAML file of
    :meth:`GripperSpec.custom`'s arguments (metres, newtons), e.g.::

        name: my_gripper
        max_opening: 0.11      # required: the largest distance between the pads
        pad_length: 0.03       # required: pad extent along the approach
        pad_width: 0.02        # required: pad extent across it
        housing: [0.13, 0.07, 0.10]   # optional, like finger_thickness,
                                      # finger_length, max_force, width_margin

    Raises :class:`InputError` naming the file and the key."""
    import inspect

    import yaml

    from egrasp_drake.estimation.gripper import GripperSpec

    p = Path(path)
    label = f"gripper spec {str(p)!r}"
    if not p.is_file():
        raise InputError(f"{label}: {'is a directory' if p.is_dir() else 'file not found'}")
    if p.stat().st_size > MAX_GRIPPER_FILE_BYTES:
        raise InputError(
            f"{label} is {p.stat().st_size} bytes; a gripper file is a few lines "
            f"(at most {MAX_GRIPPER_FILE_BYTES} bytes)"
        )
    from egrasp_drake.yaml_io import YamlError, load_yaml

    try:
        text = p.read_text()
        if any(isinstance(e, yaml.AliasEvent) for e in yaml.parse(text)):
            raise InputError(f"{label} uses YAML aliases (*name); write the values out")
        data = load_yaml(text)
    except (OSError, UnicodeDecodeError, yaml.YAMLError, YamlError) as exc:
        raise InputError(f"{label} cannot be read as YAML: {str(exc)[:300]}") from None
    params = inspect.signature(GripperSpec.custom).parameters
    required = [k for k, v in params.items() if v.default is inspect.Parameter.empty]
    if not isinstance(data, dict):
        raise InputError(
            f"{label} must be a mapping of {', '.join(params)} (got a {type(data).__name__})"
        )
    unknown = sorted(str(k) for k in data if k not in params)
    if unknown:
        raise InputError(
            f"{label}: unknown key(s) {', '.join(unknown)}; known: {', '.join(params)}"
        )
    missing = [k for k in required if k not in data]
    if missing:
        raise InputError(f"{label}: missing {', '.join(missing)} (required: {', '.join(required)})")
    for key, value in data.items():
        _check_gripper_value(label, key, value)
    try:
        return GripperSpec.custom(**data)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{label}: {exc}") from None


def _check_gripper_value(label: str, key: str, value) -> None:
    def number(v) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)

    if key == "name":
        ok, want = (
            isinstance(value, str) and 0 < len(value) <= 100,
            "a name (text, at most 100 characters)",
        )
    elif key == "housing":
        ok = isinstance(value, list) and len(value) == 3 and all(number(v) for v in value)
        want = "three finite sizes [x, y, z] in metres"
    else:
        ok, want = number(value), "a finite number"
    if not ok:
        raise InputError(f"{label}: {key} must be {want}, got {str(value)[:80]!r}")


def parse_base_pose(text: str) -> np.ndarray:
    """``"X,Y,Z"`` or ``"X,Y,Z,YAW"`` (metres, YAW in degrees about z) -> X_WB (4x4)."""
    parts = [s.strip() for s in text.split(",")]
    try:
        values = [float(s) for s in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"base pose {text!r} is not X,Y,Z or X,Y,Z,YAW (numbers; metres and degrees)"
        ) from None
    if len(values) not in (3, 4) or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(
            f"base pose {text!r} must be 3 or 4 finite numbers X,Y,Z[,YAW] (metres, degrees)"
        )
    yaw_deg = values[3] if len(values) == 4 else 0.0
    if max(abs(v) for v in values[:3]) > MAX_COORDINATE or abs(yaw_deg) > 360.0:
        raise argparse.ArgumentTypeError(
            f"base pose {text!r}: X, Y, Z must be within {MAX_COORDINATE:g} m of the origin of W "
            "and YAW within 360 degrees (metres, not millimetres?)"
        )
    yaw = math.radians(yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = values[:3]
    return T


def _gripper_arg(text: str):
    from egrasp_drake.estimation.gripper import gripper_by_name

    try:
        return gripper_by_name(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _cone_angle(text: str) -> float:
    try:
        deg = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"from-above angle {text!r} is not a number of degrees"
        ) from None
    if not 0.0 < deg <= 180.0:
        raise argparse.ArgumentTypeError(f"from-above angle {text!r} must be in (0, 180] degrees")
    return deg


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 1")
    return n


# -- estimate ----------------------------------------------------------------------------
def _inputs(args):
    """(target, target label, environment or None, environment label); with
    ``--rgbd`` the clouds come from the frame pipeline (``args.frame_grasp``
    is set by :func:`cmd_estimate` before)."""
    from egrasp_drake import data

    if getattr(args, "rgbd", None) is not None:
        fg = args.frame_grasp
        prompt = args.prompt or args.box
        how = f"prompt {_pixels(prompt)}" if prompt else f"mask {args.mask}"
        return (
            fg.target,
            f"{args.rgbd} ({fg.segmentation.backend} segmenter, {how})",
            fg.environment,
            "the rest of the frame (strided valid pixels)",
        )
    if args.example is not None:
        try:
            path = data.example_path(args.example)
        except ValueError as exc:
            raise PointCloudError(str(exc)) from None
        target = load_cloud(path, f"example {args.example!r} target cloud")
        target_label = f"example {args.example!r} ({path.name})"
    else:
        target = load_checked_cloud(args.target, "target cloud")
        target_label = str(args.target)
    if args.environment_example:
        path = data.environment_path()
        env = load_cloud(path, "bundled environment cloud", min_points=0)
        env_label = f"bundled table environment ({path.name})"
    elif args.environment is not None:
        env = load_checked_cloud(args.environment, "environment cloud", "environment", min_points=0)
        env_label = str(args.environment)
    else:
        env, env_label = None, "none"
    return target, target_label, env, env_label


def _pixels(values) -> str:
    return "(" + ", ".join(str(int(v)) for v in values) + ")"


def _pixel_list(n: int, what: str):
    def parse(text: str):
        try:
            vals = [float(x) for x in text.split(",")]
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{what} {text!r} is not {n} comma-separated pixel numbers"
            ) from None
        if not all(math.isfinite(v) for v in vals):
            raise argparse.ArgumentTypeError(f"{what} {text!r}: pixel numbers must be finite")
        vals = [int(round(v)) for v in vals]
        if len(vals) != n:
            raise argparse.ArgumentTypeError(
                f"{what} {text!r} must be {n} comma-separated pixel numbers"
            )
        return tuple(vals)

    return parse


def _transform_file(text: str) -> np.ndarray:
    """A 4x4 transform from a .npy file or 16 comma-separated numbers (row-major)."""
    p = Path(text)
    try:
        T = (
            np.load(p, allow_pickle=False)
            if p.suffix == ".npy"
            else np.array([float(x) for x in text.split(",")])
        )
    except (OSError, ValueError) as exc:
        raise argparse.ArgumentTypeError(
            f"transform {text!r}: {exc} (expected a .npy 4x4 or 16 numbers)"
        ) from None
    T = np.asarray(T, dtype=float).reshape(-1)
    if T.size != 16:
        raise argparse.ArgumentTypeError(
            f"transform {text!r} has {T.size} numbers; expected 16 (a 4x4)"
        )
    return T.reshape(4, 4)


def _frame_grasp(args, method):
    """Run the RGB-D pipeline of ``--rgbd`` (frame -> mask -> clouds -> grasp)."""
    from egrasp_drake.estimation.rgbd import estimate_from_frame, load_rgbd
    from egrasp_drake.estimation.segmentation import MaskSegmenter, make_segmenter

    frame = load_rgbd(args.rgbd)
    prompt = args.prompt or args.box
    if args.mask is not None:
        segmenter = MaskSegmenter(args.mask)
    elif args.segmenter == "mobilesam":
        segmenter = make_segmenter("mobilesam", checkpoint=args.checkpoint)
    else:
        segmenter = make_segmenter(args.segmenter)
    fg = estimate_from_frame(
        frame,
        prompt,
        segmenter=segmenter,
        method=method,
        T_WC=args.camera_pose,
        T_BF=args.flange_pose,
        T_FC=args.hand_eye,
        X_WB=args.base_pose,
    )
    return frame, fg


#: methods that honour --from-above (an approach cone)
CONE_METHODS = ("adaptive",)


def _method_name(args) -> str:
    """The grasp method of ``--method`` / ``--mode`` (default adaptive); refuses the
    two when they disagree, and ``--from-above`` for a method that has no
    approach cone (it would be ignored)."""
    if args.method is not None and args.mode is not None and args.method != args.mode:
        raise InputError(
            f"--mode {args.mode} and --method {args.method} disagree; give one "
            "(--method adaptive|paper|antipodal|pointnet; --mode adaptive|paper is its older name)"
        )
    name = args.method or args.mode or "adaptive"
    if args.from_above is not None and name not in CONE_METHODS:
        why = (
            " (its approach follows from the ellipsoid's axes and the pitch formula)"
            if name == "paper"
            else ""
        )
        raise InputError(
            f"--from-above {args.from_above:g}: method {name!r} has no approach cone and would "
            f"ignore it{why}; use --method {' or '.join(CONE_METHODS)} for a cone, or leave "
            "--from-above out"
        )
    return name


def cmd_estimate(args) -> int:
    from egrasp_drake.estimation.grasp import GraspEstimator
    from egrasp_drake.estimation.grasp_types import ApproachCone
    from egrasp_drake.estimation.gripper import AG95
    from egrasp_drake.estimation.params import MODES, GraspEstimatorParams

    rgbd = getattr(args, "rgbd", None)
    if rgbd is not None and (rgbd == BUNDLED_FRAME) != (args.example is not None):
        raise InputError(
            "give --rgbd FRAME.npz, or --rgbd --example NAME for a bundled frame "
            f"({_frame_names()}), with --target/--example left out"
        )
    if rgbd == BUNDLED_FRAME:
        from egrasp_drake import data

        try:
            rgbd = args.rgbd = data.frame_path(args.example)
        except ValueError as exc:
            raise PointCloudError(str(exc)) from None
        args.example = None
    if rgbd is None and args.target is None and args.example is None:
        raise InputError(
            "say what to grasp: --target FILE, --example NAME or --rgbd FRAME.npz "
            "(or --rgbd --example NAME)"
        )
    if rgbd is not None and args.target is not None:
        raise InputError("--rgbd and --target are two sources of the target; give one")
    if rgbd is None and (args.prompt or args.box or args.mask or args.overlay):
        raise PointCloudError(
            "--prompt, --box, --mask and --overlay need an RGB-D frame (--rgbd FRAME.npz)"
        )
    if rgbd is not None and not (args.prompt or args.box or args.mask):
        raise PointCloudError(
            f"--rgbd {rgbd}: say where the target is with --prompt U,V, --box U0,V0,U1,V1 "
            f"or --mask M.png"
        )
    if args.segmenter == "mobilesam" and not args.checkpoint:
        raise PointCloudError(
            "--segmenter mobilesam needs --checkpoint PATH/mobile_sam.pt (see docs/real_frames.md)"
        )
    args.method = _method_name(args)
    gripper = (
        load_gripper_spec(args.gripper_spec)
        if args.gripper_spec is not None
        else (args.gripper or AG95)
    )
    params = GraspEstimatorParams(
        gripper=gripper,
        mode=args.method if args.method in MODES else "adaptive",
        fit_method=args.fit_method,
        num_candidates=args.num_candidates,
        approach_cone=ApproachCone.from_above(args.from_above)
        if args.from_above is not None
        else None,
    )
    if args.method in MODES:
        method = GraspEstimator(params)
    else:
        from egrasp_drake.methods.registry import make_method

        method = make_method(args.method, gripper)
    if rgbd is not None:
        frame, args.frame_grasp = _frame_grasp(args, method)
        grasp = args.frame_grasp.grasp
        target, target_label, env, env_label = _inputs(args)
        if args.overlay is not None:
            from egrasp_drake.apps.visualize import save_frame_overlay

            args.overlay.parent.mkdir(parents=True, exist_ok=True)
            save_frame_overlay(args.overlay, args.frame_grasp, frame)
    else:
        target, target_label, env, env_label = _inputs(args)
        grasp = method.estimate(target, env, X_WB=args.base_pose)
    if args.json:
        out = grasp.to_dict()
        out["gripper"] = params.gripper.name
        out["graspnet"] = grasp.to_graspnet_array().tolist()
        out["graspnet_columns"] = GRASPNET_COLUMNS
        out["graspnet_candidates"] = grasp.candidates.to_graspnet_array().tolist()
        out["inputs"] = {
            "target": target_label,
            "target_points": int(target.shape[0]),
            "environment": env_label,
            "environment_points": 0 if env is None else int(env.shape[0]),
            "X_WB": np.asarray(args.base_pose).tolist(),
            "from_above_deg": args.from_above,
        }
        if rgbd is not None:
            fg = args.frame_grasp
            out["inputs"].update(
                {
                    "rgbd": str(rgbd),
                    "prompt": list(args.prompt or args.box or []) or None,
                    "mask": None if args.mask is None else str(args.mask),
                    "segmenter": fg.segmentation.backend,
                    "camera_pose": fg.pose_source,
                    "overlay": None if args.overlay is None else str(args.overlay),
                }
            )
            out["T_WC"] = fg.T_WC.tolist()
            out["segmentation"] = _segmentation_json(fg.segmentation)
            out["extraction"] = dict(fg.clouds.stats)
            out["frame_timings"] = {k: float(v) for k, v in fg.timings.items()}
        print(json.dumps(out, indent=2))
    else:
        print(_summary(grasp, params, target, target_label, env, env_label, args))
    return 0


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


def _summary(grasp, params, target, target_label, env, env_label, args) -> str:
    g, ell = params.gripper, grasp.ellipsoid
    n_env = 0 if env is None else env.shape[0]
    rows = [
        ("target", f"{target_label}, {target.shape[0]} points"),
        ("environment", f"{env_label}, {n_env} points" if env is not None else "none"),
        (
            "gripper",
            f"{g.name} (opening up to {1e3 * g.max_opening:.0f} mm"
            + (f", from {args.gripper_spec})" if args.gripper_spec is not None else ")"),
        ),
        (
            "method",
            args.method
            + (
                f", approach within {args.from_above:g} deg of -z"
                if args.from_above is not None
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
            f"{_vec(grasp.position)} m (G origin, backed off {1e3 * grasp.depth_shift + 0.0:.1f} "
            "mm from the ellipsoid centre)",
        ),
        ("approach", f"{_vec(grasp.approach)} (+z_G in W)"),
        (
            "closing",
            f"{_vec(grasp.closing)} (+x_G in W, across the {AXIS_NAMES[grasp.closing_axis]} axis)",
        ),
        ("width", f"{1e3 * grasp.width:.1f} mm"),
        ("pitch, yaw", f"{math.degrees(grasp.pitch):.1f} deg, {math.degrees(grasp.yaw):.1f} deg"),
        ("score", f"{grasp.score:.3f} (cost {grasp.cost:.3f})"),
        ("candidates", str(len(grasp.candidates))),
        ("timings", ", ".join(f"{k} {1e3 * v:.2f} ms" for k, v in grasp.timings.items())),
    ]
    fg = getattr(args, "frame_grasp", None)
    if fg is not None:
        cam = fg.T_WC[:3, 3]
        rows[1:1] = [("camera pose", f"{fg.pose_source}, camera at {_vec(cam)} m in W")]
        rows.append(("frame", ", ".join(f"{k} {1e3 * v:.1f} ms" for k, v in fg.timings.items())))
        if args.overlay is not None:
            rows.append(("overlay", str(args.overlay)))
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


# -- parser and entry point -------------------------------------------------------------------
#: --rgbd without a file: the bundled frame named by --example
BUNDLED_FRAME = Path("<bundled>")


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


def _add_estimate(sub) -> None:
    from egrasp_drake.estimation.ellipsoid import FIT_METHODS
    from egrasp_drake.estimation.gripper import AG95, GRIPPERS
    from egrasp_drake.estimation.params import MODES
    from egrasp_drake.methods.registry import method_names

    p = sub.add_parser(
        "estimate",
        help="estimate a grasp for a target cloud",
        description="Estimate a parallel-jaw grasp for a target cloud (N x 3 points in W, "
        "metres),\noptionally among environment points (the scene without the target).",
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
        type=_pixel_list(2, "prompt"),
        metavar="U,V",
        help="a pixel on the target (column, row) in the frame's colour image",
    )
    where.add_argument(
        "--box",
        type=_pixel_list(4, "box"),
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
        type=_transform_file,
        metavar="T_WC",
        default=None,
        help="the camera's pose in W: a .npy 4x4 or 16 numbers row-major",
    )
    pose.add_argument(
        "--flange-pose",
        type=_transform_file,
        metavar="T_BF",
        default=None,
        help="eye-in-hand: the flange pose in the arm base (W = B); needs --hand-eye",
    )
    pose.add_argument(
        "--hand-eye",
        type=_transform_file,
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
        type=_gripper_arg,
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
        "max_opening, pad_length, pad_width; optional finger_thickness, finger_length, housing "
        "[x, y, z], max_force, width_margin), metres and newtons",
    )
    p.add_argument(
        "--method",
        choices=method_names(),
        default=None,
        help="grasp method (default adaptive): adaptive and paper are the ellipsoid estimator's "
        "modes (paper: the paper's method as printed), the others are baselines",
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
        type=_cone_angle,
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
        type=_positive_int,
        default=5,
        metavar="N",
        help="ranked alternatives to keep (default 5)",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print the grasp as JSON (Grasp.to_dict() plus the 17-column graspnet row)",
    )
    p.set_defaults(func=cmd_estimate)


@contextlib.contextmanager
def _drake_info_hidden(hidden: bool):
    """Hide Drake's INFO log lines (e.g. "Meshcat listening for connections at
    ...") while the block runs, when ``hidden``: a headless run serves no view."""
    import pydrake.common  # noqa: F401  (importing it sets up the "drake" logger: first, so as not to undo ours)

    logger = logging.getLogger("drake")
    level = logger.level
    if hidden:
        logger.setLevel(max(level, logging.WARNING))
    try:
        yield
    finally:
        logger.setLevel(level)


def cmd_demo(args) -> int:
    """One full simulated pick (imports pydrake)."""
    if args.gripper_spec is not None:
        raise InputError(
            f"--gripper-spec {args.gripper_spec}: the simulated demo needs a Drake model of the "
            "gripper (its links, joints and collision geometry), and models/ has them for ag95 "
            "and robotiq_2f85 only (a scenario's gripper.model); a custom GripperSpec works with "
            "egrasp estimate --gripper-spec and with GraspEstimator in Python"
        )
    with _drake_info_hidden(not args.meshcat):
        return _run_demo_command(args)


def _run_demo_command(args) -> int:
    from egrasp_drake.apps.demo import run_demo

    if args.replay is not None:  # one stored benchmark trial, exactly as it ran
        from egrasp_drake.apps.bench.replay import replay_arguments
        from egrasp_drake.apps.cmd_report import trial_key

        db, trial_id = args.replay
        kwargs, row = replay_arguments(db, trial_id)
        result = run_demo(out=args.out, serve_meshcat=args.meshcat, **kwargs)
        stored_lift = row["lifted_height"] if row["lifted_height"] is not None else float("nan")
        same = result.outcome == row["outcome"] and abs(result.lifted_height - stored_lift) < 1e-6
        print(
            f"stored trial {row['id']} ({trial_key(row)}, code {row['code_version']}): "
            f"{row['outcome']}, lifted {stored_lift:.4f} m; the replay "
            + (
                "reproduced it"
                if same
                else f"differs: {result.outcome}, lifted {result.lifted_height:.4f} m"
            )
        )
        return 0 if result.success else 1
    result = run_demo(
        args.scenario,
        args.object,
        noise=args.noise,
        seed=args.seed,
        method=args.method,
        out=args.out,
        serve_meshcat=args.meshcat,
        look_at=args.look_at,
    )
    return 0 if result.success else 1


def _nonnegative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (np.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text!r}")
    return value


def _add_demo(sub) -> None:
    from egrasp_drake.apps.success import describe
    from egrasp_drake.methods.registry import method_names

    p = sub.add_parser(
        "demo",
        help="run one full simulated pick and write pictures of it",
        description="Run one full simulated pick headless (observe, estimate, validate, approach, "
        "close, lift, hold) and write summary.json, recording.html, camera.png, grasp.png and "
        f"frame.npz.  Success: {describe()}.  Exit status 0 on success, 1 when the pick failed, 2 "
        "on bad input.  The gripper is the scenario's (tabletop: Robotiq 2F-85; egrasp estimate's "
        "default is the AG-95).",
    )
    p.add_argument(
        "--scenario",
        default="tabletop",
        metavar="FILE",
        help="scenario YAML, or the name of one in sim/ (default tabletop: a UR10-class arm with a "
        "Robotiq 2F-85 and a wrist D455)",
    )
    p.add_argument(
        "--object",
        default=None,
        metavar="NAME",
        help="object to pick in place of the scenario's first (e.g. can, box, apple, pen)",
    )
    p.add_argument(
        "--noise",
        type=_nonnegative_float,
        default=0.005,
        metavar="SIGMA",
        help="the paper's Gaussian noise on each target point, metres (default 0.005)",
    )
    p.add_argument(
        "--seed", type=int, default=0, help="seed of the placement and the noise (default 0)"
    )
    p.add_argument(
        "--method",
        choices=method_names(),
        default="adaptive",
        help="grasp method (default adaptive)",
    )
    p.add_argument(
        "--out", default="demo_out", metavar="DIR", help="output folder (default demo_out)"
    )
    p.add_argument(
        "--look-at",
        action="store_true",
        help="aim the wrist camera at the middle of the target's placement region instead of "
        "the scenario's own observation pose",
    )
    p.add_argument(
        "--meshcat",
        action="store_true",
        help="serve the live Meshcat view on localhost and print its URL",
    )
    p.add_argument(
        "--gripper-spec",
        type=Path,
        metavar="FILE.yaml",
        help="refused: the simulated demo has Drake models of ag95 and robotiq_2f85 only (choose "
        "one with a scenario's gripper.model); custom grippers are for egrasp estimate",
    )
    p.add_argument(
        "--replay",
        nargs=2,
        metavar=("DB", "TRIAL_ID"),
        help="re-run one trial of an egrasp bench database (its row id, or "
        "METHOD/OBJECT/BIN/NOISE/INDEX such as adaptive/can/d2/5mm/0: egrasp report DB --trials "
        "lists them) with its scene, seeds and method; the other options are ignored",
    )
    p.set_defaults(func=cmd_demo)


#: subcommands defined in egrasp_drake.apps.cmd_<name> (absent modules are skipped)
COMMAND_MODULES = ("bench", "report", "train_pointnet")


def build_parser() -> argparse.ArgumentParser:
    """The ``egrasp`` parser: one subparser per command, each with ``func`` set."""
    from egrasp_drake import __version__

    parser = _Parser(
        prog="egrasp",
        description="Training-free ellipsoid grasp estimation for parallel grippers.",
    )
    parser.add_argument("--version", action="version", version=f"egrasp_drake {__version__}")
    sub = parser.add_subparsers(
        dest="command", metavar="COMMAND", required=True, parser_class=_Parser
    )
    _add_estimate(sub)
    _add_demo(sub)
    # further commands live in their own modules egrasp_drake.apps.cmd_<name>,
    # each with add_parser(subparsers) that sets ``func``
    import importlib

    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(f"{__package__}.cmd_{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"{__package__}.cmd_{name}":
                raise
            continue
        module.add_parser(sub)
    return parser


def main(argv=None) -> int:
    """Run ``egrasp`` with ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as exc:
        exc.parser.print_usage(sys.stderr)
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help, --version
        return exc.code if isinstance(exc.code, int) else 0
    try:
        status = int(args.func(args))
        sys.stdout.flush()  # a reader that went away shows here, not in Python's exit
        return status
    except BrokenPipeError:
        return _stdout_gone()
    except (EgraspError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


def _stdout_gone() -> int:
    """stdout's reader went away (``egrasp estimate ... | head``): stop quietly with
    :data:`STATUS_BROKEN_PIPE`, as a command killed by SIGPIPE would, and point
    stdout at /dev/null so that Python's final flush does not complain."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):  # stdout is not a file descriptor (captured in-process)
        pass
    return STATUS_BROKEN_PIPE


if __name__ == "__main__":
    sys.exit(main())
