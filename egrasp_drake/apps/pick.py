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

import copy
import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.analysis import InitializeParams, Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, EventStatus

from egrasp_drake.apps.success import HOLD_TIME, LIFT_HEIGHT, LIFT_PEAK_ACCELERATION, SUCCESS_HEIGHT
from egrasp_drake.estimation.camera import CameraIntrinsics
from egrasp_drake.methods.registry import make_method
from egrasp_drake.systems import models
from egrasp_drake.systems.depth_noise import DEPTH_NOISE_MODELS, make_depth_noise
from egrasp_drake.systems.perception import LabelPrompt, PointNoise
from egrasp_drake.systems.pick import PickDiagram, PickParams, PickStatus, make_pick_diagram
from egrasp_drake.systems.scenario import Scenario, load_scenario, sample_placements
from egrasp_drake.systems.station import make_sim_station, robot_labels, set_object_poses
from egrasp_drake.systems.validation import GraspValidatorParams

__all__ = [
    "FREE_SPACE",
    "PHYSICS",
    "SETTLED_SPEED",
    "SETTLE_SPEED",
    "SUCCESS_HEIGHT",
    "Observation",
    "PickOptions",
    "SimulatedPick",
    "TrialDetails",
    "TrialResult",
    "TrialSetup",
    "cached_pick",
    "default_pick_params",
    "drop_renderers",
    "robot_contacts",
    "make_simulated_pick",
    "object_pose",
    "run_pick",
    "simulate_pick",
    "scenario_with_object",
    "skip_free_space",
]


def default_pick_params() -> PickParams:
    """The pick's lift and hold of :mod:`~egrasp_drake.apps.success`."""
    return PickParams(
        lift_height=LIFT_HEIGHT, lift_peak_acceleration=LIFT_PEAK_ACCELERATION, hold_time=HOLD_TIME
    )


#: How a trial moves the arm through free space (``PickOptions.free_space``).
FREE_SPACE = ("simulated", "kinematic")

#: How much of a trial is simulated (``PickOptions.physics``).
PHYSICS = ("reference", "fast")

#: ``physics="fast"``: the hold ends once every point of the object has moved slower than this
#: (m/s) at ``_SETTLED_SAMPLES`` controller periods in a row and the outcome is decided with
#: ``_SETTLED_MARGIN`` to spare (m) beyond what the rest of the hold could move it at that speed.
SETTLED_SPEED = 5e-4
#: ``physics="fast"``: a move through free space is simulated until every object is slower than
#: this (m/s) at ``_SETTLED_SAMPLES`` controller periods in a row, then skipped
#: (:func:`skip_free_space`'s ``settle``).
SETTLE_SPEED = 1e-4
_SETTLED_SAMPLES = 5
_SETTLED_MARGIN = 0.002


