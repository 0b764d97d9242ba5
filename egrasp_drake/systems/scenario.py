"""Scenarios: YAML files (``sim/*.yaml``) loaded into typed dataclasses.

A scenario names everything a station is built from: the plant settings
(Drake's ``MultibodyPlantConfig``), the arm and its base pose, the gripper and
its grip force, the cameras (Drake's ``CameraConfig`` plus where the camera
body is mounted), the supports (table, inclined board, bin) and the objects,
each at a fixed pose or at a random placement, and for hardware the LCM buses
(Drake's ``DrakeLcmParams``, as ``ApplyLcmBusConfig`` takes them) and the
driver channels.

Loading goes through Drake's ``yaml_load_typed``, so the YAML syntax is
Drake's (``!Rpy {deg: [...]}``, ``!FovDegrees {x: .., y: ..}``,
``!RenderEngineVtkParams {}``).  Before that, the raw YAML is checked against
the dataclasses here (:func:`egrasp_drake.yaml_io.check_schema`), so that a
bad file fails with :class:`ScenarioError` naming the file, the line, the key
path (``objects[1].placement.min_distance``) and what was expected; then
the values are validated (model names, distances, ranges)::

    scenario = load_scenario("sim/tabletop.yaml")
    poses = sample_placements(scenario, seed=3)   # {object name: RigidTransform}
"""

# (no "from __future__ import annotations": Drake's yaml needs real field types)

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.schema import Rotation, Transform
from pydrake.common.yaml import yaml_load_typed
from pydrake.geometry import RenderEngineVtkParams
from pydrake.lcm import DrakeLcmParams
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.sensors import CameraConfig

from egrasp_drake.estimation.errors import EgraspError
from egrasp_drake.estimation.gripper import GripperSpec
from egrasp_drake.estimation.validation import (
    MAX_COORDINATE,
)  # m: any pose's translation, any distance
from egrasp_drake.systems import models
from egrasp_drake.systems.robot_plant import model_frame_pose
from egrasp_drake.yaml_io import (
    SchemaError,
    YamlError,
    brief,
    check_schema,
    compose_yaml,
    locate,
    node_at,
)

__all__ = [
    "ArmConfig",
    "CameraMountConfig",
    "CameraSourceConfig",
    "GripperConfig",
    "HardwareConfig",
    "ObjectConfig",
    "RandomPlacement",
    "Scenario",
    "footprint",
    "footprints_overlap",
    "ScenarioError",
    "SupportConfig",
    "default_camera_config",
    "load_scenario",
    "sample_placements",
    "support_surface_pose",
    "SIM_DIR",
]

#: The repository's ``sim/`` folder of scenario files.
SIM_DIR = Path(__file__).resolve().parents[2] / "sim"


class ScenarioError(EgraspError):
    """A scenario file or value is wrong; the message names the file and key."""


# ---------------------------------------------------------------------------
# Schema


def _default_plant_config() -> MultibodyPlantConfig:
    return models.plant_config()


def default_camera_config(name: str = "camera") -> CameraConfig:
    """A D455 depth stream (848 x 480, 87 x 58 degrees) rendered with VTK,
    with rgb, depth and label images, depth range from the model."""
    c = models.D455
    cfg = CameraConfig()
    cfg.name = name
    cfg.width, cfg.height = c.width, c.height
    cfg.focal = CameraConfig.FovDegrees(x=c.fov_x_deg, y=c.fov_y_deg)
    cfg.z_near, cfg.z_far = c.depth_range
    cfg.clipping_near, cfg.clipping_far = 0.01, 10.0
    cfg.renderer_name = "vtk"
    cfg.renderer_class = RenderEngineVtkParams()
    cfg.rgb = cfg.depth = cfg.label = True
    cfg.fps = 30.0
    return cfg


