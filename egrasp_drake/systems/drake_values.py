"""Conversions between layer-1 numpy values and the Drake values on ports.

Clouds travel as ``pydrake.perception.PointCloud`` (xyz only, float32, in W),
poses as ``RigidTransform``, images as Drake ``Image`` types.  These helpers
are the one place where those conversions happen.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.perception import PointCloud
from pydrake.systems.sensors import ImageDepth32F, ImageLabel16I, ImageRgba8U


def to_point_cloud(points: np.ndarray) -> PointCloud:
    """(N, 3) array -> Drake ``PointCloud`` with xyz only."""
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    cloud = PointCloud(pts.shape[0])
    if pts.shape[0]:
        cloud.mutable_xyzs()[:] = pts.T
    return cloud


def from_point_cloud(cloud: PointCloud) -> np.ndarray:
    """Drake ``PointCloud`` -> (N, 3) float64 array; non-finite points dropped."""
    xyz = np.asarray(cloud.xyzs(), dtype=np.float64).T
    if xyz.size == 0:
        return np.zeros((0, 3))
    return xyz[np.isfinite(xyz).all(axis=1)]


def depth_array(image: ImageDepth32F) -> np.ndarray:
    """(H, W) float32 view of a Drake depth image, metres (inf/0 where no return)."""
    return np.asarray(image.data).reshape(image.height(), image.width())


def label_array(image: ImageLabel16I) -> np.ndarray:
    """(H, W) int16 view of a Drake label image."""
    return np.asarray(image.data).reshape(image.height(), image.width())


def rgb_array(image: ImageRgba8U) -> np.ndarray:
    """(H, W, 3) uint8 copy of a Drake RGBA image."""
    return np.asarray(image.data)[:, :, :3].copy()


def depth_image(depth: np.ndarray) -> ImageDepth32F:
    """Drake depth image from an (H, W) array in metres."""
    depth = np.asarray(depth, dtype=np.float32)
    image = ImageDepth32F(depth.shape[1], depth.shape[0])
    image.mutable_data[:, :, 0] = depth
    return image


def label_image(labels: np.ndarray) -> ImageLabel16I:
    """Drake label image from an (H, W) integer array."""
    labels = np.asarray(labels, dtype=np.int16)
    image = ImageLabel16I(labels.shape[1], labels.shape[0])
    image.mutable_data[:, :, 0] = labels
    return image


def rgb_image(rgb: np.ndarray) -> ImageRgba8U:
    """Drake RGBA image from an (H, W, 3) uint8 array (alpha 255)."""
    rgb = np.asarray(rgb, dtype=np.uint8)
    image = ImageRgba8U(rgb.shape[1], rgb.shape[0])
    image.mutable_data[:, :, :3] = rgb
    image.mutable_data[:, :, 3] = 255
    return image


def to_matrix(X: RigidTransform | np.ndarray | None) -> np.ndarray:
    """4x4 array of a RigidTransform (identity for None)."""
    if X is None:
        return np.eye(4)
    if isinstance(X, RigidTransform):
        return X.GetAsMatrix4()
    return np.asarray(X, dtype=float).reshape(4, 4)
