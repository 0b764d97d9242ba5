"""Shared helpers of the model tests: fresh parsers, small simulations."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from pydrake.geometry import Box, Capsule, Convex, Cylinder, Ellipsoid, Mesh, Sphere
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant
from pydrake.multibody.tree import PdControllerGains, PrismaticJoint, SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from egrasp_drake.systems import models

REPO = Path(__file__).resolve().parents[2]


def fresh_parser(plant) -> Parser:
    """A Parser with egrasp_models added and Drake's remote model package
    removed, so any reference to it fails."""
    parser = Parser(plant)
    pm = parser.package_map()
    for name in list(pm.GetPackageNames()):
        if name != "drake":
            pm.Remove(name)
    models.add_egrasp_models_package(parser)
    return parser


def build(time_step=models.CONTACT["time_step"], **cfg):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(models.plant_config(time_step, **cfg), builder)
    return builder, plant, scene_graph, fresh_parser(plant)


def connect_gripper_controller(builder, plant, hand, gripper: models.GripperModel, opening_port):
    """The station's gripper controller between an opening command (an output
    port, m) and the fingers' drives of ``hand``."""
    from egrasp_drake.systems.station import GripperOpeningCommand

    cmd = builder.AddSystem(
        GripperOpeningCommand(gripper.max_opening, gripper.finger_speed, gripper.position_gain)
    )
    builder.Connect(opening_port, cmd.get_input_port(0))
    builder.Connect(plant.get_state_output_port(hand), cmd.get_input_port(1))
    builder.Connect(cmd.get_output_port(), plant.get_desired_state_input_port(hand))
    return cmd


# --------------------------------------------------------------------------
# Geometry


def shape_points(shape, n=48) -> np.ndarray:
    """Points on the surface of a Drake shape (in its own frame), enough for a
    bounding box to within a fraction of a millimetre."""
    if isinstance(shape, Box):
        h = 0.5 * np.array([shape.width(), shape.depth(), shape.height()])
        return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    phi = np.linspace(0, 2 * np.pi, n, endpoint=False)
    if isinstance(shape, Cylinder):
        r, L = shape.radius(), shape.length()
        ring = np.stack([r * np.cos(phi), r * np.sin(phi), 0 * phi], axis=1)
        return np.concatenate([ring + [0, 0, L / 2], ring - [0, 0, L / 2]])
    u, v = np.meshgrid(np.linspace(0, np.pi, n // 2 + 1), phi)
    sph = np.stack([np.sin(u) * np.cos(v), np.sin(u) * np.sin(v), np.cos(u)], axis=-1).reshape(
        -1, 3
    )
    if isinstance(shape, Sphere):
        return shape.radius() * sph
    if isinstance(shape, Ellipsoid):
        return sph * [shape.a(), shape.b(), shape.c()]
    if isinstance(shape, Capsule):
        r, L = shape.radius(), shape.length()
        return np.concatenate([r * sph + [0, 0, L / 2], r * sph - [0, 0, L / 2]])
    if isinstance(shape, (Mesh, Convex)):
        import sys

        sys.path.insert(0, str(REPO / "models"))
        import generate_meshes

        path = Path(shape.source().path() if hasattr(shape, "source") else shape.filename())
        read = generate_meshes.read_gltf if path.suffix == ".gltf" else generate_meshes.read_obj
        verts, _ = read(path)
        return verts * shape.scale()
    raise TypeError(type(shape))


def body_bbox(plant, scene_graph, context, body, role="proximity"):
    """(min, max) of a body's geometries in the body frame."""
    from pydrake.geometry import Role

    inspector = scene_graph.model_inspector()
    r = Role.kProximity if role == "proximity" else Role.kIllustration
    pts = []
    for gid in inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(body.index()), r):
        X_BG = inspector.GetPoseInFrame(gid)
        pts.append(
            shape_points(inspector.GetShape(gid)) @ X_BG.rotation().matrix().T + X_BG.translation()
        )
    pts = np.concatenate(pts)
    return pts.min(axis=0), pts.max(axis=0)


# --------------------------------------------------------------------------
# Simulations


def gripper_opening(gripper: models.GripperModel, target_opening: float, seconds=1.0):
    """Drives both fingers (PD actuation in the model) to half of
    ``target_opening`` and returns (measured opening between the pads' inner
    faces from their geometry, pad centre midpoint in G, G's pose in world,
    pad centres in world)."""
    builder, plant, sg, parser = build()
    (hand,) = parser.AddModelsFromUrl(gripper.url)
    X_WM = RigidTransform(RollPitchYaw(np.pi, 0, 0), [0, 0, 0.5])
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(gripper.mount_frame, hand), X_WM)
    plant.Finalize()
    src = builder.AddSystem(ConstantVectorSource([target_opening]))
    connect_gripper_controller(builder, plant, hand, gripper, src.get_output_port())
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    pc = plant.GetMyContextFromRoot(ctx)
    plant.SetPositions(pc, hand, [0.25 * gripper.max_opening] * 2)
    sim.AdvanceTo(seconds)
    query = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(ctx))
    inspector = query.inspector()
    X_WG = plant.GetFrameByName(gripper.grasp_frame, hand).CalcPoseInWorld(pc)
    x = X_WG.rotation().col(0)
    centres, inner = {}, {}
    for side, sign in (("left", 1.0), ("right", -1.0)):
        body = plant.GetBodyByName(f"{side}_finger", hand)
        (gid,) = [
            g
            for g in plant.GetCollisionGeometriesForBody(body)
            if inspector.GetName(g).endswith("pad")
        ]
        X_WP = query.GetPoseInWorld(gid)
        t = inspector.GetShape(gid).width()
        centres[side] = X_WP.translation()
        inner[side] = X_WP.translation() + sign * 0.5 * t * x
    opening = float((inner["right"] - inner["left"]) @ x)
    mid_G = X_WG.inverse() @ (0.5 * (centres["left"] + centres["right"]))
    return opening, mid_G, X_WG, X_WM, centres


