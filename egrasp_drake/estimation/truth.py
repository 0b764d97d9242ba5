"""Synthetic grasp scenes with exact geometry: the truth suite's scenes.

A :class:`TruthScene` holds the exact solids of a target, its neighbours and
its support, and the clouds a sensor would give of them: the target's points
(with the paper's Gaussian noise) and everything else (the environment).  A
grasp is judged on the solids, never on the clouds
(:mod:`egrasp_drake.systems.judge`).

Solids are boxes, cylinders and ellipsoids (:class:`Solid`); an object is a
union of solids (a mug is a cylinder and a box).  Surfaces are sampled by
area, points inside another solid of the same object or below the support
are dropped, and a *single view* keeps the points that the camera sees:
each point's line of sight is intersected exactly with every solid of the
scene (:func:`visible_from`), so neighbours hide what is behind them and the
object hides its own far side and the table under and behind it.

:func:`truth_suite` builds the suite: shapes (ellipsoids, boxes, upright and
lying cylinders, thin plates, handled bodies wider than a gripper's stroke),
on a table, on a 15-30 degree incline, or 1-2.5 cm from one or two box
neighbours; full and single views; target noise 0-15 mm.  Every scene comes
from ``(kind, view, sigma, setting, seed)`` only, so a seed set names a
sample: tune on some seeds, measure on others.

Layer 1: numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from egrasp_drake.estimation.frames import (
    invert_transform,
    make_transform,
    rot_z,
    rotation_about_axis,
    transform_points,
)
from egrasp_drake.estimation.synthetic import box_surface, cylinder_surface, ellipsoid_surface

__all__ = ["Solid", "TruthScene", "SHAPES", "SETTINGS", "make_scene", "truth_suite", "visible_from"]

#: Surface sample density, points per square metre (one point per ~3 x 3 mm).
DENSITY = 110_000.0
#: The support patch's size (m) and the density of its samples.
SUPPORT_SIZE = 0.5
SUPPORT_DENSITY = 40_000.0


@dataclass(frozen=True, eq=False)
class Solid:
    """A convex solid: ``kind`` "box" (``size`` = edge lengths x, y, z),
    "cylinder" (``size`` = radius, length; axis along local z) or "ellipsoid"
    (``size`` = semi-axes), posed by ``X`` (4x4, local frame in W)."""

    kind: str
    size: tuple
    X: np.ndarray

    def __post_init__(self):
        if self.kind not in ("box", "cylinder", "ellipsoid"):
            raise ValueError(f"unknown solid kind {self.kind!r}")

    def local(self, points: np.ndarray) -> np.ndarray:
        return (points - self.X[:3, 3]) @ self.X[:3, :3]

    def contains(self, points: np.ndarray, inflate: float = 0.0) -> np.ndarray:
        """(N,) bool: the points inside the solid grown by ``inflate`` (approximately, for the
        ellipsoid: its semi-axes grown by ``inflate``)."""
        q = self.local(points)
        s = np.asarray(self.size, dtype=float)
        if self.kind == "box":
            return np.all(np.abs(q) <= 0.5 * s + inflate, axis=1)
        if self.kind == "cylinder":
            return (np.hypot(q[:, 0], q[:, 1]) <= s[0] + inflate) & (
                np.abs(q[:, 2]) <= 0.5 * s[1] + inflate
            )
        return np.sum((q / (s + inflate)) ** 2, axis=1) <= 1.0

    def area(self) -> float:
        s = np.asarray(self.size, dtype=float)
        if self.kind == "box":
            return float(2 * (s[0] * s[1] + s[1] * s[2] + s[0] * s[2]))
        if self.kind == "cylinder":
            return float(2 * np.pi * s[0] * s[1] + 2 * np.pi * s[0] ** 2)
        a, b, c = s  # Knud Thomsen's approximation (1 % error)
        pw = 1.6075
        return float(4 * np.pi * (((a * b) ** pw + (a * c) ** pw + (b * c) ** pw) / 3) ** (1 / pw))

    def surface(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` points on the surface, uniform by area, in W."""
        s = self.size
        if self.kind == "box":
            pts = box_surface(s, n, rng).points
        elif self.kind == "cylinder":
            pts = cylinder_surface(s[0], s[1], n, rng).points
        else:
            pts = ellipsoid_surface(s, n, rng).points
        return transform_points(self.X, pts)

    def extent_along(self, direction: np.ndarray) -> float:
        """max over the solid of ``direction . (x - centre)`` (its support function)."""
        d = self.X[:3, :3].T @ np.asarray(direction, dtype=float)
        s = np.asarray(self.size, dtype=float)
        if self.kind == "box":
            return float(0.5 * np.abs(d) @ s)
        if self.kind == "cylinder":
            return float(s[0] * np.hypot(d[0], d[1]) + 0.5 * s[1] * abs(d[2]))
        return float(np.sqrt(np.sum((s * d) ** 2)))

    def ray_interval(self, origin: np.ndarray, dirs: np.ndarray):
        """(t_in, t_out), each (N,): where the rays ``origin + t dirs`` are inside the solid
        (t_in > t_out where they miss it)."""
        o = (origin - self.X[:3, 3]) @ self.X[:3, :3]
        d = dirs @ self.X[:3, :3]
        s = np.asarray(self.size, dtype=float)
        n = d.shape[0]
        if self.kind == "box":
            return _slab(o, d, 0.5 * s)
        if self.kind == "ellipsoid":
            oq, dq = o / s, d / s
            return _unit_quadric(oq[None, :].repeat(n, 0), dq)
        # cylinder: the infinite tube about z, cut by the slab |z| <= L/2
        t0, t1 = _unit_quadric((o[:2] / s[0])[None, :].repeat(n, 0), d[:, :2] / s[0])
        zl, zh = _slab(o[2:], d[:, 2:], np.array([0.5 * s[1]]))
        return np.maximum(t0, zl), np.minimum(t1, zh)


