"""Camera geometry: intrinsics, back-projection (eqs. 2-4), projection and
depth-to-colour alignment (eq. 1), checked against analytic depth images."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from egrasp_drake.estimation.camera import (
    D455_BASELINE,
    CameraIntrinsics,
    D455_COLOR_1280x720,
    D455_COLOR_1280x800,
    D455_DEPTH_848x480,
    D455_DEPTH_1280x720,
    align_depth_to_color,
    backproject_depth,
    depth_to_metres,
    project_points,
)
from egrasp_drake.estimation.errors import EgraspError, PointCloudError
from egrasp_drake.estimation.frames import rotation_about_axis

SMALL = CameraIntrinsics(width=64, height=48, fx=50.0, fy=52.0, cx=31.5, cy=23.5)


# --- analytic depth images ----------------------------------------------------


def rays(intr: CameraIntrinsics) -> np.ndarray:
    """(H, W, 3) rays with unit z through each pixel centre, in C."""
    v, u = np.mgrid[0 : intr.height, 0 : intr.width].astype(float)
    return np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], axis=-1)


def plane_depth(intr: CameraIntrinsics, n, c) -> np.ndarray:
    """Depth image of the plane n . X = c seen by the camera (0 where missed)."""
    r = rays(intr)
    denom = r @ np.asarray(n, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = c / denom
    return np.where(np.isfinite(z) & (z > 0), z, 0.0)


def box_depth(intr: CameraIntrinsics, lo, hi) -> np.ndarray:
    """Depth image of an axis-aligned box [lo, hi] in C (slab method; inf where missed)."""
    r = rays(intr)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (np.asarray(lo, float) - 0.0) / r
        t2 = (np.asarray(hi, float) - 0.0) / r
    tmin = np.nanmax(np.minimum(t1, t2), axis=-1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=-1)
    hit = (tmax >= tmin) & (tmin > 0)
    return np.where(hit, tmin, np.inf)  # ray z component is 1, so t is Z


# --- intrinsics -------------------------------------------------------------------


def test_K_layout():
    K = SMALL.K
    np.testing.assert_array_equal(K, [[50.0, 0, 31.5], [0, 52.0, 23.5], [0, 0, 1]])
    K[0, 0] = -1.0  # a copy: mutating it cannot corrupt the frozen intrinsics
    assert SMALL.fx == 50.0


def test_from_fov_matches_drake_camera_info_convention():
    # Values printed by pydrake: CameraInfo(848, 480, fov_y=radians(58)) has
    # focal 432.97146126514167 and centre (423.5, 239.5); from_fov must agree
    # so simulated RgbdSensor images and our intrinsics line up pixel for pixel.
    intr = CameraIntrinsics.from_fov(848, 480, 87.0, 58.0)
    assert intr.fy == pytest.approx(432.97146126514167, rel=1e-12)
    assert (intr.cx, intr.cy) == (423.5, 239.5)
    assert math.degrees(intr.fov_x) == pytest.approx(87.0, rel=1e-12)
    assert math.degrees(intr.fov_y) == pytest.approx(58.0, rel=1e-12)


@pytest.mark.parametrize(
    "intr, fov_x, fov_y",
    [
        (D455_DEPTH_848x480, 87.0, 58.0),
        (D455_DEPTH_1280x720, 87.0, 58.0),
        (D455_COLOR_1280x800, 90.0, 65.0),
    ],
)
def test_d455_presets_follow_fov_formula(intr, fov_x, fov_y):
    assert intr.fx == pytest.approx(intr.width / (2 * math.tan(math.radians(fov_x) / 2)), rel=1e-12)
    assert intr.fy == pytest.approx(
        intr.height / (2 * math.tan(math.radians(fov_y) / 2)), rel=1e-12
    )
    assert intr.cx == intr.width / 2 - 0.5
    assert intr.cy == intr.height / 2 - 0.5


def test_d455_color_720p_is_centred_crop_of_800p():
    # 90 x 65 degrees is the full 1280 x 800 sensor; the 16:9 mode crops rows.
    c = D455_COLOR_1280x720
    assert (c.width, c.height) == (1280, 720)
    assert c.fx == pytest.approx(640.0, rel=1e-12)  # 90 degrees over 1280 px
    assert c.fy == D455_COLOR_1280x800.fy
    assert (c.cx, c.cy) == (639.5, 359.5)
    assert math.degrees(c.fov_x) == pytest.approx(90.0)
    assert 59.0 < math.degrees(c.fov_y) < 61.0
    assert D455_BASELINE == 0.095


def test_from_K_round_trip_and_scaled():
    intr = CameraIntrinsics.from_K(SMALL.K, 64, 48)
    assert intr == SMALL
    big = SMALL.scaled(128, 96)
    assert (big.fx, big.fy) == (100.0, 104.0)
    assert (big.cx, big.cy) == (63.5, 47.5)  # still the image centre
    # A point's pixel scales about the image corner: u' = (u + 0.5) s - 0.5.
    p = np.array([[0.05, -0.03, 0.7]])
    uv, _ = project_points(p, SMALL)
    uv2, _ = project_points(p, big)
    np.testing.assert_allclose(uv2, (uv + 0.5) * 2 - 0.5, atol=1e-12)
    assert big.scaled(64, 48) == SMALL


@pytest.mark.parametrize(
    "kwargs, word",
    [
        (dict(fx=0.0), "focal"),
        (dict(fy=-3.0), "focal"),
        (dict(fx=float("nan")), "fx"),
        (dict(cx=float("inf")), "cx"),
        (dict(width=0), "width"),
        (dict(height=-4), "height"),
        (dict(width=64.0), "width"),
    ],
)
def test_intrinsics_validation(kwargs, word):
    args = dict(width=64, height=48, fx=50.0, fy=52.0, cx=31.5, cy=23.5)
    args.update(kwargs)
    with pytest.raises(EgraspError, match=word):
        CameraIntrinsics(**args)


@pytest.mark.parametrize(
    "K, word",
    [
        (np.eye(2), "shape"),
        ([[500, 1.0, 320], [0, 500, 240], [0, 0, 1]], "skew"),
        ([[500, 0, 320], [0, 500, 240], [0, 0, 2]], "intrinsic"),
        ([[500, 0, 320], [0, 500, np.nan], [0, 0, 1]], "non-finite"),
    ],
)
def test_from_K_validation(K, word):
    with pytest.raises(EgraspError, match=word):
        CameraIntrinsics.from_K(K, 640, 480)


def test_from_fov_validation():
    with pytest.raises(EgraspError, match="fov_x_deg"):
        CameraIntrinsics.from_fov(640, 480, 180.0, 60.0)


# --- back-projection --------------------------------------------------------------


def test_plane_at_known_depth():
    z0 = 0.8
    depth = np.full(SMALL.shape, z0, dtype=np.float32)
    pts, pix = backproject_depth(depth, SMALL, return_pixels=True)
    assert pts.shape == (64 * 48, 3) and pts.dtype == np.float64
    assert pix.shape == (64 * 48, 2) and pix.dtype == np.int64
    np.testing.assert_allclose(pts[:, 2], np.float32(z0))
    u, v = pix[:, 0], pix[:, 1]
    np.testing.assert_allclose(pts[:, 0], (u - 31.5) * np.float32(z0) / 50.0, atol=1e-15)
    np.testing.assert_allclose(pts[:, 1], (v - 23.5) * np.float32(z0) / 52.0, atol=1e-15)
    # +x right, +y down: the top-left pixel is up-left of the optical axis.
    first = pts[(u == 0) & (v == 0)][0]
    assert first[0] < 0 and first[1] < 0
    # Row-major order.
    assert (pix[0] == [0, 0]).all() and (pix[1] == [1, 0]).all() and (pix[64] == [0, 1]).all()


def test_box_on_plane_round_trip():
    intr = SMALL
    floor = plane_depth(intr, n=[0.0, -0.5, 1.0], c=1.2)  # tilted background
    box = box_depth(intr, lo=[-0.1, -0.05, 0.6], hi=[0.08, 0.1, 0.75])
    depth = np.where(np.isfinite(box) & (box < floor), box, floor)
    assert (box < floor).sum() > 100  # the box is really in view
    pts, pix = backproject_depth(depth, intr, return_pixels=True)
    uv, z = project_points(pts, intr)
    np.testing.assert_allclose(uv, pix, atol=1e-9)
    np.testing.assert_allclose(z, depth[pix[:, 1], pix[:, 0]], atol=0)
    # Every point lies on the box's surface or on the background plane.
    on_plane = np.abs(pts @ [0.0, -0.5, 1.0] - 1.2) < 1e-9
    lo, hi = np.array([-0.1, -0.05, 0.6]), np.array([0.08, 0.1, 0.75])
    in_box = ((pts >= lo - 1e-9) & (pts <= hi + 1e-9)).all(axis=1)
    assert (on_plane | in_box).all()
    assert np.isclose(pts[in_box, 2], 0.6).all()  # only the front face is visible


@settings(max_examples=25, deadline=None)
@given(
    fx=st.floats(100, 1500),
    aspect=st.floats(0.8, 1.25),
    cxo=st.floats(-5, 5),
    cyo=st.floats(-5, 5),
    nx=st.floats(-0.5, 0.5),
    ny=st.floats(-0.5, 0.5),
    c=st.floats(0.3, 3.0),
)
def test_round_trip_random_plane(fx, aspect, cxo, cyo, nx, ny, c):
    intr = CameraIntrinsics(40, 30, fx, fx * aspect, 19.5 + cxo, 14.5 + cyo)
    n = np.array([nx, ny, 1.0])
    depth = plane_depth(intr, n, c)
    pts, pix = backproject_depth(depth, intr, return_pixels=True)
    assert pts.shape[0] == (depth > 0).sum()
    uv, _ = project_points(pts, intr)
    np.testing.assert_allclose(uv, pix, atol=1e-9)
    np.testing.assert_allclose(pts @ n, c, rtol=1e-12)


def test_invalid_pixels_dropped_and_range():
    depth = np.full(SMALL.shape, 1.0)
    depth[0, 0] = 0.0
    depth[0, 1] = np.nan
    depth[0, 2] = np.inf
    depth[0, 3] = -1.0
    depth[1, :] = 3.0
    pts = backproject_depth(depth, SMALL)
    assert pts.shape[0] == 64 * 48 - 4
    assert np.isfinite(pts).all()
    near = backproject_depth(depth, SMALL, depth_range=(0.5, 2.0))
    assert near.shape[0] == 64 * 48 - 4 - 64
    assert near[:, 2].max() == 1.0
    with pytest.raises(EgraspError, match="depth_range"):
        backproject_depth(depth, SMALL, depth_range=(2.0, 1.0))


def test_uint16_with_scale_equals_float_path():
    rng = np.random.default_rng(1)
    mm = rng.integers(0, 4000, size=SMALL.shape).astype(np.uint16)
    mm[5, 5] = 0
    p16, px16 = backproject_depth(mm, SMALL, depth_scale=0.001, return_pixels=True)
    pf, pxf = backproject_depth(mm.astype(np.float64) * 0.001, SMALL, return_pixels=True)
    np.testing.assert_array_equal(p16, pf)
    np.testing.assert_array_equal(px16, pxf)
    assert p16.shape[0] == (mm > 0).sum()


def test_uint16_without_scale_names_dtype():
    with pytest.raises(PointCloudError, match="uint16"):
        backproject_depth(np.ones(SMALL.shape, np.uint16), SMALL)


def test_mask_selects_and_shape_mismatch_names_both():
    depth = np.ones(SMALL.shape, np.float32)
    mask = np.zeros(SMALL.shape, bool)
    mask[10:20, 30:40] = True
    pts, pix = backproject_depth(depth, SMALL, mask=mask, return_pixels=True)
    assert pts.shape[0] == 100
    assert mask[pix[:, 1], pix[:, 0]].all()
    with pytest.raises(PointCloudError) as info:
        backproject_depth(depth, SMALL, mask=np.ones((47, 64), bool))
    assert "(47, 64)" in str(info.value) and "(48, 64)" in str(info.value)


def test_accepts_bare_K_and_drake_layout():
    depth = np.full((48, 64, 1), 0.9, np.float32)  # ImageDepth32F.data layout
    a = backproject_depth(depth, SMALL.K)
    b = backproject_depth(depth[:, :, 0], SMALL)
    np.testing.assert_array_equal(a, b)


def test_intrinsics_size_mismatch():
    with pytest.raises(PointCloudError, match="64 x 48"):
        backproject_depth(np.ones((48, 60)), SMALL)


@pytest.mark.parametrize(
    "bad, word",
    [(np.ones((3, 4, 2)), "shape"), (np.ones((0, 5)), "empty"), (np.ones((4, 4), bool), "dtype")],
)
def test_bad_depth_images(bad, word):
    with pytest.raises(PointCloudError, match=word):
        depth_to_metres(bad)


def test_project_points_behind_and_empty():
    uv, z = project_points(np.array([[0.0, 0.0, -1.0], [0.1, 0.0, 1.0]]), SMALL)
    assert np.isnan(uv[0]).all() and z[0] == -1.0
    np.testing.assert_allclose(uv[1], [31.5 + 5.0, 23.5])
    uv, z = project_points(np.zeros((0, 3)), SMALL)
    assert uv.shape == (0, 2) and z.shape == (0,)


# --- alignment --------------------------------------------------------------------

# fx = 500 so that a 1 cm baseline shifts a plane at 1 m by exactly 5 px.
ALIGN = CameraIntrinsics(width=80, height=40, fx=500.0, fy=500.0, cx=39.5, cy=19.5)


@pytest.mark.parametrize("splat", ["point", "footprint"])
def test_align_identity_returns_same_image(splat):
    rng = np.random.default_rng(2)
    depth = rng.uniform(0.5, 2.0, ALIGN.shape).astype(np.float32)
    depth[3, 4] = 0.0
    depth[7, 8] = np.nan
    out = align_depth_to_color(depth, ALIGN, ALIGN, np.eye(3), np.zeros(3), splat=splat)
    assert out.dtype == np.float32 and out.shape == ALIGN.shape
    np.testing.assert_array_equal(out, np.nan_to_num(depth, nan=0.0))


def test_align_translation_shifts_by_analytic_pixels():
    depth = np.ones(ALIGN.shape, np.float32)
    # X_C = X_D + T with T = +1 cm along x: points move right by fx T_x / Z = 5 px.
    out = align_depth_to_color(
        depth, ALIGN.K, ALIGN.K, np.eye(3), [0.01, 0.0, 0.0], color_size=(80, 40)
    )
    np.testing.assert_array_equal(out[:, 5:], 1.0)
    np.testing.assert_array_equal(out[:, :5], 0.0)
    # Along -y by 2 cm: up by 10 px.
    out = align_depth_to_color(depth, ALIGN, ALIGN, np.eye(3), [0.0, -0.02, 0.0])
    np.testing.assert_array_equal(out[:-10], 1.0)
    np.testing.assert_array_equal(out[-10:], 0.0)
    # Along z the depth changes, and the centre stays put.
    out = align_depth_to_color(depth, ALIGN, ALIGN, np.eye(3), [0.0, 0.0, 0.25])
    assert out[19, 39] == np.float32(1.25)


def zbuffer_reference(depth, intr_d, intr_c, R, T):
    """Slow per-pixel reference of eq. 1 with a z-buffer (tests only)."""
    out = np.zeros(intr_c.shape)
    for v in range(depth.shape[0]):
        for u in range(depth.shape[1]):
            d = depth[v, u]
            if not (np.isfinite(d) and d > 0):
                continue
            X = np.array([(u - intr_d.cx) * d / intr_d.fx, (v - intr_d.cy) * d / intr_d.fy, d])
            Xc = R @ X + T
            if Xc[2] <= 0:
                continue
            uc = int(np.rint(intr_c.fx * Xc[0] / Xc[2] + intr_c.cx))
            vc = int(np.rint(intr_c.fy * Xc[1] / Xc[2] + intr_c.cy))
            if 0 <= uc < intr_c.width and 0 <= vc < intr_c.height:
                if out[vc, uc] == 0 or Xc[2] < out[vc, uc]:
                    out[vc, uc] = Xc[2]
    return out.astype(np.float32)


def test_align_zbuffer_keeps_nearer_surface():
    depth = np.ones(ALIGN.shape, np.float32)
    depth[:, 40:61] = 0.5  # a near pole in front of a wall at 1 m
    T = np.array([0.01, 0.0, 0.0])  # wall shifts 5 px, pole 10 px: they collide
    out = align_depth_to_color(depth, ALIGN, ALIGN, np.eye(3), T)
    row = out[20]
    np.testing.assert_array_equal(row[:5], 0.0)
    np.testing.assert_array_equal(row[5:45], 1.0)  # wall from u = 0..39
    np.testing.assert_array_equal(row[45:50], 0.0)  # disoccluded: nothing lands here
    np.testing.assert_array_equal(row[50:71], 0.5)  # pole wins over wall u = 61..65
    np.testing.assert_array_equal(row[71:], 1.0)
    np.testing.assert_array_equal(out, zbuffer_reference(depth, ALIGN, ALIGN, np.eye(3), T))


def test_align_matches_reference_with_rotation_and_other_grid():
    depth_intr = CameraIntrinsics.from_fov(53, 30, 87.0, 58.0)
    color_intr = CameraIntrinsics.from_fov(64, 40, 90.0, 65.0)
    floor = plane_depth(depth_intr, n=[0.0, -0.4, 1.0], c=1.0)
    box = box_depth(depth_intr, lo=[-0.15, -0.1, 0.5], hi=[0.1, 0.05, 0.6])
    depth = np.where(box < floor, box, floor).astype(np.float32)
    R = rotation_about_axis([0.2, 1.0, 0.1], math.radians(4.0))
    T = np.array([-0.059, 0.001, 0.002])
    out = align_depth_to_color(depth, depth_intr, color_intr, R, T)
    ref = zbuffer_reference(depth, depth_intr, color_intr, R, T)
    assert (out > 0).sum() > 0.5 * out.size
    np.testing.assert_array_equal(out > 0, ref > 0)
    # The reference multiplies R X + T in another order: float32 rounding only.
    np.testing.assert_allclose(out, ref, rtol=3e-7)


def test_align_footprint_fills_upsampling_holes():
    depth = np.full(ALIGN.shape, 1.0, np.float32)
    color = ALIGN.scaled(160, 80)  # twice the resolution, same field of view
    point = align_depth_to_color(depth, ALIGN, color, np.eye(3), np.zeros(3))
    full = align_depth_to_color(depth, ALIGN, color, np.eye(3), np.zeros(3), splat="footprint")
    assert (point > 0).mean() == pytest.approx(0.25)  # one colour pixel in four is hit
    np.testing.assert_array_equal(full, 1.0)


def test_align_with_d455_presets_lands_on_the_plane():
    # Fronto-parallel wall at 1.5 m seen by the depth imager, re-rendered in
    # the colour camera 59 mm to its side: the colour depth is still 1.5 m.
    depth = np.full(D455_DEPTH_848x480.shape, 1.5, np.float32)
    out = align_depth_to_color(
        depth,
        D455_DEPTH_848x480,
        D455_COLOR_1280x800,
        np.eye(3),
        [-0.059, 0.0, 0.0],
        splat="footprint",
    )
    hit = out > 0
    assert hit.mean() > 0.8
    np.testing.assert_allclose(out[hit], 1.5, rtol=1e-6)


def test_align_validation():
    depth = np.ones(ALIGN.shape, np.float32)
    with pytest.raises(EgraspError, match="rotation"):
        align_depth_to_color(depth, ALIGN, ALIGN, 2 * np.eye(3), np.zeros(3))
    with pytest.raises(EgraspError, match="color_size"):
        align_depth_to_color(depth, ALIGN, ALIGN.K, np.eye(3), np.zeros(3))
    with pytest.raises(EgraspError, match="splat"):
        align_depth_to_color(depth, ALIGN, ALIGN, np.eye(3), np.zeros(3), splat="bilinear")
    empty = align_depth_to_color(np.zeros(ALIGN.shape), ALIGN, ALIGN, np.eye(3), np.zeros(3))
    assert not empty.any()
