"""Pictures of what the robot saw and planned: Meshcat drawings and an image
overlay (target, fitted ellipsoid, fingertips, closing line, approach), and
the demo's two-panel figure (the whole view, and the target enlarged)."""

from __future__ import annotations

import textwrap

import numpy as np

from egrasp_drake.estimation.camera import CameraIntrinsics, project_points
from egrasp_drake.estimation.ellipsoid import Ellipsoid
from egrasp_drake.estimation.frames import invert_transform, transform_points
from egrasp_drake.estimation.grasp_types import Grasp


def draw_perception(
    meshcat,
    target: np.ndarray,
    environment: np.ndarray | None,
    grasp: Grasp | None,
    prefix: str = "perception",
) -> None:
    """Draw the target cloud (red), the environment cloud (grey), the fitted
    ellipsoid (translucent) and the grasp frame G (a triad: x red = closing,
    y green, z blue = approach) in Meshcat."""
    from pydrake.geometry import Cylinder, Rgba
    from pydrake.geometry import Ellipsoid as DrakeEllipsoid
    from pydrake.math import RigidTransform, RotationMatrix
    from pydrake.perception import PointCloud

    def cloud(name, pts, rgba, size):
        pts = np.asarray(pts, dtype=np.float32)
        pc = PointCloud(pts.shape[0])
        if pts.shape[0]:
            pc.mutable_xyzs()[:] = pts.T
        meshcat.SetObject(f"{prefix}/{name}", pc, point_size=size, rgba=rgba)

    cloud("target_cloud", target, Rgba(0.9, 0.1, 0.1, 1.0), 0.004)
    if environment is not None:
        cloud(
            "environment_cloud",
            environment[:: max(1, len(environment) // 20000)],
            Rgba(0.6, 0.6, 0.6, 1.0),
            0.002,
        )
    if grasp is None:
        return
    e: Ellipsoid = grasp.ellipsoid
    meshcat.SetObject(f"{prefix}/ellipsoid", DrakeEllipsoid(*e.radii), Rgba(0.2, 0.5, 1.0, 0.35))
    meshcat.SetTransform(f"{prefix}/ellipsoid", e.X_WE)
    length, radius = 0.08, 0.003
    meshcat.SetTransform(f"{prefix}/grasp_frame", grasp.X_WG)
    for axis, rgba, R in (
        ("x", Rgba(1, 0, 0, 1), RotationMatrix.MakeYRotation(np.pi / 2)),
        ("y", Rgba(0, 1, 0, 1), RotationMatrix.MakeXRotation(-np.pi / 2)),
        ("z", Rgba(0, 0, 1, 1), RotationMatrix()),
    ):
        path = f"{prefix}/grasp_frame/{axis}"
        meshcat.SetObject(path, Cylinder(radius, length), rgba)
        meshcat.SetTransform(path, RigidTransform(R, R.matrix()[:, 2] * length / 2))


#: legend entry of the pixels closer than the depth camera's range (the wrist camera's view of its
#: own gripper)
NEAR_LABEL = "too near for depth: the gripper's own finger"


def grasp_overlay(
    ax,
    rgb: np.ndarray,
    K: CameraIntrinsics,
    T_WC: np.ndarray,
    grasp: Grasp | None,
    target: np.ndarray | None = None,
    title: str = "",
    mask: np.ndarray | None = None,
    gripper=None,
    legend: bool = True,
    near_mask: np.ndarray | None = None,
) -> np.ndarray:
    """Draw on a matplotlib axis the camera image with the target (its pixel
    ``mask`` as a translucent fill with an outline, and/or its points), the
    outline of the fitted ellipsoid, the two fingertips (the pads, drawn as
    short bars across the closing line when ``gripper`` is known), the closing
    line, the approach direction and the gripper's back (the housing centre)
    projected into it.  ``near_mask`` (pixels closer than the depth camera's
    range: on a wrist camera, its own gripper) is hatched and named.

    Returns the (K, 2) pixels of what was drawn about the target (its points
    or mask, the outline, the fingertips, the approach), for
    :func:`zoom_window`."""
    ax.imshow(rgb)
    ax.set_axis_off()
    if title:
        ax.set_title(title, fontsize=9)
    T_CW = invert_transform(np.asarray(T_WC))
    drawn = [np.zeros((0, 2))]

    def to_image(points_W):
        uv, z = project_points(transform_points(T_CW, np.atleast_2d(points_W)), K)
        return uv[z > 0]

    if near_mask is not None and np.any(near_mask):
        _hatch(ax, np.asarray(near_mask, dtype=bool))
    if mask is not None and np.any(mask):
        m = np.asarray(mask, dtype=bool)
        fill = np.zeros(m.shape + (4,))
        fill[m] = (1.0, 0.85, 0.0, 0.45)
        ax.imshow(fill, interpolation="nearest")
        ax.contour(m.astype(float), levels=[0.5], colors="gold", linewidths=1.0)
        ax.plot([], [], "s", color="gold", alpha=0.6, label="target mask")
        drawn.append(np.argwhere(m)[:, ::-1].astype(float))
    elif target is not None and len(target):
        uv = to_image(target[:: max(1, len(target) // 3000)])
        ax.scatter(uv[:, 0], uv[:, 1], s=0.5, c="yellow", alpha=0.5, linewidths=0)
        # the legend's marker: the dots themselves are too small to show in it
        ax.plot([], [], "o", color="yellow", mec="goldenrod", ms=5, label="target points")
        drawn.append(uv)
    if grasp is not None:
        drawn += _draw_grasp(
            ax, grasp, gripper if gripper is not None else getattr(grasp, "gripper", None), to_image
        )
    if legend:
        ax.legend(loc="lower left", fontsize=7, framealpha=0.8)
    return np.concatenate(drawn)


def _hatch(ax, near: np.ndarray) -> None:
    """Grey hatching over the ``near`` pixels, outlined, with a legend entry."""
    fill = np.zeros(near.shape + (4,))
    fill[near] = (0.55, 0.55, 0.55, 0.55)
    ax.imshow(fill, interpolation="nearest")
    ax.contourf(near.astype(float), levels=[0.5, 1.5], colors="none", hatches=["//"])
    ax.contour(near.astype(float), levels=[0.5], colors="white", linewidths=0.8)
    ax.fill(
        [], [], facecolor=(0.55, 0.55, 0.55, 0.55), edgecolor="white", hatch="//", label=NEAR_LABEL
    )


def _draw_grasp(ax, grasp: Grasp, g, to_image) -> list[np.ndarray]:
    """The ellipsoid's outline, the approach arrow, the closing line and the
    pads; returns the pixels drawn."""
    drawn = []
    # the outline: the ellipsoid's silhouette is the hull of its projected surface
    uv = to_image(grasp.ellipsoid.surface_points(2000))
    if len(uv) > 3:
        from scipy.spatial import ConvexHull

        hull = ConvexHull(uv)
        loop = np.append(hull.vertices, hull.vertices[0])
        ax.plot(uv[loop, 0], uv[loop, 1], "-", color="deepskyblue", lw=1.5, label="ellipsoid")
        drawn.append(uv[hull.vertices])
    start = (
        grasp.position
        - (0.10 if g is None else g.finger_length + 0.5 * g.housing[2]) * grasp.approach
    )
    uv_a = to_image(np.stack((start, grasp.position)))
    if len(uv_a) == 2:
        ax.annotate(
            "",
            xy=uv_a[1],
            xytext=uv_a[0],
            arrowprops=dict(arrowstyle="-|>", color="lime", lw=2.5, mutation_scale=14),
        )
        ax.plot([], [], "-", color="lime", lw=2.5, label="approach (from the hand)")
        drawn.append(uv_a)
    tips = grasp.fingertip_positions()
    uv_t = to_image(tips)
    if len(uv_t) == 2:
        ax.plot(uv_t[:, 0], uv_t[:, 1], "-", color="red", lw=2, label="closing line")
        if g is not None:  # each pad as a bar along y_G, pad_width long
            y = np.cross(grasp.approach, grasp.closing) * 0.5 * g.pad_width
            for tip in tips:
                uv_p = to_image(np.stack((tip - y, tip + y)))
                if len(uv_p) == 2:
                    ax.plot(uv_p[:, 0], uv_p[:, 1], "-", color="red", lw=4, solid_capstyle="butt")
        ax.plot(uv_t[:, 0], uv_t[:, 1], "o", color="red", ms=6, mfc="white", label="fingertips")
        drawn.append(uv_t)
    return drawn


def zoom_window(
    uv: np.ndarray, shape: tuple[int, int], margin: float = 0.15, min_size: float = 60.0
) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1): a window of the image's aspect ratio around the pixels
    ``uv`` with ``margin`` (a fraction of their extent) on each side, at
    least ``min_size`` pixels high, kept inside the image (``shape`` (H, W));
    the whole image when there is nothing to frame."""
    h, w = shape[:2]
    uv = np.asarray(uv, dtype=float).reshape(-1, 2)
    uv = uv[np.all(np.isfinite(uv), axis=1)]
    uv = uv[(uv[:, 0] > -w) & (uv[:, 0] < 2 * w) & (uv[:, 1] > -h) & (uv[:, 1] < 2 * h)]
    if len(uv) == 0:
        return (-0.5, w - 0.5, h - 0.5, -0.5)
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    centre, size = 0.5 * (lo + hi), (hi - lo) * (1 + 2 * margin)
    height = min(float(h), max(min_size, size[1], size[0] * h / w))
    width = height * w / h
    cx = float(np.clip(centre[0], width / 2 - 0.5, w - 0.5 - width / 2))
    cy = float(np.clip(centre[1], height / 2 - 0.5, h - 0.5 - height / 2))
    return (cx - width / 2, cx + width / 2, cy + height / 2, cy - height / 2)  # y down, as imshow


def wrapped(text: str, width_px: float, fontsize: float) -> str:
    """``text`` broken into lines that fit ``width_px`` pixels at ``fontsize``
    points (100 dpi; a character is about 0.6 of the font size wide)."""
    chars = max(20, int(width_px / (0.6 * fontsize * 100 / 72)))
    return textwrap.fill(text, chars)


def demo_figure(
    rgb: np.ndarray,
    K: CameraIntrinsics,
    T_WC: np.ndarray,
    grasp: Grasp | None,
    target: np.ndarray | None,
    title: str = "",
    near_mask: np.ndarray | None = None,
    gripper=None,
    dpi: int = 100,
    view: str = "the wrist camera's view",
):
    """The demo's ``grasp.png``: on the left the whole camera view (titled ``view``; the
    drawings, the enlarged window outlined), on the right the target enlarged
    with the drawings and their legend; ``title`` wrapped to the figure's
    width above both.  Returns the matplotlib Figure (no pyplot state)."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    h, w = rgb.shape[:2]
    lines = wrapped(title, 2 * w, 10).count("\n") + 1 if title else 0
    top = (0.25 + 0.18 * lines) * dpi
    fig = Figure(figsize=(2 * w / dpi, (h + top) / dpi), dpi=dpi)
    frac = h / (h + top)
    whole = fig.add_axes([0.0, 0.0, 0.5, frac])
    near = fig.add_axes([0.5, 0.0, 0.5, frac])
    grasp_overlay(
        whole, rgb, K, T_WC, grasp, target, near_mask=near_mask, gripper=gripper, legend=False
    )
    whole.set_title(view, fontsize=9)
    uv = grasp_overlay(near, rgb, K, T_WC, grasp, target, near_mask=near_mask, gripper=gripper)
    x0, x1, y0, y1 = zoom_window(uv, (h, w))
    near.set_xlim(x0, x1)
    near.set_ylim(y0, y1)
    near.set_title(f"the target, enlarged {w / (x1 - x0):.1f}x", fontsize=9)
    whole.add_patch(Rectangle((x0, y1), x1 - x0, y0 - y1, fill=False, ec="white", lw=1.2, ls="--"))
    if title:
        fig.suptitle(
            wrapped(title, 2 * w, 10), fontsize=10, y=1.0 - 0.08 * dpi / (h + top), va="top"
        )
    return fig


def save_frame_overlay(path, frame_grasp, frame, title: str | None = None, dpi: int = 100) -> None:
    """Write a PNG of :func:`grasp_overlay` for an
    :class:`~egrasp_drake.estimation.pipeline.FrameGrasp` on its RGB-D frame, at
    the image's own resolution (with a one-line caption: width, approach)."""
    from matplotlib.figure import Figure  # no pyplot: no GUI backend, no global state

    h, w = frame.shape
    g = frame_grasp.grasp
    if title is None:
        cam = frame_grasp.T_WC[:3, 3]
        toward = float(g.approach @ (g.position - cam) / np.linalg.norm(g.position - cam))
        title = (
            f"{frame_grasp.segmentation.backend} mask, "
            f"{frame_grasp.clouds.stats.get('target_points', 0)} target points; width "
            f"{1e3 * g.width:.0f} mm; approach . view ray {toward:+.2f}"
        )
    title = wrapped(title, w, 9)
    top = (0.1 + 0.17 * (title.count("\n") + 1)) * dpi
    fig = Figure(figsize=(w / dpi, (h + top) / dpi), dpi=dpi)
    ax = fig.add_axes([0, 0, 1, h / (h + top)])
    grasp_overlay(
        ax,
        frame.rgb,
        frame.intrinsics,
        frame_grasp.T_WC,
        g,
        target=frame_grasp.target,
        title=title,
        mask=frame_grasp.clouds.target_mask,
    )
    fig.savefig(str(path), dpi=dpi)
