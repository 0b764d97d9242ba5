"""Reading the command line's input files: point clouds (:func:`load_cloud`,
with the checks :func:`refuse_mesh` and :func:`check_units`) and custom
grippers (:func:`load_gripper_spec`).  Every problem raises an error naming
the file and what to do (``error: <message>``, exit status 2)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from egrasp_drake.apps.cli.common import InputError
from egrasp_drake.estimation.errors import PointCloudError
from egrasp_drake.estimation.validation import as_points

__all__ = [
    "CLOUD_SUFFIXES",
    "MAX_EXTENT",
    "check_units",
    "load_checked_cloud",
    "load_cloud",
    "load_gripper_spec",
    "refuse_mesh",
]

NUMPY_SUFFIXES = (".npy",)
OPEN3D_SUFFIXES = (".ply", ".pcd", ".xyz", ".xyzn", ".xyzrgb", ".pts")
TEXT_SUFFIXES = (".csv", ".txt")
CLOUD_SUFFIXES = NUMPY_SUFFIXES + OPEN3D_SUFFIXES + TEXT_SUFFIXES

#: Largest plausible extent (m) of a cloud: a target wider than this cannot be
#: grasped by any parallel gripper, and a scene this wide is not what one RGB-D
#: view sees; beyond it the cloud is almost surely in millimetres.
MAX_EXTENT = {"target": 5.0, "environment": 50.0}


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
            f"({MAX_EXTENT[kind]:g} m): "
            "clouds are in metres, and this one looks like millimetres; divide its coordinates "
            "by 1000 "
            f"(e.g. np.save(out, np.load(path) / 1000))"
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
            "faces), not a "
            "point cloud: sample its surface first, e.g. in Python: mesh = "
            f"o3d.io.read_triangle_mesh({str(p)!r}); "
            f"o3d.io.write_point_cloud('cloud.ply', mesh.sample_points_uniformly(5000))"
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