@dataclass
class ArmConfig:
    """The arm.  ``name`` is the model-instance name and the port prefix
    (``{name}.position``); ``model`` a key of ``models.ARMS``; ``base_pose``
    X_W(base); ``initial_positions`` (rad, default the model's home);
    ``kp``/``kd`` per-joint PD gains of the position controller (default
    from the joints' effort limits)."""

    name: str = "arm"
    model: str = "ur10_class"
    base_pose: Transform = field(default_factory=Transform)
    initial_positions: list[float] | None = None
    kp: list[float] | None = None
    kd: list[float] | None = None
    gravity_compensation: bool = True

    @property
    def spec(self) -> models.ArmModel:
        return models.ARMS[self.model]

    def q0(self) -> np.ndarray:
        return np.array(
            self.initial_positions if self.initial_positions is not None else self.spec.home
        )

    def gains(self) -> tuple[np.ndarray, np.ndarray]:
        effort = np.array(self.spec.effort_limit)
        kp = np.array(self.kp) if self.kp is not None else 40.0 * effort
        kd = np.array(self.kd) if self.kd is not None else 0.05 * kp
        return kp, kd


@dataclass
class GripperConfig:
    """The gripper, welded to the arm's flange.  ``model`` a key of
    ``models.GRIPPERS``; ``grip_force`` (N, the effort limit of each finger,
    within the model's force range; default the model's); ``initial_opening``
    (m, default fully open)."""

    name: str = "gripper"
    model: str = "robotiq_2f85"
    grip_force: float | None = None
    initial_opening: float | None = None

    @property
    def spec(self) -> models.GripperModel:
        """The simulated gripper (Drake model, masses, gains) of ``model``."""
        return models.GRIPPERS[self.model]

    @property
    def gripper_spec(self) -> GripperSpec:
        """The estimator's :class:`GripperSpec` of ``model`` (the one its model holds)."""
        return self.spec.spec

    def force(self) -> float:
        return float(self.grip_force if self.grip_force is not None else self.spec.default_force)

    def opening0(self) -> float:
        return float(
            self.initial_opening if self.initial_opening is not None else self.spec.max_opening
        )


@dataclass
class CameraMountConfig:
    """A camera: the body model (``d455``), where its ``mount`` frame (back
    face) is welded -- ``mode: wrist`` (``pose`` is X_Flange(mount), on the
    arm's flange, eye-in-hand) or ``mode: fixed`` (``pose`` is X_W(mount)) --
    and Drake's ``CameraConfig`` for the rendered images.  The camera's name
    (port prefix ``{name}.rgb_image``) is ``config.name``.  The sensor sits at
    the body's ``depth_optical`` frame; ``config.X_PB`` is set by the station
    and must be left at its default.  ``depth_noise``: apply
    ``estimation.noise.StereoDepthNoise`` (default fields) to the depth image
    (seeded by ``noise_seed``)."""

    mode: str = "wrist"
    model: str = "d455"
    pose: Transform = field(default_factory=Transform)
    config: CameraConfig = field(default_factory=default_camera_config)
    depth_noise: bool = False
    noise_seed: int = 0

    @property
    def name(self) -> str:
        return self.config.name


@dataclass
class SupportConfig:
    """A static support welded to the world: ``model`` one of
    ``models.ENVIRONMENT`` (table, inclined_board, bin); ``pose`` X_W(model
    frame).  The table's model frame is on its top surface; the others stand
    on z = 0 of theirs (put them on the table with the table's pose)."""

    name: str = "table"
    model: str = "table"
    pose: Transform = field(default_factory=Transform)


@dataclass
class RandomPlacement:
    """An object resting on a support at a random place: horizontal distance
    from the arm base in ``[min_distance, max_distance]`` (m), bearing around
    the base (degrees from the base's x axis) in ``bearing_deg``, yaw about the
    support's normal in ``yaw_deg``; ``support`` names the support (default
    the first listed).  Samples that leave the support's usable area or come
    within ``clearance`` of another object are redrawn."""

    min_distance: float = 0.8
    max_distance: float = 1.0
    bearing_deg: list[float] = field(default_factory=lambda: [-25.0, 25.0])
    yaw_deg: list[float] = field(default_factory=lambda: [-180.0, 180.0])
    support: str = ""
    clearance: float = 0.01


