#!/usr/bin/env python
"""Generate the bundled example clouds in ``egrasp_drake/data/`` (deterministic).

Scene (world W = arm base B at the origin, z up, table top at z = 0): four
objects about 0.85 m from the base, a small clutter block, and a depth camera
at ``CAMERA`` looking down at them.  For each object:

* its surface is sampled uniformly by area (``egrasp_drake.estimation.synthetic``),
  posed resting on the table, the support face removed, the points whose
  normal faces away from the camera removed (self-occlusion), and the points
  hidden behind another solid of the scene removed (a ray test);
* 5 mm Gaussian noise is added per coordinate (the paper's noise model);
* the result is saved as ``<name>_target.npy`` (float32, (N, 3), N <= 3000).

The environment (everything but the targets, shared by all examples) is the
visible table patch around the objects plus the visible faces of the clutter
block, with the same noise, saved as ``table_environment.npy``.  Table points
under or in the camera shadow of any solid are removed.

``examples.json`` records, for each example, the shape and its true size, the
pose X_WO (4x4) and centre, the noise, the seed, the camera and the file, so
tests and users can compare an estimate with the truth.

Usage::

    python scripts/make_example_clouds.py            # writes egrasp_drake/data/
    python scripts/make_example_clouds.py --out DIR  # anywhere else

Re-running reproduces the files byte for byte.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from egrasp_drake.estimation.frames import rot_x, rot_z
from egrasp_drake.estimation.synthetic import (
    SurfaceSample,
    box_surface,
    cylinder_surface,
    drop_hidden_by_support,
    ellipsoid_surface,
    plane_patch,
    resting_on_table,
)

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "egrasp_drake" / "data"

CAMERA = (0.35, 0.0, 0.6)
NOISE_SIGMA = 0.005
MAX_TARGET_POINTS = 3000
TABLE_Z = 0.0

# name, shape, size, rotation (yaw about z in degrees, applied after the
# body-frame rotation), table position (x, y), surface samples, seed.
#   cylinder size: (radius, length), axis along the body z axis
#   box size:      (x, y, z) edge lengths
#   ellipsoid size: semi-axes (x, y, z)
OBJECTS = [
    dict(
        name="can",
        shape="cylinder",
        size=(0.0335, 0.101),
        lying=False,
        yaw_deg=0.0,
        xy=(0.85, 0.0),
        n_surface=4200,
        seed=101,
    ),
    dict(
        name="pen",
        shape="cylinder",
        size=(0.005, 0.14),
        lying=True,
        yaw_deg=60.0,
        xy=(0.82, 0.20),
        n_surface=2400,
        seed=102,
    ),
    dict(
        name="box",
        shape="box",
        size=(0.12, 0.06, 0.05),
        lying=False,
        yaw_deg=-25.0,
        xy=(0.82, -0.21),
        n_surface=4600,
        seed=103,
    ),
    dict(
        name="apple",
        shape="ellipsoid",
        size=(0.04, 0.04, 0.037),
        lying=False,
        yaw_deg=0.0,
        xy=(0.72, 0.42),
        n_surface=4400,
        seed=104,
    ),
]

CLUTTER = dict(
    name="clutter_block",
    shape="box",
    size=(0.05, 0.05, 0.08),
    lying=False,
    yaw_deg=15.0,
    xy=(0.96, 0.10),
    n_surface=1800,
    seed=201,
)

TABLE = dict(center=(0.80, 0.08), size=0.75, n=14000, seed=301)
NOISE_SEED = 401


# -- geometry --------------------------------------------------------------------
def _rotation(spec) -> np.ndarray:
    R = rot_z(np.radians(spec["yaw_deg"]))
    if spec["lying"]:
        R = R @ rot_x(np.pi / 2)  # the body z axis (a cylinder's axis) horizontal
    return R


def _surface(spec, rng) -> SurfaceSample:
    if spec["shape"] == "cylinder":
        r, length = spec["size"]
        return cylinder_surface(r, length, spec["n_surface"], seed=rng)
    if spec["shape"] == "box":
        return box_surface(spec["size"], spec["n_surface"], seed=rng)
    if spec["shape"] == "ellipsoid":
        return ellipsoid_surface(spec["size"], spec["n_surface"], seed=rng)
    raise ValueError(f"unknown shape {spec['shape']!r}")


def _rest_height(spec, R: np.ndarray) -> float:
    """Exact height of the body centre above the table when it rests with rotation R."""
    if spec["shape"] == "box":
        return float(0.5 * np.abs(R[2, :]) @ np.asarray(spec["size"]))
    if spec["shape"] == "ellipsoid":
        return float(np.linalg.norm(R[2, :] * np.asarray(spec["size"])))
    r, length = spec["size"]
    a_z = abs(R[2, 2])  # vertical component of the axis
    return float(r * np.sqrt(max(0.0, 1.0 - a_z**2)) + 0.5 * length * a_z)


def _inside(spec, X_WO: np.ndarray, points: np.ndarray, shrink: float = 1e-4) -> np.ndarray:
    """Mask of the points strictly inside the solid (shrunk by ``shrink`` so that
    its own surface points are not inside)."""
    q = (points - X_WO[:3, 3]) @ X_WO[:3, :3]
    if spec["shape"] == "box":
        return np.all(np.abs(q) < 0.5 * np.asarray(spec["size"]) - shrink, axis=-1)
    if spec["shape"] == "ellipsoid":
        return np.sum((q / (np.asarray(spec["size"]) - shrink)) ** 2, axis=-1) < 1.0
    r, length = spec["size"]
    return (q[..., 0] ** 2 + q[..., 1] ** 2 < (r - shrink) ** 2) & (
        np.abs(q[..., 2]) < 0.5 * length - shrink
    )


def _bounding_radius(spec) -> float:
    size = np.asarray(spec["size"], dtype=float)
    if spec["shape"] == "box":
        return float(0.5 * np.linalg.norm(size))
    if spec["shape"] == "ellipsoid":
        return float(size.max())
    return float(np.hypot(size[0], 0.5 * size[1]))


def _not_occluded(
    points: np.ndarray, solids, camera: np.ndarray, step: float = 0.0015
) -> np.ndarray:
    """Mask of the points whose segment to the camera crosses none of ``solids``
    (a list of (spec, X_WO)).  The segment is sampled every ``step`` metres
    from just off the point towards the camera, where it passes near the solid."""
    visible = np.ones(points.shape[0], dtype=bool)
    seg = camera - points
    dist = np.linalg.norm(seg, axis=1)
    unit = seg / np.maximum(dist, 1e-12)[:, None]
    for spec, X_WO in solids:
        c, rad = X_WO[:3, 3], _bounding_radius(spec)
        # the stretch of each segment within the solid's bounding sphere
        s = np.einsum("ij,ij->i", c - points, unit)
        miss2 = np.einsum("ij,ij->i", c - points, c - points) - s**2
        near = (miss2 < rad**2) & (s + rad > 0)
        if not near.any():
            continue
        idx = np.flatnonzero(near)
        half = np.sqrt(np.maximum(rad**2 - miss2[idx], 0.0))
        lo = np.maximum(s[idx] - half, step)
        hi = np.minimum(s[idx] + half, dist[idx])
        n_steps = int(np.ceil((2 * rad) / step)) + 1
        t = lo[:, None] + np.arange(n_steps)[None, :] * step  # (k, n_steps)
        valid = t <= hi[:, None]
        probe = points[idx, None, :] + t[..., None] * unit[idx, None, :]
        hit = (_inside(spec, X_WO, probe) & valid).any(axis=1)
        visible[idx[hit]] = False
    return visible


def _posed(spec):
    """The body's surface resting on the table, its support face removed, and its pose X_WO."""
    rng = np.random.default_rng(spec["seed"])
    R = _rotation(spec)
    surface = _surface(spec, rng)
    moved, X_WO = resting_on_table(surface, R, spec["xy"], table_z=TABLE_Z)
    # the sampled points' lowest one is a hair above the true contact; use the exact rest height
    exact = X_WO.copy()
    exact[2, 3] = TABLE_Z + _rest_height(spec, R)
    moved = SurfaceSample(moved.points + (exact[:3, 3] - X_WO[:3, 3]), moved.normals)
    return drop_hidden_by_support(moved, table_z=TABLE_Z), exact


