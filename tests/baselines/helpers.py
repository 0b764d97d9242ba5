"""Scenes with known surface normals for the baseline tests."""

from __future__ import annotations

import numpy as np

from egrasp_drake.estimation.frames import rot_z
from egrasp_drake.estimation.synthetic import (
    box_surface,
    cylinder_surface,
    drop_hidden_by_support,
    plane_patch,
    resting_on_table,
)


def complete_scene(
    shape: str, yaw: float = 0.3, seed: int = 0, xy=(0.8, 0.1), n_table: int = 12000
):
    """A clean (noise-free) cloud of every face a support does not hide, of a box
    (0.12 x 0.06 x 0.05 m) or a standing can (d 67 mm, 101 mm), on a table.
    Returns (target points, their true outward normals, environment)."""
    rng = np.random.default_rng(seed)
    if shape == "box":
        surf = box_surface([0.12, 0.06, 0.05], 4000, rng)
    elif shape == "can":
        surf = cylinder_surface(0.0335, 0.101, 4000, rng)
    else:
        raise ValueError(shape)
    placed, _ = resting_on_table(surf, rot_z(yaw), xy)
    seen = drop_hidden_by_support(placed)
    table = plane_patch((xy[0], xy[1], 0.0), (0, 0, 1), 0.6, n_table, rng)
    footprint = np.ptp(seen.points[:, :2], axis=0).max() * 0.5
    table = table[np.linalg.norm(table[:, :2] - np.asarray(xy), axis=1) > footprint]
    return seen.points, seen.normals, table


def contact_normals(grasp, points: np.ndarray, normals: np.ndarray, band: float = 0.004):
    """Mean true normal of the target points the left and right pad touch first:
    points between the pads (in y and z of G), within ``band`` of the extreme
    x on each side.  Returns (n_left, n_right) in G, or None when a side is empty."""
    T = grasp.T_WG
    g = grasp.gripper
    q = (points - T[:3, 3]) @ T[:3, :3]
    nq = normals @ T[:3, :3]
    pad = (
        (np.abs(q[:, 1]) <= 0.5 * g.pad_width)
        & (np.abs(q[:, 2]) <= 0.5 * g.pad_length)
        & (np.abs(q[:, 0]) <= 0.5 * grasp.width)
    )
    if pad.sum() < 2:
        return None
    x = q[pad, 0]
    left = pad.copy()
    left[pad] = x <= x.min() + band
    right = pad.copy()
    right[pad] = x >= x.max() - band
    nl, nr = nq[left].mean(axis=0), nq[right].mean(axis=0)
    return nl / np.linalg.norm(nl), nr / np.linalg.norm(nr)


def hand_hits(grasp, environment: np.ndarray, opening: float | None = None) -> dict[str, int]:
    """Environment points inside each of the hand's boxes at ``opening`` (default the grasp's
    width)."""
    T = grasp.T_WG
    P_G = (environment - T[:3, 3]) @ T[:3, :3]
    boxes = grasp.gripper.collision_boxes(grasp.width if opening is None else opening, 0.0)
    return {b.name: int(b.contains(P_G).sum()) for b in boxes}


def tiny_dataset(
    scenes=(("can", 0), ("box", 1), ("apple", 2), ("can", 3), ("box", 4), ("apple", 5)),
    per_scene: int = 12,
    num_points: int = 64,
    seed: int = 0,
):
    """A small labelled set from synthetic scenes: antipodal candidates, labelled
    1 when the target between the pads is centred on the hand (|mean x_G| < 8 mm):
    a rule the points alone decide, so a working train loop must learn it."""
    from egrasp_drake.estimation.gripper import ROBOTIQ_2F85
    from egrasp_drake.methods.antipodal import AntipodalSampler
    from egrasp_drake.methods.pointnet import GraspDataset, candidate_features
    from tests.estimation.scenes import tabletop

    rng = np.random.default_rng(seed)
    sampler = AntipodalSampler(ROBOTIQ_2F85, num_samples=20)
    P, G, Y, meta = [], [], [], []
    for name, s in scenes:
        sc = tabletop(name, seed=s, sigma=0.002)
        cs = sampler.candidates(sc.target, sc.environment)
        idx = rng.choice(len(cs), size=min(per_scene, len(cs)), replace=False)
        pts, glob = candidate_features(cs, idx, None, num_points, seed=s)
        for k, i in enumerate(idx):
            T = cs.T_WG[i]
            q = (cs.target - T[:3, 3]) @ T[:3, :3]
            pad = (
                (np.abs(q[:, 1]) <= 0.5 * ROBOTIQ_2F85.pad_width)
                & (np.abs(q[:, 2]) <= 0.5 * ROBOTIQ_2F85.pad_length)
                & (np.abs(q[:, 0]) <= 0.5 * cs.width[i])
            )
            centred = pad.any() and abs(q[pad, 0].mean()) < 0.008
            P.append(pts[k])
            G.append(glob[k])
            Y.append(int(centred))
            meta.append(
                {
                    "object": name,
                    "seed": s,
                    "noise": 0.002,
                    "outcome": "synthetic",
                    "heuristic_score": float(cs.heuristic[i]),
                }
            )
    return GraspDataset(
        np.stack(P), np.stack(G), np.array(Y, dtype=np.int64), meta, {"synthetic": True}
    )