def _slab(o: np.ndarray, d: np.ndarray, half: np.ndarray):
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        a, b = (-half - o) * inv, (half - o) * inv
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    # a ray parallel to a slab is inside it for every t or for none
    par = d == 0
    inside = np.abs(o) <= half
    lo = np.where(par, np.where(inside, -np.inf, np.inf), lo)
    hi = np.where(par, np.where(inside, np.inf, -np.inf), hi)
    return lo.max(axis=1), hi.min(axis=1)


def _unit_quadric(o: np.ndarray, d: np.ndarray):
    """Where |o + t d| <= 1 (rows), as (t_in, t_out)."""
    a = np.sum(d * d, axis=1)
    b = 2 * np.sum(o * d, axis=1)
    c = np.sum(o * o, axis=1) - 1.0
    disc = b * b - 4 * a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.sqrt(np.maximum(disc, 0.0))
        t0, t1 = (-b - r) / (2 * a), (-b + r) / (2 * a)
    miss = (disc < 0) | (a == 0)
    return np.where(miss, np.inf, t0), np.where(miss, -np.inf, t1)


def sample_union(
    solids: list[Solid], rng: np.random.Generator, density: float = DENSITY
) -> np.ndarray:
    """Points on the surface of the union of ``solids`` (points inside another solid dropped)."""
    out = []
    for i, s in enumerate(solids):
        pts = s.surface(max(int(density * s.area()), 20), rng)
        keep = np.ones(len(pts), dtype=bool)
        for j, other in enumerate(solids):
            if j != i:
                keep &= ~other.contains(pts, inflate=-1e-4)
        out.append(pts[keep])
    return np.concatenate(out)


def visible_from(
    points: np.ndarray, camera: np.ndarray, solids: list[Solid], tol: float = 1e-3
) -> np.ndarray:
    """(N,) bool: the points whose line of sight from ``camera`` enters no solid more than ``tol``
    before reaching them (exact ray casting; the points' own solid included, which hides far
    sides)."""
    v = points - camera
    L = np.linalg.norm(v, axis=1)
    dirs = v / L[:, None]
    seen = np.ones(len(points), dtype=bool)
    for s in solids:
        t_in, t_out = s.ray_interval(camera, dirs)
        seen &= ~((t_in < L - tol) & (t_out > tol) & (t_in <= t_out))
    return seen


@dataclass(frozen=True)
class SupportPlane:
    """The exact support: points x with ``normal . (x - point) <= 0`` are below it."""

    normal: np.ndarray
    point: np.ndarray

    def height(self, points: np.ndarray) -> np.ndarray:
        return (np.asarray(points) - self.point) @ self.normal


