#!/usr/bin/env python3
"""Writes every SDF of the ``egrasp_models`` package from the dimension tables
in ``egrasp_drake/systems/models.py`` (the single source of truth).

    python models/generate_sdf.py [OUT_DIR]      (default: models/)

Inertias come from the shapes (uniform density per body, composite of the
primitives, or the closed mesh for the mesh objects).  Output is
byte-for-byte reproducible; a test checks the committed files match.
Needs only numpy (no pydrake).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

import generate_meshes as gm  # noqa: E402

from egrasp_drake.systems import models  # noqa: E402

PI = math.pi
PKG = f"package://{models.PACKAGE_NAME}"


# ---------------------------------------------------------------------------
# Small maths


def rpy_matrix(r, p, y):
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def rpy_of(R: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw of a rotation matrix (the inverse of :func:`rpy_matrix`, pitch within
    (-pi/2, pi/2))."""
    pitch = math.asin(max(-1.0, min(1.0, -float(R[2, 0]))))
    return math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])


def num(v: float) -> str:
    """``v`` as SDF text: 9 significant digits, 0 below 1e-12."""
    v = float(v)
    if abs(v) < 1e-12:
        return "0"
    return f"{v:.9g}"


def pose(xyz=(0, 0, 0), rpy=(0, 0, 0), relative_to=None) -> str:
    rel = f' relative_to="{relative_to}"' if relative_to else ""
    return f"<pose{rel}>{' '.join(num(v) for v in (*xyz, *rpy))}</pose>"


class Shape:
    """A primitive in a body: kind, dims, pose (xyz, rpy) in the body frame."""

    def __init__(self, kind, dims, xyz=(0, 0, 0), rpy=(0, 0, 0), name=None):
        self.kind, self.dims, self.xyz, self.rpy, self.name = (
            kind,
            tuple(dims),
            tuple(xyz),
            tuple(rpy),
            name,
        )

    def volume(self):
        d = self.dims
        if self.kind == "box":
            return d[0] * d[1] * d[2]
        if self.kind == "cylinder":
            return PI * d[0] ** 2 * d[1]
        if self.kind == "capsule":
            return PI * d[0] ** 2 * d[1] + 4.0 / 3.0 * PI * d[0] ** 3
        if self.kind == "sphere":
            return 4.0 / 3.0 * PI * d[0] ** 3
        if self.kind == "ellipsoid":
            return 4.0 / 3.0 * PI * d[0] * d[1] * d[2]
        raise ValueError(self.kind)

    def unit_inertia_local(self):
        """Inertia about the shape's centroid, per unit mass, in its own frame."""
        d = self.dims
        if self.kind == "box":
            a, b, c = d
            return np.diag([b * b + c * c, a * a + c * c, a * a + b * b]) / 12.0
        if self.kind == "cylinder":
            r, h = d
            ixx = (3 * r * r + h * h) / 12.0
            return np.diag([ixx, ixx, r * r / 2.0])
        if self.kind == "capsule":
            r, h = d
            mc = PI * r * r * h
            mh = 2.0 / 3.0 * PI * r**3
            m = mc + 2 * mh
            izz = mc * r * r / 2 + 2 * mh * 2 * r * r / 5
            ixx = mc * (r * r / 4 + h * h / 12) + 2 * mh * (
                2 * r * r / 5 + h * h / 4 + 3 * h * r / 8
            )
            return np.diag([ixx, ixx, izz]) / m
        if self.kind == "sphere":
            return np.eye(3) * 0.4 * d[0] ** 2
        if self.kind == "ellipsoid":
            a, b, c = d
            return np.diag([b * b + c * c, a * a + c * c, a * a + b * b]) / 5.0
        raise ValueError(self.kind)

    def geometry(self) -> str:
        d = self.dims
        if self.kind == "box":
            return f"<box><size>{num(d[0])} {num(d[1])} {num(d[2])}</size></box>"
        if self.kind == "cylinder":
            return f"<cylinder><radius>{num(d[0])}</radius><length>{num(d[1])}</length></cylinder>"
        if self.kind == "capsule":
            return f"<capsule><radius>{num(d[0])}</radius><length>{num(d[1])}</length></capsule>"
        if self.kind == "sphere":
            return f"<sphere><radius>{num(d[0])}</radius></sphere>"
        if self.kind == "ellipsoid":
            return f"<ellipsoid><radii>{num(d[0])} {num(d[1])} {num(d[2])}</radii></ellipsoid>"
        raise ValueError(self.kind)


def composite_inertia(shapes, mass):
    """(com, inertia about com in the body frame) of uniform-density shapes."""
    vols = np.array([s.volume() for s in shapes])
    masses = mass * vols / vols.sum()
    coms = np.array([s.xyz for s in shapes], dtype=float)
    com = (masses[:, None] * coms).sum(axis=0) / mass
    inertia = np.zeros((3, 3))
    for s, m, c in zip(shapes, masses, coms, strict=True):
        R = rpy_matrix(*s.rpy)
        inertia += m * (R @ s.unit_inertia_local() @ R.T)
        dv = c - com
        inertia += m * (dv @ dv * np.eye(3) - np.outer(dv, dv))
    return com, inertia


