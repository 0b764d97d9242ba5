#!/usr/bin/env python3
"""Writes the OBJ meshes of the objects that primitives cannot give.

    python models/generate_meshes.py [OUT_DIR]     (default: models/meshes)

Meshes (metres, object frame at the centre of the bounding box, resting pose =
identity, +z up):

* ``banana.obj``  a curved swept capsule: a circle of radius ``BANANA_RADIUS``
  swept along a circular arc in the xy plane, closed by hemispheres.
* ``gamepad.obj`` a rounded slab whose outline is the union of a body ellipse
  and two grip ellipses, flat underneath and thicker (upwards) at the grips
  (one closed, star-shaped shell); ``gamepad_body.obj``,
  ``gamepad_grip_left.obj`` and ``gamepad_grip_right.obj`` are its convex
  pieces, the same slab over each ellipse sampled coarsely, whose convex hulls
  are the collision geometry (cheap compliant hydroelastic meshes).
* ``scissors.obj`` flat scissors: two blades in two thin layers (the lower
  one level with the bottom of the rings, so it lies flat), two handle rings
  (annuli) and the arms joining them (separate closed shells that touch).


Every face is counter-clockwise seen from outside and carries vertex normals
(``vn`` lines, ``f v//vn`` faces; RenderEngineVtk refuses an OBJ without
them): area-weighted per-vertex normals, smooth for the banana and the
gamepad; the scissors keep their sharp edges (faces more than 30 degrees apart
do not share normals), see ``vertex_normals``.

Only numpy and the standard library; the output is byte-for-byte reproducible
(fixed sampling, fixed ``%.6f`` formatting), and a test checks that running
this script reproduces the committed files.  ``mass_properties`` is used by
``generate_sdf.py`` for the inertia of the mesh objects.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

# Banana: centre line is an arc of radius BANANA_ARC_RADIUS and length
# BANANA_ARC_LENGTH (the capsule's cylinder part); total length about 0.19 m
# along the chord plus the two caps, 36 mm thick.
BANANA_RADIUS = 0.018
BANANA_ARC_RADIUS = 0.16
BANANA_ARC_LENGTH = 0.165

# Gamepad: 155 x 100 x 40 mm.
GAMEPAD_BODY = ((0.0, 0.012), (0.055, 0.034), 0.0)  # centre, semi-axes, angle
GAMEPAD_GRIPS = (((-0.050, -0.018), (0.027, 0.033), -0.5), ((0.050, -0.018), (0.027, 0.033), 0.5))
GAMEPAD_THICKNESS = 0.030
GAMEPAD_GRIP_EXTRA = 0.010

# Scissors: pivot at the origin before centring, blades towards +x.
SCISSORS_BLADE_THICKNESS = 0.0025
SCISSORS_RING_THICKNESS = 0.008
SCISSORS_RING_CENTRES = ((-0.058, 0.021), (-0.058, -0.021))
SCISSORS_RING_OUTER = 0.019
SCISSORS_RING_INNER = 0.011


def _clean(v: float) -> str:
    r = round(float(v), 6) + 0.0
    return f"{r:.6f}"


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unnormalised face normals (length = twice the triangle's area), pointing
    to the side from which the face's vertices run counter-clockwise."""
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    return np.cross(b - a, c - a)