@dataclass(frozen=True)
class PickOptions:
    """How a simulated pick is built and judged: the same for every trial of a
    benchmark cell (with the scenario, the key of a reused diagram).

    Attributes:
        method: the grasp method's name (``methods.registry``).
        camera: the camera perceived with (default the scenario's first).
        pick_params: the controller's (default :func:`default_pick_params`).
        validator_params: ``GraspValidatorParams``; its ``lift_height`` is the
            lift the arm is planned to (default the pick's).
        success_height: how far up the object must end (m).
        look_at: start from arm joints that point the wrist camera at the middle
            of the target's placement region (its distance annulus and bearing
            range, on the support) instead of the scenario's fixed observation
            pose, which suits one distance range only.  The object's true pose
            is not used.
        free_space: ``"simulated"`` (the reference: every motion is simulated)
            or ``"kinematic"``: the arm's moves through free space (to the second
            look, and the approach to the pregrasp) are not simulated; the arm and
            fingers are put where the controller commands them at the move's end,
            at rest (:func:`skip_free_space`); the descent, closing, lift and hold
            are simulated as in the reference.
        physics: ``"reference"`` (everything below as the options say) or
            ``"fast"``: the free-space moves are kinematic once the objects have
            settled (:func:`skip_free_space` with ``settle``; whatever
            ``free_space`` says), the cameras' render engines are dropped from
            the trial's context after the last observation (nothing renders
            after it; their poses are no longer updated at every step), and the
            hold ends as soon as the outcome is settled (:data:`SETTLED_SPEED`):
            the object at rest (held, or dropped) with its height and its place
            between the fingers decided by more than the rest of the hold could
            move it at that speed.  The contact phases (descent, closing, lift,
            hold until settled) are simulated at the scenario's step as in the
            reference.
        depth_noise: a depth-image noise model applied by the target extraction
            before anything else (``systems.depth_noise.DEPTH_NOISE_MODELS``:
            ``""`` none, ``"dexnet"`` the VGN / GIGA protocol's), seeded by the
            trial's ``TrialSetup.seed``.
        depth_tare: measure the depth image's scale on the scenario's first support (its
            top, whose pose the robot knows) and divide it out before the clouds are made
            (:mod:`~egrasp_drake.estimation.depth_tare`; a scale error such as the
            ``"dexnet"`` noise's Gamma draw).
        pregrasp_check: with the hand at the pregrasp (at the end of the approach),
            a contact of the robot with anything else fails the trial at stage
            ``pregrasp_contact`` (the VGN protocol's rule) and the rest is not run.
    """

    method: str = "adaptive"
    camera: str | None = None
    pick_params: PickParams | None = None
    validator_params: GraspValidatorParams | None = None
    success_height: float = SUCCESS_HEIGHT
    look_at: bool = False
    free_space: str = "simulated"
    physics: str = "reference"
    depth_noise: str = ""
    depth_tare: bool = False
    pregrasp_check: bool = False

    def __post_init__(self):
        if self.free_space not in FREE_SPACE:
            raise ValueError(
                f"free_space must be one of {', '.join(FREE_SPACE)}, got {self.free_space!r}"
            )
        if self.physics not in PHYSICS:
            raise ValueError(f"physics must be one of {', '.join(PHYSICS)}, got {self.physics!r}")
        if self.depth_noise not in DEPTH_NOISE_MODELS:
            raise ValueError(
                f"depth_noise must be one of {DEPTH_NOISE_MODELS}, got {self.depth_noise!r}"
            )

    def resolved(self) -> PickOptions:
        """These options with the defaults of ``pick_params`` and ``validator_params`` filled in."""
        pp = self.pick_params or default_pick_params()
        # the validated lift pose is the one the arm goes to
        vp = self.validator_params or GraspValidatorParams(lift_height=pp.lift_height)
        return dataclasses.replace(self, pick_params=pp, validator_params=vp)


@dataclass(frozen=True)
class TrialSetup:
    """A trial's own values, set on the context before it runs (a reused
    diagram is never changed): the paper's Gaussian ``noise`` on the target
    points (m) and its ``seed``, which also seeds the placement unless
    ``placement_seed`` is given."""

    noise: float = 0.005
    seed: int = 0
    placement_seed: int | None = None

    @property
    def placement(self) -> int:
        return self.seed if self.placement_seed is None else self.placement_seed


@dataclass
class SimulatedPick:
    """The pick diagram (:func:`~egrasp_drake.systems.pick.make_pick_diagram`)
    over the simulated station, in a root ``diagram`` with what only a
    simulation has: the target's prompt from the label image
    (:class:`~egrasp_drake.systems.perception.LabelPrompt`, ground truth) and
    the ``plant`` the outcome is judged on.  The root exports ``status``."""

    diagram: Diagram
    pick: PickDiagram
    plant: object
    target: str
    prompt: LabelPrompt

    @property
    def station(self):
        return self.pick.station

    @property
    def controller(self):
        return self.pick.controller

    @property
    def extraction(self):
        return self.pick.extraction

    @property
    def validator(self):
        return self.pick.validator

    @property
    def scenario(self) -> Scenario:
        return self.pick.scenario

    @property
    def camera(self) -> str:
        return self.pick.camera

    def body(self, name: str):
        """The body of the free object ``name`` (a model instance of one body)."""
        (b,) = self.plant.GetBodyIndices(self.plant.GetModelInstanceByName(name))
        return self.plant.get_body(b)

    def set_target(self, context, name: str) -> None:
        """Make the object ``name`` the target in the root ``context`` (its label prompted)."""
        self.prompt.set_target(
            self.prompt.GetMyMutableContextFromRoot(context), int(self.body(name).index())
        )


#: the methods whose hand placement plans for the validator's pregrasp
#: (``GraspEstimatorParams.pregrasp_distance``): the ellipsoid estimator's adaptive mode (the
#: paper's, as printed, places no hand)
PREGRASP_AWARE = ("adaptive",)