def rest_on_support(
    obj: models.ObjectModel,
    support="table",
    seconds=2.0,
    drop=0.001,
    time_step=models.CONTACT["time_step"],
):
    """Drops ``obj`` from ``drop`` above its resting pose on the table top (or
    the inclined board's surface) and simulates.  Returns (X_W_start,
    X_W_end, end speed, wall time)."""
    builder, plant, sg, parser = build(time_step)
    (table,) = parser.AddModelsFromUrl(models.TABLE.url)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("table_top", table))
    if support == "table":
        X_WS = RigidTransform()
    else:
        env = models.ENVIRONMENT[support]
        (inst,) = parser.AddModelsFromUrl(env.url)
        body = plant.GetBodyByName(support, inst)
        plant.WeldFrames(plant.world_frame(), body.body_frame())
        X_WS = None
    (o,) = parser.AddModelsFromUrl(obj.url)
    plant.Finalize()
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    pc = plant.GetMyContextFromRoot(ctx)
    if X_WS is None:
        X_WS = plant.GetFrameByName(models.ENVIRONMENT[support].surface_frame).CalcPoseInWorld(pc)
    X_W0 = X_WS @ RigidTransform([0, 0, obj.rest_height + drop])
    body = plant.GetBodyByName(obj.name, o)
    plant.SetFreeBodyPose(pc, body, X_W0)
    t0 = time.perf_counter()
    sim.AdvanceTo(seconds)
    wall = time.perf_counter() - t0
    X_W1 = body.EvalPoseInWorld(pc)
    v = body.EvalSpatialVelocityInWorld(pc)
    return X_WS, X_W0, X_W1, float(np.linalg.norm(v.translational())), wall


def _add_lifter(plant):
    """A 0.5 kg carrier on a PD-driven vertical prismatic joint from the world
    (weld a gripper to it); returns (its model instance, its body)."""
    lifter = plant.AddModelInstance("lifter")
    carrier = plant.AddRigidBody(
        "carrier", lifter, SpatialInertia.SolidBoxWithMass(0.5, 0.05, 0.05, 0.05)
    )
    joint = plant.AddJoint(
        PrismaticJoint("lift", plant.world_frame(), carrier.body_frame(), [0, 0, 1])
    )
    plant.AddJointActuator("lift", joint, 2000.0).set_controller_gains(
        PdControllerGains(p=2e5, d=2e3)
    )
    return lifter, carrier


