"""Synthetic clouds with known truth: object surfaces, single views, supports.

Used by the tests, the benchmark and the bundled example clouds.  Every
sampler takes a ``seed`` (or a numpy ``Generator``) and is deterministic for it.
Surfaces are sampled uniformly by area; a *single view* keeps the points whose
outward normal faces the viewpoint (self-occlusion of a convex body), which is
what one depth camera sees of it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from egrasp_drake.estimation.frames import make_transform, transform_points


def _rng(seed) -> np.random.Generator:
    return seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)


def random_rotation(seed=None) -> np.ndarray:
    """A uniformly random rotation matrix (det +1)."""
    q = _rng(seed).normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


@dataclass(frozen=True)
class SurfaceSample:
    """Points on a surface and their outward unit normals, both (N, 3)."""

    points: np.ndarray
    normals: np.ndarray

    def transformed(self, T: np.ndarray) -> SurfaceSample:
        return SurfaceSample(transform_points(T, self.points), self.normals @ T[:3, :3].T)

    def visible_from(self, viewpoint: np.ndarray) -> SurfaceSample:
        """The points whose normal faces ``viewpoint`` (a convex body's self-occlusion)."""
        facing = np.sum((np.asarray(viewpoint) - self.points) * self.normals, axis=1) > 0
        return SurfaceSample(self.points[facing], self.normals[facing])


def ellipsoid_surface(radii, n: int, seed=None) -> SurfaceSample:
    """``n`` points on the ellipsoid with semi-axes ``radii`` about the origin,
    uniform by area (rejection sampling on the sphere map)."""
    rng = _rng(seed)
    a, b, c = np.asarray(radii, dtype=float)
    out, normals = [], []
    need = n
    max_g = max(b * c, a * c, a * b)
    while need > 0:
        u = rng.normal(size=(2 * need + 16, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        p = u * (a, b, c)
        # area element of the map sphere -> ellipsoid is |grad|-weighted
        g = np.sqrt((b * c * u[:, 0]) ** 2 + (a * c * u[:, 1]) ** 2 + (a * b * u[:, 2]) ** 2)
        keep = rng.random(len(u)) < g / max_g
        nrm = p / np.array([a * a, b * b, c * c])
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        out.append(p[keep][:need])
        normals.append(nrm[keep][:need])
        need -= len(out[-1])
    return SurfaceSample(np.concatenate(out), np.concatenate(normals))


def box_surface(size, n: int, seed=None) -> SurfaceSample:
    """``n`` points on the surface of a box of ``size`` (x, y, z) about the origin."""
    rng = _rng(seed)
    sx, sy, sz = np.asarray(size, dtype=float)
    areas = np.array([sy * sz, sy * sz, sx * sz, sx * sz, sx * sy, sx * sy])
    face = rng.choice(6, size=n, p=areas / areas.sum())
    uv = rng.random((n, 2)) - 0.5
    pts = np.zeros((n, 3))
    normals = np.zeros((n, 3))
    axis = face // 2
    sign = np.where(face % 2 == 0, 1.0, -1.0)
    half = 0.5 * np.array([sx, sy, sz])
    other = np.array([[1, 2], [0, 2], [0, 1]])[axis]
    rows = np.arange(n)
    pts[rows, axis] = sign * half[axis]
    pts[rows, other[:, 0]] = uv[:, 0] * 2 * half[other[:, 0]]
    pts[rows, other[:, 1]] = uv[:, 1] * 2 * half[other[:, 1]]
    normals[rows, axis] = sign
    return SurfaceSample(pts, normals)


def cylinder_surface(
    radius: float, length: float, n: int, seed=None, caps: bool = True
) -> SurfaceSample:
    """``n`` points on a cylinder about the z axis (with end caps by default)."""
    rng = _rng(seed)
    side = 2 * np.pi * radius * length
    cap = np.pi * radius**2 if caps else 0.0
    which = rng.choice(3, size=n, p=np.array([side, cap, cap]) / (side + 2 * cap))
    phi = rng.random(n) * 2 * np.pi
    pts = np.zeros((n, 3))
    normals = np.zeros((n, 3))
    s = which == 0
    pts[s] = np.column_stack(
        (radius * np.cos(phi[s]), radius * np.sin(phi[s]), (rng.random(s.sum()) - 0.5) * length)
    )
    normals[s] = np.column_stack((np.cos(phi[s]), np.sin(phi[s]), np.zeros(s.sum())))
    for k, zsign in ((1, 1.0), (2, -1.0)):
        m = which == k
        r = radius * np.sqrt(rng.random(m.sum()))
        pts[m] = np.column_stack(
            (r * np.cos(phi[m]), r * np.sin(phi[m]), np.full(m.sum(), zsign * 0.5 * length))
        )
        normals[m] = np.array([0.0, 0.0, zsign])
    return SurfaceSample(pts, normals)


def curved_tube_surface(
    radius: float, arc_radius: float, arc_angle: float, n: int, seed=None
) -> SurfaceSample:
    """``n`` points on a tube of ``radius`` bent along a circular arc (a banana):
    the arc of radius ``arc_radius`` spans ``arc_angle`` radians in the xy plane,
    centred on the +x axis, with hemispherical ends left open."""
    rng = _rng(seed)
    # the outer side of the bend has more area: sample by the area element
    t = (rng.random(4 * n) - 0.5) * arc_angle
    phi = rng.random(4 * n) * 2 * np.pi
    weight = (arc_radius + radius * np.cos(phi)) / (arc_radius + radius)
    keep = rng.random(4 * n) < weight
    t, phi = t[keep][:n], phi[keep][:n]
    centre = np.column_stack((arc_radius * np.cos(t), arc_radius * np.sin(t), np.zeros_like(t)))
    radial = np.column_stack((np.cos(t), np.sin(t), np.zeros_like(t)))
    normal = np.cos(phi)[:, None] * radial + np.sin(phi)[:, None] * np.array([0.0, 0.0, 1.0])
    pts = centre + radius * normal - np.array([arc_radius, 0.0, 0.0])
    return SurfaceSample(pts, normal)


def plane_patch(center, normal, size: float, n: int, seed=None) -> np.ndarray:
    """``n`` points uniformly on a square patch ``size`` wide about ``center``."""
    rng = _rng(seed)
    nrm = np.asarray(normal, dtype=float)
    nrm /= np.linalg.norm(nrm)
    helper = np.array([1.0, 0.0, 0.0]) if abs(nrm[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(nrm, helper)
    u /= np.linalg.norm(u)
    v = np.cross(nrm, u)
    st = (rng.random((n, 2)) - 0.5) * size
    return np.asarray(center, dtype=float) + st[:, :1] * u + st[:, 1:] * v


def resting_on_table(
    sample: SurfaceSample, R: np.ndarray, xy, table_z: float = 0.0
) -> tuple[SurfaceSample, np.ndarray]:
    """Rotate a body by ``R``, then place it at ``xy`` resting on the plane z = table_z.

    Returns the moved sample and its pose X_WO (4x4).
    """
    rotated = sample.points @ R.T
    lift = table_z - rotated[:, 2].min()
    T = make_transform(R, np.array([xy[0], xy[1], lift]))
    return sample.transformed(T), T


def drop_hidden_by_support(
    sample: SurfaceSample, table_z: float = 0.0, tol: float = 1e-4
) -> SurfaceSample:
    """Remove points at or below the support plane (the face the object stands on)."""
    keep = sample.points[:, 2] > table_z + tol
    return SurfaceSample(sample.points[keep], sample.normals[keep])