@dataclass(eq=False)
class TruthScene:
    """One scene: exact solids, clouds, and how they were made.

    ``target`` and ``neighbours`` are lists of objects (each a list of
    :class:`Solid`); ``support`` the exact plane.  ``target_cloud`` and
    ``environment`` are what a sensor gives (noisy, in W); ``camera`` the
    viewpoint of a single view (None: a full view); ``X_WB`` the arm base.
    """

    key: str
    kind: str
    view: str
    sigma: float
    setting: str
    seed: int
    target: list[Solid]
    neighbours: list[list[Solid]]
    support: SupportPlane
    target_cloud: np.ndarray
    environment: np.ndarray
    camera: np.ndarray | None
    X_WB: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def obstacles(self) -> list[Solid]:
        return [s for obj in self.neighbours for s in obj]


# -- shapes -----------------------------------------------------------------------------
# Each maker returns the solids of one object in its own frame O (resting on z = 0 with
# the support's normal +z) and a short description.


def _box(size, p=(0.0, 0.0, 0.0), R=None) -> Solid:
    return Solid(
        "box",
        tuple(float(v) for v in size),
        make_transform(np.eye(3) if R is None else R, np.asarray(p, float)),
    )


def _cyl(radius, length, p=(0.0, 0.0, 0.0), R=None) -> Solid:
    return Solid(
        "cylinder",
        (float(radius), float(length)),
        make_transform(np.eye(3) if R is None else R, np.asarray(p, float)),
    )


def _ell(radii, p=(0.0, 0.0, 0.0), R=None) -> Solid:
    return Solid(
        "ellipsoid",
        tuple(float(v) for v in radii),
        make_transform(np.eye(3) if R is None else R, np.asarray(p, float)),
    )


def _rot_y90() -> np.ndarray:
    return np.array([[0.0, 0, 1.0], [0, 1.0, 0], [-1.0, 0, 0]])  # local z -> world x


def shape_ellipsoid(rng):
    r = np.sort(rng.uniform([0.025, 0.02, 0.015], [0.045, 0.04, 0.035]))[::-1]
    return [
        _ell(r, (0, 0, r[2]))
    ], f"ellipsoid {2e3 * r[0]:.0f}x{2e3 * r[1]:.0f}x{2e3 * r[2]:.0f} mm"


def shape_box(rng):
    s = rng.uniform([0.04, 0.03, 0.02], [0.15, 0.07, 0.08])
    s = s[rng.permutation(3)]
    # keep it holdable: at least one horizontal side within a 2F-85's stroke
    s[0 if s[0] < s[1] else 1] = min(s[0], s[1], 0.07)
    return [
        _box(s, (0, 0, 0.5 * s[2]))
    ], f"box {1e3 * s[0]:.0f}x{1e3 * s[1]:.0f}x{1e3 * s[2]:.0f} mm"


def shape_upright_cylinder(rng):
    r, h = rng.uniform(0.02, 0.037), rng.uniform(0.06, 0.15)
    return [_cyl(r, h, (0, 0, 0.5 * h))], f"upright cylinder r {1e3 * r:.0f} h {1e3 * h:.0f} mm"


def shape_lying_cylinder(rng):
    r, L = rng.uniform(0.006, 0.035), rng.uniform(0.08, 0.2)
    return [_cyl(r, L, (0, 0, r), _rot_y90())], f"lying cylinder r {1e3 * r:.0f} L {1e3 * L:.0f} mm"


def shape_plate(rng):
    t = rng.uniform(0.006, 0.012)
    a, b = rng.uniform(0.12, 0.2), rng.uniform(0.04, 0.07)
    return [_box((a, b, t), (0, 0, 0.5 * t))], f"plate {1e3 * a:.0f}x{1e3 * b:.0f}x{1e3 * t:.1f} mm"


def shape_mug(rng):
    """A body wider than an 85 mm stroke with a handle on its side."""
    r, h = rng.uniform(0.047, 0.055), rng.uniform(0.08, 0.11)
    ht, hw, hl = rng.uniform(0.010, 0.014), rng.uniform(0.022, 0.03), rng.uniform(0.05, 0.07)
    body = _cyl(r, h, (0, 0, 0.5 * h))
    handle = _box(
        (hw + 0.004, ht, hl), (r + 0.5 * hw - 0.002, 0, 0.5 * h + rng.uniform(-0.005, 0.01))
    )
    return [body, handle], f"mug r {1e3 * r:.0f} h {1e3 * h:.0f} mm, handle {1e3 * ht:.0f} mm thick"