def _connect_lift(builder, plant, lifter, t_grasp, t_end, height, accel):
    """Drives the lifter: still until ``t_grasp``, then up ``height`` with a
    bang-bang acceleration ``accel``, then still until after ``t_end``."""
    t1 = np.sqrt(height / accel)
    ts = np.linspace(0, 2 * t1, 41)
    pos = np.where(ts < t1, 0.5 * accel * ts**2, height - 0.5 * accel * (2 * t1 - ts) ** 2)
    vel = np.where(ts < t1, accel * ts, accel * (2 * t1 - ts))
    times = np.concatenate([[0.0], t_grasp + ts, [t_end + 1.0]])
    lift = PiecewisePolynomial.CubicHermite(
        times,
        np.concatenate([[0], pos, [height]]).reshape(1, -1),
        np.concatenate([[0], vel, [0]]).reshape(1, -1),
    )
    src = builder.AddSystem(TrajectorySource(lift, output_derivative_order=1))
    builder.Connect(src.get_output_port(), plant.get_desired_state_input_port(lifter))


def lift_with_floating_gripper(
    gripper: models.GripperModel,
    obj: models.ObjectModel,
    time_step=models.CONTACT["time_step"],
    accel=4.0,
    height=0.2,
):
    """The gripper, pointing down and moved by a PD-driven vertical prismatic
    joint, closes on ``obj`` resting on the table (pads just below the top,
    housing clear of it), then lifts ``height`` with a bang-bang profile of
    acceleration ``accel`` (the paper's success test: over 20 cm at 4 m/s^2)
    and holds.  Returns a dict: width at grasp, slip of the object in G
    (end and max, m), height lifted, wall time of the simulation."""
    builder, plant, sg, parser = build(time_step)
    (hand,) = parser.AddModelsFromUrl(gripper.url)
    (table,) = parser.AddModelsFromUrl(models.TABLE.url)
    (inst,) = parser.AddModelsFromUrl(obj.url)
    lifter, carrier = _add_lifter(plant)
    z_obj = obj.rest_height
    # G as low as the object allows with the housing 1 cm above its top.
    z_G = max(z_obj, obj.size[2] - (gripper.grasp_depth - gripper.housing[2]) + 0.01)
    plant.WeldFrames(
        carrier.body_frame(),
        plant.GetFrameByName(gripper.mount_frame, hand),
        RigidTransform(RollPitchYaw(np.pi, 0, 0), [0, 0, z_G + gripper.grasp_depth]),
    )
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("table_top", table))
    plant.Finalize()
    t_grasp, t_end = 1.0, 2.0
    _connect_lift(builder, plant, lifter, t_grasp, t_end, height, accel)
    q_open = 0.5 * gripper.max_opening
    fingers = PiecewisePolynomial.ZeroOrderHold(
        [0.0, 0.3, t_end + 1.0], np.array([[2 * q_open, 0.0, 0.0]])
    )
    fsrc = builder.AddSystem(TrajectorySource(fingers))
    connect_gripper_controller(builder, plant, hand, gripper, fsrc.get_output_port())
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    pc = plant.GetMyContextFromRoot(ctx)
    plant.SetPositions(pc, hand, [q_open, q_open])
    body = plant.GetBodyByName(obj.name, inst)
    plant.SetFreeBodyPose(pc, body, RigidTransform([0, 0, z_obj + 0.0005]))
    G = plant.GetFrameByName(gripper.grasp_frame, hand)

    def p_GO():
        return (G.CalcPoseInWorld(pc).inverse() @ body.EvalPoseInWorld(pc)).translation()

    t0 = time.perf_counter()
    sim.AdvanceTo(t_grasp)
    r0 = p_GO()
    width = float(plant.GetPositions(pc, hand).sum())
    slip_max = 0.0
    for t in np.arange(t_grasp + 0.05, t_end + 1e-9, 0.05):
        sim.AdvanceTo(t)
        slip_max = max(slip_max, float(np.linalg.norm(p_GO() - r0)))
    wall = time.perf_counter() - t0
    return dict(
        width=width,
        slip_end=float(np.linalg.norm(p_GO() - r0)),
        slip_max=slip_max,
        lifted=float(body.EvalPoseInWorld(pc).translation()[2] - z_obj),
        wall=wall,
    )


def combined_mu(mu_a: float, mu_b: float) -> float:
    """Drake's friction coefficient of a contact between two materials:
    2 mu_a mu_b / (mu_a + mu_b)."""
    return 2.0 * mu_a * mu_b / (mu_a + mu_b)


