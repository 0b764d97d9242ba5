"""Pinhole camera geometry: intrinsics, back-projection, projection and
depth-to-colour alignment (paper, Section 2.2, eqs. 1-4).

Layer 1: numpy only, no pydrake.

Conventions
-----------
* Frames: a camera's optical frame C has +z forward (along the optical axis),
  +x right and +y down in the image, as in Drake's ``RgbdSensor``.
* Pixels: ``u`` is the column index, ``v`` the row index, and pixel ``(u, v)``
  has its *centre* at the integer coordinates ``(u, v)``; the image spans
  ``[-0.5, width - 0.5] x [-0.5, height - 0.5]``.  This is the convention of
  Drake's ``CameraInfo`` and of OpenCV, so a centred principal point is
  ``cx = width / 2 - 0.5``.
* Depth images: 2-D arrays ``(height, width)`` (a trailing singleton axis, as in
  Drake's ``ImageDepth32F.data``, is accepted) holding the z coordinate in C
  (not the ray length) in metres.  ``0``, NaN and inf mean "no measurement".
  16-bit images are converted to metres at the edge with ``depth_scale``
  (metres per unit, 0.001 for a RealSense by default).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from egrasp_drake.estimation.errors import EgraspError, PointCloudError
from egrasp_drake.estimation.validation import as_points

__all__ = [
    "CameraIntrinsics",
    "D455_BASELINE",
    "D455_DEPTH_848x480",
    "D455_DEPTH_1280x720",
    "D455_COLOR_1280x800",
    "D455_COLOR_1280x720",
    "backproject_depth",
    "project_points",
    "align_depth_to_color",
    "depth_to_metres",
]


def _finite_float(value, name: str) -> float:
    try:
        f = float(value)
    except (TypeError, ValueError):
        raise EgraspError(f"{name} = {value!r} is not a number") from None
    if not math.isfinite(f):
        raise EgraspError(f"{name} = {value!r} must be finite")
    return f


def _positive_int(value, name: str) -> int:
    # bool is an int subclass; CameraIntrinsics(True, ...) is certainly a bug.
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise EgraspError(f"{name} = {value!r} must be an integer number of pixels")
    if value <= 0:
        raise EgraspError(f"{name} = {value!r} must be positive")
    return int(value)


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of an undistorted camera image.

    ``width``, ``height`` in pixels; focal lengths ``fx``, ``fy`` and principal
    point ``cx``, ``cy`` in pixels, with pixel centres at integer coordinates
    (see the module docstring).  Zero skew.  Lens distortion is not modelled:
    RealSense depth and aligned colour streams are published undistorted (or
    with distortion small enough to ignore at grasping accuracy).

    Raises :class:`EgraspError` (a ``ValueError``) for a non-positive or
    non-integer size, a non-positive or non-finite focal length, or a
    non-finite principal point.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self):
        # Normalise the numeric types so that equality and hashing behave.
        object.__setattr__(self, "width", _positive_int(self.width, "width"))
        object.__setattr__(self, "height", _positive_int(self.height, "height"))
        for name in ("fx", "fy", "cx", "cy"):
            object.__setattr__(self, name, _finite_float(getattr(self, name), name))
        if self.fx <= 0.0 or self.fy <= 0.0:
            raise EgraspError(
                f"focal lengths must be positive pixels, got fx = {self.fx}, fy = {self.fy}"
            )

    @property
    def K(self) -> np.ndarray:
        """The 3x3 intrinsic matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` (a new array)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` in pixels."""
        return (self.width, self.height)

    @property
    def shape(self) -> tuple[int, int]:
        """``(height, width)``: the numpy shape of an image from this camera."""
        return (self.height, self.width)

    @property
    def fov_x(self) -> float:
        """Horizontal field of view in radians, edge to edge of the image."""
        return 2.0 * math.atan(self.width / (2.0 * self.fx))

    @property
    def fov_y(self) -> float:
        """Vertical field of view in radians, edge to edge of the image."""
        return 2.0 * math.atan(self.height / (2.0 * self.fy))

    @classmethod
    def from_fov(
        cls, width: int, height: int, fov_x_deg: float, fov_y_deg: float
    ) -> CameraIntrinsics:
        """Intrinsics from a field of view in **degrees** with a centred principal point.

        ``fx = width / (2 tan(fov_x / 2))`` and ``fy = height / (2 tan(fov_y / 2))``:
        the field of view spans the outer edges of the outermost pixels, as in
        Drake's ``CameraInfo(width, height, fov_y)``.  The principal point is
        ``cx = width / 2 - 0.5``, ``cy = height / 2 - 0.5`` -- the image centre
        under the pixel-centre-at-integer convention, and exactly what Drake's
        ``CameraInfo`` uses -- so a simulated ``RgbdSensor`` and these
        intrinsics agree pixel for pixel.  Unequal horizontal and vertical
        fields of view give non-square pixels (``fx != fy``); Drake's
        ``CameraInfo(width, height, fov_y)`` constructor assumes square pixels,
        so build its ``CameraInfo`` from ``fx, fy, cx, cy`` instead.
        """
        fx_deg = _finite_float(fov_x_deg, "fov_x_deg")
        fy_deg = _finite_float(fov_y_deg, "fov_y_deg")
        for name, val in (("fov_x_deg", fx_deg), ("fov_y_deg", fy_deg)):
            if not 0.0 < val < 180.0:
                raise EgraspError(f"{name} = {val} must be in (0, 180) degrees")
        width = _positive_int(width, "width")
        height = _positive_int(height, "height")
        fx = width / (2.0 * math.tan(math.radians(fx_deg) / 2.0))
        fy = height / (2.0 * math.tan(math.radians(fy_deg) / 2.0))
        return cls(width, height, fx, fy, width / 2.0 - 0.5, height / 2.0 - 0.5)

    @classmethod
    def from_K(cls, K, width: int, height: int) -> CameraIntrinsics:
        """Intrinsics from a 3x3 matrix ``K`` (pixels) and the image size.

        ``K`` must be ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` with zero skew
        ``s`` (up to 1e-9 relative to fx); anything else raises
        :class:`EgraspError` naming the offending entries.
        """
        try:
            K = np.asarray(K, dtype=float)
        except (TypeError, ValueError):
            raise EgraspError(f"K = {K!r} cannot be read as a 3x3 float matrix") from None
        if K.shape != (3, 3):
            raise EgraspError(f"K has shape {K.shape}; expected (3, 3)")
        if not np.isfinite(K).all():
            raise EgraspError(f"K has non-finite entries: {K.tolist()}")
        if not np.allclose(K[2], [0.0, 0.0, 1.0], rtol=0.0, atol=1e-12) or K[1, 0] != 0.0:
            raise EgraspError(
                f"K is not an intrinsic matrix: expected rows [fx, 0, cx], [0, fy, cy], "
                f"[0, 0, 1], got {K.tolist()}"
            )
        if abs(K[0, 1]) > 1e-9 * max(abs(K[0, 0]), 1.0):
            raise EgraspError(f"K has skew K[0, 1] = {K[0, 1]}; only zero skew is supported")
        return cls(width, height, K[0, 0], K[1, 1], K[0, 2], K[1, 2])

    def scaled(self, width: int, height: int) -> CameraIntrinsics:
        """The intrinsics of this image resampled (resized, not cropped) to ``width x height``.

        Focal lengths scale with the size ratio; the principal point scales
        about the image's outer corner, ``cx' = (cx + 0.5) s_x - 0.5``, because
        pixel centres sit at integer coordinates (a plain ``cx * s_x`` would
        shift the image by a fraction of a pixel).
        """
        width = _positive_int(width, "width")
        height = _positive_int(height, "height")
        sx = width / self.width
        sy = height / self.height
        return CameraIntrinsics(
            width,
            height,
            self.fx * sx,
            self.fy * sy,
            (self.cx + 0.5) * sx - 0.5,
            (self.cy + 0.5) * sy - 0.5,
        )

    def cropped(self, left: int, top: int, width: int, height: int) -> CameraIntrinsics:
        """The intrinsics of the ``width x height`` window whose top-left pixel is
        ``(left, top)``."""
        width = _positive_int(width, "width")
        height = _positive_int(height, "height")
        return CameraIntrinsics(
            width, height, self.fx, self.fy, self.cx - float(left), self.cy - float(top)
        )


# --- Intel RealSense D455 -------------------------------------------------
# Nominal values from the datasheet's fields of view (depth 87 x 58 degrees,
# colour 90 x 65 degrees, each +-3 degrees), not a calibration: a real unit's
# intrinsics (rs2_intrinsics) differ by a few per cent -- its depth pixels are
# close to square, which the nominal 87 x 58 is not -- so build them with
# ``CameraIntrinsics.from_K`` from the device whenever one is at hand.

#: Stereo baseline of the D455 (left to right imager), metres.
D455_BASELINE = 0.095

#: Depth stream 848 x 480, 87 x 58 degrees (the RealSense's recommended depth mode).
D455_DEPTH_848x480 = CameraIntrinsics.from_fov(848, 480, 87.0, 58.0)

#: Depth stream 1280 x 720, 87 x 58 degrees.
D455_DEPTH_1280x720 = CameraIntrinsics.from_fov(1280, 720, 87.0, 58.0)

#: Colour stream 1280 x 800 (the full OV9782 sensor), 90 x 65 degrees.
D455_COLOR_1280x800 = CameraIntrinsics.from_fov(1280, 800, 90.0, 65.0)

#: Colour stream 1280 x 720.  The datasheet's 90 x 65 degrees belong to the
#: full 1280 x 800 sensor; the 16:9 mode is a centred crop of it, so it keeps
#: the 1280 x 800 focal lengths and sees about 90 x 60 degrees.  (Applying
#: 90 x 65 to 720 rows would give fy ~ 565 px against fx = 640 px, pixels no
#: real sensor has.)
D455_COLOR_1280x720 = D455_COLOR_1280x800.cropped(0, 40, 1280, 720)


# --- helpers ----------------------------------------------------------------


def _as_intrinsics(intrinsics, name: str, shape: tuple[int, int] | None = None):
    """CameraIntrinsics of ``intrinsics`` (a CameraIntrinsics or a 3x3 K).

    A bare K carries no image size; ``shape`` (height, width) supplies it.
    """
    if isinstance(intrinsics, CameraIntrinsics):
        return intrinsics
    if shape is None:
        # Callers that need no size (projection) use a placeholder; it is never read.
        shape = (1, 1)
    try:
        return CameraIntrinsics.from_K(intrinsics, width=shape[1], height=shape[0])
    except EgraspError as exc:
        raise EgraspError(f"{name}: {exc}") from None


def _as_image(image, name: str) -> np.ndarray:
    """A 2-D view of ``image``, accepting Drake's (H, W, 1) layout."""
    arr = np.asarray(image)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.ndim != 2:
        raise PointCloudError(
            f"{name} has shape {np.shape(image)}; expected a (height, width) image"
        )
    if arr.size == 0:
        raise PointCloudError(f"{name} has shape {np.shape(image)}; the image is empty")
    return arr


def depth_to_metres(depth, depth_scale: float | None = None) -> np.ndarray:
    """A depth image in metres as a 2-D float64 array (a new array).

    Floating images are taken to be in metres already; integer images (the
    16-bit depth of a RealSense or a PNG) need ``depth_scale`` in metres per
    unit (RealSense: 0.001).  A given ``depth_scale`` also multiplies a
    floating image (e.g. millimetres stored as float).  Invalid pixels keep
    their value (0, NaN or inf); callers decide what to drop.  Raises
    :class:`PointCloudError` for a non-image shape, a non-numeric dtype, or an
    integer image without ``depth_scale`` (the message names the dtype).
    """
    arr = _as_image(depth, "depth")
    if arr.dtype == bool or not (
        np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)
    ):
        raise PointCloudError(f"depth has dtype {arr.dtype}; expected float metres or uint16")
    if depth_scale is not None:
        scale = _finite_float(depth_scale, "depth_scale")
        if scale <= 0.0:
            raise PointCloudError(
                f"depth_scale = {depth_scale!r} must be positive (metres per unit)"
            )
    else:
        scale = None
    if np.issubdtype(arr.dtype, np.integer):
        if scale is None:
            raise PointCloudError(
                f"depth has dtype {arr.dtype} but no depth_scale was given; pass "
                f"depth_scale in metres per unit (RealSense: 0.001)"
            )
        return arr.astype(np.float64) * scale
    out = arr.astype(np.float64)  # always a copy, never the caller's buffer
    if scale is not None:
        out *= scale
    return out


def _check_depth_range(depth_range) -> tuple[float, float]:
    try:
        near, far = (float(x) for x in depth_range)
    except (TypeError, ValueError):
        raise EgraspError(
            f"depth_range = {depth_range!r} must be a pair (near, far) of metres"
        ) from None
    if math.isnan(near) or math.isnan(far) or near < 0.0 or far < near:
        raise EgraspError(f"depth_range = {depth_range!r} must satisfy 0 <= near <= far (metres)")
    return near, far


# --- back-projection and projection -------------------------------------------


def backproject_depth(
    depth,
    intrinsics,
    mask=None,
    depth_range: tuple[float, float] = (0.0, math.inf),
    depth_scale: float | None = None,
    return_pixels: bool = False,
):
    """Back-project a depth image to a point cloud in the camera frame C (eqs. 2-4).

    For each valid pixel ``(u, v)`` with depth ``d`` (metres)::

        X = (u - cx) d / fx,   Y = (v - cy) d / fy,   Z = d

    Parameters
    ----------
    depth : (H, W) or (H, W, 1) array
        float depth in metres, or an integer (uint16) image together with
        ``depth_scale``.
    intrinsics : CameraIntrinsics or (3, 3) array
        A ``CameraIntrinsics`` must match the image size; a bare K is taken at
        the image's size.
    mask : (H, W) array, optional
        Pixels to keep (nonzero/True); e.g. a segmentation mask on the aligned
        depth.  Must have the depth image's shape.
    depth_range : (near, far)
        Keep pixels with ``near <= d <= far`` metres.
    depth_scale : float, optional
        Metres per unit of an integer image (0.001 for a RealSense).
    return_pixels : bool
        Also return the (N, 2) int64 ``(u, v)`` = (column, row) of each point.

    Returns
    -------
    points : (N, 3) float64 in C, metres, in row-major pixel order; or
    ``(points, pixels)`` when ``return_pixels``.  Pixels with depth 0, NaN or
    inf, outside ``depth_range`` or outside ``mask`` are dropped; N may be 0.

    Raises :class:`PointCloudError` for a bad image, dtype or mask shape (the
    message names both shapes) and an intrinsics size that differs from the
    image's.
    """
    d = depth_to_metres(depth, depth_scale)
    intr = _as_intrinsics(intrinsics, "intrinsics", shape=d.shape)
    if intr.shape != d.shape:
        raise PointCloudError(
            f"depth has shape {np.shape(depth)} but the intrinsics are for "
            f"{intr.width} x {intr.height} (expected shape {intr.shape})"
        )
    near, far = _check_depth_range(depth_range)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(d) & (d > 0.0) & (d >= near) & (d <= far)
    if mask is not None:
        m = np.asarray(mask)
        m2 = m[:, :, 0] if (m.ndim == 3 and m.shape[2] == 1) else m
        if m2.shape != d.shape:
            raise PointCloudError(
                f"mask has shape {m.shape} but depth has shape {np.shape(depth)}; they must match"
            )
        valid &= m2.astype(bool)
    v, u = np.nonzero(valid)
    z = d[v, u]
    points = np.empty((z.size, 3), dtype=np.float64)
    points[:, 0] = (u - intr.cx) * z / intr.fx
    points[:, 1] = (v - intr.cy) * z / intr.fy
    points[:, 2] = z
    if return_pixels:
        return points, np.stack([u, v], axis=1).astype(np.int64)
    return points


def project_points(points_C, intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Project points in the camera frame C onto the image plane (inverse of eqs. 2-4).

    ``u = fx X / Z + cx``, ``v = fy Y / Z + cy``, continuous pixel coordinates
    (pixel centres at integers).  Returns ``(uv, z)``: ``uv`` (N, 2) float64
    ``(u, v)`` and ``z`` (N,) float64, the depth Z in metres.  Points at or
    behind the camera (Z <= 0) get ``uv = NaN``; the caller filters on ``z``.
    No bounds check: ``uv`` may fall outside the image.

    Rows keep their order (so a non-finite point raises rather than being
    silently dropped); an empty (0, 3) input gives empty outputs.
    """
    pts = as_points(points_C, name="points_C", min_points=0, drop_nonfinite=False)
    intr = _as_intrinsics(intrinsics, "intrinsics")
    z = pts[:, 2].copy()
    uv = np.full((pts.shape[0], 2), np.nan)
    front = z > 0.0
    zf = z[front]
    uv[front, 0] = intr.fx * pts[front, 0] / zf + intr.cx
    uv[front, 1] = intr.fy * pts[front, 1] / zf + intr.cy
    return uv, z


# --- alignment ------------------------------------------------------------------


def _check_extrinsics(R, T) -> tuple[np.ndarray, np.ndarray]:
    R = np.asarray(R, dtype=float)
    T = np.asarray(T, dtype=float).reshape(-1)
    if R.shape != (3, 3) or not np.isfinite(R).all():
        raise EgraspError(f"R must be a finite 3x3 rotation, got shape {R.shape}: {R.tolist()}")
    if T.shape != (3,) or not np.isfinite(T).all():
        raise EgraspError(f"T must be a finite 3-vector in metres, got {T.tolist()}")
    # A scaled or reflected R would silently warp the aligned image.
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0.0:
        raise EgraspError(f"R is not a proper rotation (R^T R != I or det < 0): {R.tolist()}")
    return R, T


def align_depth_to_color(
    depth,
    K_depth,
    K_color,
    R,
    T,
    color_size: tuple[int, int] | None = None,
    depth_scale: float | None = None,
    splat: str = "point",
) -> np.ndarray:
    """Re-render a depth image in the colour camera's pixel grid (eq. 1).

    Every valid depth pixel is back-projected with ``K_depth`` (eqs. 2-4) to
    ``X_D`` in the depth camera's optical frame, moved to the colour camera's
    optical frame by ``X_C = R X_D + T`` (``R``, ``T`` are the depth-to-colour
    extrinsics, i.e. the pose of D in C; ``T`` in metres), and projected with
    ``K_color``.  The output holds the colour-frame depth ``Z_C`` (metres,
    float32); where several depth pixels land on one colour pixel the nearest
    wins (a z-buffer), and colour pixels that receive nothing are 0.

    Parameters
    ----------
    depth : (H_d, W_d) image, float metres or integer with ``depth_scale``.
    K_depth, K_color : CameraIntrinsics or (3, 3) arrays.
    R : (3, 3) rotation; T : (3,) translation in metres.
    color_size : (width, height) of the colour image; defaults to ``K_color``'s
        size when that is a CameraIntrinsics (then they must agree).
    splat : ``"point"`` (default) writes each depth pixel into the single
        colour pixel nearest its projected centre -- eq. 1 as printed; when the
        colour grid is finer than the depth grid this leaves a lattice of
        empty pixels.  ``"footprint"`` writes it into every colour pixel whose
        centre lies inside the projection of the depth pixel's square
        (bounding box of its four projected corners, as librealsense's align
        does), which closes those holes.

    Returns
    -------
    (height, width) float32 depth in metres in the colour camera, 0 = empty.
    """
    d = depth_to_metres(depth, depth_scale)
    intr_d = _as_intrinsics(K_depth, "K_depth", shape=d.shape)
    if intr_d.shape != d.shape:
        raise PointCloudError(
            f"depth has shape {np.shape(depth)} but K_depth is for {intr_d.width} x {intr_d.height}"
        )
    if color_size is None:
        if not isinstance(K_color, CameraIntrinsics):
            raise EgraspError("color_size=(width, height) is needed when K_color is a bare 3x3 K")
        color_size = K_color.size
    try:
        cw, ch = (int(x) for x in color_size)
    except (TypeError, ValueError):
        raise EgraspError(f"color_size = {color_size!r} must be (width, height)") from None
    intr_c = _as_intrinsics(K_color, "K_color", shape=(ch, cw))
    if intr_c.size != (cw, ch):
        raise EgraspError(
            f"color_size = {tuple(color_size)} disagrees with K_color's size {intr_c.size}"
        )
    if splat not in ("point", "footprint"):
        raise EgraspError(f"splat = {splat!r}; expected 'point' or 'footprint'")
    R, T = _check_extrinsics(R, T)

    out = np.full(ch * cw, np.inf)
    pts_d, pix = backproject_depth(d, intr_d, return_pixels=True)
    if pts_d.shape[0] == 0:
        return np.zeros((ch, cw), dtype=np.float32)
    pts_c = pts_d @ R.T + T
    zc = pts_c[:, 2]
    front = zc > 0.0
    pts_c, zc, pts_d, pix = pts_c[front], zc[front], pts_d[front], pix[front]

    if splat == "point":
        uv, _ = project_points(pts_c, intr_c)
        u = np.rint(uv[:, 0])
        v = np.rint(uv[:, 1])
        inside = (u >= 0) & (u < cw) & (v >= 0) & (v < ch)
        flat = v[inside].astype(np.int64) * cw + u[inside].astype(np.int64)
        np.minimum.at(out, flat, zc[inside])
    else:
        _splat_footprints(out, pts_d, pix, zc, intr_d, intr_c, R, T, cw, ch)

    out = out.reshape(ch, cw)
    out[~np.isfinite(out)] = 0.0
    return out.astype(np.float32)


# A depth pixel rarely covers more than (colour focal / depth focal + 1) colour
# pixels per axis; the cap only guards against degenerate geometry (points
# almost in the colour camera's plane) blowing up memory.
_MAX_FOOTPRINT = 16


def _splat_footprints(out, pts_d, pix, zc, intr_d, intr_c, R, T, cw, ch):
    """z-buffer each depth pixel into the colour pixels its square covers."""
    z_d = pts_d[:, 2]
    lo_u = np.full(z_d.shape, np.inf)
    lo_v = np.full(z_d.shape, np.inf)
    hi_u = np.full(z_d.shape, -np.inf)
    hi_v = np.full(z_d.shape, -np.inf)
    # Four corners of each depth pixel, at that pixel's depth.
    for du, dv in ((-0.5, -0.5), (0.5, -0.5), (-0.5, 0.5), (0.5, 0.5)):
        corner = np.empty_like(pts_d)
        corner[:, 0] = (pix[:, 0] + du - intr_d.cx) * z_d / intr_d.fx
        corner[:, 1] = (pix[:, 1] + dv - intr_d.cy) * z_d / intr_d.fy
        corner[:, 2] = z_d
        uv, _ = project_points(corner @ R.T + T, intr_c)
        lo_u = np.fmin(lo_u, uv[:, 0])
        hi_u = np.fmax(hi_u, uv[:, 0])
        lo_v = np.fmin(lo_v, uv[:, 1])
        hi_v = np.fmax(hi_v, uv[:, 1])
    ok = np.isfinite(lo_u) & np.isfinite(hi_u) & np.isfinite(lo_v) & np.isfinite(hi_v)
    # Colour pixels whose centres fall in the half-open box [lo, hi); the
    # nearest pixel to the projected centre is always included so a footprint
    # smaller than a colour pixel (downsampling) still lands somewhere.
    uc, _ = project_points(pts_d @ R.T + T, intr_c)
    cu = np.rint(uc[:, 0])
    cv = np.rint(uc[:, 1])
    with np.errstate(invalid="ignore"):
        u0 = np.fmin(np.ceil(lo_u), cu)
        u1 = np.fmax(np.ceil(hi_u) - 1.0, cu)
        v0 = np.fmin(np.ceil(lo_v), cv)
        v1 = np.fmax(np.ceil(hi_v) - 1.0, cv)
    ok &= np.isfinite(cu) & np.isfinite(cv)
    u0, u1, v0, v1, zc = u0[ok], u1[ok], v0[ok], v1[ok], zc[ok]
    if u0.size == 0:
        return
    span_u = np.minimum(u1 - u0 + 1.0, _MAX_FOOTPRINT).astype(np.int64)
    span_v = np.minimum(v1 - v0 + 1.0, _MAX_FOOTPRINT).astype(np.int64)
    u0 = u0.astype(np.int64)
    v0 = v0.astype(np.int64)
    # Loop over the (small) offsets inside a footprint, vectorised over pixels.
    for ou in range(int(span_u.max())):
        for ov in range(int(span_v.max())):
            sel = (ou < span_u) & (ov < span_v)
            u = u0[sel] + ou
            v = v0[sel] + ov
            inside = (u >= 0) & (u < cw) & (v >= 0) & (v < ch)
            np.minimum.at(out, v[inside] * cw + u[inside], zc[sel][inside])
