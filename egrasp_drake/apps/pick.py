"""One simulated pick trial, judged against the simulated object: the main job
(``egrasp demo``) and the unit of the benchmark harness.

Success (the paper's criterion, defined in :mod:`egrasp_drake.apps.success`):
after a 0.22 m lift and the 1 s hold, the target is at least
``success_height`` (0.20 m) above where it started and still between the
fingers.  Otherwise the outcome is the stage that failed:
``perception``, ``estimation``, ``no_valid_candidate``, ``execution`` (the
hand closed on nothing, or the object did not come up), or ``slip`` (it came
up with the hand but was lost during the hold).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.analysis import InitializeParams, Simulator
from pydrake.systems.framework import EventStatus

from egrasp_drake.apps.success import HOLD_TIME, LIFT_HEIGHT, LIFT_PEAK_ACCELERATION, SUCCESS_HEIGHT
from egrasp_drake.systems import models as M
from egrasp_drake.systems.pick import PickDiagram, PickParams, PickStatus, make_pick_diagram
from egrasp_drake.systems.scenario import Scenario, load_scenario, sample_placements
from egrasp_drake.systems.station import set_object_poses
from egrasp_drake.systems.validation import GraspValidatorParams

__all__ = [
    "FREE_SPACE",
    "SUCCESS_HEIGHT",
    "TrialResult",
    "default_pick_params",
    "run_pick",
    "scenario_with_object",
    "skip_free_space",
]


def default_pick_params() -> PickParams:
    """The pick's lift and hold of :mod:`~egrasp_drake.apps.success`."""
    return PickParams(
        lift_height=LIFT_HEIGHT, lift_peak_acceleration=LIFT_PEAK_ACCELERATION, hold_time=HOLD_TIME
    )


@dataclass
class TrialResult:
    """What one pick did (JSON-friendly via :meth:`to_dict`)."""

    outcome: str  # "success" or the failed stage
    reason: str
    object: str
    method: str
    noise: float
    seed: int
    lifted_height: float  # object z at the end minus at the start (m)
    distance: float  # horizontal distance of the object from the arm base (m)
    X_WO_start: np.ndarray
    X_WG: np.ndarray | None
    width: float | None
    ellipsoid: dict | None
    timings: dict = field(default_factory=dict)
    stage_times: dict = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return self.outcome == "success"

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        for k in ("X_WO_start", "X_WG"):
            d[k] = None if d[k] is None else np.asarray(d[k]).tolist()
        d["success"] = self.success
        return d


def scenario_with_object(scenario: Scenario | str, obj: str | None) -> Scenario:
    """The scenario with its first object's model replaced by ``obj`` (a key of
    ``models.OBJECTS``), or unchanged for None."""
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    if obj is None:
        return scenario
    if obj not in M.OBJECTS:
        raise ValueError(f"unknown object {obj!r}; known: {sorted(M.OBJECTS)}")
    if not scenario.objects:
        raise ValueError(f"{scenario.source}: has no object to replace with {obj!r}")
    first = dataclasses.replace(scenario.objects[0], model=obj)
    return dataclasses.replace(scenario, objects=[first] + list(scenario.objects[1:]))


def _observation_positions(pick: PickDiagram, s: Scenario):
    """Joints that aim the wrist camera at the middle of the target's placement
    region in ``s``, the trial's scenario (a reused diagram's ``pick.scenario``
    may hold another distance bin)."""
    from egrasp_drake.systems.scenario import support_surface_pose

    target = next(o for o in s.objects if o.name == pick.target)
    if target.placement is None:
        return None
    pl = target.placement
    d = 0.5 * (pl.min_distance + pl.max_distance)
    bearing = np.radians(0.5 * (pl.bearing_deg[0] + pl.bearing_deg[1])) if pl.bearing_deg else 0.0
    X_WB = s.arm.base_pose.GetDeterministicValue()
    p = X_WB.translation() + X_WB.rotation().matrix() @ np.array(
        [d * np.cos(bearing), d * np.sin(bearing), 0.0]
    )
    p[2] = support_surface_pose(s, pl.support).translation()[2]
    return pick.validator.validator.look_at(p, q_seed=s.arm.q0())


