"""The hardware station: the arm and gripper over LCM, the cameras from
camera source systems.

Messages (Drake's own, so Drake's senders and receivers do the packing):

* arm: ``lcmt_iiwa_command`` / ``lcmt_iiwa_status`` sized for the arm's 6
  joints, position-only control mode (``IiwaCommandSender(6, kPositionOnly)``
  and ``IiwaStatusReceiver(6)`` here; ``IiwaCommandReceiver`` /
  ``IiwaStatusSender`` in the driver).  A real arm's driver (e.g. an Elfin
  bridge) must speak these two messages on the scenario's channels.
* gripper: ``lcmt_schunk_wsg_command`` / ``lcmt_schunk_wsg_status``: the
  opening between the pads in mm and the force limit in N (Drake's
  ``SchunkWsg*`` senders/receivers convert to metres).

``make_hardware_station(scenario)`` exports the arm, gripper and camera ports
of the simulated station with the same names and sizes (no label image, body
poses or query object).  Its ``{camera}.X_WC`` is computed from
``{arm}.position_measured`` by forward kinematics for a wrist camera, or is
the scenario's fixed pose.

The simulated driver that stands in for the robot on the other end of the
bus is :func:`~egrasp_drake.systems.sim_driver.make_sim_driver`.
"""

from __future__ import annotations

from pathlib import Path