#: the parameter that sets how many ranked candidates a method returns, for the methods that
#: return several (the paper's mode, as printed, returns one grasp)
CANDIDATE_COUNT = {
    "adaptive": "num_candidates",
    "antipodal": "num_selected",
    "pointnet": "num_selected",
}


def method_params(options: PickOptions) -> dict:
    """The parameters the pick gives its method:

    - the pregrasp the validator checks, to the methods of :data:`PREGRASP_AWARE` (a hand that
      reaches deep would leave a short pregrasp inside the target);
    - as many ranked candidates as the validator tries
      (``GraspValidatorParams.max_candidates``), to the methods of :data:`CANDIDATE_COUNT`:
      where the best five are all out of the arm's reach (a flat object near the base, which
      the Elfin5 reaches straight down only folded into itself) a later one may not be.  The
      candidates come in the method's own order, so a pick that one of the first five served
      is the same as with five.

    Other methods take their defaults."""
    o = options.resolved()
    params = {}
    if o.method in PREGRASP_AWARE:
        params["pregrasp_distance"] = o.validator_params.pregrasp_distance
    if o.method in CANDIDATE_COUNT:
        params[CANDIDATE_COUNT[o.method]] = o.validator_params.max_candidates
    return params


def make_simulated_pick(
    scenario: Scenario, options: PickOptions | None = None, meshcat=None
) -> SimulatedPick:
    """The simulated station, the pick diagram on it with the method named in
    ``options``, and the target's prompt (the scenario's first object) from
    the camera's label image."""
    o = (options or PickOptions()).resolved()
    station = make_sim_station(scenario, meshcat=meshcat)
    method = make_method(o.method, scenario.gripper.gripper_spec, **method_params(o))
    pick = make_pick_diagram(
        station,
        scenario,
        method,
        camera=o.camera,
        pick_params=o.pick_params,
        validator_params=o.validator_params,
        depth_noise=make_depth_noise(o.depth_noise),
        depth_tare=o.depth_tare,
    )
    if not scenario.objects:
        raise ValueError(f"{scenario.source}: no objects to pick")
    target = scenario.objects[0].name
    plant = pick.station.GetSubsystemByName("plant")
    (target_body,) = plant.GetBodyIndices(plant.GetModelInstanceByName(target))
    builder = DiagramBuilder()
    builder.AddNamedSystem("pick", pick.diagram)
    prompt = builder.AddNamedSystem(
        "target_prompt", LabelPrompt(int(target_body), robot_labels(plant, scenario))
    )
    builder.Connect(
        pick.diagram.GetOutputPort(f"{pick.camera}.label_image"), prompt.get_input_port()
    )
    builder.Connect(prompt.get_output_port(), pick.diagram.GetInputPort("target_prompt"))
    builder.ExportOutput(pick.diagram.GetOutputPort("status"), "status")
    diagram = builder.Build()
    diagram.set_name("simulated_pick")
    return SimulatedPick(diagram, pick, plant, target, prompt)


@dataclass
class Observation:
    """What the robot saw at its (last) observation, for pictures: the camera's
    ``camera_rgb`` (H, W, 3) and ``camera_depth`` (H, W, metres), its pose
    ``X_WC`` and ``intrinsics``, and the extracted clouds (N, 3) in W."""

    camera_rgb: np.ndarray
    camera_depth: np.ndarray
    X_WC: RigidTransform
    intrinsics: CameraIntrinsics
    target_cloud: np.ndarray
    environment_cloud: np.ndarray


@dataclass
class TrialDetails:
    """A trial's machinery, for callers that look further (``run_pick(details=True)``):
    the pick, its simulator and root context at the end, the controller's
    final status, the objects' start poses and the observation."""

    pick: SimulatedPick
    simulator: Simulator
    context: object
    status: PickStatus
    poses: dict
    observation: Observation | None = None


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
    details: TrialDetails | None = field(default=None, repr=False, compare=False)

    @property
    def success(self) -> bool:
        return self.outcome == "success"

    def to_dict(self) -> dict:
        """The outcome, JSON-friendly (without ``details``)."""
        d = {
            f.name: copy.deepcopy(getattr(self, f.name))
            for f in dataclasses.fields(self)
            if f.name != "details"
        }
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
    if obj not in models.OBJECTS:
        raise ValueError(f"unknown object {obj!r}; known: {sorted(models.OBJECTS)}")
    if not scenario.objects:
        raise ValueError(f"{scenario.source}: has no object to replace with {obj!r}")
    first = dataclasses.replace(scenario.objects[0], model=obj)
    return dataclasses.replace(scenario, objects=[first] + list(scenario.objects[1:]))