@dataclass
class ObjectConfig:
    """An object: ``name`` (unique instance name), ``model`` (a key of
    ``models.OBJECTS``) and exactly one of ``pose`` (a fixed X_W(object), or
    relative to a support's surface frame with ``base_frame: <support
    name>``) or ``placement`` (a :class:`RandomPlacement`)."""

    name: str = ""
    model: str = ""
    pose: Transform | None = None
    placement: RandomPlacement | None = None

    @property
    def spec(self) -> models.ObjectModel:
        return models.OBJECTS[self.model]


@dataclass
class CameraSourceConfig:
    """Where a hardware camera's images come from: ``kind: realsense``
    (pyrealsense2; ``serial`` chooses the device, empty for the first) or
    ``kind: replay`` (recorded ``.npz`` frames; ``files`` are paths or glob
    patterns, relative to the scenario file; ``loop`` at the end)."""

    kind: str = "replay"
    files: list[str] = field(default_factory=list)
    loop: bool = True
    serial: str = ""
    fps: float = 30.0


@dataclass
class HardwareConfig:
    """The LCM side of the hardware station (and of the simulated driver).

    Arm: Drake's ``lcmt_iiwa_command``/``lcmt_iiwa_status`` sized for the
    arm's 6 joints, position-only control mode.  Gripper:
    ``lcmt_schunk_wsg_command``/``lcmt_schunk_wsg_status`` with the opening
    in mm and the force limit in N.  ``lcm_bus`` names an entry of
    ``Scenario.lcm_buses``.  ``cameras``: camera name -> its source."""

    lcm_bus: str = "default"
    arm_command_channel: str = "EGRASP_ARM_COMMAND"
    arm_status_channel: str = "EGRASP_ARM_STATUS"
    gripper_command_channel: str = "EGRASP_GRIPPER_COMMAND"
    gripper_status_channel: str = "EGRASP_GRIPPER_STATUS"
    command_period: float = 0.005
    arm_status_period: float = 0.005
    gripper_status_period: float = 0.02
    cameras: dict[str, CameraSourceConfig] = field(default_factory=dict)


@dataclass
class Scenario:
    """Everything a station is built from (see the module docstring)."""

    plant_config: MultibodyPlantConfig = field(default_factory=_default_plant_config)
    arm: ArmConfig = field(default_factory=ArmConfig)
    gripper: GripperConfig = field(default_factory=GripperConfig)
    cameras: list[CameraMountConfig] = field(default_factory=list)
    supports: list[SupportConfig] = field(default_factory=lambda: [SupportConfig()])
    objects: list[ObjectConfig] = field(default_factory=list)
    random_seed: int = 0
    lcm_buses: dict[str, DrakeLcmParams] = field(
        default_factory=lambda: {"default": DrakeLcmParams(lcm_url="memq://")}
    )
    hardware: HardwareConfig = field(default_factory=HardwareConfig)
    #: Where the scenario came from (set by load_scenario; not a YAML key).
    source: str = field(default="<scenario>", metadata={"yaml": False})

    def support(self, name: str = "") -> SupportConfig:
        if not self.supports:
            raise ScenarioError(f"{self.source}: no supports, but an object needs one")
        if not name:
            return self.supports[0]
        for s in self.supports:
            if s.name == name:
                return s
        raise ScenarioError(
            f"{self.source}: no support named {name!r}; supports: {[s.name for s in self.supports]}"
        )

    def camera(self, name: str) -> CameraMountConfig:
        for c in self.cameras:
            if c.name == name:
                return c
        raise ScenarioError(
            f"{self.source}: no camera named {name!r}; cameras: {[c.name for c in self.cameras]}"
        )


# ---------------------------------------------------------------------------
# Loading and validation