def hold_box(
    gripper: models.GripperModel,
    size=(0.05, 0.03, 0.03),
    mass=0.2,
    mu=0.8,
    grip_force=None,
    tilt_deg=0.0,
    accel=4.0,
    height=0.2,
    hold=0.5,
    gravity=True,
    time_step=models.CONTACT["time_step"],
):
    """The gripper, pointing down (its approach turned ``tilt_deg`` about
    y_G, so the closing axis is tilted as much from horizontal), on a carrier
    moved by a PD-driven vertical prismatic joint, closes on a box (size along
    x_G, y_G, z_G; compliant hydroelastic like the objects, friction ``mu``)
    that starts centred between its pads, 1 mm from each, with no table.  It
    squeezes with ``grip_force`` (default the model's) for 0.3 s, then
    lifts ``height`` with a bang-bang acceleration ``accel`` and holds
    ``hold`` s.  Returns a dict: ``slide`` (the box's displacement in G from
    the end of the squeeze to the end, m), ``slide_max``, ``normal`` (the
    mean normal force of the two pads on the box at the end of the squeeze,
    N), ``opening`` (m), ``load`` (m (g + accel), N)."""
    from pydrake.geometry import (
        AddCompliantHydroelasticProperties,
        AddContactMaterial,
        Box,
        ProximityProperties,
    )
    from pydrake.multibody.plant import CoulombFriction

    builder, plant, sg, parser = build(time_step)
    (hand,) = parser.AddModelsFromUrl(gripper.url)
    force = gripper.default_force if grip_force is None else float(grip_force)
    for joint in gripper.finger_joints:
        plant.get_mutable_joint_actuator(
            plant.GetJointActuatorByName(joint, hand).index()
        ).set_effort_limit(force)
    lifter, carrier = _add_lifter(plant)
    R_WG = (
        RollPitchYaw(np.pi, 0, 0).ToRotationMatrix()
        @ RollPitchYaw(0, np.radians(tilt_deg), 0).ToRotationMatrix()
    )
    X_WG = RigidTransform(R_WG, [0, 0, 0.5])
    X_WM = X_WG @ RigidTransform([0, 0, -gripper.grasp_depth])
    plant.WeldFrames(carrier.body_frame(), plant.GetFrameByName(gripper.mount_frame, hand), X_WM)
    box = plant.AddModelInstance("box")
    body = plant.AddRigidBody("box", box, SpatialInertia.SolidBoxWithMass(mass, *size))
    props = ProximityProperties()
    AddCompliantHydroelasticProperties(0.01, models.CONTACT["object_modulus"], props)
    AddContactMaterial(
        models.CONTACT["hunt_crossley_dissipation"], None, CoulombFriction(mu, mu), props
    )
    plant.RegisterCollisionGeometry(body, RigidTransform(), Box(*size), "box", props)
    if not gravity:
        plant.mutable_gravity_field().set_gravity_vector([0, 0, 0])
    plant.Finalize()
    t_grasp = 0.3
    t_end = t_grasp + 2 * np.sqrt(height / accel) + hold
    _connect_lift(builder, plant, lifter, t_grasp, t_end, height, accel)
    closed = builder.AddSystem(ConstantVectorSource([0.0]))
    connect_gripper_controller(builder, plant, hand, gripper, closed.get_output_port())
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    pc = plant.GetMyContextFromRoot(ctx)
    plant.SetPositions(pc, hand, [0.5 * size[0] + 0.001] * 2)
    plant.SetFreeBodyPose(pc, body, X_WG)
    G = plant.GetFrameByName(gripper.grasp_frame, hand)

    def p_GO():
        return np.array((G.CalcPoseInWorld(pc).inverse() @ body.EvalPoseInWorld(pc)).translation())

    sim.AdvanceTo(t_grasp)
    r0 = p_GO()
    contacts = plant.get_contact_results_output_port().Eval(pc)
    x_G = np.array(G.CalcPoseInWorld(pc).rotation().matrix()[:, 0])
    normal = [
        abs(contacts.hydroelastic_contact_info(i).F_Ac_W().translational() @ x_G)
        for i in range(contacts.num_hydroelastic_contacts())
    ]
    opening = float(plant.GetPositions(pc, hand).sum())
    slide_max = 0.0
    for t in np.arange(t_grasp + 0.02, t_end + 1e-9, 0.02):
        sim.AdvanceTo(t)
        slide_max = max(slide_max, float(np.linalg.norm(p_GO() - r0)))
    return dict(
        slide=float(np.linalg.norm(p_GO() - r0)),
        slide_max=slide_max,
        normal=float(np.mean(normal)) if normal else 0.0,
        n_contacts=len(normal),
        opening=opening,
        load=mass * ((9.81 if gravity else 0.0) + accel),
    )