def _observation_positions(pick: SimulatedPick, s: Scenario, aim=None):
    """Joints that aim the wrist camera at the middle of the target's placement
    region in ``s``, the trial's scenario (a reused diagram's ``pick.scenario``
    may hold another distance bin), or at the point ``aim`` (in W)."""
    from egrasp_drake.systems.scenario import support_surface_pose

    if aim is not None:
        return pick.validator.validator.look_at(np.asarray(aim, float), q_seed=s.arm.q0())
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


def object_pose(pick: SimulatedPick, context, name: str | None = None) -> RigidTransform:
    """X_WO of the free object ``name`` (default the pick's target) in the root ``context``:
    the simulated truth."""
    return pick.body(name or pick.target).EvalPoseInWorld(pick.plant.GetMyContextFromRoot(context))


def _between_fingers(
    pick: SimulatedPick, context, X_WO: RigidTransform, model: str, margin: float = 0.0
) -> bool:
    """Whether the object (of ``model``; its bounding sphere about its origin) still reaches
    between the pads: its origin lies within its own half size of the closing region (grown by
    ``margin``,
    m; negative shrinks it).  A part held (a tape's wall, a mug's handle) has the origin beside
    the pads, not between them."""
    plant = pick.plant
    pc = plant.GetMyContextFromRoot(context)
    g = pick.scenario.gripper
    G = plant.GetFrameByName(g.spec.grasp_frame, plant.GetModelInstanceByName(g.name))
    p_GO = G.CalcPoseInWorld(pc).inverse() @ X_WO.translation()
    size = np.array(models.OBJECTS[model].size)
    half = 0.5 * size.max() + margin
    spec = g.gripper_spec
    return bool(
        abs(p_GO[0]) <= half + 0.5 * spec.max_opening
        and abs(p_GO[1]) <= half + 0.5 * spec.pad_width
        and abs(p_GO[2]) <= half + spec.pad_length
    )


def _observed(pick: SimulatedPick, context, status: PickStatus, meshcat) -> Observation:
    """What the robot saw and planned, for pictures (costs a second render)."""
    from egrasp_drake.systems.drake_values import depth_array, from_point_cloud, rgb_array

    cam = pick.camera
    station_ctx = pick.station.GetMyContextFromRoot(context)
    ext_ctx = pick.extraction.GetMyContextFromRoot(context)
    seen = Observation(
        camera_rgb=rgb_array(pick.station.GetOutputPort(f"{cam}.rgb_image").Eval(station_ctx)),
        camera_depth=depth_array(
            pick.station.GetOutputPort(f"{cam}.depth_image").Eval(station_ctx)
        ).copy(),
        X_WC=pick.station.GetOutputPort(f"{cam}.X_WC").Eval(station_ctx),
        intrinsics=pick.extraction.params.intrinsics,
        target_cloud=from_point_cloud(pick.extraction.GetOutputPort("target_cloud").Eval(ext_ctx)),
        environment_cloud=from_point_cloud(
            pick.extraction.GetOutputPort("environment_cloud").Eval(ext_ctx)
        ),
    )
    if meshcat is not None:
        from egrasp_drake.apps.visualize import draw_perception

        draw_perception(meshcat, seen.target_cloud, seen.environment_cloud, status.grasp)
    return seen


def skip_free_space(
    pick: SimulatedPick, simulator: Simulator, t_end: float, settle: bool = False
) -> None:
    """Jump the simulation to ``t_end``, the end of a move through free space:
    the arm's joints and the fingers are set to what the controller commands
    at ``t_end`` (the move's goal), at rest, the arm's desired-state
    interpolator to the same joints (no derivative kick), and the simulator
    is re-initialised there (without the initialisation events, so the
    controller keeps its plan).  The objects keep their state.  Does nothing
    when ``t_end`` is not ahead.

    With ``settle``, the move is first simulated a controller period at a time
    until every object is coming to rest (all its points slower than
    :data:`SETTLE_SPEED`, and no faster than a period before, for
    ``_SETTLED_SAMPLES`` periods in a row: a growing speed is an object leaving
    an unstable rest), so that the objects settle as they would during the move
    (a pen placed on an edge of its facets rolls onto a facet within a second;
    frozen by the jump, it would roll under the descending fingers instead), and
    jumps from there."""
    context = simulator.get_mutable_context()
    if settle:
        period = pick.controller.params.period
        quiet, last = 0, np.inf
        while quiet < _SETTLED_SAMPLES and context.get_time() < t_end:
            simulator.AdvanceTo(min(context.get_time() + period, t_end))
            speed = _objects_speed(pick, context)
            quiet = quiet + 1 if speed < SETTLE_SPEED and speed <= last else 0
            last = speed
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