def load_scenario(path_or_text: str | Path, *, source: str | None = None) -> Scenario:
    """Loads a scenario from a file path (``str``/``Path`` naming an existing
    file; a bare name like ``"tabletop"`` is looked up in ``sim/``) or from
    YAML text.  Raises :class:`ScenarioError` naming the file (``source`` for
    text), the line and the key for unknown keys, wrong types and bad
    values."""
    text, src = _read(path_or_text, source)
    try:
        root = compose_yaml(text)
    except YamlError as e:
        raise ScenarioError(f"{src}: {e}") from None
    if root is None:
        raise ScenarioError(f"{src}: empty scenario")
    try:
        check_schema(root, Scenario, opaque=(Rotation,))  # (a Rotation's variants: Drake's check)
    except SchemaError as e:
        raise ScenarioError(e.located(src)) from None
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text)
    except Exception as e:  # Drake's message lacks the file; add it (and may quote a whole value)
        raise ScenarioError(f"{src}: {type(e).__name__}: {str(e)[:500]}") from None
    scenario.source = src
    validate_scenario(scenario, root)
    return scenario


def _read(path_or_text, source) -> tuple[str, str]:
    if isinstance(path_or_text, Path):
        p = path_or_text
    elif "\n" not in path_or_text and len(path_or_text) < 4096:
        p = Path(path_or_text)
        if not p.is_file() and (SIM_DIR / f"{path_or_text}.yaml").is_file():
            p = SIM_DIR / f"{path_or_text}.yaml"
        if not p.is_file():
            if path_or_text.endswith((".yaml", ".yml")) or "/" in path_or_text:
                raise ScenarioError(f"{path_or_text}: no such scenario file")
            return path_or_text, source or "<scenario text>"
    else:
        return path_or_text, source or "<scenario text>"
    if not p.is_file():
        raise ScenarioError(f"{p}: no such scenario file")
    return p.read_text(), source or str(p)


