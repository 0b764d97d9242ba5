"""The pick: a controller state machine and the diagram that wires it to a
station, perception and the grasp estimator.

Stages (``PickStatus.stage``): ``wait`` -> ``observe`` (perceive; then, with
``second_look``, ``look``: the wrist camera is moved to look at the target
from close by and the target perceived again; estimate, validate, plan) ->
``approach`` (to the pregrasp) -> ``descend`` (to the
grasp) -> ``close`` (force-limited fingers) -> ``lift`` (0.20 m with a peak
acceleration of 4 m/s^2) -> ``hold`` (1 s) -> ``done``; or ``failed`` with
``failed_stage`` one of ``perception``, ``estimation``, ``no_valid_candidate``,
``execution``.  Whether the object came up with the hand is not the
controller's to know (it sees no ground truth): the trial runner decides
success or ``slip`` from the simulated object (:mod:`egrasp_drake.apps.pick`).

:func:`make_pick_diagram` puts the controller on a built station and wires
only the ports the simulated and the hardware station both have, so the same
diagram runs on either (``tests/systems/test_pick_any_station.py`` drives it
on both); the target is named on its ``target_prompt`` input.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantValueSource
from pydrake.trajectories import PiecewisePolynomial

from egrasp_drake.estimation.camera import CameraIntrinsics
from egrasp_drake.estimation.grasp_types import Grasp
from egrasp_drake.methods.registry import GraspMethod
from egrasp_drake.systems.grasp_systems import (
    GraspEstimationSystem,
    GraspOutcome,
    GraspValidatorSystem,
    LookAtPlanner,
)
from egrasp_drake.systems.perception import TargetExtractionParams, TargetExtractionSystem
from egrasp_drake.systems.scenario import Scenario, support_plane
from egrasp_drake.systems.station import camera_intrinsics
from egrasp_drake.systems.validation import GraspValidator, GraspValidatorParams, ValidationResult

FAILURE_STAGES = ("perception", "estimation", "no_valid_candidate", "execution", "slip")


@dataclass
class PickParams:
    """Timing and thresholds of :class:`PickController` (SI units).

    Attributes:
        settle_time: the controller observes at this time (the scene settles first).
        period: state-machine update period.
        max_joint_speed: joint speed of the free approach (rad/s).
        min_approach_time: shortest approach.
        descend_time: pregrasp -> grasp.
        close_time: the squeeze, after the fingers' travel: the close stage lasts
            the time the fingers take to close the pre-grasp opening at the
            gripper's ``finger_speed`` (the controller's), plus this.
        lift_height: how far the grasp is lifted.
        lift_peak_acceleration: peak acceleration of the lift; its duration
            follows (a cubic with zero end speeds peaks at 6 L / T^2).
        hold_time: held at the top before the outcome is judged.
        missed_opening: an opening below this after closing means the fingers met nothing.
        second_look: after the first observation, look at the target's centroid
            from close by (the ``look_positions`` input, when connected) and
            observe again: the first view, aimed at a region, can see the target
            small, at the image's edge or behind the fingers.
        min_look_time: shortest move to the second look.
        look_settle_time: still time before the second observation.
    """

    settle_time: float = 0.05
    period: float = 0.02
    max_joint_speed: float = 1.5
    min_approach_time: float = 0.6
    descend_time: float = 0.6
    close_time: float = 0.2
    lift_height: float = 0.20
    lift_peak_acceleration: float = 4.0
    hold_time: float = 1.0
    missed_opening: float = 0.002
    second_look: bool = True
    min_look_time: float = 0.3
    look_settle_time: float = 0.1

    @property
    def lift_time(self) -> float:
        return float(np.sqrt(6.0 * self.lift_height / self.lift_peak_acceleration))


@dataclass
class PickStatus:
    """The controller's state, also its ``status`` output."""

    stage: str = "wait"
    failed_stage: str = ""
    reason: str = ""
    q_hold: np.ndarray | None = None
    arm_trajectory: PiecewisePolynomial | None = None
    opening_open: float = 0.0
    times: dict = field(default_factory=dict)  # stage -> simulated start time
    timings: dict = field(default_factory=dict)  # wall-clock seconds per computation
    grasp: Grasp | None = None
    validation: ValidationResult | None = None
    target_points: int = 0
    looks: int = 0  # observations made

    def __deepcopy__(self, memo):
        # Drake copies abstract state on every update; a PickStatus is never
        # mutated in place (updates make a new one with dataclasses.replace),
        # so sharing its members is safe and saves a deep copy of the plan.
        return copy.copy(self)

    @property
    def finished(self) -> bool:
        return self.stage in ("done", "failed")

    def end_time(self) -> float:
        """Simulated time at which the pick ends (inf before it is planned)."""
        return self.times.get("end", np.inf)