def robot_contacts(pick: SimulatedPick, context) -> list[str]:
    """The bodies not of the arm or the gripper that the robot touches now in the root
    ``context`` (point or hydroelastic contact, from the plant's contact results)."""
    plant = pick.plant
    pc = plant.GetMyContextFromRoot(context)
    s = pick.scenario
    robot = {plant.GetModelInstanceByName(n) for n in (s.arm.name, s.gripper.name)}
    results = plant.get_contact_results_output_port().Eval(pc)
    points = (results.point_pair_contact_info(k) for k in range(results.num_point_pair_contacts()))
    pairs = [(i.bodyA_index(), i.bodyB_index()) for i in points]
    inspector = pick.station.GetSubsystemByName("scene_graph").model_inspector()
    for k in range(results.num_hydroelastic_contacts()):
        info = results.hydroelastic_contact_info(k)
        ids = (info.contact_surface().id_M(), info.contact_surface().id_N())
        pairs.append(tuple(plant.GetBodyFromFrameId(inspector.GetFrameId(g)).index() for g in ids))
    out = set()
    for a, b in pairs:
        ia, ib = plant.get_body(a).model_instance(), plant.get_body(b).model_instance()
        if (ia in robot) != (ib in robot):
            mine, other = (plant.get_body(a), plant.get_body(b))[:: 1 if ia in robot else -1]
            out.add(f"{plant.GetModelInstanceName(other.model_instance())} ({mine.name()})")
    return sorted(out)


def drop_renderers(pick: SimulatedPick, context) -> None:
    """Removes the cameras' render engines from a trial's root ``context`` (not from the
    diagram: the next trial's context has them): nothing can render in it afterwards, and the
    scene graph stops updating the engines' geometry poses at every step.  The physics is
    unchanged (rendering has no part in it)."""
    scene_graph = pick.station.GetSubsystemByName("scene_graph")
    sg_context = scene_graph.GetMyMutableContextFromRoot(context)
    for name in {c.config.renderer_name for c in pick.scenario.cameras}:
        if scene_graph.HasRenderer(sg_context, name):
            scene_graph.RemoveRenderer(sg_context, name)


def _object_speed(pick: SimulatedPick, context, name: str | None = None) -> float:
    """The fastest speed of a point of the scenario's object ``name`` (default the pick's
    target) within its bounding sphere (m/s)."""
    plant = pick.plant
    pc = plant.GetMyContextFromRoot(context)
    name = name or pick.target
    o = next(x for x in pick.scenario.objects if x.name == name)
    (b,) = plant.GetBodyIndices(plant.GetModelInstanceByName(o.name))
    V = plant.get_body(b).EvalSpatialVelocityInWorld(pc)
    r = 0.5 * float(np.linalg.norm(models.OBJECTS[o.model].size))
    return float(np.linalg.norm(V.translational()) + r * np.linalg.norm(V.rotational()))


def _objects_speed(pick: SimulatedPick, context) -> float:
    """The fastest of :func:`_object_speed` over the scenario's objects (m/s)."""
    return max(_object_speed(pick, context, x.name) for x in pick.scenario.objects)


def _hand_above(
    pick: SimulatedPick, context, X_WO: RigidTransform, model: str, margin: float
) -> bool:
    """Whether the whole hand (a box about the grasp frame G holding the fingers at full
    opening, the housing and the wrist camera, generously) is above the bounding sphere of the
    object (of ``model``, at ``X_WO``) by ``margin`` (m): lifting or holding, it can no longer
    touch the object."""
    plant = pick.plant
    pc = plant.GetMyContextFromRoot(context)
    g = pick.scenario.gripper
    spec = g.gripper_spec
    X_WG = plant.GetFrameByName(
        g.spec.grasp_frame, plant.GetModelInstanceByName(g.name)
    ).CalcPoseInWorld(pc)
    hx = 0.5 * spec.max_opening + spec.finger_thickness + 0.02
    hy = 0.5 * max(spec.pad_width, spec.housing[1]) + 0.1  # (the camera beside the housing)
    z_tip, z_back = spec.tip_offset, spec.tip_offset - spec.length - 0.05
    corners = np.array([[x, y, z] for x in (-hx, hx) for y in (-hy, hy) for z in (z_tip, z_back)])
    lowest = float(np.min((X_WG.rotation().matrix() @ corners.T)[2]) + X_WG.translation()[2])
    r = 0.5 * float(np.linalg.norm(models.OBJECTS[model].size))
    return lowest > X_WO.translation()[2] + r + margin