def validate_scenario(scenario: Scenario, root=None) -> None:
    """Checks the values (model names, ranges, unique names); raises
    :class:`ScenarioError` naming the file and key."""
    src = scenario.source

    def fail(key, message):
        raise ScenarioError(
            f"{locate(src, node_at(root, key) if root is not None else None)}: "
            f"key '{key}': {message}"
        )

    def one_of(key, value, known):
        if value not in known:
            fail(key, f"unknown name {brief(value)}; expected one of {sorted(known)}")

    pc = scenario.plant_config
    if not pc.time_step > 0:
        fail("plant_config.time_step", f"must be > 0 (a discrete plant), got {pc.time_step}")
    if pc.discrete_contact_approximation != "sap":
        fail(
            "plant_config.discrete_contact_approximation",
            f"must be 'sap' (TAMSI and lagged ignore the PD-controlled actuators), got "
            f"{brief(pc.discrete_contact_approximation)}",
        )
    one_of(
        "plant_config.contact_model",
        pc.contact_model,
        ("point", "hydroelastic", "hydroelastic_with_fallback"),
    )
    arm = scenario.arm
    one_of("arm.model", arm.model, models.ARMS)
    n = len(arm.spec.joint_names)
    for key in ("initial_positions", "kp", "kd"):
        v = getattr(arm, key)
        if v is not None and len(v) != n:
            fail(f"arm.{key}", f"expected {n} values (one a joint), got {len(v)}")
        if v is not None and key != "initial_positions" and min(v) < 0:
            fail(f"arm.{key}", f"gains must be >= 0, got {v}")
    q0 = arm.q0()
    lo, hi = np.array(arm.spec.joint_lower), np.array(arm.spec.joint_upper)
    if np.any(q0 < lo) or np.any(q0 > hi):
        fail(
            "arm.initial_positions",
            f"{q0.tolist()} outside the joint limits {lo.tolist()} .. {hi.tolist()}",
        )
    g = scenario.gripper
    one_of("gripper.model", g.model, models.GRIPPERS)
    f_lo, f_hi = g.spec.force_range
    if not f_lo <= g.force() <= f_hi:
        fail(
            "gripper.grip_force", f"{g.force()} N outside the {g.model}'s range {f_lo} .. {f_hi} N"
        )
    if not 0.0 <= g.opening0() <= g.spec.max_opening:
        fail("gripper.initial_opening", f"{g.opening0()} m outside 0 .. {g.spec.max_opening} m")
    if arm.name == g.name:
        fail("gripper.name", f"must differ from the arm's name {brief(arm.name)}")

    names = {arm.name, g.name}
    for i, cam in enumerate(scenario.cameras):
        key = f"cameras[{i}]"
        if cam.mode not in ("wrist", "fixed"):
            fail(f"{key}.mode", f"expected 'wrist' or 'fixed', got {brief(cam.mode)}")
        one_of(f"{key}.model", cam.model, models.CAMERAS)
        c = cam.config
        if not c.name or c.name in names:
            fail(
                f"{key}.config.name",
                f"camera names must be non-empty and unique, got {brief(c.name)}",
            )
        names.add(c.name)
        if c.width <= 0 or c.height <= 0:
            fail(f"{key}.config", f"image size must be positive, got {c.width} x {c.height}")
        if not 0 < c.z_near < c.z_far:
            fail(f"{key}.config.z_near", f"expected 0 < z_near < z_far, got {c.z_near}, {c.z_far}")
        if not c.fps > 0:
            fail(f"{key}.config.fps", f"must be > 0, got {c.fps}")
        if cam.pose.base_frame:
            fail(f"{key}.pose.base_frame", "leave it empty: the parent is set by 'mode'")
    for i, s in enumerate(scenario.supports):
        one_of(f"supports[{i}].model", s.model, models.ENVIRONMENT)
        if s.name in names:
            fail(f"supports[{i}].name", f"duplicate name {brief(s.name)}")
        names.add(s.name)
    support_names = {s.name for s in scenario.supports}
    for i, o in enumerate(scenario.objects):
        key = f"objects[{i}]"
        if not o.name:
            fail(f"{key}.name", "every object needs a name")
        if o.name in names:
            fail(f"{key}.name", f"duplicate name {brief(o.name)}")
        names.add(o.name)
        one_of(f"{key}.model", o.model, models.OBJECTS)
        if (o.pose is None) == (o.placement is None):
            fail(key, "give exactly one of 'pose' (fixed) or 'placement' (random)")
        if o.pose is not None and o.pose.base_frame and o.pose.base_frame not in support_names:
            fail(
                f"{key}.pose.base_frame",
                f"expected a support name {sorted(support_names)} or nothing (world)",
            )
        p = o.placement
        if p is not None:
            k = f"{key}.placement"
            if p.min_distance < 0:
                fail(f"{k}.min_distance", f"must be >= 0, got {p.min_distance}")
            if p.max_distance < 0:
                fail(f"{k}.max_distance", f"must be >= 0, got {p.max_distance}")
            if p.min_distance > p.max_distance:
                fail(
                    f"{k}.min_distance",
                    f"min_distance {p.min_distance} > max_distance {p.max_distance}",
                )
            if p.clearance < 0:
                fail(f"{k}.clearance", f"must be >= 0, got {p.clearance}")
            for r in ("bearing_deg", "yaw_deg"):
                v = getattr(p, r)
                if len(v) != 2 or v[0] > v[1]:
                    fail(f"{k}.{r}", f"expected [low, high] with low <= high, got {brief(v)}")
            if p.support and p.support not in support_names:
                fail(
                    f"{k}.support",
                    f"no support named {brief(p.support)}; supports: {sorted(support_names)}",
                )
            if not scenario.supports:
                fail(f"{k}", "a random placement needs a support")
    if scenario.hardware.lcm_bus not in scenario.lcm_buses:
        fail(
            "hardware.lcm_bus",
            f"{brief(scenario.hardware.lcm_bus)} is not in lcm_buses {sorted(scenario.lcm_buses)}",
        )
    for name, params in scenario.lcm_buses.items():
        # (an empty URL would be LCM's default, the LAN multicast bus: never by accident)
        if params is not None and not params.lcm_url.startswith(("memq://", "udpm://")):
            fail(
                f"lcm_buses.{name}.lcm_url",
                f"expected memq:// (in-process) or udpm://ADDRESS:PORT (a real "
                f"bus, named explicitly), got {brief(params.lcm_url)}",
            )
    camera_names = {c.name for c in scenario.cameras}
    for name, cs in scenario.hardware.cameras.items():
        k = f"hardware.cameras.{name}"
        if name not in camera_names:
            fail(k, f"no camera named {brief(name)}; cameras: {sorted(camera_names)}")
        if cs.kind not in ("realsense", "replay"):
            fail(f"{k}.kind", f"expected 'realsense' or 'replay', got {brief(cs.kind)}")
        if cs.kind == "replay" and not cs.files:
            fail(f"{k}.files", "a replay source needs recorded .npz files")
        if not cs.fps > 0:
            fail(f"{k}.fps", f"must be > 0, got {cs.fps}")
    _check_limits(scenario, fail)


