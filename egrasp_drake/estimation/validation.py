"""Input checking shared by every function that takes a point cloud."""

from __future__ import annotations

import numpy as np

from egrasp_drake.estimation.errors import GraspEstimationError, PointCloudError

#: The largest coordinate (m) a pose in W may have: a scene is a room, not a
#: country (a base 10^10 m away still gives a "grasp", 1e308 overflows).
MAX_COORDINATE = 100.0


def as_points(
    points,
    name: str = "points",
    min_points: int = 1,
    error: type[ValueError] = PointCloudError,
    drop_nonfinite: bool = True,
) -> np.ndarray:
    """Return ``points`` as a C-contiguous float64 (N, 3) array of finite rows.

    Rows holding NaN or inf are dropped (depth sensors produce them) unless
    ``drop_nonfinite`` is False, in which case they are an error.  Raises
    ``error`` with a message naming ``name`` and the offending value when the
    input has the wrong type, shape or dtype, or fewer than ``min_points``
    finite rows remain.
    """
    if points is None:
        raise error(f"{name} is None; expected an (N, 3) array of points in metres")
    try:
        arr = np.asarray(points)
    except Exception as exc:  # ragged lists and the like
        raise error(f"{name} cannot be read as an array: {exc}") from None
    # (the dtype's kind: floating, signed or unsigned integer; np.issubdtype says the same at
    # several times the cost, which every estimate pays three times)
    if arr.dtype.kind not in "fiu":
        raise error(f"{name} has dtype {arr.dtype}; expected a real (float) dtype")
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise error(f"{name} has shape {arr.shape}; expected (N, 3)")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    if arr.shape[0] >= min_points and np.isfinite(arr.sum()):
        return arr  # NaN and inf propagate through the sum: one cheap pass for clean clouds
    finite = np.isfinite(arr).all(axis=1)
    n_finite = int(finite.sum())
    if n_finite < arr.shape[0]:
        if not drop_nonfinite:
            raise error(f"{name} has {arr.shape[0] - n_finite} non-finite rows of {arr.shape[0]}")
        if n_finite == 0 and arr.shape[0] > 0:
            raise error(f"{name} is all NaN/inf ({arr.shape[0]} rows, none finite)")
        arr = arr[finite]
    if arr.shape[0] < min_points:
        raise error(f"{name} has {arr.shape[0]} finite points; at least {min_points} are needed")
    return arr


def grasp_inputs(target, environment=None) -> tuple[np.ndarray, np.ndarray]:
    """A grasp method's ``(target, environment)`` clouds as (N, 3) float64 arrays of finite
    rows (:func:`as_points`): the target at least 10 points, the environment any number (None:
    none).  Raises :class:`GraspEstimationError` naming the cloud and the problem."""
    tgt = as_points(target, "target cloud", min_points=10, error=GraspEstimationError)
    if environment is None:
        return tgt, np.zeros((0, 3))
    env = as_points(environment, "environment cloud", min_points=0, error=GraspEstimationError)
    return tgt, env
