"""Pictures of what the robot saw and planned: Meshcat drawings and an image
overlay (target, fitted ellipsoid, fingertips, closing line, approach)."""

from __future__ import annotations

import numpy as np

from ..estimation.camera import CameraIntrinsics, project_points
from ..estimation.ellipsoid import Ellipsoid
from ..estimation.frames import invert_transform, transform_points
from ..estimation.grasp import Grasp


def draw_perception(meshcat, target: np.ndarray, environment: np.ndarray | None, grasp: Grasp | None,
                    prefix: str = "perception") -> None:
    """Draw the target cloud (red), the environment cloud (grey), the fitted
    ellipsoid (translucent) and the grasp frame G (a triad: x red = closing,
    y green, z blue = approach) in Meshcat."""
    from pydrake.geometry import Cylinder, Ellipsoid as DrakeEllipsoid, Rgba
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
        cloud("environment_cloud", environment[:: max(1, len(environment) // 20000)], Rgba(0.6, 0.6, 0.6, 1.0), 0.002)
    if grasp is None:
        return
    e: Ellipsoid = grasp.ellipsoid
    meshcat.SetObject(f"{prefix}/ellipsoid", DrakeEllipsoid(*e.radii), Rgba(0.2, 0.5, 1.0, 0.35))
    meshcat.SetTransform(f"{prefix}/ellipsoid", e.X_WE)
    length, radius = 0.08, 0.003
    meshcat.SetTransform(f"{prefix}/grasp_frame", grasp.X_WG)
    for axis, rgba, R in (("x", Rgba(1, 0, 0, 1), RotationMatrix.MakeYRotation(np.pi / 2)),
                          ("y", Rgba(0, 1, 0, 1), RotationMatrix.MakeXRotation(-np.pi / 2)),
                          ("z", Rgba(0, 0, 1, 1), RotationMatrix())):
        path = f"{prefix}/grasp_frame/{axis}"
        meshcat.SetObject(path, Cylinder(radius, length), rgba)
        meshcat.SetTransform(path, RigidTransform(R, R.matrix()[:, 2] * length / 2))


def grasp_overlay(ax, rgb: np.ndarray, K: CameraIntrinsics, T_WC: np.ndarray, grasp: Grasp | None,
                  target: np.ndarray | None = None, title: str = "", mask: np.ndarray | None = None,
                  gripper=None, legend: bool = True) -> None:
    """Draw on a matplotlib axis the camera image with the target (its pixel
    ``mask`` as a translucent fill with an outline, and/or its points), the
    outline of the fitted ellipsoid, the two fingertips (the pads, drawn as
    short bars across the closing line when ``gripper`` is known), the closing
    line, the approach direction and the gripper's back (the housing centre)
    projected into it."""
    ax.imshow(rgb)
    ax.set_axis_off()
    if title:
        ax.set_title(title, fontsize=9)
    T_CW = invert_transform(np.asarray(T_WC))

    def to_image(points_W):
        uv, z = project_points(transform_points(T_CW, np.atleast_2d(points_W)), K)
        return uv[z > 0]

    if mask is not None and np.any(mask):
        m = np.asarray(mask, dtype=bool)
        fill = np.zeros(m.shape + (4,))
        fill[m] = (1.0, 0.85, 0.0, 0.45)
        ax.imshow(fill, interpolation="nearest")
        ax.contour(m.astype(float), levels=[0.5], colors="gold", linewidths=1.0)
        ax.plot([], [], "s", color="gold", alpha=0.6, label="target mask")
    elif target is not None and len(target):
        uv = to_image(target[:: max(1, len(target) // 3000)])
        ax.scatter(uv[:, 0], uv[:, 1], s=0.5, c="yellow", alpha=0.5, linewidths=0, label="target points")
    if grasp is None:
        if legend:
            ax.legend(loc="lower left", fontsize=7, framealpha=0.7)
        return
    e = grasp.ellipsoid
    # the outline: the ellipsoid's silhouette is the hull of its projected surface
    uv = to_image(e.surface_points(2000))
    if len(uv) > 3:
        from scipy.spatial import ConvexHull

        hull = ConvexHull(uv)
        loop = np.append(hull.vertices, hull.vertices[0])
        ax.plot(uv[loop, 0], uv[loop, 1], "-", color="deepskyblue", lw=1.5, label="ellipsoid")
    g = gripper if gripper is not None else getattr(grasp, "gripper", None)
    start = grasp.position - (0.10 if g is None else g.finger_length + 0.5 * g.housing[2]) * grasp.approach
    uv_a = to_image(np.stack((start, grasp.position)))
    if len(uv_a) == 2:
        ax.annotate("", xy=uv_a[1], xytext=uv_a[0],
                    arrowprops=dict(arrowstyle="-|>", color="lime", lw=2.5, mutation_scale=14))
        ax.plot([], [], "-", color="lime", lw=2.5, label="approach (from the hand)")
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
    if legend:
        ax.legend(loc="lower left", fontsize=7, framealpha=0.7)


def save_frame_overlay(path, frame_grasp, frame, title: str | None = None, dpi: int = 100) -> None:
    """Write a PNG of :func:`grasp_overlay` for an
    :class:`~egrasp_drake.estimation.rgbd.FrameGrasp` on its RGB-D frame, at
    the image's own resolution (with a one-line caption: width, approach)."""
    from matplotlib.figure import Figure  # no pyplot: no GUI backend, no global state

    h, w = frame.shape
    fig = Figure(figsize=(w / dpi, h / dpi + 0.3), dpi=dpi)
    ax = fig.add_axes([0, 0, 1, h / (h + 0.3 * dpi)])
    g = frame_grasp.grasp
    if title is None:
        cam = frame_grasp.T_WC[:3, 3]
        toward = float(g.approach @ (g.position - cam) / np.linalg.norm(g.position - cam))
        title = (f"{frame_grasp.segmentation.backend} mask, {frame_grasp.clouds.stats.get('target_points', 0)} "
                 f"target points; width {1e3 * g.width:.0f} mm; approach . view ray {toward:+.2f}")
    grasp_overlay(ax, frame.rgb, frame.intrinsics, frame_grasp.T_WC, g, target=frame_grasp.target, title=title,
                  mask=frame_grasp.clouds.target_mask)
    fig.savefig(str(path), dpi=dpi)