#: Bounds on a scenario's numbers: outside them a pick runs for hours (a
#: 1e-9 s step, a 10^5-pixel-wide image) or goes wrong without a word (NaN).
TIME_STEP_RANGE = (
    1e-3,
    0.02,
)  # s: the models were checked at 0.005 s; the controller runs at 0.02 s
MAX_IMAGE_SIZE = 4096  # pixels, each side
MAX_FPS = 240.0  # camera frames per second
PERIOD_RANGE = (1e-4, 1.0)  # s: LCM publish periods
MAX_ANGLE_DEG = 360.0  # placement bearings and yaws
MAX_COUNTS = {"cameras": 8, "supports": 16, "objects": 64}


def _check_limits(scenario: Scenario, fail) -> None:
    """Every number finite and within the bounds above; ``fail(key, message)`` raises."""

    def within(key, value, lo, hi, unit=""):
        # (written so that NaN fails too)
        if not (isinstance(value, (int, float)) and lo <= value <= hi):
            fail(key, f"must be within [{lo:g}, {hi:g}]{unit}, got {brief(value)}")

    within(
        "plant_config.time_step",
        scenario.plant_config.time_step,
        *TIME_STEP_RANGE,
        " s (a smaller step runs proportionally longer; the models were checked at 0.005 s)",
    )
    for key, most in MAX_COUNTS.items():
        if len(getattr(scenario, key)) > most:
            fail(key, f"at most {most} {key}, got {len(getattr(scenario, key))}")
    poses = {"arm.base_pose": scenario.arm.base_pose}
    poses.update({f"cameras[{i}].pose": c.pose for i, c in enumerate(scenario.cameras)})
    poses.update({f"supports[{i}].pose": s.pose for i, s in enumerate(scenario.supports)})
    poses.update(
        {f"objects[{i}].pose": o.pose for i, o in enumerate(scenario.objects) if o.pose is not None}
    )
    for key, pose in poses.items():
        if pose.IsDeterministic():
            X = pose.GetDeterministicValue().GetAsMatrix4()
            if not (np.isfinite(X).all() and np.abs(X[:3, 3]).max() <= MAX_COORDINATE):
                fail(
                    key,
                    f"must be finite with a translation within {MAX_COORDINATE:g} m, got "
                    f"{brief(X[:3, 3].tolist())}",
                )
    for key in ("initial_positions", "kp", "kd"):
        v = getattr(scenario.arm, key)
        if v is not None and not np.isfinite(v).all():
            fail(f"arm.{key}", f"must be finite numbers, got {brief(list(v))}")
    for i, cam in enumerate(scenario.cameras):
        c = cam.config
        within(f"cameras[{i}].config.width", c.width, 1, MAX_IMAGE_SIZE, " pixels")
        within(f"cameras[{i}].config.height", c.height, 1, MAX_IMAGE_SIZE, " pixels")
        within(f"cameras[{i}].config.fps", c.fps, 1e-3, MAX_FPS, " frames/s")
        within(f"cameras[{i}].config.z_far", c.z_far, 0.0, MAX_COORDINATE, " m")
    for i, o in enumerate(scenario.objects):
        p, k = o.placement, f"objects[{i}].placement"
        if p is None:
            continue
        within(f"{k}.min_distance", p.min_distance, 0.0, MAX_COORDINATE, " m")
        within(f"{k}.max_distance", p.max_distance, 0.0, MAX_COORDINATE, " m")
        within(f"{k}.clearance", p.clearance, 0.0, 1.0, " m")
        for r in ("bearing_deg", "yaw_deg"):
            for j, v in enumerate(getattr(p, r)):
                within(f"{k}.{r}[{j}]", v, -MAX_ANGLE_DEG, MAX_ANGLE_DEG, " degrees")
    hw = scenario.hardware
    for key in ("command_period", "arm_status_period", "gripper_status_period"):
        within(f"hardware.{key}", getattr(hw, key), *PERIOD_RANGE, " s")
    for name, cs in hw.cameras.items():
        within(f"hardware.cameras.{name}.fps", cs.fps, 1e-3, MAX_FPS, " frames/s")


