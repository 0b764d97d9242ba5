"""What one plant step costs, by what is in the scene: the station of a scenario held still
(constant arm and gripper commands) and stepped for 1 s of simulated time, CPU per step.

``python benchmarks/bench_step.py [--scenario tabletop] [--object can]``

Rows: the station as the trials build it; without its camera (no render engine to update
at every step); without the object (no object-table contact); without the table.  The
difference between rows is what that part costs a step (``docs/results/trial_speed.md``).
"""

from __future__ import annotations

import argparse
import dataclasses
import time


def step_cost(scenario, seconds: float = 1.0) -> float:
    """CPU seconds per plant step of ``scenario``'s station held at its initial command."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from egrasp_drake.systems.station import make_sim_station

    builder = DiagramBuilder()
    station = builder.AddSystem(make_sim_station(scenario))
    for port, value in (
        (f"{scenario.arm.name}.position", scenario.arm.q0()),
        (f"{scenario.gripper.name}.position", [scenario.gripper.spec.max_opening]),
    ):
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(), station.GetInputPort(port))
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    simulator.AdvanceTo(0.1)
    c0 = time.process_time()
    simulator.AdvanceTo(0.1 + seconds)
    return (time.process_time() - c0) / (seconds / scenario.plant_config.time_step)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="tabletop")
    ap.add_argument("--object", default="can", help="the first object's model")
    args = ap.parse_args(argv)

    from egrasp_drake.apps.pick import scenario_with_object

    s = scenario_with_object(args.scenario, args.object)
    rows = [
        ("the station (camera, object, table)", s),
        ("without the camera", dataclasses.replace(s, cameras=[])),
        ("without the camera and the object", dataclasses.replace(s, cameras=[], objects=[])),
        (
            "without the camera, object and table",
            dataclasses.replace(s, cameras=[], objects=[], supports=[]),
        ),
    ]
    for label, scenario in rows:
        print(f"{label:40s} {1e3 * step_cost(scenario):.3f} ms a step", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
