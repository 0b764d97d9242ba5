"""Wall time of the station (printed; run with -s): build, and 2 s of
simulated time at 5 ms with the camera off and rendering at 30 Hz.  Also
checks the placed object stays at rest in the full station."""

from __future__ import annotations

import time

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from egrasp_drake.systems.scenario import load_scenario
from egrasp_drake.systems.station import make_station
from tests.systems.conftest import SIM


def run(name, camera: str, seconds=2.0):
    s = load_scenario(SIM / f"{name}.yaml")
    if camera == "none":
        s.cameras = []
    t0 = time.perf_counter()
    station = make_station(s)
    build = time.perf_counter() - t0
    builder = DiagramBuilder()
    builder.AddSystem(station)
    grabber = None
    if camera == "on":
        from pydrake.common.value import Value
        from pydrake.systems.sensors import ImageDepth32F, ImageLabel16I, ImageRgba8U

        class Grabber(LeafSystem):
            def __init__(self, fps):
                super().__init__()
                self.inputs = [
                    self.DeclareAbstractInputPort("rgb", Value(ImageRgba8U())),
                    self.DeclareAbstractInputPort("depth", Value(ImageDepth32F())),
                    self.DeclareAbstractInputPort("label", Value(ImageLabel16I())),
                ]
                self.n = 0
                self.DeclarePeriodicPublishEvent(1.0 / fps, 0.0, self._grab)

            def _grab(self, context):
                for p in self.inputs:
                    p.Eval(context)
                self.n += 1

        grabber = builder.AddSystem(Grabber(s.cameras[0].config.fps))
        for i, p in enumerate(("rgb_image", "depth_image", "label_image")):
            builder.Connect(station.GetOutputPort(f"camera.{p}"), grabber.get_input_port(i))
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    sc = station.GetMyContextFromRoot(ctx)
    station.GetInputPort("arm.position").FixValue(sc, s.arm.q0())
    station.GetInputPort("gripper.position").FixValue(sc, [s.gripper.opening0()])
    sim = Simulator(diagram, ctx)
    sim.Initialize()
    t0 = time.perf_counter()
    sim.AdvanceTo(seconds)
    wall = time.perf_counter() - t0
    plant = station.GetSubsystemByName("plant")
    return s, station, sc, plant, build, wall, (grabber.n if grabber else 0)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["tabletop", "incline"])
def test_timing_and_objects_at_rest(name):
    for camera in ("none", "off", "on"):
        s, station, sc, plant, build, wall, frames = run(name, camera)
        print(
            f"\n{name} camera {camera}: build {build:.3f} s, 2 s sim at 5 ms {wall:.3f} s wall, "
            f"{frames} frames"
        )
    from egrasp_drake.systems.scenario import sample_placements

    X0 = sample_placements(s)["target"]
    body = plant.GetBodyByName(s.objects[0].model, plant.GetModelInstanceByName("target"))
    X1 = station.GetOutputPort("body_poses").Eval(sc)[int(body.index())]
    assert np.linalg.norm(X1.translation() - X0.translation()) < 2e-3