# ---------------------------------------------------------------------------
# Placements


def _X(t: Transform) -> RigidTransform:
    return t.GetDeterministicValue()


@functools.cache
def _surface_in_model(model: str) -> RigidTransform:
    """X_(model frame)(surface frame) of a support model, from its SDF."""
    # The support's single link sits at its model frame (the station welds the link there).
    return model_frame_pose(model, models.ENVIRONMENT[model].surface_frame)


#: Usable half extents (x, y) of each support's area, in its model frame
#: (the bin: inside its 1 cm walls).
_HALF_EXTENTS = {
    "table": (0.5 * models.TABLE.size[0], 0.5 * models.TABLE.size[1]),
    "inclined_board": (0.5 * models.INCLINED_BOARD.size[0], 0.5 * models.INCLINED_BOARD.size[1]),
    "bin": (0.5 * models.BIN.size[0] - 0.01, 0.5 * models.BIN.size[1] - 0.01),
}


def support_surface_pose(scenario: Scenario, name: str = "") -> RigidTransform:
    """X_WS of the named support's surface frame (z its normal)."""
    s = scenario.support(name)
    return _X(s.pose) @ _surface_in_model(s.model)


def support_plane(scenario: Scenario, name: str = "") -> tuple[tuple, tuple]:
    """The named support's top as ``(point, normal)`` in the world (the surface frame's origin
    and z axis): the plane the robot knows, e.g. for
    ``TargetExtractionParams.tare_plane``."""
    X = support_surface_pose(scenario, name)
    return tuple(map(float, X.translation())), tuple(map(float, X.rotation().matrix()[:, 2]))


def footprint(obj: models.ObjectModel, xy, yaw: float) -> np.ndarray:
    """Corners (4, 2) of the object's bounding-box footprint at ``xy``, ``yaw``."""
    c, s_ = math.cos(yaw), math.sin(yaw)
    hx, hy = 0.5 * obj.size[0], 0.5 * obj.size[1]
    local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
    return np.asarray(xy) + local @ np.array([[c, s_], [-s_, c]])


def footprints_overlap(a: np.ndarray, b: np.ndarray, gap: float) -> bool:
    """Whether two convex footprints come within ``gap`` (separating axes)."""
    for poly in (a, b):
        for i in range(len(poly)):
            e = poly[(i + 1) % len(poly)] - poly[i]
            n = np.array([-e[1], e[0]]) / (np.linalg.norm(e) + 1e-15)
            pa, pb = a @ n, b @ n
            if pa.max() + gap <= pb.min() or pb.max() + gap <= pa.min():
                return False
    return True