def _object_pose(pick: PickDiagram, context) -> RigidTransform:
    plant = pick.plant
    pc = plant.GetMyContextFromRoot(context)
    (b,) = plant.GetBodyIndices(plant.GetModelInstanceByName(pick.target))
    return plant.get_body(b).EvalPoseInWorld(pc)


def _between_fingers(pick: PickDiagram, context, X_WO: RigidTransform) -> bool:
    """Whether the object (its bounding sphere about its origin) still reaches between the
    pads: its origin lies within its own half size of the closing region.  A part held (a
    tape's wall, a mug's handle) has the origin beside the pads, not between them."""
    plant = pick.plant
    pc = plant.GetMyContextFromRoot(context)
    g = pick.scenario.gripper
    G = plant.GetFrameByName(g.spec.grasp_frame, plant.GetModelInstanceByName(g.name))
    p_GO = G.CalcPoseInWorld(pc).inverse() @ X_WO.translation()
    size = np.array(M.OBJECTS[pick.scenario.objects[0].model].size)
    half = 0.5 * size.max()
    spec = g.gripper_spec
    return bool(
        abs(p_GO[0]) <= half + 0.5 * spec.max_opening
        and abs(p_GO[1]) <= half + 0.5 * spec.pad_width
        and abs(p_GO[2]) <= half + spec.pad_length
    )


def _observed(pick: PickDiagram, context, status: PickStatus, keep: dict, meshcat) -> None:
    """What the robot saw and planned, for pictures (costs a second render)."""
    from egrasp_drake.systems.drake_values import depth_array, from_point_cloud, rgb_array

    cam = pick.camera
    keep["camera_rgb"] = rgb_array(pick.diagram.GetOutputPort("rgb_image").Eval(context))
    station_ctx = pick.station.GetMyContextFromRoot(context)
    keep["camera_depth"] = depth_array(
        pick.station.GetOutputPort(f"{cam}.depth_image").Eval(station_ctx)
    ).copy()
    keep["X_WC"] = pick.station.GetOutputPort(f"{cam}.X_WC").Eval(station_ctx)
    ext_ctx = pick.extraction.GetMyContextFromRoot(context)
    keep["target_cloud"] = from_point_cloud(
        pick.extraction.GetOutputPort("target_cloud").Eval(ext_ctx)
    )
    keep["environment_cloud"] = from_point_cloud(
        pick.extraction.GetOutputPort("environment_cloud").Eval(ext_ctx)
    )
    keep["intrinsics"] = pick.extraction.params.intrinsics
    if meshcat is not None:
        from egrasp_drake.apps.visualize import draw_perception

        draw_perception(meshcat, keep["target_cloud"], keep["environment_cloud"], status.grasp)


#: How a trial moves the arm through free space (``run_pick``'s ``free_space``).
FREE_SPACE = ("simulated", "kinematic")


def skip_free_space(pick: PickDiagram, simulator: Simulator, t_end: float) -> None:
    """Jump the simulation to ``t_end``, the end of a move through free space:
    the arm's joints and the fingers are set to what the controller commands
    at ``t_end`` (the move's goal), at rest, the arm's desired-state
    interpolator to the same joints (no derivative kick), and the simulator
    is re-initialised there (without the initialisation events, so the
    controller keeps its plan).  The objects keep their state.  Does nothing
    when ``t_end`` is not ahead."""
    context = simulator.get_mutable_context()
    if not t_end > context.get_time():
        return
    context.SetTime(t_end)
    s = pick.scenario
    plant, station = pick.plant, pick.station
    q = pick.controller.GetOutputPort("arm.position").Eval(
        pick.controller.GetMyContextFromRoot(context)
    )
    interp = station.GetSubsystemByName(f"{s.arm.name}.desired_state_from_position")
    interp.set_initial_position(interp.GetMyMutableContextFromRoot(context), q)
    pc = plant.GetMyMutableContextFromRoot(context)
    for name in (s.arm.name, s.gripper.name):
        inst = plant.GetModelInstanceByName(name)
        x_d = plant.get_desired_state_input_port(inst).Eval(pc)
        plant.SetPositions(pc, inst, x_d[: plant.num_positions(inst)])
        plant.SetVelocities(pc, inst, np.zeros(plant.num_velocities(inst)))
    simulator.Initialize(InitializeParams(suppress_initialization_events=True))