def shape_pan(rng):
    """A low body wider than the stroke with a long horizontal handle."""
    r, h = rng.uniform(0.055, 0.07), rng.uniform(0.035, 0.05)
    hr, hl = rng.uniform(0.009, 0.013), rng.uniform(0.09, 0.12)
    body = _cyl(r, h, (0, 0, 0.5 * h))
    handle = _cyl(hr, hl, (r + 0.5 * hl - 0.005, 0, hr + 0.004), _rot_y90())
    return [body, handle], f"pan r {1e3 * r:.0f} mm, handle r {1e3 * hr:.0f} L {1e3 * hl:.0f} mm"


def shape_gamepad(rng):
    """A flat body wider than the stroke with two grips (a game controller)."""
    a, b, c = rng.uniform(0.065, 0.08), rng.uniform(0.045, 0.052), rng.uniform(0.016, 0.02)
    body = _ell((a, b, c), (0, 0, c))
    gr = (rng.uniform(0.024, 0.03), rng.uniform(0.03, 0.036), c + 0.003)
    grips = [_ell(gr, (sx * 0.6 * a, -0.55 * b, gr[2]), rot_z(sx * 0.5)) for sx in (-1, 1)]
    return [body] + grips, f"gamepad {2e3 * a:.0f}x{2e3 * b:.0f}x{2e3 * c:.0f} mm"


SHAPES = {
    "ellipsoid": shape_ellipsoid,
    "box": shape_box,
    "upright_cylinder": shape_upright_cylinder,
    "lying_cylinder": shape_lying_cylinder,
    "plate": shape_plate,
    "mug": shape_mug,
    "pan": shape_pan,
    "gamepad": shape_gamepad,
}
SETTINGS = ("table", "incline", "neighbours")
VIEWS = ("single", "full")
SIGMAS = (0.0, 0.005, 0.010, 0.015)
#: the environment's noise: the target's, up to this (a RealSense-class sensor at 0.5-1 m)
MAX_ENVIRONMENT_NOISE = 0.005


def _posed(solids: list[Solid], T: np.ndarray) -> list[Solid]:
    return [Solid(s.kind, s.size, T @ s.X) for s in solids]


def _neighbour_boxes(target: list[Solid], T_WS: np.ndarray, rng, count: int) -> list[list[Solid]]:
    """``count`` boxes beside the target on the support, 1-2.5 cm from it, each along a
    horizontal direction of the support frame S (T_WS), at least 100 degrees apart."""
    height = (
        max(s.extent_along(T_WS[:3, 2]) + s.X[:3, 3] @ T_WS[:3, 2] for s in target)
        - T_WS[:3, 3] @ T_WS[:3, 2]
    )
    out = []
    phi0 = rng.uniform(0, 2 * np.pi)
    for k in range(count):
        phi = phi0 + k * rng.uniform(np.radians(100), np.radians(260))
        d_S = np.array([np.cos(phi), np.sin(phi), 0.0])
        d_W = T_WS[:3, :3] @ d_S
        centre_W = np.mean([s.X[:3, 3] for s in target], axis=0)
        centre_S = transform_points(invert_transform(T_WS), centre_W[None])[0]
        reach = max(s.extent_along(d_W) + (s.X[:3, 3] - centre_W) @ d_W for s in target)
        gap = rng.uniform(0.010, 0.025)
        size = np.array(
            [
                rng.uniform(0.04, 0.08),
                rng.uniform(0.05, 0.10),
                np.clip(height * rng.uniform(0.6, 1.3), 0.03, 0.15),
            ]
        )
        c_S = np.array([centre_S[0], centre_S[1], 0.0]) + (reach + gap + 0.5 * size[0]) * d_S
        c_S[2] = 0.5 * size[2]
        R_S = rot_z(phi)
        out.append([Solid("box", tuple(size), T_WS @ make_transform(R_S, c_S))])
    return out