def _place_random(scenario, rng, p_WB, base_yaw, poses, placed, max_tries):
    """Draws the random placements into ``poses``; returns None, or why it failed."""
    for i, o in enumerate(scenario.objects):
        p = o.placement
        if p is None:
            continue
        sup = scenario.support(p.support)
        X_WM = _X(sup.pose)
        X_WS = X_WM @ _surface_in_model(sup.model)
        n_W = X_WS.rotation().col(2)
        if n_W[2] < 0.2:
            raise ScenarioError(
                f"{scenario.source}: key 'objects[{i}].placement.support': support "
                f"{sup.name!r} is too steep to rest on"
            )
        hx, hy = _HALF_EXTENTS[sup.model]
        for _ in range(max_tries):
            r = math.sqrt(rng.uniform(p.min_distance**2, p.max_distance**2))
            b = base_yaw + math.radians(rng.uniform(*p.bearing_deg))
            yaw = math.radians(rng.uniform(*p.yaw_deg))
            xy = p_WB[:2] + r * np.array([math.cos(b), math.sin(b)])
            # the point of the surface plane above/below xy
            p_WS = X_WS.translation()
            z = p_WS[2] - (n_W[0] * (xy[0] - p_WS[0]) + n_W[1] * (xy[1] - p_WS[1])) / n_W[2]
            p_W = np.array([xy[0], xy[1], z])
            p_S = X_WS.inverse() @ p_W
            X_WO = X_WS @ RigidTransform(
                RotationMatrix.MakeZRotation(yaw), [p_S[0], p_S[1], o.spec.rest_height]
            )
            R_WO = X_WO.rotation().matrix()
            foot = footprint(o.spec, xy, math.atan2(R_WO[1, 0], R_WO[0, 0]))
            # corners in the support's model frame (horizontal projection) inside its area
            corners_M = (
                X_WM.inverse().rotation().matrix()[:2, :2] @ (foot - X_WM.translation()[:2]).T
            ).T
            if np.any(np.abs(corners_M[:, 0]) > hx - p.clearance) or np.any(
                np.abs(corners_M[:, 1]) > hy - p.clearance
            ):
                continue
            if any(footprints_overlap(foot, q, p.clearance) for q in placed):
                continue
            poses[o.name] = X_WO
            placed.append(foot)
            break
        else:
            return (
                f"{scenario.source}: key 'objects[{i}].placement': no place found for {o.name!r} "
                f"on {sup.name!r} at {p.min_distance}-{p.max_distance} m, bearing {p.bearing_deg} "
                f"deg after {max_tries} tries (support too small or too crowded)"
            )
    return None


def sample_placements(
    scenario: Scenario, seed: int | None = None, max_tries: int = 300, rounds: int = 30
) -> dict[str, RigidTransform]:
    """Poses X_WO of every object: fixed ones as given, random ones drawn
    (seeded; ``seed`` defaults to ``scenario.random_seed``) resting on their
    support with the body origin ``rest_height`` (from models.py) above the
    surface.  Objects are placed in order, each redrawn up to ``max_tries``
    times, the whole set up to ``rounds`` times.  Raises
    :class:`ScenarioError` if no placement is found."""
    rng = np.random.default_rng(scenario.random_seed if seed is None else seed)
    X_WB = _X(scenario.arm.base_pose)
    p_WB = X_WB.translation()
    base_yaw = math.atan2(X_WB.rotation().matrix()[1, 0], X_WB.rotation().matrix()[0, 0])
    poses: dict[str, RigidTransform] = {}
    placed: list[np.ndarray] = []  # footprints (4, 2) in world xy
    for o in scenario.objects:
        if o.pose is not None:
            X = _X(o.pose)
            if o.pose.base_frame:
                X = support_surface_pose(scenario, o.pose.base_frame) @ X
            poses[o.name] = X
            R = X.rotation().matrix()
            placed.append(footprint(o.spec, X.translation()[:2], math.atan2(R[1, 0], R[0, 0])))
    fixed_poses, fixed_feet = dict(poses), list(placed)
    failure = None
    for _ in range(rounds):  # a crowded scene may need a fresh start
        poses, placed = dict(fixed_poses), list(fixed_feet)
        failure = _place_random(scenario, rng, p_WB, base_yaw, poses, placed, max_tries)
        if failure is None:
            break
    else:
        raise ScenarioError(failure)
    return {o.name: poses[o.name] for o in scenario.objects}
