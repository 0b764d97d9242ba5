"""The depth tare: a depth image's scale error measured on a plane of known pose and divided
out (estimation.depth_tare), as the VGN protocol's Gamma scale needs it."""

from __future__ import annotations

import numpy as np
import pytest

from egrasp_drake.estimation.camera import CameraIntrinsics, backproject_depth
from egrasp_drake.estimation.depth_tare import measure_depth_scale, tare_depth
from egrasp_drake.estimation.errors import EgraspError
from egrasp_drake.estimation.frames import transform_points

K = CameraIntrinsics(320, 240, 270.0, 270.0, 159.5, 119.5)


def look_at(eye, target) -> np.ndarray:
    """T_WC of a camera at ``eye`` looking at ``target`` (z forward, y down)."""
    z = np.asarray(target, float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.c_[x, np.cross(z, x), z]
    T[:3, 3] = eye
    return T


def render(T_WC, box=None) -> np.ndarray:
    """The true depth of the table z = 0 (and of a box's top ``(x0, x1, y0, y1, h)`` at height
    h), by each pixel's ray in the world frame."""
    v, u = np.mgrid[0 : K.height, 0 : K.width]
    rays_C = np.stack(((u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones(u.shape)), axis=-1)
    rays_W = rays_C @ T_WC[:3, :3].T
    eye = T_WC[:3, 3]
    depth = np.where(rays_W[..., 2] < 0, -eye[2] / rays_W[..., 2], 0.0)
    if box is not None:
        x0, x1, y0, y1, h = box
        t = (h - eye[2]) / rays_W[..., 2]
        hit = eye[:2] + t[..., None] * rays_W[..., :2]
        on = (hit[..., 0] > x0) & (hit[..., 0] < x1) & (hit[..., 1] > y0) & (hit[..., 1] < y1)
        depth = np.where(on & (t > 0), t, depth)  # (the ray's C-frame z is 1: t is the depth)
    return depth


TABLE = ((0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
CAMERA = look_at(np.array([0.0, -0.52, 0.45]), [0.0, 0.0, 0.15])


@pytest.mark.parametrize("scale", [0.95, 1.0, 1.032, 1.08])
def test_the_scale_is_found_beside_an_object_and_divided_out(scale):
    rng = np.random.default_rng(3)
    true = render(CAMERA, box=(-0.1, 0.1, -0.1, 0.1, 0.12))
    # the scale, and a 2 mm per-pixel noise on top
    noisy = np.where(true > 0, true * scale + rng.normal(0.0, 0.002, true.shape), 0.0)
    tare = measure_depth_scale(noisy, K, CAMERA, *TABLE)
    assert tare.measured, tare.error
    assert abs(tare.scale - scale) < 1e-3, tare
    # the box's top back at 12 cm once divided out (it was 1-2 cm off)
    fixed = tare_depth(noisy, tare)
    top = (true > 0) & (true < render(CAMERA) - 0.01)
    pts = transform_points(CAMERA, backproject_depth(fixed, K, mask=top))
    assert abs(np.median(pts[:, 2]) - 0.12) < 0.002
    if scale != 1.0:
        raw = transform_points(CAMERA, backproject_depth(noisy.astype(np.float32), K, mask=top))
        assert abs(np.median(raw[:, 2]) - 0.12) > 0.004


def test_a_plane_out_of_view_or_a_wrong_one_leaves_the_image_alone_and_says_why():
    true = render(CAMERA)
    # a plane 0.5 m below the table: every ratio is more than 20 % off
    tare = measure_depth_scale(true, K, CAMERA, (0.0, 0.0, -0.5), (0.0, 0.0, 1.0))
    assert not tare.measured and tare.scale == 1.0
    assert "pixels within 20%" in tare.error
    np.testing.assert_array_equal(tare_depth(true, tare), true.astype(np.float32))
    # an image of nothing
    empty = measure_depth_scale(np.zeros_like(true), K, CAMERA, *TABLE)
    assert empty.error == "no valid depth pixels" and empty.scale == 1.0
    # mostly a near object: the table a sliver, too few pixels agree
    sliver = np.where(np.arange(K.width)[None, :] < 6, true, 0.3)
    few = measure_depth_scale(sliver, K, CAMERA, *TABLE, stride=1, min_share=0.1)
    assert not few.measured and "is the plane in view" in few.error, few


def test_bad_planes_and_images_are_errors_naming_the_value():
    true = render(CAMERA)
    with pytest.raises(EgraspError, match="normal must be a non-zero vector"):
        measure_depth_scale(true, K, CAMERA, (0, 0, 0), (0, 0, 0))
    with pytest.raises(EgraspError, match="point must be finite"):
        measure_depth_scale(true, K, CAMERA, (0, np.nan, 0), (0, 0, 1))
    with pytest.raises(EgraspError, match="depth image is 10x10"):
        measure_depth_scale(np.ones((10, 10)), K, CAMERA, *TABLE)
    with pytest.raises(EgraspError, match="window"):
        measure_depth_scale(true, K, CAMERA, *TABLE, window=0.5)
