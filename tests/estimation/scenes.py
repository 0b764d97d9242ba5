"""Tabletop scenes with known truth for the grasp tests."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from egrasp_drake.estimation.frames import make_transform, rot_x, rot_z, transform_points
from egrasp_drake.estimation.synthetic import (
    SurfaceSample,
    box_surface,
    curved_tube_surface,
    cylinder_surface,
    drop_hidden_by_support,
    ellipsoid_surface,
    plane_patch,
    resting_on_table,
)

CAMERA = np.array([0.35, 0.0, 0.6])


@dataclass
class Scene:
    target: np.ndarray
    environment: np.ndarray
    X_WO: np.ndarray  # object pose
    camera: np.ndarray
    support_normal: np.ndarray


OBJECTS = {
    # name: (surface maker, resting rotation, thinnest graspable width, long axis in the object
    # frame)
    "pen": (
        lambda rng: cylinder_surface(0.005, 0.14, 2500, rng),
        rot_x(np.pi / 2),
        0.010,
        np.array([0, 0, 1.0]),
    ),
    "can": (
        lambda rng: cylinder_surface(0.0335, 0.101, 3000, rng),
        np.eye(3),
        0.067,
        np.array([0, 0, 1.0]),
    ),
    "box": (
        lambda rng: box_surface([0.12, 0.06, 0.05], 3000, rng),
        np.eye(3),
        0.060,
        np.array([1.0, 0, 0]),
    ),
    "apple": (
        lambda rng: ellipsoid_surface([0.04, 0.04, 0.037], 3000, rng),
        np.eye(3),
        0.074,
        np.array([1.0, 0, 0]),
    ),
    "banana": (
        lambda rng: curved_tube_surface(0.018, 0.12, 1.4, 3000, rng),
        np.eye(3),
        0.036,
        np.array([0, 1.0, 0]),
    ),
}


def tabletop(
    name: str,
    seed: int = 0,
    sigma: float = 0.005,
    xy=(0.8, 0.1),
    yaw: float | None = None,
    wall: bool = False,
    incline_deg: float = 0.0,
    n_table: int = 15000,
) -> Scene:
    """One object resting on a table (optionally inclined about the world x axis
    through the object), seen by a camera; the target has Gaussian noise."""
    rng = np.random.default_rng(seed)
    make, R_rest, _, _ = OBJECTS[name]
    yaw = rng.uniform(0, 2 * np.pi) if yaw is None else yaw
    surf, X_WO = resting_on_table(make(rng), rot_z(yaw) @ R_rest, xy)
    seen = drop_hidden_by_support(surf).visible_from(CAMERA).points
    target = seen + rng.normal(scale=sigma, size=seen.shape) if sigma else seen
    env = [plane_patch((xy[0], xy[1], 0.0), (0, 0, 1), 0.6, n_table, rng)]
    if wall:
        env.append(plane_patch((xy[0], xy[1] + 0.07, 0.10), (0, 1, 0), 0.2, 4000, rng))
    env = np.concatenate(env)
    # drop the table points under the object: the camera cannot see them
    under = (
        np.linalg.norm(env[:, :2] - np.asarray(xy), axis=1)
        < 0.5 * np.ptp(surf.points[:, :2], axis=0).max()
    )
    env = env[~(under & (env[:, 2] < 1e-6))]
    normal = np.array([0.0, 0.0, 1.0])
    camera = CAMERA.copy()
    if incline_deg:
        pivot = np.array([xy[0], xy[1], 0.0])
        T = (
            make_transform(np.eye(3), pivot)
            @ make_transform(rot_x(np.radians(incline_deg)), np.zeros(3))
            @ make_transform(np.eye(3), -pivot)
        )
        target, env = transform_points(T, target), transform_points(T, env)
        camera = transform_points(T, camera[None])[0]
        X_WO = T @ X_WO
        normal = T[:3, :3] @ normal
    return Scene(target, env, X_WO, camera, normal)


BOTTLE = dict(body_radius=0.0325, body_height=0.16, neck_radius=0.012, neck_height=0.055)


def upright_bottle(seed: int = 0, sigma: float = 0.005, xy=(0.8, 0.1)) -> Scene:
    """A 500 ml bottle standing on the table (body and neck cylinders, BOTTLE's
    sizes), seen by CAMERA: the hand comes from above, tilted towards the base,
    and its pads reach only the neck."""
    rng = np.random.default_rng(seed)
    b = BOTTLE
    body = cylinder_surface(b["body_radius"], b["body_height"], 3000, rng)
    neck = cylinder_surface(b["neck_radius"], b["neck_height"], 600, rng)
    pts = np.vstack(
        [
            body.points + [0, 0, 0.5 * b["body_height"]],
            neck.points + [0, 0, b["body_height"] + 0.5 * b["neck_height"]],
        ]
    ) + [xy[0], xy[1], 0.0]
    seen = drop_hidden_by_support(
        SurfaceSample(pts, np.vstack([body.normals, neck.normals]))
    ).visible_from(CAMERA)
    target = seen.points + rng.normal(scale=sigma, size=seen.points.shape)
    env = plane_patch((xy[0], xy[1], 0.0), (0, 0, 1), 0.6, 15000, rng)
    env = env[np.linalg.norm(env[:, :2] - np.asarray(xy), axis=1) > b["body_radius"]]
    return Scene(
        target,
        env,
        make_transform(np.eye(3), np.array([xy[0], xy[1], 0.0])),
        CAMERA.copy(),
        np.array([0.0, 0.0, 1.0]),
    )


def hand_hits(grasp, environment: np.ndarray) -> dict[str, int]:
    """Environment points inside each of the hand's boxes (full cloud, exact boxes)."""
    T = grasp.T_WG
    P_G = (environment - T[:3, 3]) @ T[:3, :3]
    return {
        b.name: int(b.contains(P_G).sum()) for b in grasp.gripper.collision_boxes(grasp.width, 0.0)
    }


def hand_clearance_above(grasp, normal, offset: float = 0.0) -> float:
    """The lowest corner of the hand's finger and housing boxes above the plane
    ``normal . x = offset`` (m; negative: inside the support)."""
    centres, half = grasp.gripper.hand_boxes([grasp.width])
    signs = np.array(
        [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float
    )
    corners_G = (centres[0][:, None, :] + signs[None] * half[0][:, None, :]).reshape(-1, 3)
    corners_W = corners_G @ grasp.T_WG[:3, :3].T + grasp.T_WG[:3, 3]
    return float((corners_W @ np.asarray(normal, dtype=float)).min() - offset)