def _segment(t0: float, t1: float, q0: np.ndarray, q1: np.ndarray) -> PiecewisePolynomial:
    """A cubic from q0 to q1 with zero speed at both ends."""
    return PiecewisePolynomial.CubicHermite(
        [t0, t1], np.column_stack((q0, q1)), np.zeros((len(q0), 2))
    )


class PickController(LeafSystem):
    """Observe, estimate, validate, approach, close, lift, hold.

    Input ports:
        arm.position_measured (n), gripper.state_measured (2: opening, rate),
        perception_status (str: "" or why perception failed),
        grasp (:class:`GraspOutcome`), validation (:class:`ValidationResult` or None),
        look_positions (optional: joints for a second look, or None).
    Output ports:
        arm.position (n), gripper.position (1: opening, m), status (:class:`PickStatus`).
    The perception-side inputs are evaluated at the observation, in that
    order (so each stage's wall time is measured on its own); with a second
    look, perception and look_positions at the first, all of them at the second.

    ``finger_speed`` (m/s, each finger; the gripper model's, which
    :func:`make_pick_diagram` passes): the close stage waits for the fingers to
    travel the pre-grasp opening, then squeezes for ``params.close_time``.
    None takes the fingers as instant (the close stage is the squeeze alone):
    for a test double, not a real gripper.
    """

    def __init__(
        self,
        num_joints: int = 6,
        params: PickParams | None = None,
        max_opening: float = 0.085,
        finger_speed: float | None = None,
    ):
        super().__init__()
        self.params = params or PickParams()
        self.max_opening = float(max_opening)
        if finger_speed is not None and not (np.isfinite(finger_speed) and finger_speed > 0):
            raise ValueError(
                "finger_speed must be a positive speed in m/s (or None: instant), got "
                f"{finger_speed!r}"
            )
        # each finger's closing speed (m/s): the close stage waits for the fingers to travel
        self.finger_speed = None if finger_speed is None else float(finger_speed)
        n = int(num_joints)
        self._q = self.DeclareVectorInputPort("arm.position_measured", n)
        self._gripper = self.DeclareVectorInputPort("gripper.state_measured", 2)
        self._perception = self.DeclareAbstractInputPort(
            "perception_status", AbstractValue.Make("")
        )
        self._grasp = self.DeclareAbstractInputPort("grasp", AbstractValue.Make(GraspOutcome()))
        self._validation = self.DeclareAbstractInputPort("validation", AbstractValue.Make(object()))
        self._look = self.DeclareAbstractInputPort("look_positions", AbstractValue.Make(object()))
        self._state = self.DeclareAbstractState(AbstractValue.Make(PickStatus()))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialise)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.params.period, 0.0, self._update)
        deps = {self.abstract_state_ticket(self._state), self.time_ticket()}
        self.DeclareVectorOutputPort("arm.position", n, self._calc_arm, deps)
        self.DeclareVectorOutputPort("gripper.position", 1, self._calc_gripper, deps)
        self.DeclareAbstractOutputPort(
            "status",
            lambda: AbstractValue.Make(PickStatus()),
            self._calc_status,
            {self.abstract_state_ticket(self._state)},
        )

    # -- events ----------------------------------------------------------------------
    def _initialise(self, context, state):
        status = PickStatus(
            q_hold=np.array(self._q.Eval(context)),
            opening_open=self.max_opening,
            times={"wait": context.get_time()},
        )
        state.get_mutable_abstract_state(self._state).set_value(status)

    def _update(self, context, state):
        s: PickStatus = context.get_abstract_state(self._state).get_value()
        t = context.get_time()
        p = self.params
        new = None
        if s.stage == "wait" and t >= p.settle_time - 1e-9:
            new = self._observe(context, s, t)
        elif s.stage == "look":
            if t >= s.times["relook"] - 1e-9:
                new = self._observe(context, s, t)
        elif s.stage not in ("wait", "observe", "done", "failed"):
            new = self._advance(context, s, t)
        if new is not None:
            state.get_mutable_abstract_state(self._state).set_value(new)

    def _fail(self, s: PickStatus, t: float, stage: str, reason: str, **kw) -> PickStatus:
        return replace(
            s,
            stage="failed",
            failed_stage=stage,
            reason=reason,
            times={**s.times, "failed": t, "end": t},
            **kw,
        )

    def _observe(self, context, s: PickStatus, t: float) -> PickStatus:
        p = self.params
        q_now = np.array(self._q.Eval(context))
        timings = dict(s.timings)
        t0 = time.perf_counter()
        problem = self._perception.Eval(context)  # renders, extracts the target
        timings["perception"] = timings.get("perception", 0.0) + time.perf_counter() - t0
        s = replace(
            s,
            stage="observe",
            times={**s.times, "observe": t},
            timings=timings,
            q_hold=q_now,
            looks=s.looks + 1,
        )
        if problem:
            return self._fail(s, t, "perception", problem)
        if p.second_look and s.looks == 1 and self._look.HasValue(context):
            t3 = time.perf_counter()
            q_look = self._look.Eval(context)
            timings["look"] = time.perf_counter() - t3
            if q_look is not None and np.max(np.abs(q_look - q_now)) > 1e-3:
                t_l = t + max(p.min_look_time, np.max(np.abs(q_look - q_now)) / p.max_joint_speed)
                return replace(
                    s,
                    stage="look",
                    arm_trajectory=_segment(t, t_l, q_now, np.asarray(q_look)),
                    times={**s.times, "look": t, "relook": t_l + p.look_settle_time},
                    timings=timings,
                )
        t1 = time.perf_counter()
        outcome: GraspOutcome = self._grasp.Eval(context)
        timings["estimation"] = time.perf_counter() - t1
        if outcome.grasp is None:
            return self._fail(s, t, "estimation", outcome.error)
        grasp = outcome.grasp
        t2 = time.perf_counter()
        result: ValidationResult = self._validation.Eval(context)
        timings["validation"] = time.perf_counter() - t2
        s = replace(s, grasp=grasp, validation=result, timings=timings)
        if not result.ok:
            return self._fail(s, t, "no_valid_candidate", result.summary())
        # plan: approach, descend, (close), lift, hold
        t_a = t + max(
            p.min_approach_time, np.max(np.abs(result.q_pregrasp - q_now)) / p.max_joint_speed
        )
        t_d = t_a + p.descend_time
        opening = float(min(self.max_opening, result.grasp.width))
        # the fingers travel the pre-grasp opening (each half of it), then squeeze
        travel = 0.5 * opening / self.finger_speed if self.finger_speed else 0.0
        t_c = t_d + travel + p.close_time
        t_l = t_c + p.lift_time
        t_h = t_l + p.hold_time
        traj = _segment(t, t_a, q_now, result.q_pregrasp)
        traj.ConcatenateInTime(_segment(t_a, t_d, result.q_pregrasp, result.q_grasp))
        traj.ConcatenateInTime(_segment(t_d, t_c, result.q_grasp, result.q_grasp))
        traj.ConcatenateInTime(_segment(t_c, t_l, result.q_grasp, result.q_lift))
        traj.ConcatenateInTime(_segment(t_l, t_h, result.q_lift, result.q_lift))
        times = {
            **s.times,
            "approach": t,
            "descend": t_a,
            "close": t_d,
            "lift": t_c,
            "hold": t_l,
            "done": t_h,
            "end": t_h,
        }
        return replace(
            s,
            stage="approach",
            arm_trajectory=traj,
            opening_open=opening,
            times=times,
            grasp=result.grasp,
        )

    def _advance(self, context, s: PickStatus, t: float) -> PickStatus | None:
        order = ("approach", "descend", "close", "lift", "hold", "done")
        stage = s.stage
        for name in order:
            if t >= s.times[name] - 1e-9:
                stage = name
        if stage == s.stage:
            return None
        if s.stage == "close" and stage != "close":
            opening = float(self._gripper.Eval(context)[0])
            if opening < self.params.missed_opening:
                return self._fail(
                    s,
                    t,
                    "execution",
                    f"the fingers closed on nothing (opening {1e3 * opening:.1f} mm)",
                )
        return replace(s, stage=stage)

    # -- outputs ------------------------------------------------------------------------
    def _calc_arm(self, context, output):
        s: PickStatus = context.get_abstract_state(self._state).get_value()
        if s.arm_trajectory is None:
            q = s.q_hold if s.q_hold is not None else np.zeros(output.size())
        else:
            traj = s.arm_trajectory
            t = min(max(context.get_time(), traj.start_time()), traj.end_time())
            q = traj.value(t)[:, 0]
            if s.stage == "failed" and s.times.get("failed", np.inf) < traj.end_time():
                q = traj.value(min(t, s.times["failed"]))[:, 0]
        output.SetFromVector(q)

    def _calc_gripper(self, context, output):
        s: PickStatus = context.get_abstract_state(self._state).get_value()
        closing = (
            "close" in s.times and context.get_time() >= s.times["close"] and s.stage != "failed"
        )
        output.SetFromVector([0.0 if closing else s.opening_open])

    def _calc_status(self, context, output):
        output.set_value(context.get_abstract_state(self._state).get_value())


