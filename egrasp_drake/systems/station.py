"""The simulated station: arm, gripper, cameras, supports and objects in a
MultibodyPlant, exporting the ports of docs/design.md.

``make_station(scenario, meshcat=None, hardware=False)`` returns a Diagram
with, for arm ``a``, gripper ``g`` and each camera ``c``:

=========================  =====  ==========================================
port                       size   meaning
=========================  =====  ==========================================
``a.position`` (in)        6      commanded joint positions (rad)
``a.position_measured``    6      joint positions (rad)
``a.state_estimated``      12     joint positions and velocities
``g.position`` (in)        1      commanded opening between the pads (m)
``g.state_measured``       2      opening (m) and its rate (m/s)
``c.rgb_image``            abs    ImageRgba8U
``c.depth_image``          abs    ImageDepth32F, metres
``c.label_image``          abs    ImageLabel16I (simulation only)
``c.X_WC``                 abs    RigidTransform of the optical frame C
``body_poses``             abs    the plant's body poses (simulation only)
``query_object``           abs    SceneGraph's QueryObject (simulation only)
=========================  =====  ==========================================

``hardware=True`` builds the LCM station of :mod:`.hardware` instead, with
the same arm, gripper and camera ports.

Control: the arm's actuators get PD gains (``ArmConfig.kp``/``kd``), which
SAP applies implicitly, on the desired state made from ``a.position`` by a
``StateInterpolatorWithDiscreteDerivative``, plus a gravity-compensation
feed-forward from the plant's state (:func:`add_gravity_compensation`).  The
fingers (coupled, one mimicking the other) are velocity servos with the grip
force as their effort limit (set to ``GripperConfig.grip_force`` before
Finalize); :class:`GripperOpeningCommand`, the gripper's controller, moves them
at the model's ``finger_speed`` to the commanded opening, and a closed gripper
squeezes with the grip force at any width.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.schema import Transform
from pydrake.common.value import Value
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.multibody.tree import PdControllerGains
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.lcm import ApplyLcmBusConfig
from pydrake.systems.primitives import MatrixGain, StateInterpolatorWithDiscreteDerivative
from pydrake.systems.sensors import ApplyCameraConfig, CameraConfig, ImageDepth32F, RgbdSensor

from egrasp_drake.estimation.camera import CameraIntrinsics
from egrasp_drake.systems import models
from egrasp_drake.systems.robot_plant import RobotCamera, add_robot_models
from egrasp_drake.systems.scenario import (
    CameraMountConfig,
    Scenario,
    load_scenario,
    sample_placements,
)

__all__ = [
    "DepthNoise",
    "FramePoseInWorld",
    "GripperOpeningCommand",
    "StationParts",
    "add_gravity_compensation",
    "add_station_models",
    "camera_intrinsics",
    "make_sim_station",
    "make_station",
    "robot_labels",
    "set_object_poses",
    "station_port_sizes",
    "SIM_ONLY_PORTS",
]

#: Port name suffixes that only the simulated station has.
SIM_ONLY_PORTS = ("label_image", "body_poses", "query_object")


# ---------------------------------------------------------------------------
# Small systems


class GripperOpeningCommand(LeafSystem):
    """The gripper's own controller: commanded opening (m, size 1) and the
    measured finger state ``[q_l, q_r, v_l, v_r]`` -> the desired state of
    the fingers' velocity-servo drives (see ``models.GripperModel``).

    Like a real electric gripper given a position, a speed and a force, the
    fingers move towards half the commanded opening (clipped to
    ``[0, max_opening]``) at ``finger_speed``, slowing within
    ``finger_speed / position_gain`` of it (``v = position_gain * distance``).
    A command of 0 (close) aims ``finger_speed / position_gain`` beyond the
    closed position, so a finger stalled on an object, however thin, is asked
    for the full speed and pushes with its force limit, the grip force.  The
    desired positions are the measured ones (the drives have no position
    gain)."""

    def __init__(
        self, max_opening: float, finger_speed: float = 0.075, position_gain: float = 20.0
    ):
        super().__init__()
        if not (finger_speed > 0 and position_gain > 0):
            raise ValueError(
                f"finger_speed {finger_speed} and position_gain {position_gain} must be > 0"
            )
        self._max = float(max_opening)
        self._v, self._k = float(finger_speed), float(position_gain)
        self.DeclareVectorInputPort("position", 1)
        self.DeclareVectorInputPort("finger_state", 4)
        self.DeclareVectorOutputPort("desired_state", 4, self._calc)

    def target(self, opening: float) -> float:
        """Where each finger is sent for a commanded ``opening`` (m)."""
        o = min(max(float(opening), 0.0), self._max)
        return 0.5 * o if o > 0.0 else -self._v / self._k

    def _calc(self, context, output):
        # (evaluated at every step: plain floats, the arithmetic of np.clip)
        x0, x1 = self.get_input_port(1).Eval(context)[:2].tolist()
        u = float(self.get_input_port(0).Eval(context)[0])
        v = min(max(self._k * (self.target(u) - 0.5 * (x0 + x1)), -self._v), self._v)
        output.SetFromVector([x0, x1, v, v])


def add_gravity_compensation(builder: DiagramBuilder, plant: MultibodyPlant, arm, name: str):
    """Adds the arm's gravity-compensation feed-forward, ``-tau_g(q)`` at the arm's actuators,
    to ``builder`` (C++ systems only, evaluated at every step): Drake's ``InverseDynamics`` in
    gravity-compensation mode on the plant's whole state, then the arm's rows.  The arm's rows
    of ``tau_g`` hold the weight of every body the arm carries (its links, the gripper, the
    camera), never the free objects (no arm joint carries them).  Returns the system whose
    output is the feed-forward (size: the arm's actuators)."""
    gravity = builder.AddNamedSystem(
        f"{name}.gravity",
        InverseDynamics(plant, InverseDynamics.InverseDynamicsMode.kGravityCompensation),
    )
    builder.Connect(plant.get_state_output_port(), gravity.get_input_port_estimated_state())
    # actuator order of the arm -> the plant's velocity indices
    rows = [
        plant.get_joint_actuator(i).joint().velocity_start()
        for i in sorted(plant.GetJointActuatorIndices(arm), key=int)
    ]
    select = np.zeros((len(rows), plant.num_velocities()))
    select[np.arange(len(rows)), rows] = 1.0
    arm_rows = builder.AddNamedSystem(name, MatrixGain(select))
    builder.Connect(gravity.get_output_port_generalized_force(), arm_rows.get_input_port())
    return arm_rows


class FramePoseInWorld(LeafSystem):
    """``body_poses`` (the plant's output) -> ``X_WF`` (RigidTransform) of a
    frame F fixed on a body."""

    def __init__(self, plant: MultibodyPlant, frame):
        super().__init__()
        self._body = int(frame.body().index())
        self._X_BF = frame.GetFixedPoseInBodyFrame()
        self.DeclareAbstractInputPort("body_poses", Value([RigidTransform()]))
        self.DeclareAbstractOutputPort("X_WF", lambda: Value(RigidTransform()), self._calc)

    def _calc(self, context, output):
        poses = self.get_input_port().Eval(context)
        output.set_value(poses[self._body] @ self._X_BF)


class DepthNoise(LeafSystem):
    """Applies ``estimation.noise.StereoDepthNoise`` to a depth image,
    deterministically for a ``seed`` and the simulation time."""

    def __init__(self, focal_px: float, seed: int = 0, noise=None):
        super().__init__()
        from egrasp_drake.estimation.noise import StereoDepthNoise

        self._noise = noise if noise is not None else StereoDepthNoise()
        self._f, self._seed = float(focal_px), int(seed)
        self.DeclareAbstractInputPort("depth_image", Value(ImageDepth32F()))
        self.DeclareAbstractOutputPort("depth_image", lambda: Value(ImageDepth32F()), self._calc)

    def _calc(self, context, output):
        image = self.get_input_port().Eval(context)
        d = np.array(image.data[:, :, 0], copy=True)
        d[~np.isfinite(d)] = 0.0
        seed = np.random.SeedSequence([self._seed, int(round(context.get_time() * 1e6))])
        noisy = self._noise.apply(d, self._f, seed=np.random.default_rng(seed))
        out = ImageDepth32F(image.width(), image.height())
        out.mutable_data[:, :, 0] = noisy
        output.set_value(out)


# ---------------------------------------------------------------------------
# Building


class StationParts:
    """Handles on what :func:`add_station_models` added: ``plant``,
    ``scene_graph``, model instances ``arm``, ``gripper``, ``cameras``
    (name -> instance), ``supports``, ``objects`` (name -> instance), and the
    object poses used as defaults."""

    def __init__(self, **kw):
        self.__dict__.update(kw)


def _X(t: Transform) -> RigidTransform:
    return t.GetDeterministicValue()


def add_station_models(
    scenario: Scenario,
    plant: MultibodyPlant,
    *,
    objects: bool = True,
    cameras: bool = True,
    supports: bool = True,
) -> StationParts:
    """Parses and welds the scenario's models into ``plant`` (not finalized):
    the arm at its base pose with the PD gains, the gripper on the flange with
    its grip force, the camera bodies, the supports, and the objects at
    :func:`sample_placements` (``scenario.random_seed``) as default poses."""
    parser = Parser(plant)
    a, g = scenario.arm, scenario.gripper
    robot = add_robot_models(
        plant,
        a.model,
        g.model,
        _X(a.base_pose),
        [
            RobotCamera(cam.model, _X(cam.pose), wrist=cam.mode == "wrist", name=cam.name)
            for cam in (scenario.cameras if cameras else ())
        ],
        arm_name=a.name,
        gripper_name=g.name,
        parser=parser,
    )
    arm, gripper, cams = robot.arm, robot.gripper, robot.cameras
    kp, kd = a.gains()
    for k, joint in enumerate(
        a.spec.joint_names
    ):  # (actuator indices are not listed before Finalize)
        index = plant.GetJointActuatorByName(joint, arm).index()
        plant.get_mutable_joint_actuator(index).set_controller_gains(
            PdControllerGains(p=float(kp[k]), d=float(kd[k]))
        )
    for joint in g.spec.finger_joints:
        index = plant.GetJointActuatorByName(joint, gripper).index()
        plant.get_mutable_joint_actuator(index).set_effort_limit(g.force())
    sups = {}
    for s in scenario.supports if supports else ():
        inst = models.add_model(parser, s.model, model_name=s.name)
        plant.WeldFrames(
            plant.world_frame(), plant.GetBodyByName(s.model, inst).body_frame(), _X(s.pose)
        )
        sups[s.name] = inst
    objs, poses = {}, {}
    if objects and scenario.objects:
        poses = sample_placements(scenario)
        for o in scenario.objects:
            inst = models.add_model(parser, o.model, model_name=o.name)
            objs[o.name] = inst
            plant.SetDefaultFloatingBaseBodyPose(plant.GetBodyByName(o.model, inst), poses[o.name])
    return StationParts(
        plant=plant,
        arm=arm,
        gripper=gripper,
        cameras=cams,
        supports=sups,
        objects=objs,
        object_poses=poses,
        scenario=scenario,
    )


def _set_defaults(parts: StationParts):
    s, plant = parts.scenario, parts.plant
    plant.SetDefaultPositions(parts.arm, s.arm.q0())
    plant.SetDefaultPositions(parts.gripper, [0.5 * s.gripper.opening0()] * 2)


def _sensor_config(cam: CameraMountConfig) -> CameraConfig:
    cfg = CameraConfig(**{f.name: getattr(cam.config, f.name) for f in CameraConfig.__fields__})
    cfg.X_PB = Transform(base_frame=f"{cam.name}::{models.CAMERAS[cam.model].depth_frame}")
    cfg.lcm_bus = "station_null_lcm"
    return cfg


def camera_intrinsics(scenario: Scenario, camera: str) -> CameraIntrinsics:
    """The pinhole intrinsics of a simulated camera (from its CameraConfig),
    as layer 1's :class:`CameraIntrinsics`."""
    color, _ = scenario.camera(camera).config.MakeCameras()
    info = color.core().intrinsics()
    return CameraIntrinsics(
        info.width(),
        info.height(),
        info.focal_x(),
        info.focal_y(),
        info.center_x(),
        info.center_y(),
    )


def make_sim_station(scenario: Scenario | str, meshcat=None) -> Diagram:
    """The simulated station (see the module docstring)."""
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    parts = add_station_models(scenario, plant)
    plant.Finalize()
    _set_defaults(parts)
    a, g = scenario.arm, scenario.gripper
    n = plant.num_positions(parts.arm)
    dt = scenario.plant_config.time_step

    # arm: position command -> desired state of the PD actuators, plus gravity feed-forward
    interp = builder.AddNamedSystem(
        f"{a.name}.desired_state_from_position",
        StateInterpolatorWithDiscreteDerivative(n, dt, suppress_initial_transient=True),
    )
    builder.Connect(interp.get_output_port(), plant.get_desired_state_input_port(parts.arm))
    builder.ExportInput(interp.get_input_port(), f"{a.name}.position")
    if a.gravity_compensation:
        grav = add_gravity_compensation(builder, plant, parts.arm, f"{a.name}.gravity_compensation")
        builder.Connect(grav.get_output_port(), plant.get_actuation_input_port(parts.arm))
    q_of_x = builder.AddNamedSystem(
        f"{a.name}.position_from_state", MatrixGain(np.hstack([np.eye(n), np.zeros((n, n))]))
    )
    builder.Connect(plant.get_state_output_port(parts.arm), q_of_x.get_input_port())
    builder.ExportOutput(q_of_x.get_output_port(), f"{a.name}.position_measured")
    builder.ExportOutput(plant.get_state_output_port(parts.arm), f"{a.name}.state_estimated")

    # gripper: opening command -> finger desired state; finger state -> opening state
    cmd = builder.AddNamedSystem(
        f"{g.name}.finger_command",
        GripperOpeningCommand(g.spec.max_opening, g.spec.finger_speed, g.spec.position_gain),
    )
    builder.Connect(cmd.get_output_port(), plant.get_desired_state_input_port(parts.gripper))
    builder.Connect(plant.get_state_output_port(parts.gripper), cmd.get_input_port(1))
    builder.ExportInput(cmd.get_input_port(0), f"{g.name}.position")
    opening = builder.AddNamedSystem(
        f"{g.name}.opening_from_state",
        MatrixGain(np.array([[1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0]])),
    )
    builder.Connect(plant.get_state_output_port(parts.gripper), opening.get_input_port())
    builder.ExportOutput(opening.get_output_port(), f"{g.name}.state_measured")

    # cameras: RgbdSensor through ApplyCameraConfig (images are not published over LCM)
    if scenario.cameras or meshcat is not None:
        buses = ApplyLcmBusConfig({"station_null_lcm": None}, builder)  # (in-process, memq://null)
    for cam in scenario.cameras:
        cfg = _sensor_config(cam)
        ApplyCameraConfig(
            config=cfg, builder=builder, lcm_buses=buses, plant=plant, scene_graph=scene_graph
        )
        sensor: RgbdSensor = builder.GetMutableSubsystemByName(f"rgbd_sensor_{cam.name}")
        c = cam.name
        if cfg.rgb:
            builder.ExportOutput(sensor.color_image_output_port(), f"{c}.rgb_image")
        if cfg.depth:
            depth_port = sensor.depth_image_32F_output_port()
            if cam.depth_noise:
                color, _ = cfg.MakeCameras()
                noise = builder.AddNamedSystem(
                    f"{c}.depth_noise",
                    DepthNoise(color.core().intrinsics().focal_x(), cam.noise_seed),
                )
                builder.Connect(depth_port, noise.get_input_port())
                depth_port = noise.get_output_port()
            builder.ExportOutput(depth_port, f"{c}.depth_image")
        if cfg.label:
            builder.ExportOutput(sensor.label_image_output_port(), f"{c}.label_image")
        frame = plant.GetFrameByName(models.CAMERAS[cam.model].depth_frame, parts.cameras[c])
        pose = builder.AddNamedSystem(f"{c}.pose", FramePoseInWorld(plant, frame))
        builder.Connect(plant.get_body_poses_output_port(), pose.get_input_port())
        builder.ExportOutput(pose.get_output_port(), f"{c}.X_WC")

    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    if meshcat is not None:
        from pydrake.visualization import ApplyVisualizationConfig, VisualizationConfig

        # contact forces are drawn at 10 N per metre: a 60 N grip would cross the room.  The LCM
        # visualizer messages go to the in-process null bus (memq://null), given explicitly:
        # without it Drake would make a default DrakeLcm, which multicasts on the LAN
        # (LCM_DEFAULT_URL: on a robot, its own bus)
        ApplyVisualizationConfig(
            VisualizationConfig(lcm_bus="station_null_lcm", publish_contacts=False),
            builder=builder,
            meshcat=meshcat,
            lcm=buses.Find("the station's visualization", "station_null_lcm"),
        )
    diagram = builder.Build()
    diagram.set_name("station")
    return diagram


def make_station(
    scenario: Scenario | str, meshcat=None, hardware: bool = False, **kwargs
) -> Diagram:
    """The simulated station, or with ``hardware=True`` the LCM hardware
    station of :func:`.hardware.make_hardware_station` (``kwargs``: ``lcm``,
    a DrakeLcmInterface to use instead of the scenario's bus; ``camera_sources``)."""
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    if hardware:
        from egrasp_drake.systems.hardware import make_hardware_station

        return make_hardware_station(scenario, meshcat=meshcat, **kwargs)
    if kwargs:
        raise TypeError(f"make_station(hardware=False) takes no {sorted(kwargs)}")
    return make_sim_station(scenario, meshcat)


def set_object_poses(station: Diagram, context, poses: dict) -> None:
    """Sets the free objects' poses (name -> RigidTransform, e.g. from
    ``sample_placements(scenario, seed)``) in a simulated station's context."""
    plant = station.GetSubsystemByName("plant")
    pc = plant.GetMyMutableContextFromRoot(context)
    for name, X in poses.items():
        inst = plant.GetModelInstanceByName(name)
        (body_index,) = plant.GetBodyIndices(inst)
        plant.SetFreeBodyPose(pc, plant.get_body(body_index), X)


def robot_labels(plant: MultibodyPlant, scenario: Scenario) -> tuple[int, ...]:
    """Render labels (body indices) of the arm, gripper and camera bodies of a
    simulated station's ``plant``."""
    names = [scenario.arm.name, scenario.gripper.name] + [c.name for c in scenario.cameras]
    labels = []
    for n in names:
        inst = plant.GetModelInstanceByName(n)
        labels += [int(b) for b in plant.GetBodyIndices(inst)]
    return tuple(labels)


def station_port_sizes(station: Diagram) -> dict[str, tuple[str, int | str]]:
    """``{port name: ("in"|"out", size or "abstract")}`` of a station."""
    from pydrake.systems.framework import PortDataType

    out = {}
    for kind, n, get in (
        ("in", station.num_input_ports(), station.get_input_port),
        ("out", station.num_output_ports(), station.get_output_port),
    ):
        for i in range(n):
            p = get(i)
            out[p.get_name()] = (
                kind,
                p.size() if p.get_data_type() == PortDataType.kVectorValued else "abstract",
            )
    return out