def _noisy(points: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return points + rng.normal(scale=NOISE_SIGMA, size=points.shape)


def _thin(points: np.ndarray, limit: int) -> np.ndarray:
    """At most ``limit`` points, an even stride through them (deterministic)."""
    if points.shape[0] <= limit:
        return points
    idx = np.linspace(0, points.shape[0] - 1, limit).round().astype(int)
    return points[idx]


def _r(x, nd=6):
    return np.round(np.asarray(x, dtype=float), nd).tolist()


# -- the scene ---------------------------------------------------------------------
def build(out: Path) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    camera = np.asarray(CAMERA, dtype=float)
    posed = {spec["name"]: (spec, *_posed(spec)) for spec in OBJECTS + [CLUTTER]}
    solids = [(spec, X) for spec, _, X in posed.values()]
    noise_rng = np.random.default_rng(NOISE_SEED)

    info = {
        "description": "Synthetic single-view clouds of objects on a table (egrasp_drake bundled "
        "examples). "
        "World frame W = arm base at the origin, z up, table top at z = 0, metres. "
        "Generated by scripts/make_example_clouds.py.",
        "frame": "W (arm base at the origin, z up)",
        "camera": {
            "position": _r(camera),
            "model": "single view: self-occlusion by normals, "
            "occlusion by the other solids by ray test",
        },
        "noise": {"model": "gaussian", "sigma": NOISE_SIGMA, "seed": NOISE_SEED},
        "table_z": TABLE_Z,
        "examples": {},
    }

    for spec in OBJECTS:
        name = spec["name"]
        _, sample, X_WO = posed[name]
        seen = sample.visible_from(camera)
        others = [(s, X) for s, _, X in posed.values() if s["name"] != name]
        pts = seen.points[_not_occluded(seen.points, others, camera)]
        pts = _thin(pts, MAX_TARGET_POINTS)
        pts = _noisy(pts, noise_rng).astype(np.float32)
        fname = f"{name}_target.npy"
        np.save(out / fname, pts)
        info["examples"][name] = {
            "file": fname,
            "shape": spec["shape"],
            "size": _r(spec["size"]),
            "size_convention": {
                "cylinder": "(radius, length), axis = body z",
                "box": "(x, y, z) edge lengths",
                "ellipsoid": "semi-axes (x, y, z)",
            }[spec["shape"]],
            "X_WO": [_r(row) for row in X_WO],
            "center": _r(X_WO[:3, 3]),
            "distance_from_base": round(float(np.hypot(*X_WO[:2, 3])), 6),
            "num_points": int(pts.shape[0]),
            "seed": spec["seed"],
            "noise_sigma": NOISE_SIGMA,
            "camera": _r(camera),
        }

    # environment: the table patch and the clutter block, as the camera sees them
    cx, cy = TABLE["center"]
    table = plane_patch(
        (cx, cy, TABLE_Z), (0.0, 0.0, 1.0), TABLE["size"], TABLE["n"], seed=TABLE["seed"]
    )
    table = table[_not_occluded(table, solids, camera)]
    _, block, X_block = posed[CLUTTER["name"]]
    block_seen = block.visible_from(camera)
    others = [(s, X) for s, _, X in posed.values() if s["name"] != CLUTTER["name"]]
    block_pts = block_seen.points[_not_occluded(block_seen.points, others, camera)]
    env = _noisy(np.concatenate((table, block_pts)), noise_rng).astype(np.float32)
    np.save(out / "table_environment.npy", env)
    info["environment"] = {
        "file": "table_environment.npy",
        "num_points": int(env.shape[0]),
        "table": {
            "center": _r((cx, cy, TABLE_Z)),
            "size": TABLE["size"],
            "samples": TABLE["n"],
            "seed": TABLE["seed"],
        },
        "clutter": [
            {
                "name": CLUTTER["name"],
                "shape": CLUTTER["shape"],
                "size": _r(CLUTTER["size"]),
                "X_WO": [_r(row) for row in X_block],
                "center": _r(X_block[:3, 3]),
                "seed": CLUTTER["seed"],
            }
        ],
        "excludes": "the target objects (each example's target cloud is separate)",
    }
    (out / "examples.json").write_text(json.dumps(info, indent=2, sort_keys=True) + "\n")
    return info


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, help=f"output directory (default {DEFAULT_OUT})"
    )
    parser.add_argument("--quiet", action="store_true", help="print nothing")
    args = parser.parse_args(argv)
    info = build(args.out)
    if not args.quiet:
        total = sum(
            p.stat().st_size for p in args.out.iterdir() if p.name.endswith((".npy", ".json"))
        )
        for ex in info["examples"].values():
            print(f"{ex['file']:24s} {ex['num_points']:5d} points  centre {ex['center']}")
        print(f"{'table_environment.npy':24s} {info['environment']['num_points']:5d} points")
        print(f"wrote {args.out} ({total / 1024:.0f} KB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