@dataclass
class PickDiagram:
    """Handles on a pick diagram's parts (``station``: the simulated or the
    hardware station it was built over)."""

    diagram: object
    station: object
    controller: PickController
    extraction: TargetExtractionSystem
    estimator: GraspEstimationSystem
    validator: GraspValidatorSystem
    scenario: Scenario
    camera: str
    look_planner: LookAtPlanner | None = None


def station_camera_intrinsics(station, scenario: Scenario, camera: str) -> CameraIntrinsics:
    """The intrinsics of a station's camera: its camera source's (a hardware
    station's ``{camera}.source``), else the simulated camera's of the scenario."""
    if station.HasSubsystemNamed(f"{camera}.source"):
        return station.GetSubsystemByName(f"{camera}.source").intrinsics
    return camera_intrinsics(scenario, camera)


def make_pick_diagram(
    station,
    scenario: Scenario,
    method: GraspMethod,
    *,
    camera: str | None = None,
    intrinsics: CameraIntrinsics | None = None,
    validator_params: GraspValidatorParams | None = None,
    pick_params: PickParams | None = None,
    depth_noise=None,
    depth_tare: bool = False,
) -> PickDiagram:
    """A built ``station`` (simulated, :func:`~egrasp_drake.systems.station.make_sim_station`,
    or hardware, :func:`~egrasp_drake.systems.hardware.make_hardware_station`, of
    ``scenario``) with the controller on it: target extraction, the grasp
    ``method`` (an object with ``estimate(target, environment, X_WB)``, e.g.
    :func:`~egrasp_drake.methods.registry.make_method`'s), the validator, the
    look planner (wrist camera) and :class:`PickController`.

    Only the ports both stations have are wired: ``{camera}.depth_image``,
    ``{camera}.X_WC``, ``{arm}.position_measured``, ``{gripper}.state_measured``
    in, ``{arm}.position``, ``{gripper}.position`` out.  The diagram exports the
    input ``target_prompt`` (a :class:`~egrasp_drake.systems.perception.TargetPrompt`:
    which pixels are the target; a simulation fills it from the label image,
    a robot from a pixel or box), the output ``status`` (:class:`PickStatus`),
    and every other station port under its own name (``body_poses`` and the label
    images of a simulated station, a hardware camera source's inputs), so the
    caller can wire what only its station has.  Nothing in it knows the target's
    true pose or label: judging the outcome is the caller's.

    ``camera`` (default the scenario's first) is the one perceived with;
    ``intrinsics`` (default :func:`station_camera_intrinsics`) its pinhole model.
    ``depth_noise``: a depth-image noise model the extraction applies first
    (``TargetExtractionParams.stereo_noise``; seeded by each trial's noise draw).
    ``depth_tare``: measure the depth's scale on the scenario's first support, whose pose the
    robot knows (its top surface), and divide it out (``TargetExtractionParams.tare_plane``).
    """
    if not scenario.cameras:
        raise ValueError(f"{scenario.source}: a pick needs a camera")
    cam = scenario.camera(camera) if camera else scenario.cameras[0]
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", station)
    K = intrinsics or station_camera_intrinsics(station, scenario, cam.name)
    # the target and the noise are per trial: the target_prompt input, the noise parameter
    extraction = builder.AddNamedSystem(
        "target_extraction",
        TargetExtractionSystem(
            TargetExtractionParams(
                K,
                prompt_input=True,
                stereo_noise=depth_noise,
                tare_plane=support_plane(scenario) if depth_tare else None,
            )
        ),
    )
    gripper_spec = scenario.gripper.gripper_spec
    estimator = builder.AddNamedSystem("grasp_estimator", GraspEstimationSystem(method))
    a = scenario.arm
    X_WB = a.base_pose.GetDeterministicValue()
    wrist = cam.pose.GetDeterministicValue() if cam.mode == "wrist" else None
    validator = builder.AddNamedSystem(
        "grasp_validator",
        GraspValidatorSystem(
            GraspValidator(
                a.model,
                scenario.gripper.model,
                X_WB=X_WB,
                wrist_camera=wrist,
                params=validator_params,
            )
        ),
    )
    looker = (
        builder.AddNamedSystem("look_planner", LookAtPlanner(validator.validator))
        if wrist is not None
        else None
    )
    controller = builder.AddNamedSystem(
        "pick_controller",
        PickController(
            len(a.spec.joint_names),
            pick_params,
            max_opening=gripper_spec.max_opening,
            finger_speed=scenario.gripper.spec.finger_speed,
        ),
    )
    base = builder.AddNamedSystem("arm_base_pose", ConstantValueSource(AbstractValue.Make(X_WB)))

    c, g = cam.name, scenario.gripper.name
    builder.Connect(
        station.GetOutputPort(f"{c}.depth_image"), extraction.GetInputPort("depth_image")
    )
    builder.Connect(station.GetOutputPort(f"{c}.X_WC"), extraction.GetInputPort("X_WC"))
    builder.Connect(station.GetOutputPort(f"{c}.X_WC"), estimator.GetInputPort("X_WC"))
    builder.Connect(
        extraction.GetOutputPort("target_cloud"), estimator.GetInputPort("target_cloud")
    )
    builder.Connect(
        extraction.GetOutputPort("environment_cloud"), estimator.GetInputPort("environment_cloud")
    )
    builder.Connect(base.get_output_port(), estimator.GetInputPort("X_WB"))
    builder.Connect(estimator.GetOutputPort("grasp"), validator.GetInputPort("grasp"))
    builder.Connect(
        extraction.GetOutputPort("environment_cloud"), validator.GetInputPort("environment_cloud")
    )
    builder.Connect(
        station.GetOutputPort(f"{a.name}.position_measured"),
        validator.GetInputPort("arm.position_measured"),
    )
    builder.Connect(estimator.GetOutputPort("grasp"), controller.GetInputPort("grasp"))
    builder.Connect(validator.GetOutputPort("validation"), controller.GetInputPort("validation"))
    builder.Connect(
        extraction.GetOutputPort("status"), controller.GetInputPort("perception_status")
    )
    if looker is not None:  # a second, closer look needs the camera on the wrist
        builder.Connect(
            extraction.GetOutputPort("target_cloud"), looker.GetInputPort("target_cloud")
        )
        builder.Connect(
            station.GetOutputPort(f"{a.name}.position_measured"),
            looker.GetInputPort("arm.position_measured"),
        )
        builder.Connect(
            extraction.GetOutputPort("target_occlusion"), looker.GetInputPort("target_occlusion")
        )
        builder.Connect(
            looker.GetOutputPort("look_positions"), controller.GetInputPort("look_positions")
        )
    builder.Connect(
        station.GetOutputPort(f"{a.name}.position_measured"),
        controller.GetInputPort("arm.position_measured"),
    )
    builder.Connect(
        station.GetOutputPort(f"{g}.state_measured"),
        controller.GetInputPort("gripper.state_measured"),
    )
    builder.Connect(
        controller.GetOutputPort("arm.position"), station.GetInputPort(f"{a.name}.position")
    )
    builder.Connect(
        controller.GetOutputPort("gripper.position"), station.GetInputPort(f"{g}.position")
    )
    builder.ExportInput(extraction.GetInputPort("target_prompt"), "target_prompt")
    builder.ExportOutput(controller.GetOutputPort("status"), "status")
    # the station's other ports, for what only the caller's station has (see above)
    wired = {f"{a.name}.position", f"{g}.position"}
    for i in range(station.num_input_ports()):
        port = station.get_input_port(i)
        if port.get_name() not in wired:
            builder.ExportInput(port, port.get_name())
    for i in range(station.num_output_ports()):
        port = station.get_output_port(i)
        builder.ExportOutput(port, port.get_name())
    diagram = builder.Build()
    diagram.set_name("pick")
    return PickDiagram(
        diagram, station, controller, extraction, estimator, validator, scenario, cam.name, looker
    )
