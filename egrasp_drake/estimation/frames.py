"""Rigid transforms as plain 4x4 numpy arrays (no pydrake in layer 1).

Layer 1 computes with homogeneous matrices; conversion to pydrake's
``RigidTransform`` happens only in :func:`to_rigid_transform`, which imports
pydrake lazily so that the estimation layer stays importable and fast without
it.
"""

from __future__ import annotations

import numpy as np


def make_transform(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """4x4 homogeneous transform from a rotation matrix and a translation."""
    # (zeros and one entry: what np.eye(4) gives, at a third of its cost)
    T = np.zeros((4, 4))
    T[3, 3] = 1.0
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply the 4x4 transform ``T`` (X_AB) to (N, 3) points in B; returns points in A."""
    T = np.asarray(T, dtype=float)
    return points @ T[:3, :3].T + T[:3, 3]


def invert_transform(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform."""
    R = T[:3, :3]
    p = T[:3, 3]
    return make_transform(R.T, -R.T @ p)


def rotation_about_axis(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues rotation matrix for ``angle`` radians about the unit ``axis``."""
    k = np.asarray(axis, dtype=float)
    k = k / np.linalg.norm(k)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def as_transform(X) -> np.ndarray:
    """Accept a 4x4 array, a pydrake RigidTransform (anything with ``GetAsMatrix4``) or None
    (identity)."""
    if X is None:
        return np.eye(4)
    if hasattr(X, "GetAsMatrix4"):
        return np.asarray(X.GetAsMatrix4(), dtype=float)
    T = np.asarray(X, dtype=float)
    if T.shape != (4, 4):
        raise ValueError(f"expected a 4x4 transform or RigidTransform, got shape {T.shape}")
    return T


def as_rigid_transform(
    X, name: str = "transform", error: type[ValueError] = ValueError
) -> np.ndarray:
    """:func:`as_transform`, checked: finite, a rotation (orthonormal, det +1, to 1e-6), the last
    row [0, 0, 0, 1] and a translation within
    :data:`~egrasp_drake.estimation.validation.MAX_COORDINATE`.  Raises ``error`` naming
    ``name`` and what is wrong (a NaN, a scale, a shear, a mirror) instead of a silent wrong
    answer."""
    if X is None:
        return np.eye(4)
    try:
        T = as_transform(X)
    except (TypeError, ValueError) as exc:
        raise error(f"{name}: {exc}") from None
    if not np.isfinite(T).all():
        raise error(f"{name} has non-finite entries: {np.array2string(T, precision=3)}")
    if np.abs(T[3] - (0.0, 0.0, 0.0, 1.0)).max() > 1e-9:
        raise error(f"{name}: last row must be [0, 0, 0, 1], got {T[3].tolist()}")
    R = T[:3, :3]
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if err > 1e-6:
        scales = np.linalg.norm(R, axis=0)
        raise error(
            f"{name}: the 3x3 block is not a rotation (|R^T R - I| = {err:.3g}; column norms "
            f"{np.round(scales, 6).tolist()}): a scaled, sheared or zero matrix"
        )
    if np.linalg.det(R) < 0:
        raise error(f"{name}: the 3x3 block is a reflection (det = -1), not a rotation")
    from egrasp_drake.estimation.validation import MAX_COORDINATE

    if np.abs(T[:3, 3]).max() > MAX_COORDINATE:
        raise error(f"{name}: translation {T[:3, 3].tolist()} m is beyond {MAX_COORDINATE:g} m")
    return T


def to_rigid_transform(T: np.ndarray):
    """pydrake ``RigidTransform`` of a 4x4 array (imports pydrake on first use)."""
    from pydrake.math import RigidTransform, RotationMatrix

    R = RotationMatrix.ProjectToRotationMatrix(np.asarray(T[:3, :3], dtype=float))
    return RigidTransform(R, np.asarray(T[:3, 3], dtype=float))
