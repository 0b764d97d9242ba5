"""Target segmentation on RGB-D frames: the :class:`Segmenter` interface and
the segmenters that need no learned weights.

A segmenter turns a :class:`Prompt` (a pixel on the target, a box around it,
or nothing) on an :class:`~egrasp_drake.estimation.rgbd.RGBDFrame` into a
:class:`Segmentation`: an (H, W) bool mask on the colour image, the 3-D point
of the prompt in C when it knows one, and the support plane when it found
one.  The pipeline in :mod:`~egrasp_drake.estimation.rgbd` then applies the
mask to the depth and clusters it, whatever segmenter made it.

* :class:`PlaneClusterSegmenter` (``"plane"``, the default): RANSAC removal
  of the support plane, Euclidean clustering of what stands on it near the
  prompt, and the cluster under the prompt pixel (or the largest one inside
  the prompt box).
* :class:`MaskSegmenter` (``"mask"``): a mask given by the caller, as an array
  or a PNG (nonzero = target), for users with a segmenter of their own.
* ``"mobilesam"``: :class:`egrasp_drake.learning.mobilesam.MobileSAMSegmenter`
  (torch, the ``learning`` extra), which needs a local checkpoint.

Layer 1: no pydrake, no torch at import time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .cloud import SupportPlane
from .errors import PointCloudError
from .rgbd import ExtractionParams, RGBDFrame, _as_mask, _block_upsample

__all__ = ["SegmentationError", "Prompt", "as_prompt", "Segmentation", "Segmenter", "PlaneClusterSegmenter",
           "MaskSegmenter", "load_mask_png", "make_segmenter", "SEGMENTERS"]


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
    None, ``score`` (the backend's confidence, 1.0 when it has none) and
    ``backend`` (the segmenter's name)."""

    mask: np.ndarray
    prompt_point: np.ndarray | None = None
    plane: SupportPlane | None = None
    score: float = 1.0
    backend: str = ""


