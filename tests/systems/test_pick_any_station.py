"""One controller diagram, any station: :func:`make_pick_diagram` over the
simulated station (the app's pick, judged on the simulated can) and over the
hardware station talking over in-process ``memq://`` LCM to the simulated
station acting as the robot (:func:`make_sim_driver`).  Both pick the same can
from the same placement with the same noise draw."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from egrasp_drake.apps.pick import PickOptions, TrialSetup, run_pick
from egrasp_drake.methods.registry import make_method
from egrasp_drake.systems.camera_sources import InputCameraSource
from egrasp_drake.systems.hardware import make_hardware_station
from egrasp_drake.systems.perception import LabelPrompt, PointNoise
from egrasp_drake.systems.pick import make_pick_diagram
from egrasp_drake.systems.scenario import load_scenario, sample_placements
from egrasp_drake.systems.sim_driver import deliver_initial_status, make_sim_driver
from egrasp_drake.systems.station import camera_intrinsics, robot_labels, set_object_poses

SETUP = TrialSetup(noise=0.005, seed=0)
STAGES = ("wait", "observe", "approach", "descend", "close", "lift", "hold", "done")


def _pick_over_the_hardware_station(scenario, options: PickOptions):
    """The pick diagram on a hardware station whose arm and gripper are the
    simulated driver's over memq:// LCM and whose camera is the driver's
    simulated one (wired, as a camera's driver would deliver it).  Returns the
    final status, the can's start and end heights, and the arm's joints as
    the driver simulated them and as the hardware station measured them."""
    s, o = scenario, options.resolved()
    lcm = DrakeLcm("memq://egrasp_pick_any_station")  # in-process: never a network bus
    builder = DiagramBuilder()
    driver = builder.AddNamedSystem("driver", make_sim_driver(s, lcm=lcm))
    hardware = make_hardware_station(
        s, lcm=lcm, camera_sources={"camera": InputCameraSource(camera_intrinsics(s, "camera"))}
    )
    method = make_method(o.method, s.gripper.spec.spec)
    pick = make_pick_diagram(
        hardware, s, method, pick_params=o.pick_params, validator_params=o.validator_params
    )
    builder.AddNamedSystem("pick", pick.diagram)
    for image in ("rgb_image", "depth_image"):
        builder.Connect(
            driver.GetOutputPort(f"camera.{image}"),
            pick.diagram.GetInputPort(f"camera.source.{image}"),
        )
    # the target's prompt from the simulated labels: what the app does in simulation
    plant = driver.GetSubsystemByName("station").GetSubsystemByName("plant")
    target = plant.get_body(
        plant.GetBodyIndices(plant.GetModelInstanceByName(s.objects[0].name))[0]
    )
    prompt = builder.AddSystem(LabelPrompt(int(target.index()), robot_labels(plant, s)))
    builder.Connect(driver.GetOutputPort("camera.label_image"), prompt.get_input_port())
    builder.Connect(prompt.get_output_port(), pick.diagram.GetInputPort("target_prompt"))
    diagram = builder.Build()

    simulator = Simulator(diagram)
    ctx = simulator.get_mutable_context()
    set_object_poses(
        driver.GetSubsystemByName("station"), ctx, sample_placements(s, SETUP.placement)
    )
    pick.extraction.set_noise(
        pick.extraction.GetMyMutableContextFromRoot(ctx), PointNoise(SETUP.noise, SETUP.seed)
    )
    deliver_initial_status(diagram, ctx, driver, lcm)
    hc = pick.station.GetMyContextFromRoot(ctx)
    assert np.allclose(pick.station.GetOutputPort("arm.position_measured").Eval(hc), s.arm.q0())
    pc = plant.GetMyContextFromRoot(ctx)
    z0 = target.EvalPoseInWorld(pc).translation()[2]
    simulator.Initialize()
    status_port = pick.diagram.GetOutputPort("status")
    simulator.AdvanceTo(o.pick_params.settle_time + 2 * o.pick_params.period)
    status = status_port.Eval(pick.diagram.GetMyContextFromRoot(ctx))
    assert not status.finished, status.reason
    simulator.AdvanceTo(status.end_time() + 2 * o.pick_params.period)
    status = status_port.Eval(pick.diagram.GetMyContextFromRoot(ctx))
    z1 = target.EvalPoseInWorld(pc).translation()[2]
    q_sim = driver.GetOutputPort("arm.position_measured").Eval(driver.GetMyContextFromRoot(ctx))
    q_hw = pick.station.GetOutputPort("arm.position_measured").Eval(hc)
    return status, z0, z1, q_sim, q_hw


def test_the_same_pick_diagram_picks_on_the_simulated_and_the_hardware_station():
    s = load_scenario("tabletop")
    options = PickOptions()
    # the simulated station (the app's pick: make_pick_diagram over make_sim_station)
    sim = run_pick(s, None, SETUP, options, details=True)
    assert sim.outcome == "success", (sim.outcome, sim.reason)
    assert [k for k in STAGES if k in sim.stage_times] == list(STAGES)
    # the hardware station over memq:// LCM, the simulated station as the robot
    status, z0, z1, q_sim, q_hw = _pick_over_the_hardware_station(s, options)
    assert status.stage == "done", (status.failed_stage, status.reason)
    assert [k for k in STAGES if k in status.times] == list(STAGES)
    # the robot moved (to the lift pose) and the hardware station reported it
    assert np.max(np.abs(q_sim - s.arm.q0())) > 0.1
    assert np.allclose(q_hw, q_sim, atol=1e-3)
    # the can came up with the hand in the robot's (the driver's) simulation
    assert z1 - z0 >= options.success_height, (z0, z1)
    # the same grasp as on the simulated station (the statuses lag a step over LCM)
    g_sim, g_hw = sim.details.status.grasp, status.grasp
    assert np.linalg.norm(g_hw.position - g_sim.position) < 0.01
    assert g_hw.width == pytest.approx(g_sim.width, abs=0.005)
    assert status.times["descend"] == pytest.approx(sim.stage_times["descend"], abs=0.1)