def _settled_outcome(
    pick: SimulatedPick,
    context,
    z0: float,
    t_end: float,
    o: PickOptions,
    holding: bool,
    target: str,
    model: str,
):
    """With the object at rest now: whether the pick's outcome is settled as it would be
    judged at ``t_end`` (True: a success, False: not; None: not settled), with the margin the
    object could move by at :data:`SETTLED_SPEED` until then.  A miss (the object below the
    success height) is settled once the hand is above it (:func:`_hand_above`), in the lift
    or the hold; a success only in the hold (``holding``: the arm at the top, still)."""
    X_WO = object_pose(pick, context, target)
    margin = _SETTLED_MARGIN + SETTLED_SPEED * max(0.0, t_end - context.get_time())
    lifted = X_WO.translation()[2] - z0
    if lifted < o.success_height - margin:
        return False if _hand_above(pick, context, X_WO, model, margin) else None
    if not holding:
        return None
    inside = _between_fingers(pick, context, X_WO, model, -margin)
    if inside != _between_fingers(pick, context, X_WO, model, margin):
        return None  # (on the edge)
    if lifted >= o.success_height + margin:
        return inside
    return None


def _lift_until_settled(
    pick: SimulatedPick, simulator: Simulator, z0: float, o: PickOptions, target: str, model: str
):
    """From the end of the closing, steps the lift and the hold a controller period at a time
    until the outcome is settled (:func:`_settled_outcome`, the object slower than
    :data:`SETTLED_SPEED` for ``_SETTLED_SAMPLES`` periods in a row), the controller stops, or
    the hold ends.  Returns (the time it settled or None, the lifted height at the top of the
    lift or None if the lift did not end)."""
    context = simulator.get_mutable_context()
    status_port = pick.diagram.GetOutputPort("status")
    status: PickStatus = status_port.Eval(context)
    period = o.pick_params.period
    t_top, t_end = status.times["hold"], status.end_time()
    lifted_at_top = None
    quiet = 0
    while context.get_time() + period < t_end:
        t = context.get_time()
        simulator.AdvanceTo(t_top if t < t_top < t + period else t + period)
        if lifted_at_top is None and context.get_time() >= t_top:
            lifted_at_top = object_pose(pick, context, target).translation()[2] - z0
        if status_port.Eval(context).finished:  # (the controller failed: the outcome is its)
            return None, lifted_at_top
        quiet = quiet + 1 if _object_speed(pick, context, target) < SETTLED_SPEED else 0
        holding = context.get_time() >= t_top
        if (
            quiet >= _SETTLED_SAMPLES
            and _settled_outcome(pick, context, z0, t_end, o, holding, target, model) is not None
        ):
            return context.get_time(), lifted_at_top
    return None, lifted_at_top


def set_trial(
    pick: SimulatedPick,
    context,
    scenario: Scenario,
    setup: TrialSetup,
    look_at: bool,
    poses: dict | None = None,
    target: str | None = None,
    aim=None,
):
    """Sets a trial's values on a root ``context`` of ``pick``: the noise draw
    (the extraction's parameter), the objects' seeded placement in
    ``scenario`` (the trial's: a reused diagram's ``pick.scenario`` may hold
    another distance bin), or the given ``poses`` (name -> RigidTransform,
    every object), the ``target`` (default the scenario's first object) and,
    with ``look_at``, the arm's starting joints: the wrist camera aimed at the
    placement region's middle, or at the point ``aim`` (W).  Returns the
    placement."""
    pick.extraction.set_noise(
        pick.extraction.GetMyMutableContextFromRoot(context),
        PointNoise(float(setup.noise), int(setup.seed)),
    )
    pick.set_target(context, target or pick.target)
    if poses is None:
        poses = sample_placements(scenario, setup.placement)
    set_object_poses(pick.station, context, poses)  # (any root context holding the station)
    if look_at:
        q_obs = _observation_positions(pick, scenario, aim)
        if q_obs is not None:
            plant = pick.plant
            plant.SetPositions(
                plant.GetMyMutableContextFromRoot(context),
                plant.GetModelInstanceByName(scenario.arm.name),
                q_obs,
            )
    return poses