class Segmenter:
    """Interface: ``segment(frame, prompt) -> Segmentation``.

    ``frame`` an :class:`RGBDFrame`, ``prompt`` a :class:`Prompt`.  Raise
    :class:`SegmentationError` (a ``ValueError``) naming the prompt and the
    problem when there is no target.  ``name`` identifies the backend."""

    name = "segmenter"

    def segment(self, frame: RGBDFrame, prompt: Prompt) -> Segmentation:  # pragma: no cover - interface
        raise NotImplementedError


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

    def __init__(self, cluster_eps: float = 0.01, plane_threshold: float = 0.01, min_cluster_points: int = 20,
                 max_object_size: float = 0.35, depth_range=(0.1, 2.0), stride: int | None = None,
                 search_px: int = 4, seed: int = 0):
        self.cluster_eps = float(cluster_eps)
        self.plane_threshold = float(plane_threshold)
        self.min_cluster_points = int(min_cluster_points)
        self.max_object_size = float(max_object_size)
        self.depth_range = tuple(float(x) for x in depth_range)
        self.stride = stride
        self.search_px = int(search_px)
        self.seed = int(seed)

    @classmethod
    def from_params(cls, params: ExtractionParams, **kw) -> "PlaneClusterSegmenter":
        return cls(cluster_eps=params.cluster_eps, plane_threshold=params.plane_threshold,
                   min_cluster_points=params.min_cluster_points, depth_range=params.depth_range, **kw)

    def _stride(self, frame: RGBDFrame) -> int:
        if self.stride is not None:
            return max(1, int(self.stride))
        # ~320 columns: 3 mm between points at 1 m, well inside cluster_eps
        return max(1, int(round(frame.size[0] / 320)))

    def segment(self, frame: RGBDFrame, prompt: Prompt) -> Segmentation:
        prompt = as_prompt(prompt)
        if prompt.kind == "none":
            raise SegmentationError("the plane-and-cluster segmenter needs a prompt pixel or box on the target")
        prompt.check(frame)
        s = self._stride(frame)
        g = frame.grid(s, self.depth_range)
        if g.points.shape[0] == 0:
            raise SegmentationError(f"{frame.source}: no pixel has a valid depth in "
                                    f"[{self.depth_range[0]:g}, {self.depth_range[1]:g}] m")
        plane = frame.support_plane(self.plane_threshold, self.depth_range, seed=self.seed)
        near, far = self.depth_range
        if prompt.kind == "point":
            u, v = prompt.point
            r = max(0, self.search_px // s)
            gv, gu = v // s, u // s
            win = g.index[max(0, gv - r): gv + r + 1, max(0, gu - r): gu + r + 1]
            rows = win[win >= 0]
            if rows.size == 0:
                raw = float(frame.depth[v, u])
                what = (f"its depth {raw:.3f} m is outside [{near:g}, {far:g}] m (empty space or background)"
                        if raw > 0 else "the sensor gave no return there (a hole, or empty space)")
                raise SegmentationError(f"prompt pixel ({u}, {v}) has no valid depth within {self.search_px} px: "
                                        f"{what}; put the prompt on the object")
            d2 = (g.uv[rows, 0] - u) ** 2 + (g.uv[rows, 1] - v) ** 2
            seed_row = int(rows[np.argmin(d2)])
            q = g.points[seed_row]
            if plane is not None:
                h = float(q @ plane.normal + plane.offset)
                if h <= self.plane_threshold:
                    where = "lies on the support plane" if h >= -self.plane_threshold else "lies below the support plane"
                    raise SegmentationError(f"prompt pixel ({u}, {v}) {where} ({1e3 * h:+.1f} mm from it), "
                                            f"not on an object; put the prompt on the object")
            plane = self._local_plane(g, plane, q)
            pts, rows_sel = self._candidates(g, plane, center=q)
            labels = grid_clusters(g, rows_sel, self.cluster_eps)
            mine = labels == labels[np.flatnonzero(rows_sel == seed_row)[0]]
            what = f"prompt pixel ({u}, {v})"
        else:
            u0, v0, u1, v1 = prompt.box
            inbox = (g.uv[:, 0] >= u0) & (g.uv[:, 0] <= u1) & (g.uv[:, 1] >= v0) & (g.uv[:, 1] <= v1)
            if plane is not None and inbox.any():
                plane = self._local_plane(g, plane, np.median(g.points[inbox], axis=0))
                inbox &= g.points @ plane.normal + plane.offset > self.plane_threshold
            if plane is not None:
                inbox &= g.points @ plane.normal + plane.offset > self.plane_threshold
            rows_in = np.flatnonzero(inbox)
            if rows_in.size < self.min_cluster_points:
                raise SegmentationError(f"prompt box {prompt.box} holds {rows_in.size} valid depth pixels above "
                                        f"the support plane (on a {s}-pixel grid); it is on the table, on holes or "
                                        f"on empty space")
            pts, rows_sel = g.points[rows_in], rows_in
            labels = grid_clusters(g, rows_sel, self.cluster_eps)
            mine = labels == np.argmax(np.bincount(labels))  # the largest cluster inside the box
            q = None
            what = f"prompt box {prompt.box}"
        count = int(np.count_nonzero(mine))
        if count < self.min_cluster_points:
            raise SegmentationError(f"the object under the {what} has {count} points on a {s}-pixel grid; at least "
                                    f"{self.min_cluster_points} are needed (noise, or a very thin object)")
        obj = pts[mine]
        if q is None:
            c = obj.mean(axis=0)
            q = obj[np.argmin(np.einsum("ij,ij->i", obj - c, obj - c))]
        extent = float(np.sqrt(np.einsum("ij,ij->i", obj - q, obj - q).max()))
        if prompt.kind == "point" and extent > self.max_object_size - 2 * self.cluster_eps:
            raise SegmentationError(f"the surface under the {what} reaches more than {self.max_object_size:g} m from "
                                    f"it: background (a wall, the floor), not an object a gripper can take")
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
        near = np.einsum("ij,ij->i", diff, diff) <= self.max_object_size ** 2
        pts = g.points[near]
        on = np.abs(pts @ plane.normal + plane.offset) <= 2.0 * self.plane_threshold
        if np.count_nonzero(on) < 50:
            return plane
        sel = pts[on][:: max(1, int(np.count_nonzero(on)) // 3000)]
        c = sel.mean(axis=0)
        _, sv, vt = np.linalg.svd(sel - c, full_matrices=False)
        if sv[1] < 1e-6:
            return plane
        n = vt[-1] if vt[-1] @ plane.normal >= 0 else -vt[-1]
        return SupportPlane(n, float(-n @ c), on)

    def _candidates(self, g, plane, center):
        """Grid points above the plane within max_object_size of ``center``, and their rows."""
        diff = g.points - center
        near = np.einsum("ij,ij->i", diff, diff) <= self.max_object_size ** 2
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
            b = node[dy:, x0 + dx: x1 + dx]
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
        m = _as_mask(self.mask, frame, name=f"mask {self.source!r}" if self.source != "mask array" else "mask")
        point = None
        if prompt.kind == "point":
            prompt.check(frame)
            u, v = prompt.point
            if frame.depth[v, u] > 0:
                point = frame.backproject(np.array([u]), np.array([v]))[0]
        return Segmentation(m, prompt_point=point, backend=self.name)


def _mobilesam(checkpoint=None, **kw):
    from ..learning.mobilesam import MobileSAMSegmenter

    if checkpoint is None:
        raise SegmentationError("the mobilesam segmenter needs a local checkpoint path (mobile_sam.pt)")
    return MobileSAMSegmenter(checkpoint, **kw)


SEGMENTERS = {"plane": PlaneClusterSegmenter, "mask": MaskSegmenter, "mobilesam": _mobilesam}


def make_segmenter(name: str = "plane", **kwargs) -> Segmenter:
    """A segmenter by name: ``plane`` (default), ``mask`` (``mask=``) or
    ``mobilesam`` (``checkpoint=``; needs torch)."""
    if name not in SEGMENTERS:
        raise SegmentationError(f"unknown segmenter {name!r}; choose one of {sorted(SEGMENTERS)}")
    return SEGMENTERS[name](**kwargs)
