"""The footprint's narrow places (``adaptive._footprint_parts``) are found where the object's
points are dense, not in the halo the sensor's noise scatters about it: at 15 mm of noise
the halo's ridges put grasps of nothing beside a simulated gamepad (Table 1, seed 12)."""

from __future__ import annotations

import numpy as np
import pytest

from egrasp_drake import ROBOTIQ_2F85
from egrasp_drake.estimation.adaptive import _footprint_parts, _spacing
from egrasp_drake.estimation.frames import make_transform, transform_points
from egrasp_drake.estimation.hand import Surroundings
from egrasp_drake.estimation.synthetic import plane_patch

#: the project's gamepad (models/objects/gamepad.sdf, its frame at the bounding box's centre,
#: the table at z = -19.5 mm): its body and two grips as boxes, ((x0, x1), (y0, y1), top) in m
BODY = ((-0.055, 0.055), (-0.020, 0.048), 0.0117)
GRIPS = (((-0.078, -0.022), (-0.047, 0.015), 0.0203), ((0.022, 0.078), (-0.047, 0.015), 0.0203))
FLOOR = -0.0195


def gamepad_top(rng, density: float = 0.6e6) -> np.ndarray:
    """The gamepad's top faces as a camera above sees them (``density`` points per m^2)."""
    pts = []
    for (x0, x1), (y0, y1), z in (BODY, *GRIPS):
        n = int(density * (x1 - x0) * (y1 - y0))
        pts.append(np.c_[rng.uniform(x0, x1, n), rng.uniform(y0, y1, n), np.full(n, z)])
    p = np.concatenate(pts)
    hidden = np.zeros(len(p), dtype=bool)  # the body's top under a grip's
    for (x0, x1), (y0, y1), z in GRIPS:
        inside = (p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)
        hidden |= inside & (p[:, 2] < z - 1e-9)
    return p[~hidden]


def gamepad_scene(seed: int, sigma: float):
    """The gamepad at a random yaw 0.5 m in front of the base with ``sigma`` of Gaussian noise
    on its points, and the table around it: (target, environment, X_WO)."""
    rng = np.random.default_rng(seed)
    yaw = rng.uniform(0.0, 2.0 * np.pi)
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    X_WO = make_transform(R, [0.5, 0.0, -FLOOR])
    obj = gamepad_top(rng)
    target = transform_points(X_WO, obj) + rng.normal(0.0, sigma, obj.shape)
    table = plane_patch((0.5, 0.0, 0.0), (0, 0, 1), 0.6, 15000, rng)
    local = transform_points(np.linalg.inv(X_WO), table)
    under = (np.abs(local[:, 0]) < 0.08) & (np.abs(local[:, 1]) < 0.05)
    return target, table[~under], X_WO


def distance_outside(p_O) -> float:
    """How far the point (the gamepad's frame) lies outside its footprint, seen from above (m)."""
    d = np.inf
    for (x0, x1), (y0, y1), _ in (BODY, *GRIPS):
        dx = max(x0 - p_O[0], 0.0, p_O[0] - x1)
        dy = max(y0 - p_O[1], 0.0, p_O[1] - y1)
        d = min(d, float(np.hypot(dx, dy)))
    return d


def _parts(seed, sigma, **kw):
    target, env, X_WO = gamepad_scene(seed, sigma)
    surroundings = Surroundings.from_cloud(env, target=target)
    parts = list(
        _footprint_parts(target, surroundings, ROBOTIQ_2F85, _spacing(target), 0.0015, **kw)
    )
    X_OW = np.linalg.inv(X_WO)
    return [distance_outside(transform_points(X_OW, c[None])[0]) for c, *_ in parts]


@pytest.mark.parametrize("sigma", [0.005, 0.010, 0.015])
@pytest.mark.parametrize("seed", range(3))
def test_the_footprints_parts_lie_on_the_object_at_any_noise(seed, sigma):
    outside = _parts(seed, sigma)
    # the grips and the body between them give narrow places (8-12 on these seeds), every one
    # on the object: its centre within 3 mm of the footprint's edge
    assert len(outside) >= 5, outside
    assert max(outside) < 0.003, outside


def test_without_the_density_the_halo_gives_parts_beside_the_object():
    # the check above can fail: taking every cell that holds a point (min_density 0, the
    # footprint before), 15 mm of noise leaves few parts, most of them 2-3 cm off the object
    outside = [d for seed in range(3) for d in _parts(seed, 0.015, min_density=0.0)]
    assert outside and max(outside) > 0.02, outside