def inertial(mass, com, inertia) -> str:
    (ixx, ixy, ixz), (_, iyy, iyz), (_, _, izz) = np.asarray(inertia)
    return (
        f"<inertial>{pose(com)}<mass>{num(mass)}</mass><inertia>"
        f"<ixx>{num(ixx)}</ixx><ixy>{num(ixy)}</ixy><ixz>{num(ixz)}</ixz>"
        f"<iyy>{num(iyy)}</iyy><iyz>{num(iyz)}</iyz><izz>{num(izz)}</izz>"
        f"</inertia></inertial>"
    )


def compliant(modulus, hint, mu, dissipation=models.CONTACT["hunt_crossley_dissipation"]) -> str:
    return (
        "<drake:proximity_properties><drake:compliant_hydroelastic/>"
        f"<drake:hydroelastic_modulus>{num(modulus)}</drake:hydroelastic_modulus>"
        f"<drake:mesh_resolution_hint>{num(hint)}</drake:mesh_resolution_hint>"
        f"<drake:hunt_crossley_dissipation>{num(dissipation)}</drake:hunt_crossley_dissipation>"
        f"<drake:mu_dynamic>{num(mu)}</drake:mu_dynamic><drake:mu_static>{num(mu)}</drake:mu_static>"
        "</drake:proximity_properties>"
    )


def support_props(mu) -> str:
    """Static supports: compliant hydroelastic, 10 x stiffer than the objects
    (1e8 Pa on a 4 cm slab: sub-micrometre sinkage).  Rigid-hydroelastic
    supports made thin flat objects (phone, scissors, tape) jump or go NaN at
    5 ms with SAP, and so did a 1e9 Pa support with flat-faced light objects;
    see models/README.md."""
    return compliant(models.CONTACT["support_modulus"], 0.1, mu)


def rigid(mu) -> str:
    return (
        "<drake:proximity_properties><drake:rigid_hydroelastic/>"
        f"<drake:mu_dynamic>{num(mu)}</drake:mu_dynamic><drake:mu_static>{num(mu)}</drake:mu_static>"
        "</drake:proximity_properties>"
    )


def point_props(mu) -> str:
    return (
        "<drake:proximity_properties>"
        f"<drake:mu_dynamic>{num(mu)}</drake:mu_dynamic><drake:mu_static>{num(mu)}</drake:mu_static>"
        "</drake:proximity_properties>"
    )


def rgba(c) -> str:
    values = " ".join(num(v) for v in c)
    return f"<material><diffuse>{values}</diffuse><ambient>{values}</ambient></material>"


def visual(name, s: Shape, color, geometry=None) -> str:
    return (
        f'<visual name="{name}">{pose(s.xyz, s.rpy)}<geometry>{geometry or s.geometry()}</geometry>'
        f"{rgba(color)}</visual>"
    )


def collision(name, s: Shape, props, geometry=None) -> str:
    return (
        f'<collision name="{name}">{pose(s.xyz, s.rpy)}'
        f"<geometry>{geometry or s.geometry()}</geometry>{props}</collision>"
    )


def link(name, body: str, pose_str="") -> str:
    return f'<link name="{name}">{pose_str}{body}</link>'


def sdf_document(model_name, body, comment, static=False) -> str:
    st = "<static>true</static>" if static else ""
    return (
        '<?xml version="1.0"?>\n'
        f"<!-- {comment.strip()}\n"
        "     Generated by models/generate_sdf.py from egrasp_drake/systems/models.py;"
        " do not edit by hand. -->\n"
        '<sdf version="1.9" xmlns:drake="http://drake.mit.edu">\n'
        f'<model name="{model_name}">{st}\n{body}\n</model>\n</sdf>\n'
    ).replace("><", ">\n<")


def shapes_link(name, shapes, mass, color, props, pose_str="", extra=""):
    com, inertia = composite_inertia(shapes, mass)
    parts = [inertial(mass, com, inertia)]
    for i, s in enumerate(shapes):
        cname = s.name or f"part{i}"
        parts.append(visual(f"{cname}_visual", s, color))
        parts.append(collision(cname, s, props))
    return link(name, "".join(parts) + extra, pose_str)


def sdf_joint(
    name, parent, child, xyz, rpy, lower, upper, velocity, effort, kind="revolute", axis=(0, 0, 1)
) -> str:
    """A joint (``kind`` revolute or prismatic) about / along ``axis`` of its frame."""
    ax = " ".join(num(v) for v in axis)
    return (
        f'<joint name="{name}" type="{kind}">{pose(xyz, rpy, relative_to=parent)}'
        f"<parent>{parent}</parent><child>{child}</child>"
        f"<axis><xyz>{ax}</xyz><limit><lower>{num(lower)}</lower><upper>{num(upper)}</upper>"
        f"<effort>{num(effort)}</effort><velocity>{num(velocity)}</velocity></limit>"
        "<dynamics><damping>0.1</damping></dynamics></axis></joint>"
    )


# ---------------------------------------------------------------------------
# Arms

ARM_GREY = (0.82, 0.82, 0.85, 1.0)
ARM_DARK = (0.25, 0.25, 0.3, 1.0)
ARM_MU = 0.6