def cached_pick(
    scenario: Scenario, options: PickOptions, cache: dict | None = None, meshcat=None
) -> SimulatedPick:
    """The pick of ``scenario`` with ``options``: from ``cache`` (a dict the
    caller keeps across trials) when one was built for the same scenario
    source, objects, arm model and base and options, else built (and kept there)."""
    o = options.resolved()
    key = None
    if cache is not None:
        key = (
            scenario.source,
            tuple((x.name, x.model) for x in scenario.objects),
            scenario.arm.model,
            tuple(scenario.arm.base_pose.GetDeterministicValue().GetAsMatrix34().ravel()),
            o.method,
            o.camera,
            repr(o.pick_params),
            repr(o.validator_params),
            o.depth_noise,
            o.depth_tare,
        )
    pick = cache.get(key) if key is not None else None
    if pick is None:
        pick = make_simulated_pick(scenario, o, meshcat=meshcat)
        if key is not None:
            cache[key] = pick
    return pick


def run_pick(
    scenario: Scenario | str = "tabletop",
    obj: str | None = None,
    trial: TrialSetup | None = None,
    options: PickOptions | None = None,
    *,
    meshcat=None,
    record: bool = False,
    cache: dict | None = None,
    monitor=None,
    details: bool = False,
) -> TrialResult:
    """Build the scene (``obj``: the first object's model, see
    :func:`scenario_with_object`), set the ``trial`` (:class:`TrialSetup`) on a
    fresh context, run the pick, judge it.

    ``options`` (:class:`PickOptions`): how the pick is built and judged.
    ``cache`` (a dict the caller keeps across trials, without meshcat): the
    pick for the same scenario source, objects and options is built once and
    reused; each trial runs from a fresh default context with its own
    :class:`TrialSetup`, so its outcome is the same as with a new diagram.
    With ``meshcat`` and ``record``, the run is recorded in it and the
    perceived cloud, ellipsoid and grasp frame are drawn.  ``monitor`` (for
    profiling, ``benchmarks/profile_trial.py``): called as ``monitor(pick,
    context)`` after the simulator's initialisation and after every step; it
    must not change the context.  ``details``: the result's ``details``
    (:class:`TrialDetails`) hold the pick, simulator, context, final status,
    placement and the :class:`Observation` (a second render).
    """
    setup = trial or TrialSetup()
    o = (options or PickOptions()).resolved()
    t0 = time.perf_counter()
    scenario = scenario_with_object(scenario, obj)
    pick = cached_pick(scenario, o, cache if meshcat is None else None, meshcat)
    return simulate_pick(
        pick,
        scenario,
        setup,
        o,
        t0=t0,
        meshcat=meshcat,
        record=record,
        monitor=monitor,
        details=details,
    )


