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
                  target: np.ndarray | None = None, title: str = "") -> None:
    """Draw on a matplotlib axis the camera image with the target points, the
    outline of the fitted ellipsoid, the two fingertips, the closing line and
    the approach direction projected into it."""
    ax.imshow(rgb)
    ax.set_axis_off()
    if title:
        ax.set_title(title, fontsize=9)
    T_CW = invert_transform(np.asarray(T_WC))

    def to_image(points_W):
        uv, z = project_points(transform_points(T_CW, np.atleast_2d(points_W)), K)
        return uv[z > 0]

    if target is not None and len(target):
        uv = to_image(target[:: max(1, len(target) // 3000)])
        ax.scatter(uv[:, 0], uv[:, 1], s=0.5, c="yellow", alpha=0.5, linewidths=0, label="target points")
    if grasp is None:
        return
    e = grasp.ellipsoid
    # the outline: the ellipsoid's silhouette is the hull of its projected surface
    uv = to_image(e.surface_points(2000))
    if len(uv) > 3:
        from scipy.spatial import ConvexHull

        hull = ConvexHull(uv)
        loop = np.append(hull.vertices, hull.vertices[0])
        ax.plot(uv[loop, 0], uv[loop, 1], "-", color="deepskyblue", lw=1.5, label="ellipsoid")
    tips = grasp.fingertip_positions()
    uv_t = to_image(tips)
    if len(uv_t) == 2:
        ax.plot(uv_t[:, 0], uv_t[:, 1], "-", color="red", lw=2, label="closing line")
        ax.plot(uv_t[:, 0], uv_t[:, 1], "o", color="red", ms=6, mfc="white", label="fingertips")
    start = grasp.position - 0.10 * grasp.approach
    uv_a = to_image(np.stack((start, grasp.position)))
    if len(uv_a) == 2:
        ax.annotate("", xy=uv_a[1], xytext=uv_a[0],
                    arrowprops=dict(arrowstyle="->", color="lime", lw=2))
        ax.plot([], [], "-", color="lime", label="approach")
    ax.legend(loc="lower left", fontsize=7, framealpha=0.7)