def vertex_normals(
    vertices: np.ndarray, faces: np.ndarray, crease_deg: float | None = None
) -> np.ndarray:
    """Unit normals per face corner, shape (n_faces, 3, 3), area-weighted.

    ``crease_deg=None``: smooth shading, each vertex gets the area-weighted mean
    of the normals of all its faces.  Otherwise a corner averages only the
    faces around its vertex whose normal is within ``crease_deg`` of its own
    face's, so edges sharper than that stay sharp (flat faces meeting at the
    edge keep their own normals).  Either way every corner normal lies on the
    outer side of its face (positive dot product with the face normal)."""
    fn = face_normals(vertices, faces)
    area2 = np.linalg.norm(fn, axis=1)
    unit = fn / area2[:, None]
    if crease_deg is None:
        vn = np.zeros_like(vertices, dtype=float)
        for k in range(3):
            np.add.at(vn, faces[:, k], fn)
        corner = vn[faces]
    else:
        cos_crease = math.cos(math.radians(crease_deg))
        incident: list[list[int]] = [[] for _ in range(len(vertices))]
        for i, f in enumerate(faces):
            for v in f:
                incident[v].append(i)
        corner = np.zeros((len(faces), 3, 3))
        for i, f in enumerate(faces):
            for k, v in enumerate(f):
                near = [j for j in incident[v] if unit[i] @ unit[j] >= cos_crease]
                corner[i, k] = fn[near].sum(axis=0)
    corner = corner / np.linalg.norm(corner, axis=2)[:, :, None]
    assert np.all(np.einsum("fkj,fj->fk", corner, unit) > 0.0), (
        "a vertex normal points into the mesh"
    )
    return corner


def write_obj(
    path: Path,
    vertices: np.ndarray,
    faces: np.ndarray,
    header: str,
    crease_deg: float | None = None,
) -> None:
    """Writes ``v``, ``vn`` (see ``vertex_normals``; identical normals are
    written once) and ``f v//vn`` lines; faces counter-clockwise seen from outside."""
    corner = vertex_normals(vertices, faces, crease_deg)
    normals: dict[str, int] = {}
    face_lines = []
    for f, nrm in zip(faces, corner, strict=True):
        refs = []
        for v, n in zip(f, nrm, strict=True):
            key = " ".join(_clean(t) for t in n)
            idx = normals.setdefault(key, len(normals))
            refs.append(f"{v + 1}//{idx + 1}")
        face_lines.append("f " + " ".join(refs))
    lines = [f"# {line}" for line in header.strip().splitlines()]
    shading = (
        "smooth"
        if crease_deg is None
        else f"smooth below a {crease_deg:g} degree crease, sharp above"
    )
    lines.append(
        f"# {len(vertices)} vertices, {len(normals)} normals ({shading}), {len(faces)} triangles;"
        " generated by models/generate_meshes.py"
    )
    lines.append(f"o {path.stem}")
    for x, y, z in vertices:
        lines.append(f"v {_clean(x)} {_clean(y)} {_clean(z)}")
    lines += [f"vn {key}" for key in normals]
    lines += face_lines
    path.write_text("\n".join(lines) + "\n", encoding="ascii", newline="\n")


def read_obj(path: Path) -> tuple[np.ndarray, np.ndarray]:
    verts, faces = [], []
    for line in Path(path).read_text().splitlines():
        if line.startswith("v "):
            verts.append([float(t) for t in line.split()[1:4]])
        elif line.startswith("f "):
            faces.append([int(t.split("/")[0]) - 1 for t in line.split()[1:4]])
    return np.array(verts), np.array(faces, dtype=int)


