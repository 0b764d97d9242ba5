"""Target segmentation on RGB-D frames: the :class:`Segmenter` interface and
the segmenters that need no learned weights.

A segmenter turns a :class:`Prompt` (a pixel on the target, a box around it,
or nothing) on an :class:`~egrasp_drake.estimation.rgbd.RGBDFrame` into a
:class:`Segmentation`: an (H, W) bool mask on the colour image, the 3-D point
of the prompt in C when it knows one, and the support plane when it found
one.  The pipeline in :mod:`~egrasp_drake.estimation.rgbd` then applies the
mask to the depth and clusters it, whatever segmenter made it.

* :class:`RegionGrowingSegmenter` (``"region"``, the default): touching
  objects apart by region growing on the organised cloud from the prompt
  (depth discontinuities, concave creases, colour edges where the geometry
  bends too), above the support's measured noise band.
* :class:`PlaneClusterSegmenter` (``"plane"``, the earlier default): RANSAC removal
  of the support plane, Euclidean clustering of what stands on it near the
  prompt, and the cluster under the prompt pixel (or the largest one inside
  the prompt box).
* :class:`MaskSegmenter` (``"mask"``): a mask given by the caller, as an array
  or a PNG (nonzero = target), for users with a segmenter of their own.
* ``"mobilesam"``: :class:`egrasp_drake.methods.mobilesam.MobileSAMSegmenter`
  (torch, the ``learning`` extra), which needs a local checkpoint; the
  methods layer registers it as an entry point
  (:mod:`~egrasp_drake.estimation.plugins`), this layer never imports it.

Layer 1: no pydrake, no torch at import time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from egrasp_drake.estimation.cloud import SupportPlane, refine_plane, support_noise
from egrasp_drake.estimation.errors import PointCloudError
from egrasp_drake.estimation.plugins import SEGMENTERS as SEGMENTER_PLUGINS
from egrasp_drake.estimation.plugins import load_plugin, plugin_names
from egrasp_drake.estimation.rgbd import ExtractionParams, RGBDFrame, _as_mask, _block_upsample

__all__ = [
    "SegmentationError",
    "Prompt",
    "as_prompt",
    "Segmentation",
    "Segmenter",
    "PlaneClusterSegmenter",
    "RegionGrowingSegmenter",
    "SupportBand",
    "support_band",
    "SegmentationConfidence",
    "MaskSegmenter",
    "load_mask_png",
    "make_segmenter",
    "SEGMENTERS",
]


class SegmentationError(PointCloudError):
    """The prompt or mask does not give a target (the message says why and where)."""


@dataclass(frozen=True)
class Prompt:
    """Where the target is: a ``point`` (u, v) on it, a ``box`` (u0, v0, u1, v1)
    around it (pixels, inclusive corners, column u then row v), or neither."""

    point: tuple[int, int] | None = None
    box: tuple[int, int, int, int] | None = None

    def __post_init__(self):
        if self.point is not None and self.box is not None:
            raise SegmentationError("give a prompt point or a prompt box, not both")
        if self.point is not None:
            object.__setattr__(self, "point", _ints(self.point, 2, "prompt point (u, v)"))
        if self.box is not None:
            b = _ints(self.box, 4, "prompt box (u0, v0, u1, v1)")
            if b[2] < b[0] or b[3] < b[1]:
                raise SegmentationError(f"prompt box {b} must have u0 <= u1 and v0 <= v1")
            object.__setattr__(self, "box", b)

    @property
    def kind(self) -> str:
        return "point" if self.point is not None else "box" if self.box is not None else "none"

    def check(self, frame: RGBDFrame) -> None:
        """Raise :class:`SegmentationError` when the prompt lies outside the image."""
        w, h = frame.size
        if self.point is not None:
            u, v = self.point
            if not (0 <= u < w and 0 <= v < h):
                raise SegmentationError(f"prompt pixel ({u}, {v}) is outside the {w}x{h} image")
        if self.box is not None:
            u0, v0, u1, v1 = self.box
            if u1 < 0 or v1 < 0 or u0 >= w or v0 >= h:
                raise SegmentationError(f"prompt box {self.box} is outside the {w}x{h} image")

    def __str__(self) -> str:
        if self.point is not None:
            return f"pixel ({self.point[0]}, {self.point[1]})"
        if self.box is not None:
            return "box ({}, {}, {}, {})".format(*self.box)
        return "no prompt"


def _ints(values, n: int, name: str) -> tuple:
    try:
        vals = [float(x) for x in values]
    except (TypeError, ValueError):
        raise SegmentationError(f"{name} = {values!r} must be {n} numbers (pixels)") from None
    if len(vals) != n or not all(math.isfinite(x) for x in vals):
        raise SegmentationError(f"{name} = {values!r} must be {n} finite numbers (pixels)")
    return tuple(int(round(x)) for x in vals)


def as_prompt(prompt) -> Prompt:
    """A :class:`Prompt` from a Prompt, None, a (u, v) pair or a (u0, v0, u1, v1) box."""
    if prompt is None:
        return Prompt()
    if isinstance(prompt, Prompt):
        return prompt
    vals = list(np.asarray(prompt, dtype=float).reshape(-1))
    if len(vals) == 2:
        return Prompt(point=vals)
    if len(vals) == 4:
        return Prompt(box=vals)
    raise SegmentationError(f"prompt {prompt!r} must be a pixel (u, v) or a box (u0, v0, u1, v1)")


@dataclass(eq=False)
class Segmentation:
    """A segmenter's answer: ``mask`` (H, W) bool on the colour image,
    ``prompt_point`` (3,) in C or None, ``plane`` (the support plane in C) or
    None, ``score`` (the backend's confidence, 1.0 when it has none),
    ``backend`` (the segmenter's name), ``support`` (the
    :class:`SupportBand` it measured, or None), ``claimed`` ((H, W) bool
    pixels it gave to other objects, or None) and ``confidence`` (the region
    segmenter's :class:`SegmentationConfidence`, whose ``score`` is ``score``;
    None for the other backends)."""

    mask: np.ndarray
    prompt_point: np.ndarray | None = None
    plane: SupportPlane | None = None
    score: float = 1.0
    backend: str = ""
    support: SupportBand | None = None
    claimed: np.ndarray | None = None
    confidence: SegmentationConfidence | None = None


class Segmenter:
    """Interface: ``segment(frame, prompt) -> Segmentation``.

    ``frame`` an :class:`RGBDFrame`, ``prompt`` a :class:`Prompt`.  Raise
    :class:`SegmentationError` (a ``ValueError``) naming the prompt and the
    problem when there is no target.  ``name`` identifies the backend."""

    name = "segmenter"

    def segment(
        self, frame: RGBDFrame, prompt: Prompt
    ) -> Segmentation:  # pragma: no cover - interface
        raise NotImplementedError


def _prepare(seg, frame: RGBDFrame, prompt, name: str):
    """What a prompt-driven segmenter ``seg`` starts from: (the checked prompt, the grid
    stride, the frame's grid, its support plane or None)."""
    prompt = as_prompt(prompt)
    if prompt.kind == "none":
        raise SegmentationError(f"the {name} segmenter needs a prompt pixel or box on the target")
    prompt.check(frame)
    s = seg._stride(frame)
    g = frame.grid(s, seg.depth_range)
    if g.points.shape[0] == 0:
        raise SegmentationError(
            f"{frame.source}: no pixel has a valid depth in "
            f"[{seg.depth_range[0]:g}, {seg.depth_range[1]:g}] m"
        )
    return prompt, s, g, frame.support_plane(seg.plane_threshold, seg.depth_range, seed=seg.seed)


def _checked_object(
    obj: np.ndarray,
    q,
    prompt: Prompt,
    what: str,
    s: int,
    min_points: int,
    limit: float,
    max_size: float,
) -> np.ndarray:
    """The prompt's point of a segmented object's points ``obj`` (``q``, or for a box the
    point nearest their centroid), after the checks: at least ``min_points``, and for a point
    prompt no point farther than ``limit`` from it (background, reported as ``max_size``)."""
    if obj.shape[0] < min_points:
        raise SegmentationError(
            f"the object under the {what} has {obj.shape[0]} points on a {s}-pixel grid; at "
            f"least {min_points} are needed (noise, or a very thin object)"
        )
    if q is None:
        c = obj.mean(axis=0)
        q = obj[np.argmin(np.einsum("ij,ij->i", obj - c, obj - c))]
    extent = float(np.sqrt(np.einsum("ij,ij->i", obj - q, obj - q).max()))
    if prompt.kind == "point" and extent > limit:
        raise SegmentationError(
            f"the surface under the {what} reaches more than {max_size:g} m from "
            f"it: background (a wall, the floor), not an object a gripper can take"
        )
    return q


def _seed_pixel(frame: RGBDFrame, g, s: int, prompt: Prompt, search_px: int, depth_range):
    """(row of the grid ``g``, its point in C): the valid grid pixel nearest a point
    prompt within ``search_px``; a :class:`SegmentationError` saying why when none is."""
    near, far = depth_range
    u, v = prompt.point
    r = max(0, search_px // s)
    gv, gu = v // s, u // s
    win = g.index[max(0, gv - r) : gv + r + 1, max(0, gu - r) : gu + r + 1]
    rows = win[win >= 0]
    if rows.size == 0:
        raw = float(frame.depth[v, u])
        what = (
            f"its depth {raw:.3f} m is outside [{near:g}, {far:g}] m (empty space or background)"
            if raw > 0
            else "the sensor gave no return there (a hole, or empty space)"
        )
        raise SegmentationError(
            f"prompt pixel ({u}, {v}) has no valid depth within {search_px} px: "
            f"{what}; put the prompt on the object"
        )
    d2 = (g.uv[rows, 0] - u) ** 2 + (g.uv[rows, 1] - v) ** 2
    seed_row = int(rows[np.argmin(d2)])
    return seed_row, g.points[seed_row]


class PlaneClusterSegmenter(Segmenter):
    """Support-plane removal (RANSAC) + Euclidean clustering + the cluster of the prompt.

    The frame's support plane is fitted once (``RGBDFrame.support_plane``);
    the valid pixels on a ``stride`` grid standing more than
    ``plane_threshold`` above it, within ``max_object_size`` of the prompt's
    3-D point, are clustered with threshold ``cluster_eps``.  A point prompt
    takes the cluster of its pixel (the nearest valid pixel within
    ``search_px``); a box prompt the largest cluster of the points inside the
    box.  The mask is that cluster's grid blocks, grown by one block so the
    pipeline's clustering at full resolution sees the object's rim.

    Errors: a prompt outside the image; no valid depth under the prompt (a
    hole or empty space); a prompt on or below the support plane; a cluster
    too small, or one reaching past ``max_object_size`` (the floor, a wall:
    not an object a gripper can take).
    """

    name = "plane"

    def __init__(
        self,
        cluster_eps: float = 0.01,
        plane_threshold: float = 0.01,
        min_cluster_points: int = 20,
        max_object_size: float = 0.35,
        depth_range=(0.1, 2.0),
        stride: int | None = None,
        search_px: int = 4,
        seed: int = 0,
    ):
        self.cluster_eps = float(cluster_eps)
        self.plane_threshold = float(plane_threshold)
        self.min_cluster_points = int(min_cluster_points)
        self.max_object_size = float(max_object_size)
        self.depth_range = tuple(float(x) for x in depth_range)
        self.stride = stride
        self.search_px = int(search_px)
        self.seed = int(seed)

    @classmethod
    def from_params(cls, params: ExtractionParams, **kw) -> PlaneClusterSegmenter:
        return cls(
            cluster_eps=params.cluster_eps,
            plane_threshold=params.plane_threshold,
            min_cluster_points=params.min_cluster_points,
            depth_range=params.depth_range,
            **kw,
        )

    def _stride(self, frame: RGBDFrame) -> int:
        if self.stride is not None:
            return max(1, int(self.stride))
        # ~320 columns: 3 mm between points at 1 m, well inside cluster_eps
        return max(1, int(round(frame.size[0] / 320)))

    def segment(self, frame: RGBDFrame, prompt: Prompt) -> Segmentation:
        prompt, s, g, plane = _prepare(self, frame, prompt, "plane-and-cluster")
        if prompt.kind == "point":
            u, v = prompt.point
            seed_row, q = _seed_pixel(frame, g, s, prompt, self.search_px, self.depth_range)
            if plane is not None:
                h = float(q @ plane.normal + plane.offset)
                if h <= self.plane_threshold:
                    where = (
                        "lies on the support plane"
                        if h >= -self.plane_threshold
                        else "lies below the support plane"
                    )
                    raise SegmentationError(
                        f"prompt pixel ({u}, {v}) {where} ({1e3 * h:+.1f} mm from it), "
                        f"not on an object; put the prompt on the object"
                    )
            plane = self._local_plane(g, plane, q)
            pts, rows_sel = self._candidates(g, plane, center=q)
            labels = grid_clusters(g, rows_sel, self.cluster_eps)
            mine = labels == labels[np.flatnonzero(rows_sel == seed_row)[0]]
            what = f"prompt pixel ({u}, {v})"
        else:
            u0, v0, u1, v1 = prompt.box
            inbox = (
                (g.uv[:, 0] >= u0) & (g.uv[:, 0] <= u1) & (g.uv[:, 1] >= v0) & (g.uv[:, 1] <= v1)
            )
            if plane is not None and inbox.any():
                plane = self._local_plane(g, plane, np.median(g.points[inbox], axis=0))
                inbox &= g.points @ plane.normal + plane.offset > self.plane_threshold
            if plane is not None:
                inbox &= g.points @ plane.normal + plane.offset > self.plane_threshold
            rows_in = np.flatnonzero(inbox)
            if rows_in.size < self.min_cluster_points:
                raise SegmentationError(
                    f"prompt box {prompt.box} holds {rows_in.size} valid depth pixels above "
                    f"the support plane (on a {s}-pixel grid); it is on the table, on holes or "
                    f"on empty space"
                )
            pts, rows_sel = g.points[rows_in], rows_in
            labels = grid_clusters(g, rows_sel, self.cluster_eps)
            mine = labels == np.argmax(np.bincount(labels))  # the largest cluster inside the box
            q = None
            what = f"prompt box {prompt.box}"
        q = _checked_object(
            pts[mine],
            q,
            prompt,
            what,
            s,
            self.min_cluster_points,
            self.max_object_size - 2 * self.cluster_eps,
            self.max_object_size,
        )
        small = np.zeros(g.index.shape, bool)
        uv = g.uv[rows_sel[mine]]
        small[uv[:, 1] // s, uv[:, 0] // s] = True
        if s > 1:
            from scipy.ndimage import binary_dilation

            small = binary_dilation(small, structure=np.ones((3, 3), bool))
        mask = _block_upsample(small, s, frame.shape)
        return Segmentation(mask, prompt_point=q.copy(), plane=plane, backend=self.name)

    def _local_plane(self, g, plane, center):
        """The support plane refitted (total least squares) to its points within
        max_object_size of ``center``: real tables are not flat to a centimetre
        over a metre, and a depth camera's error grows across the image."""
        if plane is None:
            return None
        diff = g.points - center
        near = np.einsum("ij,ij->i", diff, diff) <= self.max_object_size**2
        pts = g.points[near]
        thr = 2.0 * self.plane_threshold
        r = refine_plane(
            pts,
            plane.normal,
            plane.offset,
            thr,
            iterations=1,
            min_points=50,
            max_fit_points=3000,
            min_spread=1e-6,
        )
        return SupportPlane(r.normal, r.offset, r.inliers) if r.n_fit else plane

    def _candidates(self, g, plane, center):
        """Grid points above the plane within max_object_size of ``center``, and their rows."""
        diff = g.points - center
        near = np.einsum("ij,ij->i", diff, diff) <= self.max_object_size**2
        if plane is not None:
            near &= g.points @ plane.normal + plane.offset > self.plane_threshold
        rows = np.flatnonzero(near)
        return g.points[rows], rows


def grid_clusters(grid, rows: np.ndarray, eps: float, reach: int = 2) -> np.ndarray:
    """Euclidean clustering of the organised points ``grid.points[rows]``.

    Two points are joined when their pixels are within ``reach`` grid steps of
    each other (so holes up to ``reach - 1`` grid pixels wide do not split an
    object) and they are closer than ``eps`` metres; the clusters are the
    connected components.  On a depth image this equals
    :func:`~egrasp_drake.estimation.cloud.euclidean_clusters` except for
    surfaces that come within ``eps`` of each other without being neighbours
    in the image, and it is linear in the number of pixels (vectorised over
    ``(2 reach + 1) reach + reach`` pixel offsets), which is what keeps a
    640x480 frame within a few milliseconds.  Returns (len(rows),) int64
    labels, 0 .. n-1, in no particular order.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    rows = np.asarray(rows, dtype=np.int64)
    n = rows.size
    if n == 0:
        return np.zeros(0, np.int64)
    s = grid.stride
    gv, gu = grid.uv[rows, 1] // s, grid.uv[rows, 0] // s
    v0, u0 = gv.min(), gu.min()
    node = np.full((gv.max() - v0 + 1, gu.max() - u0 + 1), -1, dtype=np.int64)
    node[gv - v0, gu - u0] = np.arange(n)
    pts = grid.points[rows]
    h, w = node.shape
    src, dst = [], []
    eps2 = float(eps) ** 2
    for dy in range(reach + 1):
        for dx in range(-reach, reach + 1):
            if (dy == 0 and dx <= 0) or dy >= h:
                continue
            x0, x1 = max(0, -dx), w - max(0, dx)
            if x1 <= x0:
                continue
            a = node[: h - dy, x0:x1]
            b = node[dy:, x0 + dx : x1 + dx]
            both = (a >= 0) & (b >= 0)
            ia, ib = a[both], b[both]
            diff = pts[ia] - pts[ib]
            close = np.einsum("ij,ij->i", diff, diff) <= eps2
            src.append(ia[close])
            dst.append(ib[close])
    src = np.concatenate(src) if src else np.zeros(0, np.int64)
    dst = np.concatenate(dst) if dst else np.zeros(0, np.int64)
    graph = coo_matrix((np.ones(src.size, np.int8), (src, dst)), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return labels.astype(np.int64)


def load_mask_png(path) -> np.ndarray:
    """An (H, W) bool mask from an image file (nonzero grey level = target)."""
    from PIL import Image, UnidentifiedImageError

    p = Path(path)
    if not p.is_file():
        raise SegmentationError(f"mask {str(p)!r}: file not found")
    try:
        with Image.open(p) as im:
            if im.mode in ("RGBA", "LA"):
                alpha = np.asarray(im.getchannel("A"))
                grey = np.asarray(im.convert("L"))
                return (grey > 0) & (alpha > 0)
            return np.asarray(im.convert("L")) > 0
    except (UnidentifiedImageError, OSError) as exc:
        raise SegmentationError(f"mask {str(p)!r} cannot be read as an image: {exc}") from None


class MaskSegmenter(Segmenter):
    """A target mask given by the caller: an (H, W) array (nonzero = target) or
    an image file (PNG).  The prompt, if any, only picks the cluster: its pixel's
    3-D point is handed on so the pipeline keeps the cluster under it."""

    name = "mask"

    def __init__(self, mask):
        self.source = str(mask) if isinstance(mask, (str, Path)) else "mask array"
        self.mask = load_mask_png(mask) if isinstance(mask, (str, Path)) else np.asarray(mask)

    def segment(self, frame: RGBDFrame, prompt: Prompt | None = None) -> Segmentation:
        prompt = as_prompt(prompt)
        m = _as_mask(
            self.mask,
            frame,
            name=f"mask {self.source!r}" if self.source != "mask array" else "mask",
        )
        point = None
        if prompt.kind == "point":
            prompt.check(frame)
            u, v = prompt.point
            if frame.depth[v, u] > 0:
                point = frame.backproject(np.array([u]), np.array([v]))[0]
        return Segmentation(m, prompt_point=point, backend=self.name)


#: name -> factory(**kwargs); the entry points of SEGMENTER_PLUGINS (mobilesam) come after these
SEGMENTERS = {
    "region": None,
    "plane": PlaneClusterSegmenter,
    "mask": MaskSegmenter,
}


def make_segmenter(name: str = "region", **kwargs) -> Segmenter:
    """A segmenter by name: ``region`` (default, :class:`RegionGrowingSegmenter`),
    ``plane`` (:class:`PlaneClusterSegmenter`), ``mask`` (``mask=``) or
    ``mobilesam`` (``checkpoint=``; needs torch)."""
    factory = SEGMENTERS.get(name)
    if factory is None:
        known = sorted(set(SEGMENTERS) | set(plugin_names(SEGMENTER_PLUGINS)))
        if name not in known:
            raise SegmentationError(f"unknown segmenter {name!r}; choose one of {known}")
        factory = load_plugin(SEGMENTER_PLUGINS, name)
    return factory(**kwargs)


# -- region growing on the organised cloud ------------------------------------------------------
@dataclass(frozen=True)
class SupportBand:
    """The support plane near a place of the frame and how far its own points
    scatter: ``plane`` (in C, normal towards the camera), ``noise`` (their
    sigma, m, measured) and ``band`` (the height up to which a point is the
    support's: ``max(k sigma, floor)``)."""

    plane: SupportPlane
    noise: float
    band: float

    def height(self, points: np.ndarray) -> np.ndarray:
        return points @ self.plane.normal + self.plane.offset


def support_band(
    points: np.ndarray,
    plane: SupportPlane | None,
    center,
    radius: float = 0.35,
    k: float = 4.0,
    floor: float = 0.002,
    threshold: float = 0.01,
) -> SupportBand | None:
    """The support plane refitted near ``center`` and its measured noise band.

    ``points`` (N, 3) in C (a frame's valid pixels on a grid), ``plane`` the
    frame's support plane (RANSAC, :meth:`RGBDFrame.support_plane`) or None.
    The plane is refitted (total least squares) to its points within
    ``threshold`` of it and ``radius`` of ``center``, then twice more to those
    within 3 sigma of the refit (so that a low object does not tilt or lift
    it; real tables are not flat
    to a centimetre over a metre, and a depth camera's error grows across the
    image); its noise sigma is measured on the refitted plane's points as the
    hand model measures it (:func:`~egrasp_drake.estimation.cloud.support_noise`:
    only the support's own noise lies below it); ``band = max(k sigma,
    floor)``.  None without a plane.
    """
    if plane is None:
        return None
    diff = points - np.asarray(center, float)
    near = np.einsum("ij,ij->i", diff, diff) <= radius**2
    pts = points[near]
    # refit to the points within the slab, then narrow it to 3 sigma (>= 2 mm)
    r = refine_plane(
        pts,
        plane.normal,
        plane.offset,
        threshold,
        iterations=3,
        min_points=50,
        floor=0.002,
        max_fit_points=4000,
        min_spread=1e-6,
    )
    if r.n_fit:
        plane = SupportPlane(r.normal, r.offset, r.inliers)
    sigma = support_noise(r.heights, threshold) if r.heights.size else 0.0
    return SupportBand(plane, float(sigma), float(max(k * sigma, floor)))


def _dense(frame: RGBDFrame, s: int, depth_range) -> tuple[np.ndarray, np.ndarray]:
    """(h, w, 3) points in C of the ``s``-grid (NaN where no valid depth) and the valid mask."""
    g = frame.grid(s, depth_range)
    shape = g.index.shape
    P = np.full(shape + (3,), np.nan)
    ok = g.index >= 0
    P[ok] = g.points[g.index[ok]]
    return P, ok


def _normals(P: np.ndarray, r: int) -> np.ndarray:
    """(h, w, 3) unit normals of an organised cloud from central differences
    ``r`` pixels wide (NaN where a neighbour is missing), facing the camera."""
    h, w, _ = P.shape
    N = np.full(P.shape, np.nan)
    if h <= 2 * r or w <= 2 * r:
        return N
    du = P[r:-r, 2 * r :] - P[r:-r, : -2 * r]
    dv = P[2 * r :, r:-r] - P[: -2 * r, r:-r]
    n = np.cross(du, dv)
    norm = np.linalg.norm(n, axis=2, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = n / norm
    # facing the camera (the origin of C): n . p < 0
    flip = np.einsum("ijk,ijk->ij", n, P[r:-r, r:-r]) > 0
    n[flip] *= -1.0
    N[r:-r, r:-r] = n
    return N


def _normals_filled(P: np.ndarray, r: int) -> tuple[np.ndarray, np.ndarray]:
    """(normals (h, w, 3), rough (h, w) bool): :func:`_normals` ``r`` pixels wide, and where
    a neighbour is missing (beside a hole: the stereo sensor leaves holes where two objects
    meet) the normal one pixel wide, or of the first of the four one-sided pixel triangles
    around the pixel that has all three (``rough``: those two, noisier)."""
    N = _normals(P, r)
    rough = np.isnan(N[:, :, 0])
    h, w, _ = P.shape
    gv, gu = np.nonzero(rough & ~np.isnan(P[:, :, 0]))
    if r > 1 and gv.size:
        # (central differences one pixel wide, at those pixels only)
        inner = (gv > 0) & (gv < h - 1) & (gu > 0) & (gu < w - 1)
        iv, iu = gv[inner], gu[inner]
        n = np.cross(P[iv, iu + 1] - P[iv, iu - 1], P[iv + 1, iu] - P[iv - 1, iu])
        with np.errstate(invalid="ignore", divide="ignore"):
            n = n / np.linalg.norm(n, axis=1, keepdims=True)
        n[np.einsum("ij,ij->i", n, P[iv, iu]) > 0] *= -1.0
        N[iv, iu] = n
        gv, gu = np.nonzero(np.isnan(N[:, :, 0]) & ~np.isnan(P[:, :, 0]))
    for sv, su in ((1, 1), (-1, -1), (1, -1), (-1, 1)):
        if gv.size == 0:
            break
        # (the pixel and its neighbours su columns and sv rows away, differences taken along +u
        # and +v so that the cross product turns as the central differences' does)
        ua, va = np.clip(gu + su, 0, w - 1), np.clip(gv + sv, 0, h - 1)
        du = (P[gv, ua] - P[gv, gu]) * su
        dv = (P[va, gu] - P[gv, gu]) * sv
        n = np.cross(du, dv)
        with np.errstate(invalid="ignore", divide="ignore"):
            n = n / np.linalg.norm(n, axis=1, keepdims=True)
        n[np.einsum("ij,ij->i", n, P[gv, gu]) > 0] *= -1.0
        got = np.isfinite(n[:, 0]) & (ua != gu) & (va != gv)
        N[gv[got], gu[got]] = n[got]
        gv, gu = gv[~got], gu[~got]
    return N, rough & ~np.isnan(N[:, :, 0])


def _chroma(rgb: np.ndarray, s: int, shape) -> np.ndarray:
    """(h, w, 4) colour at each ``s``-grid pixel (the mean of the 3 x 3 pixels
    around it): chromaticity (r, g, b) / (r + g + b), which shading does not
    change, and brightness (r + g + b) / 3."""
    H, W = rgb.shape[:2]
    pad = np.pad(rgb, ((1, 1), (1, 1), (0, 0)), mode="edge").astype(np.float32)
    h, w = min(shape[0], -(-H // s)), min(shape[1], -(-W // s))
    acc = np.zeros((h, w, 3), np.float32)
    for dy in range(3):
        for dx in range(3):
            acc += pad[dy : dy + H : s, dx : dx + W : s][:h, :w]
    img = np.zeros(tuple(shape) + (3,))
    img[:h, :w] = acc / (9.0 * 255.0)
    total = img.sum(axis=2, keepdims=True)
    chroma = img / np.maximum(total, 1e-6)
    return np.concatenate((chroma, total / 3.0), axis=2)


def _border_pairs(mine: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 8-neighbour pixel pairs across the border of the grid mask ``mine``:
    ``(inside (K, 2), outside (K, 2))`` (row, column) of each pair."""
    vv, uu = np.nonzero(mine)
    if vv.size == 0:
        z = np.zeros((0, 2), np.int64)
        return z, z
    # (on the target's bounding box grown by a pixel: the pairs are there)
    v0, u0 = max(0, vv.min() - 1), max(0, uu.min() - 1)
    sub = mine[v0 : vv.max() + 2, u0 : uu.max() + 2]
    ta, tb = _border_pairs_full(sub)
    off = np.array([v0, u0])
    return ta + off, tb + off


def _border_pairs_full(mine: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    h, w = mine.shape
    ta, tb = [], []
    for dy, dx in ((0, 1), (1, -1), (1, 0), (1, 1)):
        x0, x1 = max(0, -dx), w - max(0, dx)
        a = mine[: h - dy, x0:x1]
        b = mine[dy:, x0 + dx : x1 + dx]
        va, ua = np.nonzero(a & ~b)
        vb, ub = np.nonzero(b & ~a)
        ta += [np.stack((va, ua + x0), 1), np.stack((vb + dy, ub + x0 + dx), 1)]
        tb += [np.stack((va + dy, ua + x0 + dx), 1), np.stack((vb, ub + x0), 1)]
    return np.concatenate(ta), np.concatenate(tb)


@dataclass(frozen=True)
class SegmentationConfidence:
    """How sure the region segmenter is of its mask, each in [0, 1] (higher: surer).

    * ``boundary``: the share of the mask's border (pixel pairs across it on the
      grid) where the outside is the support, a hole, or a step of more than 1 cm
      in depth -- a border the geometry draws.  The rest is a contact with another
      object's pixels, where only a crease or a colour edge cut.
    * ``solidity``: the mask's area over its convex hull's (on the grid): low for a
      mask that took in part of a neighbour, or lost a part of a convex object.
    * ``stability``: the mean IoU of the target with the masks that prompts a few
      grid pixels away (within the mask) would give, on the same regions.
    * ``score``: ``solidity * stability``, what :attr:`Segmentation.score` reports
      (``boundary`` is reported but not scored: on the development scenes it did not
      separate good masks from bad).
    """

    score: float
    boundary: float
    solidity: float
    stability: float

    def to_dict(self) -> dict:
        return {
            "score": self.score,
            "boundary": self.boundary,
            "solidity": self.solidity,
            "stability": self.stability,
        }


@dataclass(frozen=True)
class _PartStats:
    """What :meth:`RegionGrowingSegmenter._merge_parts` compares of two components:
    ``top``/``bottom`` (m above the support: their 98th/2nd percentile heights),
    ``colour`` (median chromaticity of the lit pixels, or None), ``open_share``
    (:func:`_open_share`) and ``hull`` ((F, 4) facets ``n . x + c <= 0`` of the
    points' convex hull, or None)."""

    top: float
    bottom: float
    colour: np.ndarray | None
    open_share: float
    hull: np.ndarray | None


def _part_stats(points, heights, colours, sigma_at, dark: float = 0.12) -> _PartStats:
    lit = colours[:, 3] >= dark
    share, hull = _open_share(points, sigma_at)
    return _PartStats(
        float(np.percentile(heights, 98)),
        float(np.percentile(heights, 2)),
        np.median(colours[lit, :3], axis=0) if np.count_nonzero(lit) >= 3 else None,
        share,
        hull,
    )


def _open_share(points: np.ndarray, sigma_at, max_points: int = 400):
    """(share, hull facets (F, 4) or None): the share of a surface's points (N, 3) in C
    that lie behind its own convex hull seen from the camera (the origin): farther along
    their ray than where the ray enters
    the hull, by more than 4 sigma of the sensor's noise, 5 mm and a tenth of the
    surface's size.  About 0 for a convex body facing the camera (a can, a box), large
    for a surface seen from its open side (a cup's inside through its mouth).  The
    facets are ``hull.equations`` (``n . x + c <= 0`` inside)."""
    from scipy.spatial import ConvexHull, QhullError

    pts = points[:: max(1, points.shape[0] // max_points)]
    if pts.shape[0] < 8:
        return 0.0, None
    try:
        hull = ConvexHull(pts)
    except (QhullError, ValueError):
        return 0.0, None  # flat or degenerate: no inside to see
    n, c = hull.equations[:, :3], hull.equations[:, 3]  # n . x + c <= 0 inside
    r = np.linalg.norm(pts, axis=1)
    d = pts / r[:, None]
    nd = d @ n.T  # (N, F)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -c[None, :] / nd
    t_in = np.where(nd < 0, t, -np.inf).max(axis=1)  # the ray enters through the facets facing it
    size = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))
    margin = np.maximum(np.maximum(4.0 * sigma_at(pts[:, 2]), 0.005), 0.1 * size)
    return float(np.mean(r - t_in > margin)), hull.equations


class RegionGrowingSegmenter(Segmenter):
    """Touching objects apart on one RGB-D frame: region growing on the organised cloud.

    The default segmenter (no weights).  On the frame's valid pixels on a
    ``stride`` grid (by default pixels about 5 mm apart at 1 m), in a window
    of ``max_object_size`` around the prompt:

    1. the support: the frame's RANSAC plane refitted near the prompt, and its
       measured noise (:func:`support_band`); pixels higher than the band
       are object pixels, the others the support's (a prompt there is
       refused with its measured height);
    2. a graph joins neighbouring object pixels (8-neighbours; ``reach`` > 1
       also joins pixels that many grid steps apart, across holes, but such
       edges jump over a one-pixel boundary, and on the tuning scenes reach 2
       took 53 % of centre prompts to IoU 0.8 where reach 1 took 70 %)
       unless one of three cues says they lie on different objects:

       * a *depth discontinuity*: they are farther apart in 3-D than a surface
         inclined up to ``max_slope_deg`` to the view ray would put them, plus
         three sigma of the sensor's noise (the support's, scaled as z^2);
       * a *concave crease*: their normals (central differences
         ``normal_px`` grid pixels wide) differ by more than
         ``concave_deg`` and fold inwards, ``(n_i - n_j) . (p_i - p_j) < 0``
         -- where two objects meet, or an object meets the table (convex edges,
         the rim of a can, stay joined); where the smoothing of the normals
         spreads a crease over a few pixels, the normals ``normal_px`` beyond
         each pixel of the pair that differ by ``wide_concave_deg`` and fold
         inwards cut it too; beside a hole (where two objects meet, a stereo
         sensor loses pixels) a pixel's normal is the one-sided one, which
         cuts only at ``wide_concave_deg`` and only where 7 of the pixel's
         8 neighbours are object pixels (not on a pen two pixels wide);
       * a *colour edge*: their chromaticity differs by more than
         ``colour_edge`` (a step between two differently coloured bodies; the
         shading of one body changes brightness, not chromaticity) where the
         surface also folds inwards by ``weak_deg`` or steps by half the
         depth tolerance, or where one side has the support's colour (a
         shadow the sensor lifts off the table beside an object), or where
         both sides are vivid (chromaticity ``vivid`` from grey), differ by
         ``strong_colour_edge`` and keep their colour one pixel farther on
         (two bodies side by side, their tops level); printing in white,
         grey or black on one body, a can's rim between lid and label, stay
         joined;

       before that, object pixels lower than ``lifted_support`` that face up
       (normal within 30 degrees of the plane's, or unknown), have the support's
       colour and lie within 3 grid pixels of a hole are the support's (beside
       the holes of an occlusion a stereo sensor lifts the table's shadow, or
       the table between two objects, by a centimetre or two);

    3. the target is the connected component of the prompt pixel (the nearest
       object pixel within ``search_px``), or for a box the component with the
       most pixels in the box weighed by the square of the share of it inside
       the box, joined by every other component that lies ``box_inside``
       inside the box and touches it;
    4. parts of one object that a cue cut apart are joined again
       (:meth:`_merge_parts`: a cup's inside and floor, seen through its
       mouth, with its walls; a bottle's neck with the body it stands on);
       holes enclosed by the target are filled, but not where they show the
       support (a tape roll's core, a pair of scissors' finger loops).

    The mask is at full resolution: each valid pixel of a target block (and
    of the blocks around it) that stands above the band and lies within the
    depth tolerance of its block's point.  ``Segmentation.confidence`` is its
    :class:`SegmentationConfidence` (``score`` also in ``Segmentation.score``).  Errors as for
    :class:`PlaneClusterSegmenter` (outside the image, a hole or empty space,
    on the support with the measured height and band, too small, or
    background reaching past ``max_object_size``).
    """

    name = "region"

    def __init__(
        self,
        max_object_size: float = 0.35,
        depth_range=(0.1, 2.0),
        stride: int | None = None,
        search_px: int = 4,
        min_cluster_points: int = 10,
        max_slope_deg: float = 75.0,
        concave_deg: float = 25.0,
        colour_edge: float = 0.06,
        normal_px: int = 2,
        reach: int = 1,
        band_sigmas: float = 3.0,
        box_inside: float = 0.85,
        plane_threshold: float = 0.01,
        dark: float = 0.12,
        weak_deg: float = 10.0,
        weak_step: float = 0.5,
        lifted_support: float = 0.02,
        strong_colour_edge: float = 0.2,
        wide_concave_deg: float = 45.0,
        vivid: float = 0.08,
        open_share: float = 0.3,
        float_height: float = 0.025,
        rim_step: float = 0.01,
        contact_share: float = 0.3,
        seed: int = 0,
    ):
        self.strong_colour_edge = float(strong_colour_edge)
        self.wide_concave_deg = float(wide_concave_deg)
        self.vivid = float(vivid)
        self.open_share = float(open_share)
        self.float_height = float(float_height)
        self.rim_step = float(rim_step)
        self.contact_share = float(contact_share)
        self.dark = float(dark)
        self.lifted_support = float(lifted_support)
        self.weak_deg = float(weak_deg)
        self.weak_step = float(weak_step)
        self._cos_weak = math.cos(math.radians(self.weak_deg))
        self.max_object_size = float(max_object_size)
        self.depth_range = tuple(float(x) for x in depth_range)
        self.stride = stride
        self.search_px = int(search_px)
        self.min_cluster_points = int(min_cluster_points)
        self.max_slope_deg = float(max_slope_deg)
        self.concave_deg = float(concave_deg)
        self.colour_edge = float(colour_edge)
        self.normal_px = int(normal_px)
        self.reach = int(reach)
        self.band_sigmas = float(band_sigmas)
        self.box_inside = float(box_inside)
        self.plane_threshold = float(plane_threshold)
        self.seed = int(seed)

    @classmethod
    def from_params(cls, params: ExtractionParams, **kw) -> RegionGrowingSegmenter:
        return cls(
            depth_range=params.depth_range,
            band_sigmas=params.band_sigmas,
            plane_threshold=params.plane_threshold,
            **kw,
        )

    def _stride(self, frame: RGBDFrame) -> int:
        """The grid: ``stride``, or the one whose pixels are about 5 mm apart at 1 m."""
        if self.stride is not None:
            return max(1, int(self.stride))
        k = frame.intrinsics
        return max(1, int(round(0.005 * min(k.fx, k.fy))))

    # -- the steps ------------------------------------------------------------------------
    def _edges(self, P, obj, N, C, sigma_at, spacing, support_colour=None, rough=None):
        """The neighbour pairs of object pixels: ``(a, b, joined, step1)`` -- flat
        indices, whether no cue separates them, and whether they are 8-neighbours.
        ``support_colour`` (4,): the support's colour (see :meth:`components`); ``rough``
        (h, w) bool: normals from one side only, which cut a crease of ``wide_concave_deg``."""
        h, w = obj.shape
        tan_slope = math.tan(math.radians(self.max_slope_deg))
        cos_concave = math.cos(math.radians(self.concave_deg))
        cos_wide = math.cos(math.radians(self.wide_concave_deg))
        flat = np.flatnonzero(obj.reshape(-1))
        node = np.full((h, w), -1, dtype=np.int64)
        node.reshape(-1)[flat] = np.arange(flat.size)
        Pc, Nc, Cc = P.reshape(-1, 3)[flat], N.reshape(-1, 3)[flat], C.reshape(-1, 4)[flat]
        rough_c = None if rough is None else rough.reshape(-1)[flat]
        zc = Pc[:, 2]
        slack = 3.0 * math.sqrt(2.0) * sigma_at(zc)  # the noise of a difference, 3 sigma
        lateral = spacing * zc * math.sqrt(1.0 + tan_slope**2)
        lit = Cc[:, 3] >= self.dark
        grey = Cc[:, :3] - 1.0 / 3.0
        vivid = lit & (np.einsum("ij,ij->i", grey, grey) > self.vivid**2)
        like_support = np.zeros(flat.size, bool)
        if support_colour is not None:
            dcs = Cc[:, :3] - support_colour[:3]
            like_support = lit & (np.einsum("ij,ij->i", dcs, dcs) <= self.colour_edge**2)
        A, B, J, S1 = [], [], [], []
        for dy in range(self.reach + 1):
            for dx in range(-self.reach, self.reach + 1):
                if (dy == 0 and dx <= 0) or dy >= h or abs(dx) >= w:
                    continue
                x0, x1 = max(0, -dx), w - max(0, dx)
                a = node[: h - dy, x0:x1]
                b = node[dy:, x0 + dx : x1 + dx]
                both = (a >= 0) & (b >= 0)
                ia, ib = a[both], b[both]
                if ia.size == 0:
                    continue
                d = Pc[ia] - Pc[ib]
                dist = np.sqrt(np.einsum("ij,ij->i", d, d))
                step = math.hypot(dx, dy)
                allowed = 0.5 * (lateral[ia] + lateral[ib]) * step + 0.5 * (slack[ia] + slack[ib])
                ok = dist <= allowed
                na, nb = Nc[ia], Nc[ib]
                cosang = np.einsum("ij,ij->i", na, nb)
                with np.errstate(invalid="ignore"):
                    folds_in = np.einsum("ij,ij->i", na - nb, d) < 0
                    crease = cosang < cos_concave
                    if rough_c is not None:
                        crease &= ~(rough_c[ia] | rough_c[ib]) | (cosang < cos_wide)
                    ok &= ~(crease & folds_in)
                yy, xx = np.nonzero(both)
                xx = xx + x0
                if self.wide_concave_deg > 0:
                    # (a crease the normals' differences smooth over a few pixels, where a thin
                    # object meets its neighbour's side: the normals ``normal_px`` beyond each
                    # pixel of the pair, where the smoothing ends, fold inwards)
                    r = max(1, self.normal_px)
                    ya, xa = np.clip(yy - r * dy, 0, h - 1), np.clip(xx - r * dx, 0, w - 1)
                    yb = np.clip(yy + (r + 1) * dy, 0, h - 1)
                    xb = np.clip(xx + (r + 1) * dx, 0, w - 1)
                    n2a, n2b = N[ya, xa], N[yb, xb]
                    with np.errstate(invalid="ignore"):
                        wide = (np.einsum("ij,ij->i", n2a, n2b) < cos_wide) & (
                            np.einsum("ij,ij->i", n2a - n2b, P[ya, xa] - P[yb, xb]) < 0
                        )
                        ok &= ~(wide & (cosang < self._cos_weak) & folds_in)
                if self.colour_edge > 0:
                    dc = Cc[ia, :3] - Cc[ib, :3]
                    # (the hue of dark pixels is noise: no colour edge between two of them; printing
                    # on one body is a colour edge too: a colour edge separates only where the
                    # surface folds inwards or steps a little as well -- not at a can's rim)
                    with np.errstate(invalid="ignore"):
                        weak = ((cosang < self._cos_weak) & folds_in) | (
                            dist > self.weak_step * allowed
                        )
                    # (a step to the support's colour is the support: a shadow the sensor lifts off
                    # the table beside an object, the table seen between two objects)
                    weak |= like_support[ia] != like_support[ib]
                    # (and a step between two strong colours of different hue is two bodies
                    # wherever it is: two boxes side by side, their tops level; printing in
                    # white, grey or black on a coloured body stays joined)
                    # (each side's colour the same one pixel farther on: a step, not the
                    # mixed colours across a pen two pixels wide)
                    if self.strong_colour_edge > 0:
                        ya, xa = np.clip(yy - dy, 0, h - 1), np.clip(xx - dx, 0, w - 1)
                        yb, xb = np.clip(yy + 2 * dy, 0, h - 1), np.clip(xx + 2 * dx, 0, w - 1)
                        da = C[ya, xa, :3] - Cc[ia, :3]
                        db = C[yb, xb, :3] - Cc[ib, :3]
                        steady = (np.einsum("ij,ij->i", da, da) <= self.colour_edge**2) & (
                            np.einsum("ij,ij->i", db, db) <= self.colour_edge**2
                        )
                        weak |= (
                            vivid[ia]
                            & vivid[ib]
                            & (np.einsum("ij,ij->i", dc, dc) > self.strong_colour_edge**2)
                            & steady
                        )
                    ok &= ~(
                        (lit[ia] | lit[ib])
                        & weak
                        & (np.einsum("ij,ij->i", dc, dc) > self.colour_edge**2)
                    )
                A.append(flat[ia])
                B.append(flat[ib])
                J.append(ok)
                S1.append(np.full(ok.size, max(abs(dx), dy) == 1))
        if not A:
            z0 = np.zeros(0, np.int64)
            return z0, z0, np.zeros(0, bool), np.zeros(0, bool)
        return np.concatenate(A), np.concatenate(B), np.concatenate(J), np.concatenate(S1)

    def _label(self, obj, a, b, joined, step1):
        """Connected components robust to a leak: pixels with a separated
        8-neighbour are boundary; the interior's components are grown first
        and each boundary pixel then joins the component of a joined interior
        neighbour (or stays alone).  Returns (h, w) labels, -1 off objects."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        n = obj.size
        cut = ~joined & step1
        boundary = np.zeros(n, bool)
        boundary[a[cut]] = True
        boundary[b[cut]] = True
        interior = obj.reshape(-1) & ~boundary
        inner = joined & interior[a] & interior[b]
        graph = coo_matrix((np.ones(int(inner.sum()), np.int8), (a[inner], b[inner])), shape=(n, n))
        _, lab = connected_components(graph, directed=False)
        lab = np.where(interior, lab, -1)
        # boundary pixels: the label of a joined interior neighbour (the first found)
        bnd_a = joined & boundary[a] & interior[b]
        bnd_b = joined & boundary[b] & interior[a]
        out = lab.copy()
        out[a[bnd_a]] = lab[b[bnd_a]]
        out[b[bnd_b]] = lab[a[bnd_b]]
        # boundary pixels with no interior neighbour joined to them (thin parts: a pen, a
        # handle, all boundary) form components of their own through their joined edges
        lone = obj.reshape(-1) & (out < 0)
        among = joined & lone[a] & lone[b]
        graph = coo_matrix((np.ones(int(among.sum()), np.int8), (a[among], b[among])), shape=(n, n))
        _, lab2 = connected_components(graph, directed=False)
        out[lone] = n + lab2[lone]
        out = np.where(obj.reshape(-1), out, -1)
        valid = out >= 0
        _, dense = np.unique(out[valid], return_inverse=True)
        out[valid] = dense.reshape(-1)
        return out.reshape(obj.shape)

    def components(self, frame: RGBDFrame, center=None, plane=None, window=None):
        """The region-growing labels of a frame: ``(labels (h, w) int64, -1 off
        objects), the grid stride, the dense points (h, w, 3), the
        :class:`SupportBand` or None)``, the band measured near ``center``
        (a point in C; default the frame's median point).  ``window``
        ``(v0, v1, u0, u1)`` in grid pixels: grow regions there only (-1
        elsewhere)."""
        return self._components(frame, center, plane, window)[:4]

    def _components(self, frame: RGBDFrame, center=None, plane=None, window=None):
        """:meth:`components` and the grid's colour (h, w, 4) (:func:`_chroma`, NaN outside
        the window) and the sensor noise model ``sigma_at(z)``."""
        s = self._stride(frame)
        g = frame.grid(s, self.depth_range)
        P_all, valid_all = _dense(frame, s, self.depth_range)
        v0, v1, u0, u1 = window if window is not None else (0, P_all.shape[0], 0, P_all.shape[1])
        P, valid = P_all[v0:v1, u0:u1], valid_all[v0:v1, u0:u1]
        if plane is None:
            plane = frame.support_plane(self.plane_threshold, self.depth_range, seed=self.seed)
        if center is None:
            center = np.median(g.points, axis=0)
        band = support_band(
            g.points,
            plane,
            center,
            self.max_object_size,
            k=self.band_sigmas,
            threshold=self.plane_threshold,
        )
        obj = valid.copy()
        if band is not None:
            with np.errstate(invalid="ignore"):
                obj &= band.height(P) > band.band
        z_ref = float(center[2]) if band is not None else 1.0
        sigma_ref = band.noise if band is not None and band.noise > 0 else 0.002 * z_ref**2

        def sigma_at(z):
            return sigma_ref * (z / z_ref) ** 2

        k = frame.intrinsics
        spacing = s / math.sqrt(k.fx * k.fy)  # metres between grid neighbours per metre of depth
        N, rough = _normals_filled(np.where(obj[:, :, None], P, np.nan), max(1, self.normal_px))
        # (a rough normal only cuts where the pixel is no part of a thin thing: a pen's, a pair of
        # scissors' blades, whose one-sided normals are noise; 7 of its 8 neighbours on objects)
        from scipy import ndimage

        full = ndimage.convolve(obj.astype(np.int8), np.ones((3, 3), np.int8), mode="constant") >= 8
        N[rough & ~full] = np.nan
        C = _chroma(frame.rgb[v0 * s : v1 * s + 2, u0 * s : u1 * s + 2], s, obj.shape)
        support_colour = None
        if band is not None:
            with np.errstate(invalid="ignore"):
                H = band.height(P)
                on = valid & (np.abs(H) <= band.band)
            if np.count_nonzero(on) >= 50:
                support_colour = np.median(C[on], axis=0)
                # a low patch with the support's colour that faces up is the support, lifted off
                # it by the sensor (the shadow beside an object, the table between two)
                dcs = C[:, :, :3] - support_colour[:3]
                with np.errstate(invalid="ignore"):
                    flat = (
                        obj
                        & (H <= self.lifted_support)
                        & (C[:, :, 3] >= self.dark)
                        & (np.einsum("ijk,ijk->ij", dcs, dcs) <= self.colour_edge**2)
                        & ~(
                            np.abs(np.einsum("ijk,k->ij", N, band.plane.normal))
                            < math.cos(math.radians(30.0))
                        )
                    )
                # (only beside the holes a stereo sensor leaves at an occlusion, where it lifts
                # them: a low flat part of the support's colour elsewhere, a mallet's handle, is
                # an object's)
                from scipy import ndimage

                flat &= ndimage.binary_dilation(
                    ~valid, structure=np.ones((3, 3), bool), iterations=3
                )
                obj &= ~flat
        a, b, joined, step1 = self._edges(
            P, obj, N, C, sigma_at, spacing, support_colour, rough=rough & full
        )
        labels = np.full(valid_all.shape, -1, dtype=np.int64)
        labels[v0:v1, u0:u1] = self._label(obj, a, b, joined, step1)
        C_all = np.full(valid_all.shape + (4,), np.nan)
        C_all[v0:v1, u0:u1] = C
        return labels, s, P_all, band, C_all, sigma_at

    def _window(self, frame: RGBDFrame, s: int, prompt: Prompt, q=None):
        """(v0, v1, u0, u1) grid pixels: where the target can be.  Around a point whose
        3-D point is ``q``: ``max_object_size`` around it projected at its depth; around a
        box: the box grown by its own size (so that a neighbour reaching into it is
        seen whole) and at least 40 pixels each way."""
        H, W = frame.shape
        if prompt.kind == "point":
            u, v = prompt.point
            k = frame.intrinsics
            r = max(self.max_object_size * max(k.fx, k.fy) / max(float(q[2]), 0.05), 40.0)
            box = (u - r, v - r, u + r, v + r)
        else:
            u0, v0, u1, v1 = prompt.box
            gu, gv = max(u1 - u0, 40), max(v1 - v0, 40)
            box = (u0 - gu, v0 - gv, u1 + gu, v1 + gv)
        hs, ws = -(-H // s), -(-W // s)
        return (
            int(max(0, box[1] // s)),
            int(min(hs, box[3] // s + 2)),
            int(max(0, box[0] // s)),
            int(min(ws, box[2] // s + 2)),
        )

    def segment(self, frame: RGBDFrame, prompt: Prompt) -> Segmentation:
        from scipy import ndimage

        prompt, s, g, plane = _prepare(self, frame, prompt, "region-growing")
        if prompt.kind == "point":
            seed_row, q = _seed_pixel(frame, g, s, prompt, self.search_px, self.depth_range)
            center = q
        else:
            u0, v0, u1, v1 = prompt.box
            inbox = (
                (g.uv[:, 0] >= u0) & (g.uv[:, 0] <= u1) & (g.uv[:, 1] >= v0) & (g.uv[:, 1] <= v1)
            )
            center = (
                np.median(g.points[inbox], axis=0) if inbox.any() else np.median(g.points, axis=0)
            )
        labels, s, P, band, C, sigma_at = self._components(
            frame,
            center,
            plane,
            self._window(frame, s, prompt, q if prompt.kind == "point" else None),
        )
        what = f"prompt {prompt}"
        stats = {}  # the components' _PartStats, measured once
        if prompt.kind == "point":
            u, v = prompt.point
            if band is not None:
                hq = float(band.height(q))
                if hq <= band.band:
                    where = (
                        "lies on the support plane"
                        if hq >= -band.band
                        else "lies below the support plane"
                    )
                    raise SegmentationError(
                        f"prompt pixel ({u}, {v}) {where} ({1e3 * hq:+.1f} mm from it; its "
                        f"points scatter by {1e3 * band.noise:.1f} mm, so heights within "
                        f"{1e3 * band.band:.1f} mm are the support's), "
                        f"not on an object; put the prompt on the object"
                    )
            gv, gu = g.uv[seed_row, 1] // s, g.uv[seed_row, 0] // s
            target = labels[gv, gu]
            r = max(1, self.search_px // s)
            win = labels[max(0, gv - r) : gv + r + 1, max(0, gu - r) : gu + r + 1]
            counts = (
                np.bincount(labels[labels >= 0]) if (labels >= 0).any() else np.zeros(1, np.int64)
            )
            if target < 0 or counts[target] < self.min_cluster_points:
                cand = np.unique(win[win >= 0])
                if cand.size:
                    target = int(cand[np.argmax(counts[cand])])
            mine = labels == target if target >= 0 else np.zeros(labels.shape, bool)
            if target >= 0:
                mine = self._merge_parts(labels, mine, P, C, band, sigma_at, stats=stats)
            what = f"prompt pixel ({u}, {v})"
        else:
            u0, v0, u1, v1 = prompt.box
            h, w = labels.shape
            inbox = np.zeros(labels.shape, bool)
            inbox[-(-v0 // s) : v1 // s + 1, -(-u0 // s) : u1 // s + 1] = True
            lab_in = labels[inbox & (labels >= 0)]
            if lab_in.size < self.min_cluster_points:
                raise SegmentationError(
                    f"prompt box {prompt.box} holds {lab_in.size} valid depth pixels above "
                    f"the support plane (on a {s}-pixel grid); it is on the table, on holes or "
                    f"on empty space"
                )
            n_all = np.bincount(labels[labels >= 0])
            n_in = np.bincount(lab_in, minlength=n_all.size)
            frac = n_in / np.maximum(n_all, 1)
            # the component with the most pixels in the box, weighed by the share of it that is
            # inside (a neighbour that only crosses the box, a pen across a pair of scissors'
            # box, has many pixels in it but most of it outside)
            main = int(np.argmax(n_in * frac**2))
            mine = labels == main
            grown = ndimage.binary_dilation(mine, structure=np.ones((3, 3), bool), iterations=2)
            extra = np.flatnonzero((frac >= self.box_inside) & (n_all >= self.min_cluster_points))
            touching = np.unique(labels[grown & np.isin(labels, extra)])
            if touching.size:
                mine |= np.isin(labels, touching)
            mine = self._merge_parts(labels, mine, P, C, band, sigma_at, stats=stats)
            q = None
        q = _checked_object(
            P[mine],
            q,
            prompt,
            what,
            s,
            self.min_cluster_points,
            self.max_object_size,
            self.max_object_size,
        )
        # the other objects' grid blocks and the blocks beside them (a block's pixel samples the
        # block: its other pixels may be the neighbour's), which the target's pixels never take
        sizes = np.bincount(labels[labels >= 0])
        others = (labels >= 0) & ~mine
        others[others] = sizes[labels[others]] >= self.min_cluster_points
        others = ndimage.binary_dilation(others, structure=np.ones((3, 3), bool)) & ~mine
        mask = self._full_resolution(frame, mine, s, P, band, others=others)
        H, W = frame.shape
        claimed = np.repeat(np.repeat(others, s, axis=0), s, axis=1)[:H, :W] & ~mask
        confidence = self._confidence(
            labels,
            mine,
            P,
            C,
            band,
            sigma_at,
            (gv, gu) if prompt.kind == "point" else None,
            stats=stats,
        )
        return Segmentation(
            mask,
            prompt_point=np.asarray(q, float).copy(),
            plane=band.plane if band is not None else plane,
            score=confidence.score,
            backend=self.name,
            support=band,
            claimed=claimed,
            confidence=confidence,
        )

    def _confidence(
        self,
        labels,
        mine,
        P,
        C,
        band,
        sigma_at,
        seed_px=None,
        samples: int = 8,
        radius=3,
        stats=None,
    ):
        """The :class:`SegmentationConfidence` of the grid target ``mine`` among the
        components ``labels``; ``seed_px`` (row, column) the prompt's grid pixel, the
        other prompts ``radius`` and 2 ``radius`` grid pixels from it."""
        from scipy import ndimage
        from scipy.spatial import ConvexHull, QhullError

        ta, tb = _border_pairs(mine)
        if ta.shape[0]:
            outside = labels[tb[:, 0], tb[:, 1]] < 0
            with np.errstate(invalid="ignore"):
                step = np.linalg.norm(P[ta[:, 0], ta[:, 1]] - P[tb[:, 0], tb[:, 1]], axis=1) > 0.01
            boundary = float(np.mean(outside | step))
        else:
            boundary = 1.0  # the target fills the window
        vv, uu = np.nonzero(mine)
        solidity = 1.0
        if vv.size >= 3:
            try:
                hull = ConvexHull(np.stack((vv, uu), 1).astype(float))
                # (a hull of pixel centres misses half a pixel all round: its perimeter / 2 + 1;
                # the holes of a ring, a tape roll's core, count as its own)
                area = np.count_nonzero(ndimage.binary_fill_holes(mine))
                solidity = float(min(1.0, area / (hull.volume + hull.area / 2.0 + 1.0)))
            except QhullError:
                pass  # a line of pixels: as solid as it can be
        # prompts a few pixels from the prompt's (for a box: from the target's innermost
        # pixel), on whichever object is there: the regions under them, joined as the
        # target's were
        if seed_px is None:
            dt = ndimage.distance_transform_edt(np.pad(mine, 1))[1:-1, 1:-1]
            seed_px = np.unravel_index(int(np.argmax(dt)), mine.shape)
        cv, cu = seed_px
        ious, seen = [], {}
        for k in range(samples):
            a = 2.0 * math.pi * k / samples
            r = radius * (1 + k % 2)
            v, u = int(round(cv + r * math.sin(a))), int(round(cu + r * math.cos(a)))
            if not (0 <= v < mine.shape[0] and 0 <= u < mine.shape[1]) or labels[v, u] < 0:
                continue
            lb = int(labels[v, u])
            if lb not in seen:
                if mine[v, u]:
                    seen[lb] = 1.0
                else:
                    other = self._merge_parts(
                        labels, labels == lb, P, C, band, sigma_at, stats=stats
                    )
                    seen[lb] = np.count_nonzero(other & mine) / np.count_nonzero(other | mine)
            ious.append(seen[lb])
        stability = float(np.mean(ious)) if ious else 1.0
        # (the boundary's share did not separate good masks from bad on the development
        # scenes, seeds 0-29, ROC AUC 0.5: it is reported, not scored)
        return SegmentationConfidence(solidity * stability, boundary, solidity, stability)

    def _merge_parts(self, labels, mine, P, C, band, sigma_at, rounds: int = 4, stats=None):
        """The target ``mine`` joined by the neighbouring components that are parts of the
        same object although a cue separated them.  A neighbour of the target's colour
        (median chromaticity within ``colour_edge``, or too dark to tell) joins it when

        * one of the two is open towards the camera (a cup's inside, seen through its mouth:
          :func:`_open_share` of its points at least ``open_share``) and their tops are at
          one height (the rim), or
        * one of the two stands clear of the support (its lowest point ``float_height``
          above the band) and rests on the other: a share ``contact_share`` of the pixel
          pairs of their common border are within 1 cm in 3-D (a contact, not an
          occlusion) and at that one's bottom (a bottle's neck on its shoulder), or
        * one of the two is open and the other lies inside its hull, or in contact with
          it leaves their union open (a cup's floor and its inner wall).

        "At one height": within ``rim_step``.  Without a support band nothing is joined.
        ``stats``: a dict of the components' :class:`_PartStats` by label, filled as they
        are measured (shared between the calls on one frame's labels)."""
        if band is None:
            return mine
        from scipy import ndimage

        H = band.height(P)
        stats = {} if stats is None else stats  # (a part's do not change as the target grows)
        boxes = ndimage.find_objects(labels + 1)  # label lb's bounding box: boxes[lb]
        for _ in range(rounds):
            ta, tb = _border_pairs(mine)
            keep = labels[tb[:, 0], tb[:, 1]] >= 0
            ta, tb = ta[keep], tb[keep]
            if ta.shape[0] == 0:
                return mine
            nb = labels[tb[:, 0], tb[:, 1]]
            merged = False
            t_stats = _part_stats(P[mine], H[mine], C[mine], sigma_at)
            for lb in np.unique(nb):
                part = np.zeros(labels.shape, bool)
                part[boxes[lb]] = labels[boxes[lb]] == lb
                if np.count_nonzero(part) < 3:
                    continue
                if lb not in stats:
                    stats[lb] = _part_stats(P[part], H[part], C[part], sigma_at)
                b_stats = stats[lb]
                # (a part too dark to have a colour, a mug's inside in its own shadow, is not
                # told apart by colour)
                if (
                    t_stats.colour is not None
                    and b_stats.colour is not None
                    and np.linalg.norm(t_stats.colour - b_stats.colour) > self.colour_edge
                ):
                    continue
                on = nb == lb
                pa, pb = P[ta[on, 0], ta[on, 1]], P[tb[on, 0], tb[on, 1]]
                close = np.linalg.norm(pa - pb, axis=1) <= 0.01
                rim = (
                    abs(t_stats.top - b_stats.top) <= self.rim_step
                    and max(t_stats.open_share, b_stats.open_share) >= self.open_share
                )
                # (or one lies inside the other, which is open: a cup's floor inside its walls)
                for x, py in ((t_stats, P[part]), (b_stats, P[mine])):
                    if x.open_share >= self.open_share and x.hull is not None:
                        out = py @ x.hull[:, :3].T + x.hull[:, 3]
                        rim |= bool(np.mean(out.max(axis=1) <= 0.005) >= 0.8)
                rests = False
                contact = np.count_nonzero(close) >= 3 and np.mean(close) >= self.contact_share
                if (
                    contact
                    and not rim
                    and max(t_stats.open_share, b_stats.open_share) >= self.open_share
                ):
                    # (a part in contact with an open one that leaves their union open: the floor
                    # of a cup and its inner wall)
                    union = np.concatenate((P[mine], P[part]))
                    rim = _open_share(union, sigma_at)[0] >= self.open_share
                if contact:
                    for x, hx in (
                        (t_stats, H[ta[on, 0], ta[on, 1]]),
                        (b_stats, H[tb[on, 0], tb[on, 1]]),
                    ):
                        if x.bottom >= band.band + self.float_height and (
                            np.median(hx[close]) <= x.bottom + 0.02
                        ):
                            rests = True
                if rim or rests:
                    mine = mine | part
                    merged = True
            if not merged:
                break
        return mine

    def _full_resolution(self, frame, mine, s, P, band, others=None):
        """The target's pixels at full resolution: every valid pixel of a block
        next to a target block that stands above the band and lies within the
        depth tolerance of the nearest target block's point, and the holes the
        target encloses (no depth, or a print on the object) filled; never a
        pixel of a block of ``others`` (other objects' grid blocks)."""
        from scipy import ndimage

        H, W = frame.shape
        gv_, gu_ = np.nonzero(mine)
        g0, g1 = max(0, gv_.min() - 2), min(mine.shape[0], gv_.max() + 3)
        h0, h1 = max(0, gu_.min() - 2), min(mine.shape[1], gu_.max() + 3)
        sub = mine[g0:g1, h0:h1]
        grown = ndimage.binary_dilation(sub, structure=np.ones((3, 3), bool))
        _, (iv, iu) = ndimage.distance_transform_edt(~sub, return_indices=True)
        V0, V1, U0, U1 = g0 * s, min(H, g1 * s), h0 * s, min(W, h1 * s)
        vv, uu = np.mgrid[V0:V1, U0:U1]
        gv, gu = (
            np.minimum(vv // s - g0, sub.shape[0] - 1),
            np.minimum(uu // s - h0, sub.shape[1] - 1),
        )
        ref_z = P[iv[gv, gu] + g0, iu[gv, gu] + h0, 2]
        z = frame.depth[V0:V1, U0:U1].astype(np.float64)
        valid = frame.valid(self.depth_range)[V0:V1, U0:U1]
        # the depth tolerance of a block: its diagonal at the steepest slope, plus the noise
        k = frame.intrinsics
        tol = ref_z * (s * math.sqrt(2.0) / math.sqrt(k.fx * k.fy)) * math.tan(
            math.radians(self.max_slope_deg)
        ) + (
            3.0 * band.noise * (ref_z / max(float(np.nanmedian(P[mine][:, 2])), 1e-3)) ** 2
            if band
            else 0.005
        )
        mask_sub = grown[gv, gu] & valid & (np.abs(z - ref_z) <= tol)
        if others is not None:
            mask_sub &= ~others[g0:g1, h0:h1][gv, gu]
        if band is not None and mask_sub.any():
            sel_v, sel_u = np.nonzero(mask_sub)
            pts = frame.backproject(sel_u + U0, sel_v + V0)
            low = band.height(pts) <= band.band
            mask_sub[sel_v[low], sel_u[low]] = False
        filled = ndimage.binary_fill_holes(
            mask_sub | (ndimage.binary_fill_holes(sub)[gv, gu] & ~valid)
        )
        if others is not None:
            # (nor another object the target surrounds in the image: a can in a bowl)
            filled &= ~(others[g0:g1, h0:h1][gv, gu] & valid) | mask_sub
        if band is not None:
            # (but not where the hole shows the support: the table through a tape roll's core
            # or a pair of scissors' finger loops is not the object's)
            sel_v, sel_u = np.nonzero(filled & ~mask_sub & valid)
            if sel_v.size:
                pts = frame.backproject(sel_u + U0, sel_v + V0)
                low = band.height(pts) <= band.band
                filled[sel_v[low], sel_u[low]] = False
        mask = np.zeros(frame.shape, bool)
        mask[V0:V1, U0:U1] = filled
        return mask


SEGMENTERS["region"] = RegionGrowingSegmenter
