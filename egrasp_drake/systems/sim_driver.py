"""The simulated station acting as the robot's driver on the other end of the
hardware station's LCM bus (a test double: nothing here runs on a robot).

``make_sim_driver(scenario)`` wraps the simulated station
(:func:`~egrasp_drake.systems.station.make_sim_station`): it subscribes to the
arm's and gripper's commands of :mod:`.hardware`, feeds them to the station
and publishes the statuses, so a hardware station can be tested against it
over the in-process ``memq://`` LCM.  The simulated gripper squeezes with the
scenario's ``grip_force``; the force limit in the command is not applied, and
the status reports force 0.

It lives apart from :mod:`.hardware` so that the hardware station does not
import the simulated one (and :mod:`.station`, which builds the hardware
station on request, is not imported back).
"""

from __future__ import annotations

import numpy as np
from drake import (
    lcmt_iiwa_command,
    lcmt_iiwa_status,
    lcmt_schunk_wsg_command,
    lcmt_schunk_wsg_status,
)
from pydrake.lcm import DrakeLcmInterface
from pydrake.manipulation import (
    IiwaCommandReceiver,
    IiwaControlMode,
    IiwaStatusSender,
    SchunkWsgCommandReceiver,
    SchunkWsgStatusSender,
)
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer

from egrasp_drake.systems.hardware import Clock, _pub, _sub, hardware_lcm
from egrasp_drake.systems.scenario import Scenario, load_scenario
from egrasp_drake.systems.station import make_sim_station

__all__ = ["deliver_initial_status", "make_sim_driver"]


def make_sim_driver(
    scenario: Scenario | str, lcm: DrakeLcmInterface | None = None, meshcat=None
) -> Diagram:
    """The simulated station acting as the robot's driver: arm and gripper
    commands from LCM into the station, statuses from the station onto LCM.
    Exports every output of the simulated station (cameras, ``body_poses``,
    ``query_object``, ...) so a test can watch the simulated world."""
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    hw = scenario.hardware
    a, g = scenario.arm, scenario.gripper
    n = len(a.spec.joint_names)
    builder = DiagramBuilder()
    lcm = hardware_lcm(scenario, builder, lcm)
    station = builder.AddNamedSystem("station", make_sim_station(scenario, meshcat))

    # arm
    cmd_sub = _sub(
        builder, f"{a.name}.command_subscriber", hw.arm_command_channel, lcmt_iiwa_command, lcm
    )
    cmd = builder.AddNamedSystem(
        f"{a.name}.command_receiver", IiwaCommandReceiver(n, IiwaControlMode.kPositionOnly)
    )
    builder.Connect(cmd_sub.get_output_port(), cmd.GetInputPort("lcmt_iiwa_command"))
    builder.Connect(
        station.GetOutputPort(f"{a.name}.position_measured"), cmd.GetInputPort("position_measured")
    )
    builder.Connect(cmd.GetOutputPort("position"), station.GetInputPort(f"{a.name}.position"))
    status = builder.AddNamedSystem(f"{a.name}.status_sender", IiwaStatusSender(n))
    demux = builder.AddNamedSystem(f"{a.name}.split_state", Demultiplexer([n, n]))
    builder.Connect(station.GetOutputPort(f"{a.name}.state_estimated"), demux.get_input_port())
    builder.Connect(cmd.GetOutputPort("position"), status.GetInputPort("position_commanded"))
    builder.Connect(demux.get_output_port(0), status.GetInputPort("position_measured"))
    builder.Connect(demux.get_output_port(1), status.GetInputPort("velocity_estimated"))
    clock = builder.AddNamedSystem("clock", Clock())
    builder.Connect(clock.get_output_port(), status.GetInputPort("time_measured"))
    zero = builder.AddNamedSystem(f"{a.name}.zero_torque", ConstantVectorSource(np.zeros(n)))
    builder.Connect(zero.get_output_port(), status.GetInputPort("torque_commanded"))
    status_pub = _pub(
        builder,
        f"{a.name}.status_publisher",
        hw.arm_status_channel,
        lcmt_iiwa_status,
        lcm,
        hw.arm_status_period,
    )
    builder.Connect(status.get_output_port(), status_pub.get_input_port())

    # gripper
    wsg_sub = _sub(
        builder,
        f"{g.name}.command_subscriber",
        hw.gripper_command_channel,
        lcmt_schunk_wsg_command,
        lcm,
    )
    wsg_cmd = builder.AddNamedSystem(
        f"{g.name}.command_receiver", SchunkWsgCommandReceiver(g.opening0(), g.force())
    )
    builder.Connect(wsg_sub.get_output_port(), wsg_cmd.get_input_port())
    builder.Connect(wsg_cmd.GetOutputPort("position"), station.GetInputPort(f"{g.name}.position"))
    wsg_status = builder.AddNamedSystem(f"{g.name}.status_sender", SchunkWsgStatusSender())
    builder.Connect(station.GetOutputPort(f"{g.name}.state_measured"), wsg_status.get_input_port(0))
    zero_f = builder.AddNamedSystem(f"{g.name}.zero_force", ConstantVectorSource([0.0]))
    builder.Connect(zero_f.get_output_port(), wsg_status.get_input_port(1))
    wsg_pub = _pub(
        builder,
        f"{g.name}.status_publisher",
        hw.gripper_status_channel,
        lcmt_schunk_wsg_status,
        lcm,
        hw.gripper_status_period,
    )
    builder.Connect(wsg_status.get_output_port(), wsg_pub.get_input_port())

    for i in range(station.num_output_ports()):
        p = station.get_output_port(i)
        builder.ExportOutput(p, p.get_name())
    diagram = builder.Build()
    diagram.set_name("sim_driver")
    return diagram


def deliver_initial_status(diagram: Diagram, context, driver: Diagram, lcm: DrakeLcmInterface):
    """Publishes ``driver``'s statuses at the state in the root ``context`` of
    ``diagram`` (which holds the driver and a hardware station on ``lcm``) and
    has the station's receivers take them, so its measured ports hold the
    robot's state before ``Simulator.Initialize``: a controller initialises on
    them (the pick's hold position), as on a robot after its first status."""
    driver.ForcedPublish(driver.GetMyContextFromRoot(context))
    lcm.HandleSubscriptions(0)
    # (the subscribers store a received message in their state on a forced update)
    diagram.ExecuteForcedEvents(context, publish=False)