def read_gltf(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (in Drake's mesh frame) and triangles of a one-primitive glTF file (the
    YCB copies in ``meshes/ycb/``).  glTF is +y up and Drake turns it +z up on loading, so
    (x, y, z) of the file is (x, -z, y) in the frame a ``<mesh>`` of it is posed in."""
    import json

    g = json.loads(Path(path).read_text())
    buf = (Path(path).parent / g["buffers"][0]["uri"]).read_bytes()
    (prim,) = [p for m in g["meshes"] for p in m["primitives"]]
    if prim.get("mode", 4) != 4:
        raise ValueError(f"{path}: primitive mode {prim.get('mode')} is not triangles (4)")

    def accessor(index: int, dtype) -> np.ndarray:
        a = g["accessors"][index]
        view = g["bufferViews"][a["bufferView"]]
        width = {"SCALAR": 1, "VEC3": 3}[a["type"]]
        start = view.get("byteOffset", 0) + a.get("byteOffset", 0)
        return np.frombuffer(buf, dtype, a["count"] * width, start).reshape(a["count"], width)

    v = accessor(prim["attributes"]["POSITION"], np.float32).astype(float)
    index_type = {5121: np.uint8, 5123: np.uint16, 5125: np.uint32}
    idx = accessor(prim["indices"], index_type[g["accessors"][prim["indices"]]["componentType"]])
    return np.column_stack((v[:, 0], -v[:, 2], v[:, 1])), idx.astype(np.int64).reshape(-1, 3)


def level_scan(vertices: np.ndarray, yaw_step_deg: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) that put a scanned object standing on its base into the project's object
    frame (``p_object = R @ p_mesh + t``): its base levelled (the plane fitted to the
    vertices within 2 mm of the lowest, turned to face -z; again in a band of 1, then
    0.5 mm), then turned about z to the
    smallest-area footprint rectangle (over ``yaw_step_deg`` steps), its longer side along
    x, and centred on its bounding box."""
    R_level = np.eye(3)
    # (three passes, the band 2, then 1, then 0.5 mm thick: a tilted base's lowest 2 mm also
    # hold points of its sides, which tilt the fitted plane; a levelled base's thin band not)
    for band in (0.002, 0.001, 0.0005):
        w = vertices @ R_level.T
        base = vertices[w[:, 2] < w[:, 2].min() + band]
        _, _, vt = np.linalg.svd(base - base.mean(axis=0))
        n = vt[2] if vt[2] @ R_level[2] < 0 else -vt[2]  # the base's outward normal, down
        down = np.array([0.0, 0.0, -1.0])
        axis, c = np.cross(n, down), float(n @ down)
        s = float(np.linalg.norm(axis))
        K = np.zeros((3, 3))
        if s > 1e-12:
            k = axis / s
            K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        R_level = np.eye(3) + s * K + (1 - c) * (K @ K)
    xy = vertices @ R_level[:2].T
    best = None
    for deg in np.arange(0.0, 90.0, yaw_step_deg):
        t = math.radians(deg)
        q = xy @ np.array([[math.cos(t), math.sin(t)], [-math.sin(t), math.cos(t)]]).T
        ext = q.max(axis=0) - q.min(axis=0)
        if best is None or ext[0] * ext[1] < best[0] - 1e-12:
            best = (ext[0] * ext[1], t + (math.pi / 2 if ext[1] > ext[0] else 0.0))
    t = best[1]
    Rz = np.array([[math.cos(t), math.sin(t), 0], [-math.sin(t), math.cos(t), 0], [0, 0, 1]])
    R = Rz @ R_level
    w = vertices @ R.T
    return R, -0.5 * (w.min(axis=0) + w.max(axis=0))


def mass_properties(vertices: np.ndarray, faces: np.ndarray):
    """Volume, centroid and inertia tensor about the centroid (unit density)
    of a closed, outward-oriented triangle mesh (sum over its shells)."""
    a = vertices[faces[:, 0]]
    b = vertices[faces[:, 1]]
    c = vertices[faces[:, 2]]
    det = np.einsum("ij,ij->i", a, np.cross(b, c))
    volume = det.sum() / 6.0
    centroid = (det[:, None] * (a + b + c)).sum(axis=0) / (24.0 * volume)
    canon = np.array([[2.0, 1.0, 1.0], [1.0, 2.0, 1.0], [1.0, 1.0, 2.0]]) / 120.0
    A = np.stack([a, b, c], axis=2)  # (n, 3 coords, 3 vertices)
    cov = np.einsum("n,nij,jk,nlk->il", det, A, canon, A)
    cov_c = cov - volume * np.outer(centroid, centroid)
    inertia = np.trace(cov_c) * np.eye(3) - cov_c
    return float(volume), centroid, inertia


# --------------------------------------------------------------------------
# Mesh builders


def _ring_faces(i0: int, i1: int, n: int) -> list[tuple[int, int, int]]:
    """Quads between ring i0 (n vertices) and ring i1, split into triangles."""
    out = []
    for k in range(n):
        k1 = (k + 1) % n
        out.append((i0 + k, i0 + k1, i1 + k1))
        out.append((i0 + k, i1 + k1, i1 + k))
    return out


def _tube(centres, tangents, radii, n_around, pole0, pole1):
    """A closed tube through rings (centre, tangent, radius) with end poles."""
    verts = [pole0]
    faces = []
    ref = np.array([0.0, 0.0, 1.0])
    for c, t, r in zip(centres, tangents, radii, strict=True):
        u = np.cross(ref, t)
        u /= np.linalg.norm(u)
        w = np.cross(t, u)
        for k in range(n_around):
            phi = 2.0 * math.pi * k / n_around
            verts.append(c + r * (math.cos(phi) * u + math.sin(phi) * w))
    n_rings = len(centres)
    verts.append(pole1)
    last = len(verts) - 1
    for k in range(n_around):  # start cap fan, tangent points out of the tube at the end
        faces.append((0, 1 + (k + 1) % n_around, 1 + k))
    for i in range(n_rings - 1):
        faces += _ring_faces(1 + i * n_around, 1 + (i + 1) * n_around, n_around)
    base = 1 + (n_rings - 1) * n_around
    for k in range(n_around):
        faces.append((base + k, base + (k + 1) % n_around, last))
    return np.array(verts), np.array(faces, dtype=int)


def banana_arc_points(n: int):
    """Points and unit tangents of the banana's centre arc (the capsule's
    cylinder part), centred like the mesh (bounding box centre at the origin)."""
    pts, tan = _banana_arc_raw(n)
    return pts - banana_offset(), tan


def _banana_arc_raw(n: int):
    theta = BANANA_ARC_LENGTH / BANANA_ARC_RADIUS
    s = np.linspace(-0.5 * theta, 0.5 * theta, n)
    pts = np.stack([BANANA_ARC_RADIUS * np.sin(s), -BANANA_ARC_RADIUS * np.cos(s), 0.0 * s], axis=1)
    tan = np.stack([np.cos(s), np.sin(s), 0.0 * s], axis=1)
    return pts, tan


def banana_offset() -> np.ndarray:
    verts, _ = _banana_raw()
    return 0.5 * (verts.min(axis=0) + verts.max(axis=0))


def _banana_raw():
    n_body, n_cap, n_around = 33, 8, 24
    r = BANANA_RADIUS
    pts, tans = _banana_arc_raw(n_body)
    centres, tangents, radii = [], [], []
    # start cap: latitudes from the pole towards the equator
    for k in range(1, n_cap):
        phi = 0.5 * math.pi * k / n_cap
        centres.append(pts[0] - tans[0] * r * math.cos(phi))
        tangents.append(tans[0])
        radii.append(r * math.sin(phi))
    for p, t in zip(pts, tans, strict=True):
        centres.append(p)
        tangents.append(t)
        radii.append(r)
    for k in range(n_cap - 1, 0, -1):
        phi = 0.5 * math.pi * k / n_cap
        centres.append(pts[-1] + tans[-1] * r * math.cos(phi))
        tangents.append(tans[-1])
        radii.append(r * math.sin(phi))
    return _tube(centres, tangents, radii, n_around, pts[0] - tans[0] * r, pts[-1] + tans[-1] * r)


def make_banana():
    verts, faces = _banana_raw()
    return verts - banana_offset(), faces


def _inside_ellipse(x, y, ell):
    (cx, cy), (a, b), ang = ell
    ca, sa = math.cos(ang), math.sin(ang)
    dx, dy = x - cx, y - cy
    u = ca * dx + sa * dy
    v = -sa * dx + ca * dy
    return (u / a) ** 2 + (v / b) ** 2 <= 1.0


def _gamepad_outline(n_theta: int) -> np.ndarray:
    ells = (GAMEPAD_BODY,) + GAMEPAD_GRIPS
    radii = np.zeros(n_theta)
    steps = np.arange(1, 1201) * 1.0e-4  # 0.1 mm steps up to 0.12 m
    for i in range(n_theta):
        th = 2.0 * math.pi * i / n_theta
        c, s = math.cos(th), math.sin(th)
        best = 0.0
        for d in steps:
            x, y = d * c, d * s
            if any(_inside_ellipse(x, y, e) for e in ells):
                best = d
        radii[i] = best
    return radii


def _gamepad_thickness(x, y):
    g = math.exp(-((abs(x) - 0.050) ** 2 + (y + 0.022) ** 2) / (2 * 0.018**2))
    return GAMEPAD_THICKNESS + GAMEPAD_GRIP_EXTRA * g


def _slab(centre, radius_at, n_theta, n_s):
    """The gamepad's rounded slab over an outline star-shaped about
    ``centre`` (``radius_at(theta)``: distance from ``centre`` to the outline
    in direction theta): flat underneath, ``_gamepad_thickness`` on top,
    rounded to the rim by the profile (1 - s^4)^(1/4); not centred."""
    cx, cy = centre
    rad = [radius_at(2.0 * math.pi * i / n_theta) for i in range(n_theta)]
    # rings s in (0, 1), denser towards the rim; rim (s = 1) is shared.
    s_vals = [math.sin(0.5 * math.pi * k / n_s) for k in range(1, n_s)]
    verts = [
        (cx, cy, _gamepad_thickness(cx, cy) - 0.5 * GAMEPAD_THICKNESS),
        (cx, cy, -0.5 * GAMEPAD_THICKNESS),
    ]
    top_rings, bot_rings = [], []
    for s in s_vals:
        prof = (1.0 - s**4) ** 0.25
        top = len(verts)
        for i in range(n_theta):
            th = 2.0 * math.pi * i / n_theta
            x, y = cx + s * rad[i] * math.cos(th), cy + s * rad[i] * math.sin(th)
            verts.append((x, y, (_gamepad_thickness(x, y) - 0.5 * GAMEPAD_THICKNESS) * prof))
        bot = len(verts)
        for i in range(n_theta):
            th = 2.0 * math.pi * i / n_theta
            x, y = cx + s * rad[i] * math.cos(th), cy + s * rad[i] * math.sin(th)
            verts.append((x, y, -0.5 * GAMEPAD_THICKNESS * prof))
        top_rings.append(top)
        bot_rings.append(bot)
    rim = len(verts)
    for i in range(n_theta):
        th = 2.0 * math.pi * i / n_theta
        verts.append((cx + rad[i] * math.cos(th), cy + rad[i] * math.sin(th), 0.0))
    faces = []
    n = n_theta
    for i in range(n):  # top centre fan (counter-clockwise seen from +z: outward up)
        faces.append((0, top_rings[0] + i, top_rings[0] + (i + 1) % n))
        faces.append((1, bot_rings[0] + (i + 1) % n, bot_rings[0] + i))
    chain_top = top_rings + [rim]
    chain_bot = bot_rings + [rim]
    for j in range(len(chain_top) - 1):
        a0, a1 = chain_top[j], chain_top[j + 1]
        b0, b1 = chain_bot[j], chain_bot[j + 1]
        for i in range(n):
            i1 = (i + 1) % n
            faces.append((a0 + i, a1 + i, a1 + i1))
            faces.append((a0 + i, a1 + i1, a0 + i1))
            faces.append((b0 + i, b1 + i1, b1 + i))
            faces.append((b0 + i, b0 + i1, b1 + i1))
    return np.array(verts), np.array(faces, dtype=int)


def _gamepad_raw(n_theta=120, n_s=14):
    rad = _gamepad_outline(n_theta)
    return _slab(
        (0.0, 0.0),
        lambda th: rad[int(round(th * n_theta / (2.0 * math.pi))) % n_theta],
        n_theta,
        n_s,
    )


def make_gamepad(n_theta=120, n_s=14):
    verts, faces = _gamepad_raw(n_theta, n_s)
    return _centre(verts), faces


def gamepad_offset() -> np.ndarray:
    """Centre of the bounding box of the (fine) gamepad mesh before centring:
    the body frame of the gamepad is there."""
    verts, _ = _gamepad_raw()
    return 0.5 * (verts.min(axis=0) + verts.max(axis=0))


def _ellipse_radius(ell, theta: float) -> float:
    """Distance from an ellipse's centre to its boundary in direction theta."""
    _, (a, b), ang = ell
    c, s = math.cos(theta - ang), math.sin(theta - ang)
    return 1.0 / math.sqrt((c / a) ** 2 + (s / b) ** 2)


#: The gamepad's convex pieces (its collision geometry): the body and the two
#: grips, each the rounded slab over one of the outline's ellipses.
GAMEPAD_PARTS = (
    ("body", GAMEPAD_BODY),
    ("grip_left", GAMEPAD_GRIPS[0]),
    ("grip_right", GAMEPAD_GRIPS[1]),
)


def make_gamepad_part(name: str, n_theta=20, n_s=3):
    """One convex piece of the gamepad (``GAMEPAD_PARTS``) in the gamepad's
    body frame; their union is the gamepad's outline (the union of the
    ellipses).  Each is nearly convex (the grips' thickening bump), and the
    collision geometry is each piece's convex hull (``drake:declare_convex``),
    so the gamepad keeps its real width: 68 mm across the body, where the
    convex hull of the whole was 96 mm, wider than the 2F-85's stroke."""
    ell = dict(GAMEPAD_PARTS)[name]
    verts, faces = _slab(ell[0], lambda th: _ellipse_radius(ell, th), n_theta, n_s)
    return verts - gamepad_offset(), faces


def _prism(poly, z0, z1):
    """Closed prism over a counter-clockwise simple polygon (fan-triangulable
    from its first vertex, i.e. convex), between heights z0 < z1."""
    n = len(poly)
    verts = [(x, y, z0) for x, y in poly] + [(x, y, z1) for x, y in poly]
    faces = []
    for k in range(1, n - 1):
        faces.append((0, k + 1, k))  # bottom, normal -z
        faces.append((n, n + k, n + k + 1))  # top, normal +z
    for k in range(n):
        k1 = (k + 1) % n
        faces.append((k, k1, n + k1))
        faces.append((k, n + k1, n + k))
    return verts, faces


def _annulus(cx, cy, r_out, r_in, z0, z1, n=32):
    verts, faces = [], []
    rings = []
    for r, z in ((r_out, z0), (r_out, z1), (r_in, z1), (r_in, z0)):
        rings.append(len(verts))
        for k in range(n):
            phi = 2.0 * math.pi * k / n
            verts.append((cx + r * math.cos(phi), cy + r * math.sin(phi), z))
    o0, o1, i1, i0 = rings
    for k in range(n):
        k1 = (k + 1) % n
        faces += [(o0 + k, o0 + k1, o1 + k1), (o0 + k, o1 + k1, o1 + k)]  # outer wall
        faces += [(o1 + k, o1 + k1, i1 + k1), (o1 + k, i1 + k1, i1 + k)]  # top
        faces += [(i1 + k, i1 + k1, i0 + k1), (i1 + k, i0 + k1, i0 + k)]  # inner wall
        faces += [(i0 + k, i0 + k1, o0 + k1), (i0 + k, o0 + k1, o0 + k)]  # bottom
    return verts, faces


def scissors_parts():
    """The scissors' convex pieces before centring: list of (name, polygon or
    ring, z0, z1).  Used by the mesh and by generate_sdf.py's collision boxes."""
    tb, tr = SCISSORS_BLADE_THICKNESS, SCISSORS_RING_THICKNESS
    blade_up = [(-0.012, -0.008), (0.008, -0.0075), (0.118, 0.001), (0.030, 0.010), (-0.012, 0.008)]
    blade_lo = [(x, -y) for x, y in reversed(blade_up)]
    (rx, ry0), (_, ry1) = SCISSORS_RING_CENTRES
    ro = SCISSORS_RING_OUTER
    # arm of the upper blade runs to the lower ring and vice versa (they cross at the pivot)
    arm_up = [
        (-0.012, 0.006),
        (rx + 0.55 * ro, ry1 + 0.75 * ro),
        (rx + 0.9 * ro, ry1 + 0.1 * ro),
        (-0.012, -0.006),
    ]
    arm_lo = [(x, -y) for x, y in reversed(arm_up)]
    return [
        ("blade_a", blade_up, -0.5 * tr + tb, -0.5 * tr + 2 * tb),
        ("blade_b", blade_lo, -0.5 * tr, -0.5 * tr + tb),
        ("arm_a", _ccw(arm_up), -0.5 * tr + tb, -0.5 * tr + 2 * tb),
        ("arm_b", _ccw(arm_lo), -0.5 * tr, -0.5 * tr + tb),
        ("ring_a", (rx, ry1), -0.5 * tr, 0.5 * tr),
        ("ring_b", (rx, ry0), -0.5 * tr, 0.5 * tr),
    ]


def _ccw(poly):
    area = 0.0
    for (x0, y0), (x1, y1) in zip(poly, poly[1:] + poly[:1], strict=True):
        area += x0 * y1 - x1 * y0
    return poly if area > 0 else list(reversed(poly))


def scissors_offset() -> np.ndarray:
    verts, _ = _scissors_raw()
    return 0.5 * (verts.min(axis=0) + verts.max(axis=0))


def _scissors_raw():
    verts, faces = [], []
    for name, geom, z0, z1 in scissors_parts():
        if name.startswith("ring"):
            v, f = _annulus(geom[0], geom[1], SCISSORS_RING_OUTER, SCISSORS_RING_INNER, z0, z1)
        else:
            v, f = _prism(_ccw(geom), z0, z1)
        base = len(verts)
        verts += v
        faces += [(a + base, b + base, c + base) for a, b, c in f]
    return np.array(verts), np.array(faces, dtype=int)


def make_scissors():
    verts, faces = _scissors_raw()
    return verts - scissors_offset(), faces


def _centre(verts: np.ndarray) -> np.ndarray:
    return verts - 0.5 * (verts.min(axis=0) + verts.max(axis=0))


# name: (builder, header, crease angle in degrees or None for smooth shading).
# The banana and the gamepad are smooth surfaces (the gamepad's largest
# dihedral angles, up to 90 degrees, are sampling artefacts along the spokes
# where its outline ellipses meet, best hidden by smooth shading); the
# scissors are flat plates with sharp edges but round ring walls.
MESHES = {
    "banana": (
        make_banana,
        "Banana: swept capsule, radius 18 mm, along a 0.16 m-radius arc in the xy plane.",
        None,
    ),
    "gamepad": (
        make_gamepad,
        "Gamepad: rounded slab, body ellipse plus two grips, 30-40 mm thick.",
        None,
    ),
    **{
        f"gamepad_{part}": (
            (lambda part=part: make_gamepad_part(part)),
            f"Gamepad, convex piece '{part}' (20 x 3 samples): its convex hull is a collision "
            "geometry.",
            None,
        )
        for part, _ in GAMEPAD_PARTS
    },
    "scissors": (
        make_scissors,
        "Scissors: two 2.5 mm blades in two layers, arms, two 8 mm handle rings.",
        30.0,
    ),
}


def generate(out_dir: Path) -> list[Path]:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, (fn, header, crease_deg) in MESHES.items():
        verts, faces = fn()
        path = out_dir / f"{name}.obj"
        write_obj(path, verts, faces, header, crease_deg)
        written.append(path)
    return written


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE / "meshes"
    for p in generate(out):
        print(p)