from drake import (
    lcmt_iiwa_command,
    lcmt_iiwa_status,
    lcmt_schunk_wsg_command,
    lcmt_schunk_wsg_status,
)
from pydrake.common.value import Value
from pydrake.lcm import DrakeLcmInterface
from pydrake.manipulation import (
    IiwaCommandSender,
    IiwaControlMode,
    IiwaStatusReceiver,
    SchunkWsgCommandSender,
    SchunkWsgStatusReceiver,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.lcm import (
    ApplyLcmBusConfig,
    LcmInterfaceSystem,
    LcmPublisherSystem,
    LcmSubscriberSystem,
)
from pydrake.systems.primitives import ConstantVectorSource, Multiplexer

from egrasp_drake.systems import models
from egrasp_drake.systems.camera_sources import CameraSourceError, make_camera_source
from egrasp_drake.systems.robot_plant import RobotCamera, add_robot_models, model_frame_pose
from egrasp_drake.systems.scenario import Scenario, load_scenario

__all__ = ["ArmCameraPose", "Clock", "make_hardware_station", "hardware_lcm"]


class ArmCameraPose(LeafSystem):
    """``position_measured`` (n) -> ``X_WC`` of a wrist camera's optical
    frame, by forward kinematics on a plant of the arm, gripper and camera
    bodies (no scene graph)."""

    def __init__(self, scenario: Scenario, camera: str):
        super().__init__()
        cam = scenario.camera(camera)
        if cam.mode != "wrist":
            raise ValueError(
                f"camera {camera!r} is {cam.mode!r}: ArmCameraPose is for a wrist camera"
            )
        a = scenario.arm
        plant = MultibodyPlant(0.0)
        robot = add_robot_models(
            plant,
            a.model,
            scenario.gripper.model,
            a.base_pose.GetDeterministicValue(),
            [RobotCamera(cam.model, cam.pose.GetDeterministicValue(), name=cam.name)],
        )
        plant.Finalize()
        self._plant, self._arm = plant, robot.arm
        self._frame = plant.GetFrameByName(
            models.CAMERAS[cam.model].depth_frame, robot.cameras[camera]
        )
        self._ctx = plant.CreateDefaultContext()
        n = plant.num_positions(robot.arm)
        self.DeclareVectorInputPort("position_measured", n)
        self.DeclareAbstractOutputPort("X_WC", lambda: Value(RigidTransform()), self._calc)

    def _calc(self, context, output):
        self._plant.SetPositions(self._ctx, self._arm, self.get_input_port().Eval(context))
        output.set_value(self._frame.CalcPoseInWorld(self._ctx))


class Clock(LeafSystem):
    """Outputs the context time (s), size 1 (for the messages' utime)."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorOutputPort("time", 1, lambda c, o: o.SetAtIndex(0, c.get_time()))


def hardware_lcm(scenario: Scenario, builder: DiagramBuilder, lcm: DrakeLcmInterface | None = None):
    """The DrakeLcmInterface of the scenario's hardware bus, added (pumped)
    to ``builder``; or ``lcm``, pumped by an LcmInterfaceSystem in ``builder``."""
    if lcm is None:
        bus = scenario.hardware.lcm_bus
        buses = ApplyLcmBusConfig({bus: scenario.lcm_buses[bus]}, builder)
        return buses.Find("hardware station", bus)
    builder.AddNamedSystem("lcm_pump", LcmInterfaceSystem(lcm))
    return lcm


def _sub(builder, name, channel, lcm_type, lcm):
    return builder.AddNamedSystem(
        name,
        LcmSubscriberSystem.Make(
            channel=channel, lcm_type=lcm_type, lcm=lcm, use_cpp_serializer=True
        ),
    )


def _pub(builder, name, channel, lcm_type, lcm, period):
    return builder.AddNamedSystem(
        name,
        LcmPublisherSystem.Make(
            channel=channel,
            lcm_type=lcm_type,
            lcm=lcm,
            publish_period=period,
            use_cpp_serializer=True,
        ),
    )


def make_hardware_station(
    scenario: Scenario | str,
    meshcat=None,
    lcm: DrakeLcmInterface | None = None,
    camera_sources: dict | None = None,
) -> Diagram:
    """The hardware station: the arm's and gripper's commands published and
    statuses received over LCM (``lcm``, or the scenario's ``hardware.lcm_bus``),
    the cameras from ``camera_sources`` (name -> a source system, see
    :mod:`.camera_sources`) or else from ``scenario.hardware.cameras``.
    ``meshcat`` is accepted for symmetry and unused (there is no plant to show)."""
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    hw = scenario.hardware
    a, g = scenario.arm, scenario.gripper
    if a.spec.simulated_only:
        real = sorted(k for k, v in models.ARMS.items() if not v.simulated_only)
        raise ValueError(
            f"{scenario.source}: arm.model {a.model!r} is a simulated model with no hardware "
            f"behind it (the benchmarks' free-floating hand); a hardware station needs one of "
            f"{real}"
        )
    n = len(a.spec.joint_names)
    builder = DiagramBuilder()
    lcm = hardware_lcm(scenario, builder, lcm)

    # arm
    cmd = builder.AddNamedSystem(
        f"{a.name}.command_sender", IiwaCommandSender(n, IiwaControlMode.kPositionOnly)
    )
    cmd_pub = _pub(
        builder,
        f"{a.name}.command_publisher",
        hw.arm_command_channel,
        lcmt_iiwa_command,
        lcm,
        hw.command_period,
    )
    builder.Connect(cmd.get_output_port(), cmd_pub.get_input_port())
    builder.ExportInput(cmd.GetInputPort("position"), f"{a.name}.position")
    # (a message with utime 0 reads as "no command yet" to the receiver)
    clock = builder.AddNamedSystem("clock", Clock())
    builder.Connect(clock.get_output_port(), cmd.GetInputPort("time"))
    status_sub = _sub(
        builder, f"{a.name}.status_subscriber", hw.arm_status_channel, lcmt_iiwa_status, lcm
    )
    status = builder.AddNamedSystem(f"{a.name}.status_receiver", IiwaStatusReceiver(n))
    builder.Connect(status_sub.get_output_port(), status.get_input_port())
    builder.ExportOutput(status.GetOutputPort("position_measured"), f"{a.name}.position_measured")
    mux = builder.AddNamedSystem(f"{a.name}.state_from_status", Multiplexer([n, n]))
    builder.Connect(status.GetOutputPort("position_measured"), mux.get_input_port(0))
    builder.Connect(status.GetOutputPort("velocity_estimated"), mux.get_input_port(1))
    builder.ExportOutput(mux.get_output_port(), f"{a.name}.state_estimated")

    # gripper
    wsg_cmd = builder.AddNamedSystem(f"{g.name}.command_sender", SchunkWsgCommandSender(g.force()))
    wsg_pub = _pub(
        builder,
        f"{g.name}.command_publisher",
        hw.gripper_command_channel,
        lcmt_schunk_wsg_command,
        lcm,
        hw.command_period,
    )
    builder.Connect(wsg_cmd.get_output_port(), wsg_pub.get_input_port())
    builder.ExportInput(wsg_cmd.GetInputPort("position"), f"{g.name}.position")
    force = builder.AddNamedSystem(f"{g.name}.force_limit", ConstantVectorSource([g.force()]))
    builder.Connect(force.get_output_port(), wsg_cmd.GetInputPort("force_limit"))
    wsg_sub = _sub(
        builder,
        f"{g.name}.status_subscriber",
        hw.gripper_status_channel,
        lcmt_schunk_wsg_status,
        lcm,
    )
    wsg_status = builder.AddNamedSystem(f"{g.name}.status_receiver", SchunkWsgStatusReceiver())
    builder.Connect(wsg_sub.get_output_port(), wsg_status.get_input_port())
    builder.ExportOutput(wsg_status.GetOutputPort("state"), f"{g.name}.state_measured")

    # cameras
    camera_sources = dict(camera_sources or {})
    base_dir = Path(scenario.source).parent if Path(scenario.source).is_file() else Path.cwd()
    for cam in scenario.cameras:
        c = cam.name
        X_fixed = (
            cam.pose.GetDeterministicValue() @ _mount_to_optical(cam.model)
            if cam.mode == "fixed"
            else None
        )
        source = camera_sources.pop(c, None)
        if source is None:
            if c not in hw.cameras:
                raise CameraSourceError(
                    f"{scenario.source}: camera {c!r} has no source: add hardware.cameras.{c} "
                    f"(kind: replay or realsense) or pass camera_sources={{'{c}': ...}}"
                )
            source = make_camera_source(hw.cameras[c], base_dir, X_WC=X_fixed)
        builder.AddNamedSystem(f"{c}.source", source)
        for i in range(source.num_input_ports()):  # a source fed from outside (InputCameraSource)
            port = source.get_input_port(i)
            builder.ExportInput(port, f"{c}.source.{port.get_name()}")
        builder.ExportOutput(source.GetOutputPort("rgb_image"), f"{c}.rgb_image")
        builder.ExportOutput(source.GetOutputPort("depth_image"), f"{c}.depth_image")
        if cam.mode == "wrist":
            pose = builder.AddNamedSystem(f"{c}.pose", ArmCameraPose(scenario, c))
            builder.Connect(status.GetOutputPort("position_measured"), pose.get_input_port())
            builder.ExportOutput(pose.get_output_port(), f"{c}.X_WC")
        else:
            builder.ExportOutput(source.GetOutputPort("X_WC"), f"{c}.X_WC")
    if camera_sources:
        raise CameraSourceError(
            f"camera_sources for unknown cameras {sorted(camera_sources)}; "
            f"the scenario's cameras: {[c.name for c in scenario.cameras]}"
        )
    diagram = builder.Build()
    diagram.set_name("hardware_station")
    return diagram


def _mount_to_optical(model: str) -> RigidTransform:
    """X_(mount)(optical) of a camera model, from its SDF."""
    cam = models.CAMERAS[model]
    return model_frame_pose(model, cam.depth_frame, relative_to=cam.mount_frame)