def run_pick(
    scenario: Scenario | str = "tabletop",
    obj: str | None = None,
    noise: float = 0.005,
    seed: int = 0,
    method: str = "adaptive",
    meshcat=None,
    pick_params: PickParams | None = None,
    placement_seed: int | None = None,
    keep=None,
    record: bool = False,
    camera: str | None = None,
    validator_params=None,
    success_height: float = SUCCESS_HEIGHT,
    cache: dict | None = None,
    look_at: bool = False,
    monitor=None,
    free_space: str = "simulated",
) -> TrialResult:
    """Build the scene, place the object (seeded), run the pick, judge it.

    ``seed`` seeds both the placement and the noise draw unless
    ``placement_seed`` is given.  ``keep`` (a dict) receives the diagram,
    simulator, context, the wrist camera's RGB image at the observation
    (``camera_rgb``, with ``X_WC`` and the clouds) for callers that want
    images.  With ``meshcat`` and ``record``, the run is recorded in it and
    the perceived cloud, ellipsoid and grasp frame are drawn.

    ``look_at``: start from arm joints that point the wrist camera at the
    middle of the target's placement region (its distance annulus and bearing
    range, on the support), instead of the scenario's fixed observation pose,
    which suits one distance range only.  The object's true pose is not used.

    ``pick_params`` (default :func:`default_pick_params`),
    ``validator_params`` (``GraspValidatorParams``; its ``lift_height`` is
    the lift the arm is planned to, by default the pick's) and
    ``success_height`` (how far up the object must end) are for the
    benchmark harness.  ``cache`` (a dict the
    caller keeps across trials, without meshcat): the pick diagram for the
    same scenario source, objects, method, camera and parameters is built
    once and reused; each trial runs from a fresh default context with its
    own noise draw, so its outcome is the same as with a new diagram.
    ``monitor`` (for profiling, ``benchmarks/profile_trial.py``): called as
    ``monitor(pick, context)`` after the simulator's initialisation and after
    every step; it must not change the context.

    ``free_space``: ``"simulated"`` (the reference: every motion is simulated)
    or ``"kinematic"``: the arm's moves through free space (to the second
    look, and the approach to the pregrasp) are not simulated; the arm and
    fingers are put where the controller commands them at the move's end, at
    rest, and the simulation goes on from there (:func:`skip_free_space`);
    the descent, closing, lift and hold are simulated as in the reference.
    """
    if free_space not in FREE_SPACE:
        raise ValueError(f"free_space must be one of {', '.join(FREE_SPACE)}, got {free_space!r}")
    kinematic = free_space == "kinematic"
    t0 = time.perf_counter()
    scenario = scenario_with_object(scenario, obj)
    pick_params = pick_params or default_pick_params()
    if validator_params is None:  # the validated lift pose is the one the arm goes to
        validator_params = GraspValidatorParams(lift_height=pick_params.lift_height)
    key = None
    if cache is not None and meshcat is None:
        key = (
            scenario.source,
            tuple((o.name, o.model) for o in scenario.objects),
            method,
            camera,
            repr(pick_params),
            repr(validator_params),
        )
    pick = cache.get(key) if key is not None else None
    if pick is None:
        pick = make_pick_diagram(
            scenario,
            method=method,
            noise=noise,
            seed=seed,
            meshcat=meshcat,
            pick_params=pick_params,
            camera=camera,
            validator_params=validator_params,
        )
        if key is not None:
            cache[key] = pick
    else:  # the extraction reads its noise and seed when it runs
        pick.extraction.params = dataclasses.replace(
            pick.extraction.params, gaussian_sigma=noise, seed=seed
        )
    simulator = Simulator(pick.diagram)
    if monitor is not None:

        def _watch(root_context, _pick=pick):
            monitor(_pick, root_context)
            return EventStatus.Succeeded()

        simulator.set_monitor(_watch)
    context = simulator.get_mutable_context()
    poses = sample_placements(scenario, seed if placement_seed is None else placement_seed)
    set_object_poses(pick.station, context, poses)  # (any root context holding the station)
    if look_at:
        q_obs = _observation_positions(pick, scenario)
        if q_obs is not None:
            plant = pick.plant
            plant.SetPositions(
                plant.GetMyMutableContextFromRoot(context),
                plant.GetModelInstanceByName(scenario.arm.name),
                q_obs,
            )
    X_WO0 = _object_pose(pick, context)
    t_build = time.perf_counter() - t0
    t1 = time.perf_counter()
    simulator.Initialize()
    status_port = pick.diagram.GetOutputPort("status")
    p = pick_params
    # step to the observation, then to the planned end (checking for failure on the way)
    if meshcat is not None and record:
        meshcat.StartRecording(set_visualizations_while_recording=False)
    simulator.AdvanceTo(p.settle_time + 2 * p.period)
    status: PickStatus = status_port.Eval(context)
    if status.stage == "look":  # to the second observation
        if kinematic:  # (the settling before it is simulated)
            skip_free_space(pick, simulator, status.times["relook"] - p.look_settle_time)
        simulator.AdvanceTo(status.times["relook"] + 2 * p.period)
        status = status_port.Eval(context)
    if kinematic and status.stage == "approach":
        skip_free_space(pick, simulator, status.times["descend"])
    if keep is not None or (meshcat is not None and record):
        _observed(pick, context, status, keep if keep is not None else {}, meshcat)
    lifted_at_top = None
    if not status.finished:
        t_top = status.times.get("hold", np.inf)
        if np.isfinite(t_top):
            simulator.AdvanceTo(t_top)
            lifted_at_top = _object_pose(pick, context).translation()[2] - X_WO0.translation()[2]
            status = status_port.Eval(context)
        if not status.finished:
            simulator.AdvanceTo(status.end_time() + 2 * p.period)
            status = status_port.Eval(context)
    t_sim = time.perf_counter() - t1
    if meshcat is not None and record:
        meshcat.StopRecording()
        meshcat.PublishRecording()
    X_WO = _object_pose(pick, context)
    lifted = float(X_WO.translation()[2] - X_WO0.translation()[2])
    base = scenario.arm.base_pose.GetDeterministicValue().translation()
    distance = float(np.hypot(*(X_WO0.translation()[:2] - base[:2])))
    if status.stage == "failed":
        outcome, reason = status.failed_stage, status.reason
    elif lifted >= success_height and _between_fingers(pick, context, X_WO):
        outcome, reason = "success", ""
    elif lifted_at_top is not None and lifted_at_top >= success_height:
        outcome, reason = (
            "slip",
            f"lifted {lifted_at_top:.3f} m, then lost during the hold (now {lifted:.3f} m)",
        )
    else:
        outcome, reason = (
            "execution",
            f"the object came up {lifted:.3f} m (needs {success_height} m)",
        )
    g = status.grasp
    timings = {
        **status.timings,
        "build": t_build,
        "simulation": t_sim - sum(status.timings.values()),
        "total": time.perf_counter() - t0,
    }
    if keep is not None:
        keep.update(pick=pick, simulator=simulator, context=context, status=status, poses=poses)
    return TrialResult(
        outcome,
        reason,
        scenario.objects[0].model,
        method,
        float(noise),
        int(seed),
        lifted,
        distance,
        X_WO0.GetAsMatrix4(),
        None if g is None else g.T_WG,
        None if g is None else float(g.width),
        None if g is None else g.ellipsoid.to_dict(),
        timings,
        dict(status.times),
    )