def make_scene(kind: str, view: str, sigma: float, setting: str, seed: int) -> TruthScene:
    """The scene named by its parameters (deterministic).  See the module docstring."""
    if kind not in SHAPES:
        raise ValueError(f"unknown shape {kind!r}; known: {sorted(SHAPES)}")
    if view not in VIEWS or setting not in SETTINGS:
        raise ValueError(
            f"view must be one of {VIEWS} and setting one of {SETTINGS}; got {view!r}, {setting!r}"
        )
    key = f"{kind}/{view}/{1e3 * sigma:.0f}mm/{setting}/{seed}"
    rng = np.random.default_rng([seed, sum(map(ord, key))])
    solids_O, description = SHAPES[kind](rng)
    # the support frame S: a table at z = 0, or an incline about a random horizontal axis
    tilt = np.radians(rng.uniform(15, 30)) if setting == "incline" else 0.0
    axis = rot_z(rng.uniform(0, 2 * np.pi)) @ np.array([1.0, 0.0, 0.0])
    xy = np.array([rng.uniform(0.6, 0.9), rng.uniform(-0.2, 0.2)])
    T_WS = make_transform(rotation_about_axis(axis, tilt), np.array([xy[0], xy[1], 0.0]))
    T_SO = make_transform(rot_z(rng.uniform(0, 2 * np.pi)), np.zeros(3))
    target = _posed(solids_O, T_WS @ T_SO)
    neighbours = (
        _neighbour_boxes(target, T_WS, rng, int(rng.integers(1, 3)))
        if setting == "neighbours"
        else []
    )
    support = SupportPlane(T_WS[:3, 2].copy(), T_WS[:3, 3].copy())

    # the sensor: a camera above the front of the scene, the arm base behind it
    centre = np.mean([s.X[:3, 3] for s in target], axis=0)
    az = np.arctan2(-centre[1], -centre[0]) + rng.uniform(-0.6, 0.6)
    el, dist = rng.uniform(np.radians(35), np.radians(75)), rng.uniform(0.45, 0.8)
    toward = np.array([np.cos(az) * np.cos(el), np.sin(az) * np.cos(el), np.sin(el)])
    camera = centre + dist * toward
    X_WB = np.eye(4)

    t_pts = sample_union(target, rng)
    o_pts = [sample_union(obj, rng) for obj in neighbours]
    # the support patch: a square about the target, minus what the objects cover
    n_sup = int(SUPPORT_DENSITY * SUPPORT_SIZE**2)
    st = (rng.random((n_sup, 2)) - 0.5) * SUPPORT_SIZE
    s_pts = transform_points(T_WS, np.column_stack((st, np.zeros(n_sup))))
    every = target + [s for obj in neighbours for s in obj]
    for s in every:
        s_pts = s_pts[~s.contains(s_pts, inflate=1e-3)]
    t_pts = t_pts[support.height(t_pts) > 1e-4]
    o_pts = [p[support.height(p) > 1e-4] for p in o_pts]
    if view == "single":
        t_pts = t_pts[visible_from(t_pts, camera, every)]
        o_pts = [p[visible_from(p, camera, every)] for p in o_pts]
        s_pts = s_pts[visible_from(s_pts, camera, every)]
    env = np.concatenate([s_pts] + o_pts)
    sigma_env = min(sigma, MAX_ENVIRONMENT_NOISE)
    target_cloud = t_pts + rng.normal(scale=sigma, size=t_pts.shape) if sigma > 0 else t_pts
    environment = env + rng.normal(scale=sigma_env, size=env.shape) if sigma_env > 0 else env
    return TruthScene(
        key,
        kind,
        view,
        float(sigma),
        setting,
        int(seed),
        target,
        neighbours,
        support,
        target_cloud,
        environment,
        camera if view == "single" else None,
        X_WB,
        {
            "description": description,
            "incline_deg": float(np.degrees(tilt)),
            "environment_sigma": sigma_env,
        },
    )


def truth_suite(seeds=(0,), kinds=None, views=VIEWS, sigmas=SIGMAS, settings=SETTINGS):
    """Every scene of the grid kinds x views x sigmas x settings x seeds, as a generator."""
    for seed in seeds:
        for kind in kinds or SHAPES:
            for view in views:
                for sigma in sigmas:
                    for setting in settings:
                        yield make_scene(kind, view, sigma, setting, seed)