def cyl_between(p0, p1, r, name=None):
    """A cylinder from p0 to p1 (both on a body axis: x, y or z)."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    axis = int(np.argmax(np.abs(d)))
    L = float(np.linalg.norm(d))
    rpy = {0: (0, PI / 2, 0), 1: (PI / 2, 0, 0), 2: (0, 0, 0)}[axis]
    return Shape("cylinder", (r, L), tuple((p0 + p1) / 2), rpy, name)


def cyl_axis(centre, axis, r, L, name=None):
    rpy = {"x": (0, PI / 2, 0), "y": (PI / 2, 0, 0), "z": (0, 0, 0)}[axis]
    return Shape("cylinder", (r, L), centre, rpy, name)


def arm_joint(arm: models.ArmModel, i: int, parent, child, xyz, rpy) -> str:
    """``joint{i}`` of ``arm`` (1-based): its kind, axis and limits from the model."""
    k = i - 1
    return sdf_joint(
        f"joint{i}",
        parent,
        child,
        xyz,
        rpy,
        arm.joint_lower[k],
        arm.joint_upper[k],
        arm.velocity_limit[k],
        arm.effort_limit[k],
        kind=arm.joint_types[k],
        axis=arm.joint_axes[k],
    )


def arm_sdf(
    arm: models.ArmModel, joints, links_shapes, base_shapes, base_mass, flange_xyz, filters, comment
):
    """joints: list of (xyz, rpy) of joint i in link i-1 (base for joint1)."""
    parts = [shapes_link("base", base_shapes, base_mass, ARM_DARK, point_props(ARM_MU))]
    parent = "base"
    for i, ((xyz, rpy), shapes, mass) in enumerate(
        zip(joints, links_shapes, arm.link_masses, strict=True), start=1
    ):
        child = f"link{i}"
        parts.append(arm_joint(arm, i, parent, child, xyz, rpy))
        color = ARM_GREY if i % 2 else ARM_DARK
        parts.append(
            shapes_link(
                child,
                shapes,
                mass,
                color,
                point_props(ARM_MU),
                pose_str=pose(relative_to=f"joint{i}"),
            )
        )
        parent = child
    parts.append(f'<frame name="flange" attached_to="link6">{pose(flange_xyz)}</frame>')
    for gname, members in filters:
        parts.append(
            f'<drake:collision_filter_group name="{gname}">'
            + "".join(f"<drake:member>{m}</drake:member>" for m in members)
            + "<drake:ignored_collision_filter_group>"
            f"{gname}</drake:ignored_collision_filter_group></drake:collision_filter_group>"
        )
    return sdf_document(arm.name, "".join(parts), comment)


def elfin5_sdf():
    a = models.ELFIN5
    joints = [
        ((0, 0, 0.22), (0, 0, 0)),
        ((0, 0, 0), (PI / 2, 0, 0)),
        ((0, 0.38, 0), (PI, 0, PI / 2)),
        ((0, 0, 0), (PI / 2, 0, PI / 2)),
        ((0, 0, 0.42), (-PI / 2, 0, 0)),
        ((0, 0, 0), (PI / 2, 0, 0)),
    ]
    base = [cyl_between((0, 0, 0), (0, 0, 0.13), 0.075, "base_column")]
    links = [
        # link1: column up to the shoulder, shoulder motor along joint2's axis (link1's y)
        [
            cyl_between((0, 0, -0.085), (0, 0, -0.02), 0.065, "column"),
            cyl_axis((0, 0, 0), "y", 0.062, 0.15, "shoulder_housing"),
        ],
        # link2: upper arm along y to the elbow at y = 0.38
        [cyl_between((0, 0.075, 0), (0, 0.315, 0), 0.045, "upper_arm")],
        # link3: elbow housing about joint3 (z)
        [cyl_axis((0, 0, 0), "z", 0.055, 0.13, "elbow_housing")],
        # link4: forearm along z to the wrist at z = 0.42
        [cyl_between((0, 0, 0.07), (0, 0, 0.365), 0.04, "forearm")],
        # link5: wrist housing about joint5 (z)
        [cyl_axis((0, 0, 0), "z", 0.045, 0.11, "wrist_housing")],
        # link6: wrist-3 and flange along z to 0.1565
        [cyl_between((0, 0, 0.052), (0, 0, 0.1565), 0.04, "flange_column")],
    ]
    filters = [("shoulder", ["base", "link1", "link2"]), ("wrist", ["link4", "link5", "link6"])]
    return arm_sdf(
        a,
        joints,
        links,
        base,
        2.0,
        (0, 0, 0.1565),
        filters,
        "Elfin5-like 6-DoF arm: the vendor's public joint origins and limits, primitive links.\n"
        "     Frames: base (on the mounting surface, z up), flange (tool flange face, z out).",
    )


def ur10_class_sdf():
    a = models.UR10_CLASS
    dh = models.UR10_DH
    d1, a2, a3, d4, d5, d6 = dh["d1"], dh["a2"], dh["a3"], dh["d4"], dh["d5"], dh["d6"]
    # Standard DH: joint i+1's frame in link i's frame = Tz(d_i) Tx(a_i) Rx(alpha_i).
    # joint1 is turned by pi about z so that the zero pose stretches along +x of base.
    joints = [
        ((0, 0, 0), (0, 0, PI)),
        ((0, 0, d1), (PI / 2, 0, 0)),
        ((a2, 0, 0), (0, 0, 0)),
        ((a3, 0, 0), (0, 0, 0)),
        ((0, 0, d4), (PI / 2, 0, 0)),
        ((0, 0, d5), (-PI / 2, 0, 0)),
    ]
    # Real UR10 offsets along the parallel joint axes (z2, z3, z4): the upper
    # arm runs 0.176 m out along z2, the forearm 0.049 m, the wrist at d4.
    base = [cyl_between((0, 0, 0), (0, 0, 0.05), 0.09, "base_column")]
    links = [
        [
            cyl_between((0, 0, 0.05), (0, 0, d1 - 0.075), 0.075, "column"),
            cyl_axis((0, -0.09, d1), "y", 0.075, 0.18, "shoulder_housing"),
        ],
        [
            cyl_axis((0, 0, 0.176), "z", 0.075, 0.09, "shoulder_cap"),
            cyl_between((-0.07, 0, 0.176), (a2 + 0.06, 0, 0.176), 0.054, "upper_arm"),
            cyl_axis((a2, 0, 0.12), "z", 0.06, 0.18, "elbow_housing"),
        ],
        [cyl_between((-0.06, 0, 0.049), (a3 + 0.05, 0, 0.049), 0.043, "forearm")],
        [cyl_axis((0, 0, 0.1), "z", 0.046, 0.13, "wrist1_housing")],
        [cyl_axis((0, 0, 0.058), "z", 0.046, 0.12, "wrist2_housing")],
        [cyl_between((0, 0, 0.03), (0, 0, d6), 0.045, "wrist3_flange")],
    ]
    filters = [
        ("shoulder", ["base", "link1", "link2"]),
        ("wrist", ["link3", "link4", "link5", "link6"]),
    ]
    return arm_sdf(
        a,
        joints,
        links,
        base,
        4.0,
        (0, 0, d6),
        filters,
        "Long-reach (about 1.3 m) 6-DoF arm with the public UR10 Denavit-Hartenberg kinematics\n"
        "     (d1 0.1273, a2 -0.612, a3 -0.5723, d4 0.163941, d5 0.1157, d6 0.0922) and primitive "
        "links.\n"
        "     Frames: base (z up), flange (z out of the flange).",
    )


def floating_hand_sdf():
    """The free-floating hand (models.FLOATING_HAND): six actuated joints in a chain, no
    geometry; their links a token mass with the inertia of a 2 cm sphere."""
    a = models.FLOATING_HAND

    def token(mass):  # (a solid 2 cm sphere's inertia: 2/5 m r^2)
        return inertial(mass, (0, 0, 0), 0.4 * mass * 0.02**2 * np.eye(3))

    parts = [link("base", token(0.05))]
    parent = "base"
    for i, mass in enumerate(a.link_masses, start=1):
        child = f"link{i}"
        parts.append(arm_joint(a, i, parent, child, (0, 0, 0), (0, 0, 0)))
        parts.append(link(child, token(mass), pose(relative_to=f"joint{i}")))
        parent = child
    parts.append(f'<frame name="flange" attached_to="link6">{pose(rpy=(PI, 0, 0))}</frame>')
    return sdf_document(
        a.name,
        "".join(parts),
        "A free-floating hand: the gripper's mount on six actuated joints (x, y, z\n"
        "     prismatic, then yaw, pitch, roll about z, y, x), no geometry, token masses.\n"
        "     Frames: base (z up), flange (z out of the flange: down at zero).",
    )


# ---------------------------------------------------------------------------
# Grippers

HAND_COLOR = (0.15, 0.15, 0.17, 1.0)
FINGER_COLOR = (0.5, 0.5, 0.55, 1.0)
PAD_COLOR = (0.85, 0.45, 0.1, 1.0)
#: the compliant rubber layer of each pad, on the finger's inner face (m)
PAD_LAYER = 0.002


def gripper_sdf(g: models.GripperModel, comment):
    """Housing, two fingers on prismatic joints (the right one mimics the
    left), each a velocity-servo drive with the grip force as its effort
    limit (see ``GripperModel``); compliant hydroelastic pads."""
    hx, hy, hz = g.housing
    t, w, L, pl = g.pad_thickness, g.pad_width, g.finger_length, g.pad_length
    housing = Shape("box", (hx, hy, hz), (0, 0, hz / 2), name="housing")
    parts = [
        shapes_link("base", [housing], g.mass - 2 * g.finger_mass, HAND_COLOR, point_props(0.6))
    ]
    # Fingers: at q = 0 the pad's inner face is at x = 0; q > 0 opens outwards.
    for side, sign in (("left", -1.0), ("right", 1.0)):
        upper_len = L - pl
        upper = Shape(
            "box", (t, w, upper_len), (sign * t / 2, 0, hz + upper_len / 2), name="finger"
        )
        pad = Shape("box", (t, w, pl), (sign * t / 2, 0, hz + L - pl / 2), name="pad")
        # the pad: a rubber layer on the rigid finger (a compliant box as thick as the whole finger
        # pushes along the approach wherever an object is nearer its tip face than its half
        # thickness, 3.2 mm: a thin object pinched by the fingertips is squeezed out)
        lt = min(PAD_LAYER, t)
        layer = Shape("box", (lt, w, pl), (sign * lt / 2, 0, hz + L - pl / 2), name="pad")
        backing = Shape(
            "box",
            (t - lt, w, pl),
            (sign * (lt + (t - lt) / 2), 0, hz + L - pl / 2),
            name="pad_backing",
        )
        com, inertia = composite_inertia([upper, pad], g.finger_mass)
        body = (
            inertial(g.finger_mass, com, inertia)
            + visual("finger_visual", upper, FINGER_COLOR)
            + visual("pad_visual", pad, PAD_COLOR)
            + collision("finger", upper, point_props(models.CONTACT["pad_mu"]))
            + (
                collision("pad_backing", backing, point_props(models.CONTACT["pad_mu"]))
                if t > lt
                else ""
            )
            + collision("pad", layer, compliant(g.pad_modulus, 0.01, models.CONTACT["pad_mu"]))
        )
        parts.append(
            f'<joint name="{side}_finger_joint" type="prismatic">{pose(relative_to="base")}'
            f"<parent>base</parent><child>{side}_finger</child>"
            f"<axis><xyz>{num(sign)} 0 0</xyz><limit><lower>0</lower>"
            f"<upper>{num(g.max_opening / 2)}</upper><effort>{num(g.default_force)}</effort>"
            f"<velocity>{num(g.finger_speed)}</velocity></limit>"
            "<dynamics><damping>1</damping></dynamics></axis>"
            f'<drake:controller_gains p="{num(g.kp)}" d="{num(g.kd)}"/>'
            # one motor and a symmetric linkage in the real grippers: the right finger mimics the
            # left one
            + (
                '<drake:mimic joint="left_finger_joint" multiplier="1" offset="0"/>'
                if side == "right"
                else ""
            )
            + "</joint>"
        )
        parts.append(link(f"{side}_finger", body, pose(relative_to=f"{side}_finger_joint")))
    parts.append(f'<frame name="mount" attached_to="base">{pose()}</frame>')
    parts.append(
        f'<frame name="grasp_frame" attached_to="base">{pose((0, 0, g.grasp_depth))}</frame>'
    )
    parts.append(
        '<drake:collision_filter_group name="hand">'
        "<drake:member>base</drake:member><drake:member>left_finger</drake:member>"
        "<drake:member>right_finger</drake:member>"
        "<drake:ignored_collision_filter_group>hand</drake:ignored_collision_filter_group>"
        "</drake:collision_filter_group>"
    )
    return sdf_document(g.name, "".join(parts), comment)


# ---------------------------------------------------------------------------
# Camera


def d455_sdf():
    c = models.D455
    sx, sy, sz = c.size
    box = Shape("box", c.size, name="body")
    glass = Shape("box", (sx - 0.01, sy - 0.008, 0.001), (0, 0, sz / 2 - 0.0004), name="glass")
    com, inertia = composite_inertia([box], c.mass)
    body = (
        inertial(c.mass, com, inertia)
        + visual("body_visual", box, (0.55, 0.57, 0.6, 1.0))
        + visual("glass_visual", glass, (0.05, 0.05, 0.05, 1.0))
        + collision("body", box, point_props(0.5))
    )
    parts = [
        link("d455", body),
        f'<frame name="mount" attached_to="d455">{pose((0, 0, -sz / 2))}</frame>',
        f'<frame name="depth_optical" attached_to="d455">{pose(c.depth_origin)}</frame>',
    ]
    return sdf_document(
        "d455",
        "".join(parts),
        "Intel RealSense D455 body (124 x 26 x 29 mm box; x along the length, y down, z forward).\n"
        "     Frames: d455 (body centre), mount (back face centre), depth_optical (left imager,\n"
        "     Drake camera convention +z forward, +x right, +y down). Intrinsics come from "
        "CameraConfig.",
    )


# ---------------------------------------------------------------------------
# Environment

WOOD = (0.72, 0.58, 0.42, 1.0)
WHITE = (0.92, 0.92, 0.9, 1.0)


def static_link(name, shapes, props_for, color, mass=10.0, extra=""):
    com, inertia = composite_inertia(shapes, mass)
    parts = [inertial(mass, com, inertia)]
    for s in shapes:
        parts.append(visual(f"{s.name}_visual", s, color))
        props = props_for(s)
        if props is not None:
            parts.append(collision(s.name, s, props))
    return link(name, "".join(parts) + extra)


def table_sdf():
    lx, ly, h = models.TABLE.size
    top_t = 0.04
    shapes = [Shape("box", (lx, ly, top_t), (0, 0, -top_t / 2), name="top")]
    for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
        shapes.append(
            Shape(
                "box",
                (0.05, 0.05, h - top_t),
                (sx * (lx / 2 - 0.05), sy * (ly / 2 - 0.05), -top_t - (h - top_t) / 2),
                name=f"leg{i}",
            )
        )
    tmu = models.CONTACT["table_mu"]
    body = static_link(
        "table",
        shapes,
        lambda s: support_props(tmu) if s.name == "top" else point_props(tmu),
        WOOD,
        30.0,
    )
    body = body.replace(
        "</link>", f'</link><frame name="table_top" attached_to="table">{pose()}</frame>'
    )
    return sdf_document(
        "table",
        body,
        "Table 1.6 x 1.2 m, top surface at z = 0 of the model frame, 0.75 m high; stiff "
        "compliant-hydroelastic top (E 1e8 Pa).\n"
        "     Weld its 'table' body (or frame 'table_top') to the world.",
    )


def inclined_board_sdf():
    ang = models.INCLINE_ANGLE
    L, W, T = 0.40, 0.40, 0.02
    # The board's bottom face rests with its lower edge at x = -L cos/2 on z = 0.
    x0 = -0.5 * L * math.cos(ang)
    # board centre: from the lower bottom edge go L/2 up the slope and T/2 along the normal
    up = np.array([math.cos(ang), 0, math.sin(ang)])
    nrm = np.array([-math.sin(ang), 0, math.cos(ang)])
    edge = np.array([x0, 0, 0])
    centre = edge + 0.5 * L * up + 0.5 * T * nrm
    top_centre = edge + 0.5 * L * up + T * nrm
    high = edge + L * up
    rpy = (0, -ang, 0)
    shapes = [
        Shape("box", (L, W, T), tuple(centre), rpy, name="board"),
        # vertical back support under the high edge
        Shape("box", (0.02, W, high[2]), (high[0] - 0.01, 0, high[2] / 2), name="support"),
        # lip at the lower edge, standing on the board
        Shape("box", (0.01, W, 0.02), tuple(edge + 0.005 * up + (T + 0.01) * nrm), rpy, name="lip"),
    ]
    body = static_link("inclined_board", shapes, lambda s: support_props(0.8), WHITE, 3.0)
    body = body.replace(
        "</link>",
        '</link><frame name="surface" attached_to="inclined_board">'
        f"{pose(top_centre, rpy)}</frame>",
    )
    return sdf_document(
        "inclined_board",
        body,
        "Board inclined 30 degrees (rising along +x), 0.4 x 0.4 m, 2 cm lip at the lower edge;\n"
        "     stands on z = 0 of its model frame. Frame 'surface': top face centre, z normal, "
        "x uphill.",
    )


def bin_sdf():
    lx, ly, h = models.BIN.size
    t = 0.01
    shapes = [
        Shape("box", (lx, ly, t), (0, 0, t / 2), name="floor"),
        Shape("box", (t, ly, h), (lx / 2 - t / 2, 0, h / 2), name="wall_px"),
        Shape("box", (t, ly, h), (-lx / 2 + t / 2, 0, h / 2), name="wall_nx"),
        Shape("box", (lx - 2 * t, t, h), (0, ly / 2 - t / 2, h / 2), name="wall_py"),
        Shape("box", (lx - 2 * t, t, h), (0, -ly / 2 + t / 2, h / 2), name="wall_ny"),
    ]
    body = static_link("bin", shapes, lambda s: support_props(0.6), (0.3, 0.45, 0.7, 1.0), 2.0)
    body = body.replace(
        "</link>", f'</link><frame name="floor" attached_to="bin">{pose((0, 0, t))}</frame>'
    )
    return sdf_document(
        "bin",
        body,
        "Open bin 0.40 x 0.30 x 0.12 m with 1 cm walls, standing on z = 0 of its model frame;\n"
        "     frame 'floor' on the inner floor centre. Stiff compliant hydroelastic (E 1e8 Pa).",
    )


# ---------------------------------------------------------------------------
# Objects

OBJ_COLORS = {
    "pen": (0.1, 0.2, 0.8, 1.0),
    "banana": (0.95, 0.85, 0.2, 1.0),
    "apple": (0.8, 0.1, 0.1, 1.0),
    "bottle": (0.6, 0.8, 0.95, 1.0),
    "can": (0.85, 0.1, 0.15, 1.0),
    "gamepad": (0.15, 0.15, 0.15, 1.0),
    "scissors": (0.9, 0.4, 0.1, 1.0),
    "glasses_case": (0.3, 0.2, 0.15, 1.0),
    "mobile_phone": (0.05, 0.05, 0.08, 1.0),
    "box": (0.7, 0.55, 0.35, 1.0),
    "tape": (0.85, 0.8, 0.6, 1.0),
    "glue": (0.9, 0.9, 0.2, 1.0),
    "cup": (0.95, 0.95, 0.95, 1.0),
    "mouse": (0.4, 0.4, 0.45, 1.0),
    # the YCB scans' (baked into their glTF copies by models/import_ycb.py)
    "ycb_cracker_box": (0.75, 0.15, 0.1, 1.0),
    "ycb_sugar_box": (0.95, 0.9, 0.55, 1.0),
    "ycb_soup_can": (0.8, 0.2, 0.15, 1.0),
    "ycb_mustard_bottle": (0.95, 0.8, 0.1, 1.0),
    "ycb_gelatin_box": (0.85, 0.2, 0.3, 1.0),
    "ycb_potted_meat_can": (0.25, 0.35, 0.7, 1.0),
}


def ring_boxes(r_out, r_in, z0, z1, n, name, offset=(0, 0)):
    rm, tr = 0.5 * (r_out + r_in), r_out - r_in
    chord = 2 * r_out * math.tan(PI / n)  # outer corners touch: no gaps
    out = []
    for k in range(n):
        phi = 2 * PI * k / n
        out.append(
            Shape(
                "box",
                (tr, chord, z1 - z0),
                (offset[0] + rm * math.cos(phi), offset[1] + rm * math.sin(phi), 0.5 * (z0 + z1)),
                (0, 0, phi),
                name=f"{name}{k}",
            )
        )
    return out


#: mesh objects whose collision is a set of convex meshes (meshes/<mesh>_<part>.obj)
CONVEX_PARTS = {"gamepad": tuple(part for part, _ in gm.GAMEPAD_PARTS)}


def object_shapes(o: models.ObjectModel):
    """(collision shapes, inertia shapes or None for mesh inertia, visual mesh or None)."""
    sx, sy, sz = o.size
    n = o.name
    if n == "pen":
        s = [Shape("cylinder", (sy / 2, sx), rpy=(0, PI / 2, 0), name="body")]
        return s, s, None
    if n in ("apple", "mouse"):
        s = [Shape("ellipsoid", (sx / 2, sy / 2, sz / 2), name="body")]
        return s, s, None
    if n in ("can", "glue"):
        s = [Shape("cylinder", (sx / 2, sz), name="body")]
        return s, s, None
    if n in ("glasses_case", "mobile_phone", "box"):
        s = [Shape("box", o.size, name="body")]
        return s, s, None
    if n == "bottle":
        body_h, neck_r = 0.165, 0.013
        s = [
            Shape("cylinder", (sx / 2, body_h), (0, 0, -sz / 2 + body_h / 2), name="body"),
            Shape(
                "cylinder", (neck_r, sz - body_h), (0, 0, sz / 2 - (sz - body_h) / 2), name="neck"
            ),
        ]
        return s, s, None
    if n == "tape":
        s = ring_boxes(sx / 2, 0.038, -sz / 2, sz / 2, 16, "ring")
        return s, s, None
    if n == "cup":
        r_out, wall, floor_t = 0.041, 0.005, 0.008
        cx = -sx / 2 + r_out  # cup axis; the handle reaches +x to the bbox edge
        s = [
            Shape(
                "cylinder",
                (r_out - wall / 2, floor_t),
                (cx, 0, -sz / 2 + floor_t / 2),
                name="floor",
            )
        ]
        s += ring_boxes(r_out, r_out - wall, -sz / 2 + floor_t, sz / 2, 16, "wall", (cx, 0))
        hx0 = cx + r_out - 0.002
        hx1 = sx / 2
        s += [
            Shape("box", (hx1 - hx0, 0.012, 0.01), ((hx0 + hx1) / 2, 0, 0.028), name="handle_top"),
            Shape(
                "box", (hx1 - hx0, 0.012, 0.01), ((hx0 + hx1) / 2, 0, -0.032), name="handle_bottom"
            ),
            Shape("box", (0.01, 0.012, 0.07), (hx1 - 0.005, 0, -0.002), name="handle_side"),
        ]
        return s, s, None
    if n == "banana":
        pts, tans = gm.banana_arc_points(7)
        s = []
        for k in range(6):
            p0, p1 = pts[k], pts[k + 1]
            mid, d = 0.5 * (p0 + p1), p1 - p0
            yaw = math.atan2(d[1], d[0])
            s.append(
                Shape(
                    "capsule",
                    (gm.BANANA_RADIUS, float(np.linalg.norm(d))),
                    tuple(mid),
                    (0, PI / 2, yaw),
                    name=f"segment{k}",
                )
            )
        return s, None, "banana"
    if n == "gamepad":
        return [], None, "gamepad"
    if n == "scissors":
        off = gm.scissors_offset()
        s = []
        for name, geom, z0, z1 in gm.scissors_parts():
            zc = 0.5 * (z0 + z1) - off[2]
            if name.startswith("ring"):
                s.append(
                    Shape(
                        "cylinder",
                        (gm.SCISSORS_RING_OUTER, z1 - z0),
                        (geom[0] - off[0], geom[1] - off[1], zc),
                        name=name,
                    )
                )
            else:
                s.append(_box_around_polygon(geom, z1 - z0, (off[0], off[1], -zc), name))
        return s, None, "scissors"
    raise KeyError(n)


def _box_around_polygon(poly, thickness, off, name):
    """Smallest-area oriented box (over the polygon's edge directions) around a convex polygon."""
    P = np.array(poly, float)
    best = None
    for i in range(len(P)):
        e = P[(i + 1) % len(P)] - P[i]
        ang = math.atan2(e[1], e[0])
        R = np.array([[math.cos(ang), math.sin(ang)], [-math.sin(ang), math.cos(ang)]])
        Q = P @ R.T
        lo, hi = Q.min(axis=0), Q.max(axis=0)
        area = float(np.prod(hi - lo))
        if best is None or area < best[0] - 1e-15:
            c_local = 0.5 * (lo + hi)
            c = R.T @ c_local
            best = (area, hi - lo, c, ang)
    _, dims, c, ang = best
    return Shape(
        "box",
        (dims[0], dims[1], thickness),
        (c[0] - off[0], c[1] - off[1], -off[2]),
        (0, 0, ang),
        name=name,
    )


def ycb_sdf(o: models.ObjectModel) -> str:
    """A YCB scan (``meshes/ycb/<id>.gltf``): the mesh, levelled, turned and centred
    (:func:`generate_meshes.level_scan`), is the visual; its convex hull, compliant
    hydroelastic, the collision; the inertia is the closed scan's at uniform density."""
    v, faces = gm.read_gltf(HERE / "meshes" / "ycb" / f"{o.ycb}.gltf")
    R, t = gm.level_scan(v)
    w = v @ R.T + t
    size = w.max(axis=0) - w.min(axis=0)
    if np.max(np.abs(size - np.array(o.size))) > 5e-4:
        raise ValueError(
            f"{o.name}: the scan {o.ycb} measures {np.round(size, 4).tolist()} m, the registry"
            f" (egrasp_drake/systems/models.py) says {list(o.size)}: update the registry"
        )
    vol, com, I_unit = gm.mass_properties(w, faces)
    uri = f"{PKG}/meshes/ycb/{o.ycb}.gltf"
    placed = Shape("box", (1, 1, 1), tuple(t), rpy_of(R), name="scan")
    props = compliant(o.modulus, o.resolution_hint, o.mu)
    parts = [
        inertial(o.mass, com, I_unit * (o.mass / vol)),
        # (the glTF carries its own flat colour: an SDF diffuse would not apply to it)
        f'<visual name="visual">{pose(placed.xyz, placed.rpy)}'
        f"<geometry><mesh><uri>{uri}</uri></mesh></geometry></visual>",
        collision("hull", placed, props, f"<mesh><uri>{uri}</uri><drake:declare_convex/></mesh>"),
    ]
    return object_document(
        o,
        parts,
        "     The YCB Object and Model Set (CC BY 4.0, models/meshes/ycb/README.md).\n",
        f"Compliant hydroelastic convex hull, E = {num(o.modulus)} Pa, mu = {num(o.mu)}.",
    )


def object_document(o: models.ObjectModel, parts: list[str], source: str, contact: str) -> str:
    """An object's SDF: its one body of ``parts``, the header saying what it is (``source``:
    where it comes from, a comment line or empty) and its ``contact`` properties."""
    return sdf_document(
        o.name,
        link(o.name, "".join(parts)),
        f"{o.name}: {o.shape}; size {' x '.join(num(x) for x in o.size)} m, {num(o.mass)} kg.\n"
        f"{source}"
        f"     Body frame at the bounding-box centre; identity = resting pose.\n"
        f"     {contact}",
    )


def object_sdf(o: models.ObjectModel):
    if o.ycb:
        return ycb_sdf(o)
    coll, inertia_shapes, mesh = object_shapes(o)
    props = compliant(o.modulus, o.resolution_hint, o.mu)
    color = OBJ_COLORS[o.name]
    if inertia_shapes is not None:
        com, inertia = composite_inertia(inertia_shapes, o.mass)
    else:
        v, fc = gm.read_obj(HERE / "meshes" / f"{mesh}.obj")
        vol, com, I_unit = gm.mass_properties(v, fc)
        inertia = I_unit * (o.mass / vol)
    parts = [inertial(o.mass, com, inertia)]
    if mesh is not None:
        uri = f"{PKG}/meshes/{mesh}.obj"
        mshape = Shape("box", (1, 1, 1), name="mesh")
        parts.append(visual("visual", mshape, color, f"<mesh><uri>{uri}</uri></mesh>"))
        if not coll:  # convex pieces, each a compliant hydroelastic convex hull
            for part in CONVEX_PARTS[mesh]:
                curi = f"{PKG}/meshes/{mesh}_{part}.obj"
                parts.append(
                    collision(
                        part,
                        mshape,
                        props,
                        f"<mesh><uri>{curi}</uri><drake:declare_convex/></mesh>",
                    )
                )
    for s in coll:
        if mesh is None:
            parts.append(visual(f"{s.name}_visual", s, color))
        parts.append(collision(s.name, s, props))
    return object_document(
        o,
        parts,
        "",
        f"Compliant hydroelastic, E = {num(o.modulus)} Pa, "
        f"resolution hint {num(o.resolution_hint)} m, mu = {num(o.mu)}.",
    )


# ---------------------------------------------------------------------------


def all_files() -> dict[str, str]:
    out = {
        "arms/elfin5.sdf": elfin5_sdf(),
        "arms/ur10_class.sdf": ur10_class_sdf(),
        "arms/floating_hand.sdf": floating_hand_sdf(),
        "grippers/ag95.sdf": gripper_sdf(
            models.GRIPPERS["ag95"],
            "DH-Robotics AG-95-like parallel gripper (primitive shapes).\n"
            "     Frames: mount (back of the housing), grasp_frame (G of docs/design.md).",
        ),
        "grippers/robotiq_2f85.sdf": gripper_sdf(
            models.GRIPPERS["robotiq_2f85"],
            "Robotiq 2F-85-like parallel gripper, modelled with two prismatic\n"
            "     fingers (the real one is a linkage). Frames: mount, grasp_frame (G).",
        ),
        "sensors/d455.sdf": d455_sdf(),
        "env/table.sdf": table_sdf(),
        "env/inclined_board.sdf": inclined_board_sdf(),
        "env/bin.sdf": bin_sdf(),
    }
    for o in models.OBJECTS.values():
        out[o.path] = object_sdf(o)
    return out


def generate(out_dir: Path) -> list[Path]:
    written = []
    for rel, text in all_files().items():
        p = Path(out_dir) / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="ascii", newline="\n")
        written.append(p)
    return written


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE
    for p in generate(out):
        print(p)
