"""Synthetic clouds with known truth for the ellipsoid-fit tests (shared by the
tests and by ``python tests/estimation/fit_cases.py``, which prints the
measured error statistics the test bounds were set from)."""

from __future__ import annotations

import numpy as np

from egrasp_drake.estimation.frames import make_transform
from egrasp_drake.estimation.synthetic import (
    box_surface,
    cylinder_surface,
    ellipsoid_surface,
    random_rotation,
)


def make_case(shape: str, view: str, sigma: float, seed: int, n: int = 3000):
    """(points, centre, long axis, true semi-axes sorted descending)."""
    rng = np.random.default_rng(seed)
    if shape == "ellipsoid":
        radii = np.sort(rng.uniform(0.02, 0.08, 3))[::-1]
        radii[0] = max(radii[0], 1.6 * radii[1])
        surf, long_local, truth = ellipsoid_surface(radii, n, rng), np.array([1.0, 0, 0]), radii
    elif shape == "box":
        size = np.sort(rng.uniform(0.03, 0.16, 3))[::-1]
        size[0] = max(size[0], 1.6 * size[1])
        surf, long_local, truth = box_surface(size, n, rng), np.array([1.0, 0, 0]), size / 2
    elif shape == "cylinder":
        r = rng.uniform(0.01, 0.04)
        length = rng.uniform(3 * r, 0.2)
        surf, long_local, truth = (
            cylinder_surface(r, length, n, rng),
            np.array([0, 0, 1.0]),
            np.array([length / 2, r, r]),
        )
    else:
        raise ValueError(shape)
    R = random_rotation(rng)
    c = rng.uniform(-1, 1, 3)
    surf = surf.transformed(make_transform(R, c))
    if view == "single":
        surf = surf.visible_from(c + 0.8 * random_rotation(rng)[:, 0])
    pts = surf.points + (rng.normal(scale=sigma, size=surf.points.shape) if sigma else 0.0)
    return pts, c, R @ long_local, truth


def errors(ell, centre, long_axis, truth):
    """(centre error m, long-axis angle deg, max |radius - truth| m, radius ratio min, max)."""
    ang = np.degrees(np.arccos(min(1.0, abs(float(ell.R[:, 0] @ long_axis)))))
    ratio = ell.radii / truth
    return (
        float(np.linalg.norm(ell.center - centre)),
        float(ang),
        float(np.max(np.abs(ell.radii - truth))),
        float(ratio.min()),
        float(ratio.max()),
    )


if __name__ == "__main__":
    from egrasp_drake import fit_ellipsoid

    for shape in ("ellipsoid", "box", "cylinder"):
        for view in ("full", "single"):
            for sigma in (0.0, 0.005, 0.015):
                e = np.array(
                    [
                        errors(
                            fit_ellipsoid(make_case(shape, view, sigma, s)[0]),
                            *make_case(shape, view, sigma, s)[1:],
                        )
                        for s in range(20)
                    ]
                )
                print(
                    f"{shape:9s} {view:6s} sigma={sigma:.3f}  centre p50/p90 "
                    f"{1e3 * np.median(e[:, 0]):5.1f}/{1e3 * np.percentile(e[:, 0], 90):5.1f} mm  "
                    f"angle p50/p90 {np.median(e[:, 1]):4.1f}/{np.percentile(e[:, 1], 90):4.1f} "
                    f"deg  ratio {e[:, 3].min():.2f}-{e[:, 4].max():.2f}"
                )