def simulate_pick(
    pick: SimulatedPick,
    scenario: Scenario,
    setup: TrialSetup,
    options: PickOptions,
    *,
    poses: dict | None = None,
    target: str | None = None,
    aim=None,
    t0: float | None = None,
    meshcat=None,
    record: bool = False,
    monitor=None,
    details: bool = False,
    observe: bool | None = None,
) -> TrialResult:
    """Run one pick on a built ``pick`` (of ``scenario``, the trial's) from a
    fresh context and judge it on the simulated object (see :func:`run_pick`):
    the objects placed by ``setup``'s seed, or at ``poses`` (every object), the
    target the scenario's first object or ``target``, the camera aimed (with
    ``look_at``) at the placement region or at ``aim``.  ``observe`` (default
    ``details``): the details hold the :class:`Observation` (a second render)."""
    o = options.resolved()
    fast = o.physics == "fast"
    kinematic = fast or o.free_space == "kinematic"
    t0 = time.perf_counter() if t0 is None else t0
    target = target or pick.target
    model = next(x.model for x in scenario.objects if x.name == target)
    simulator = Simulator(pick.diagram)
    if monitor is not None:

        def _watch(root_context, _pick=pick):
            monitor(_pick, root_context)
            return EventStatus.Succeeded()

        simulator.set_monitor(_watch)
    context = simulator.get_mutable_context()
    poses = set_trial(pick, context, scenario, setup, o.look_at, poses, target, aim)
    X_WO0 = object_pose(pick, context, target)
    t_build = time.perf_counter() - t0
    t1 = time.perf_counter()
    simulator.Initialize()
    status_port = pick.diagram.GetOutputPort("status")
    p = o.pick_params
    # step to the observation, then to the planned end (checking for failure on the way)
    if meshcat is not None and record:
        meshcat.StartRecording(set_visualizations_while_recording=False)
    simulator.AdvanceTo(p.settle_time + 2 * p.period)
    status: PickStatus = status_port.Eval(context)
    if status.stage == "look":  # to the second observation
        if kinematic:  # (the settling before it is simulated)
            skip_free_space(
                pick, simulator, status.times["relook"] - p.look_settle_time, settle=fast
            )
        simulator.AdvanceTo(status.times["relook"] + 2 * p.period)
        status = status_port.Eval(context)
    # what the camera saw, two controller periods after the last observation: the arm has
    # not moved yet (a picture taken later, at the pregrasp, shows a wrist camera's view cut
    # by the fingers that the estimator never saw)
    observation = None
    if (details if observe is None else observe) or (meshcat is not None and record):
        observation = _observed(pick, context, status, meshcat)
    if kinematic and status.stage == "approach":
        skip_free_space(pick, simulator, status.times["descend"], settle=fast)
    touching = []
    if o.pregrasp_check and not status.finished and "descend" in status.times:
        if context.get_time() < status.times["descend"]:
            simulator.AdvanceTo(status.times["descend"])
        status = status_port.Eval(context)
        touching = robot_contacts(pick, context)
    if fast and status.stage not in ("wait", "observe", "look"):  # (the last observation made)
        drop_renderers(pick, context)
    lifted_at_top = None
    settled_at = None
    z0 = X_WO0.translation()[2]
    if not status.finished and not touching:
        t_top = status.times.get("hold", np.inf)
        if fast and np.isfinite(t_top):  # (the controller's timings are planned)
            simulator.AdvanceTo(status.times["lift"])
            if not status_port.Eval(context).finished:
                settled_at, lifted_at_top = _lift_until_settled(
                    pick, simulator, z0, o, target, model
                )
        elif np.isfinite(t_top):
            simulator.AdvanceTo(t_top)
            lifted_at_top = object_pose(pick, context, target).translation()[2] - z0
        status = status_port.Eval(context)
        if settled_at is None and not status.finished:
            simulator.AdvanceTo(status.end_time() + 2 * p.period)
            status = status_port.Eval(context)
    t_sim = time.perf_counter() - t1
    if meshcat is not None and record:
        meshcat.StopRecording()
        meshcat.PublishRecording()
    X_WO = object_pose(pick, context, target)
    lifted = float(X_WO.translation()[2] - X_WO0.translation()[2])
    base = scenario.arm.base_pose.GetDeterministicValue().translation()
    distance = float(np.hypot(*(X_WO0.translation()[:2] - base[:2])))
    if touching:
        outcome, reason = (
            "pregrasp_contact",
            "at the pregrasp the robot touches " + ", ".join(touching),
        )
    elif status.stage == "failed":
        outcome, reason = status.failed_stage, status.reason
    elif lifted >= o.success_height and _between_fingers(pick, context, X_WO, model):
        outcome, reason = "success", ""
    elif lifted_at_top is not None and lifted_at_top >= o.success_height:
        outcome, reason = (
            "slip",
            f"lifted {lifted_at_top:.3f} m, then lost during the hold (now {lifted:.3f} m)",
        )
    else:
        outcome, reason = (
            "execution",
            f"the object came up {lifted:.3f} m (needs {o.success_height} m)",
        )
    stage_times = dict(status.times)
    if settled_at is not None:
        stage_times["settled"] = settled_at
    g = status.grasp
    timings = {
        **status.timings,
        "build": t_build,
        "simulation": t_sim - sum(status.timings.values()),
        "total": time.perf_counter() - t0,
    }
    return TrialResult(
        outcome,
        reason,
        model,
        o.method,
        float(setup.noise),
        int(setup.seed),
        lifted,
        distance,
        X_WO0.GetAsMatrix4(),
        None if g is None else g.T_WG,
        None if g is None else float(g.width),
        None if g is None else g.ellipsoid.to_dict(),
        timings,
        stage_times,
        TrialDetails(pick, simulator, context, status, poses, observation) if details else None,
    )
